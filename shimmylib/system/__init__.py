"""The system and its parts: one object every analysis reads.

* :class:`ShimmySystem` -- ``M q' + (K0 + V K1) q = sum of terms``, named states, SI floats;
* the terms (:mod:`.nonlinearities`): :class:`FreeplaySpring`, :class:`CoulombFriction`,
  :class:`QuadraticDamper`;
* :func:`appendix_a_system` -- the paper's gear (Appendix A, Eqs. A19-A29, written once);
* :func:`load_system` -- a gear file, ``[gear]`` (Appendix A) or ``[state_space]``.
"""

from .appendix_a import AppendixA, appendix_a_system
from .files import load_system
from .nonlinearities import STUCK, CoulombFriction, FreeplaySpring, Nonlinearity, QuadraticDamper, deadzone
from .system import ShimmySystem, as_system

__all__ = [
    "ShimmySystem",
    "as_system",
    "Nonlinearity",
    "FreeplaySpring",
    "CoulombFriction",
    "QuadraticDamper",
    "STUCK",
    "deadzone",
    "AppendixA",
    "appendix_a_system",
    "load_system",
]
