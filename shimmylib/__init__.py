"""shimmylib: nonlinear landing-gear shimmy after Gordon (2002), J. Aircraft 39(2).

Packages show the architecture: :mod:`system` (the one gear definition every method reads:
:class:`ShimmySystem`, its terms, the Appendix A gear, gear files) and :mod:`exact` (the exact
numerics). Modules follow the paper: :mod:`units`, :mod:`parameters` (Appendix B),
:mod:`linear` (Sec. III.A), :mod:`multiple_scales` (Secs. II-IV), :mod:`closed_forms`
(Sec. V); :mod:`model`, :mod:`integration`, :mod:`orbits` keep the first layout's names; :mod:`claims`,
:mod:`figures`, :mod:`report`, :mod:`cli`; :mod:`api` is the one dispatch
(:func:`critical_speeds`, :func:`limit_cycles`, :func:`branch`) they share.
"""

from . import api
from .api import branch, critical_speeds, limit_cycles
from .errors import ShimmyInputError
from .model import ShimmyModel
from .parameters import GearParameters, Nonlinearities, appendix_b, load_gear, nonlinearities_from
from .system import (
    CoulombFriction,
    FreeplaySpring,
    QuadraticDamper,
    ShimmySystem,
    appendix_a_system,
    load_system,
)
from .units import Q_, ureg

__all__ = [
    "api",
    "critical_speeds",
    "limit_cycles",
    "branch",
    "ShimmyInputError",
    "ShimmyModel",
    "ShimmySystem",
    "FreeplaySpring",
    "CoulombFriction",
    "QuadraticDamper",
    "appendix_a_system",
    "load_system",
    "GearParameters",
    "Nonlinearities",
    "appendix_b",
    "load_gear",
    "nonlinearities_from",
    "ureg",
    "Q_",
]

__version__ = "0.1.0"
