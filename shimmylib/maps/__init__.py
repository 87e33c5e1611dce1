"""Stability maps in (V, p): Hopf, fold, grazing and sticking curves of the shimmy gear (issue 9).

Modules, one concept each:

* :mod:`~shimmylib.maps.curves`: result types and :func:`with_parameter` (any named parameter);
* :mod:`~shimmylib.maps.hopf`: every linear critical speed continued along p;
* :mod:`~shimmylib.maps.perturbation`: fold-of-cycles curves of the amplitude equation
  (Eq. 39), their end on V = V0 from its large-amplitude limit;
* :mod:`~shimmylib.maps.similarity`: the friction-freeplay similarity law;
* :mod:`~shimmylib.maps.exact`: fold-of-cycles curves of the exact gear (augmented shooting);
* :mod:`~shimmylib.maps.events`: grazing and sticking curves of the exact gear (event chains);
* :mod:`~shimmylib.maps.assemble`: :func:`stability_map`, one map by one method;
* :mod:`~shimmylib.maps.regions`: the (V, p) plane shaded by what the gear does;
* :mod:`~shimmylib.maps.plot`: the figure.
"""

from .assemble import MAP_METHODS, stability_map
from .curves import (
    CURVE_KINDS,
    PARAMETER_KINDS,
    FoldEnd,
    MapCurve,
    MapPoint,
    StabilityMap,
    parameter_kind,
    parameter_to_si,
    parameter_value,
    with_parameter,
)
from .events import exact_event_curves
from .exact import FoldShooting, exact_fold_curves, extrapolated_end
from .hopf import critical_near, hopf_curves
from .perturbation import (
    PerturbationFamily,
    closed_form_fold_end_ratio,
    fold_end,
    large_amplitude_coefficients,
    perturbation_fold_curves,
    perturbation_folds,
)
from .plot import plot_stability_map
from .regions import REGIONS, RegionMap, classify, region_map
from .similarity import curve_at_freeplay, friction_freeplay_ratio, ratio_points, scale_nonlinearities

__all__ = [
    "MAP_METHODS",
    "stability_map",
    "CURVE_KINDS",
    "PARAMETER_KINDS",
    "FoldEnd",
    "MapCurve",
    "MapPoint",
    "StabilityMap",
    "parameter_kind",
    "parameter_to_si",
    "parameter_value",
    "with_parameter",
    "exact_event_curves",
    "FoldShooting",
    "exact_fold_curves",
    "extrapolated_end",
    "critical_near",
    "hopf_curves",
    "PerturbationFamily",
    "closed_form_fold_end_ratio",
    "fold_end",
    "large_amplitude_coefficients",
    "perturbation_fold_curves",
    "perturbation_folds",
    "curve_at_freeplay",
    "friction_freeplay_ratio",
    "ratio_points",
    "scale_nonlinearities",
    "plot_stability_map",
    "REGIONS",
    "RegionMap",
    "classify",
    "region_map",
]
