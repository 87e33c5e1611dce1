"""Time integration of the nonsmooth shimmy equations (Eq. 95): the names of the first layout.

The code lives in :mod:`shimmylib.exact`: the exact flow (:mod:`shimmylib.exact.flow`),
the paper's RK4 (:mod:`shimmylib.exact.paper`), :func:`simulate` and
:func:`stable_limit_cycle` (:mod:`shimmylib.exact.simulation`).
"""

from .exact.common import amplitude_scale, converged, oscillatory_eigenvector, static_force
from .exact.flow import PEAK_KINDS, FlowResult, PiecewiseAffineFlow, SwitchEvent
from .exact.paper import PAPER_TIME_STEP
from .exact.simulation import ConvergenceError, Trajectory, simulate, stable_limit_cycle

__all__ = [
    "SwitchEvent",
    "Trajectory",
    "ConvergenceError",
    "simulate",
    "stable_limit_cycle",
    "static_torque",
    "PAPER_TIME_STEP",
    "PEAK_KINDS",
    "amplitude_scale",
    "PiecewiseAffineFlow",
    "FlowResult",
    "oscillatory_eigenvector",
    "converged",
]


def static_torque(model, q):
    """The static torque T = -k1 theta - k3 y + k_theta clip(theta, -theta_fp, theta_fp) of the
    Appendix A gear: :func:`shimmylib.exact.common.static_force` of its friction term."""
    return static_force(model, q)
