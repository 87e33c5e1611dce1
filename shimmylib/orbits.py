"""Exact periodic orbits (shooting, Floquet, all cycles at a speed, continuation): the names of
the first layout. The code lives in :mod:`shimmylib.exact` (:mod:`~shimmylib.exact.shooting`,
:mod:`~shimmylib.exact.scan`, :mod:`~shimmylib.exact.continuation`)."""

from .exact.continuation import (
    END_AMPLITUDE_UNBOUNDED,
    END_AMPLITUDE_ZERO,
    END_FAILED,
    END_GRAZING,
    END_MAX_POINTS,
    END_RANGE,
    END_STICKING,
    continue_branch,
)
from .exact.scan import scan_section_map
from .exact.shooting import floquet_multipliers, grazing_margins, limit_cycles, periodic_orbit

__all__ = [
    "periodic_orbit",
    "limit_cycles",
    "continue_branch",
    "floquet_multipliers",
    "scan_section_map",
    "END_RANGE",
    "END_GRAZING",
    "END_AMPLITUDE_ZERO",
    "END_AMPLITUDE_UNBOUNDED",
    "END_MAX_POINTS",
    "END_FAILED",
    "END_STICKING",
    "grazing_margins",
]
