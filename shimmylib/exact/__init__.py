"""The exact numerics: one flow per kind of system, and the methods built on it.

* :mod:`.flow` -- the closed-form piecewise-affine flow (:class:`PiecewiseAffineFlow`);
* :mod:`.smooth` -- the event-located DOP853 flow with variational equations, for smooth
  terms such as the orifice damper (:class:`SmoothFlow`);
* :mod:`.paper` -- the paper's fixed-step RK4;
* :mod:`.simulation` -- :func:`simulate`, :func:`stable_limit_cycle`;
* :mod:`.section`, :mod:`.shooting` -- shooting, Floquet multipliers, all cycles at a speed;
* :mod:`.scan` -- the reduced section map; :mod:`.continuation` -- branches and folds;
* :mod:`.tolerances` -- every tolerance, in one place.
"""

from .common import amplitude_scale, converged, oscillatory_eigenvector, static_force
from .continuation import (
    END_AMPLITUDE_UNBOUNDED,
    END_AMPLITUDE_ZERO,
    END_FAILED,
    END_GRAZING,
    END_MAX_POINTS,
    END_RANGE,
    END_STICKING,
    continue_branch,
)
from .flow import PEAK_KINDS, FlowResult, PiecewiseAffineFlow, SwitchEvent
from .paper import PAPER_TIME_STEP
from .scan import scan_section_map
from .section import ShootingProblem, make_flow
from .shooting import ShootingResult, floquet_multipliers, grazing_margins, limit_cycles, periodic_orbit
from .simulation import ConvergenceError, Trajectory, simulate, stable_limit_cycle

__all__ = [
    "PiecewiseAffineFlow",
    "FlowResult",
    "SwitchEvent",
    "PEAK_KINDS",
    "PAPER_TIME_STEP",
    "Trajectory",
    "ConvergenceError",
    "simulate",
    "stable_limit_cycle",
    "ShootingProblem",
    "ShootingResult",
    "make_flow",
    "periodic_orbit",
    "limit_cycles",
    "floquet_multipliers",
    "grazing_margins",
    "scan_section_map",
    "continue_branch",
    "amplitude_scale",
    "static_force",
    "oscillatory_eigenvector",
    "converged",
    "END_RANGE",
    "END_GRAZING",
    "END_AMPLITUDE_ZERO",
    "END_AMPLITUDE_UNBOUNDED",
    "END_MAX_POINTS",
    "END_FAILED",
    "END_STICKING",
]
