"""One call for a whole map: the Hopf curves and the fold curves of one parameter, by one method."""

from __future__ import annotations

from ..errors import ShimmyInputError
from ..linear import DEFAULT_SPEED_RANGE
from .curves import StabilityMap, linear_shimmy_speed, parameter_unit
from .events import exact_event_curves
from .exact import exact_fold_curves
from .harmonic import harmonic_balance_fold_curves
from .hopf import hopf_curves
from .perturbation import perturbation_fold_curves

__all__ = ["stability_map", "MAP_METHODS"]

#: How the fold curves of a map are found.
MAP_METHODS = ("perturbation", "shooting", "harmonic-balance")


def stability_map(model, name, value_from, value_to, method="perturbation", *, stations=(),
                  speed_range=DEFAULT_SPEED_RANGE, speed_max_ratio=8.0, events=True, **options):
    """The curves of the (V, p) map of parameter ``name`` over [value_from, value_to] (SI).

    Parameters
    ----------
    model : ShimmyModel
        The gear and its nonlinear terms; ``name`` is varied from it.
    name : str
        Any named parameter (``coulomb_friction``, ``freeplay``, ``torsional_damping``, ...,
        ``<entry>.<field>`` of a term, e.g. ``damper.coefficient``).
    value_from, value_to : float
        The range, SI (either order; equal values give the map at one value).
    method : {"perturbation", "shooting", "harmonic-balance"}
        How the fold curves are found (the Hopf curves are linear, the same for all):
        continued in two parameters (perturbation, shooting), or the harmonic-balance turning
        points on a grid of the parameter (:mod:`shimmylib.maps.harmonic`).
    stations : sequence of float
        Values of p the fold curves land on exactly.
    events : bool
        Shooting: add the exact grazing and sticking curves (:mod:`shimmylib.maps.events`).
    **options
        Passed to the fold-curve function.

    Returns
    -------
    StabilityMap
        Hopf curves (every critical speed in ``speed_range``), fold curves (and, by shooting,
        grazing and sticking curves) and fold ends;
        no fold curve in the range is an answer (an empty list), not an error.
    """
    si_unit = parameter_unit(name, model)
    if method not in MAP_METHODS:
        raise ShimmyInputError(f"method: got {method!r}; expected one of {', '.join(MAP_METHODS)} for a map")
    lo, hi = sorted((float(value_from), float(value_to)))
    v0 = linear_shimmy_speed(model).speed
    curves = hopf_curves(model, name, lo, hi, speed_range=speed_range)
    if method == "perturbation":
        folds, ends = perturbation_fold_curves(model, name, lo, hi, stations=stations,
                                               speed_max_ratio=speed_max_ratio, **options)
    elif method == "harmonic-balance":
        folds, ends = harmonic_balance_fold_curves(model, name, lo, hi, stations=stations,
                                                   speed_max_ratio=speed_max_ratio, **options)
    else:
        folds, ends = exact_fold_curves(model, name, lo, hi, stations=stations, speed_max_ratio=speed_max_ratio,
                                        **options)
        if events:  # the grazing and sticking curves (issue 9, item 4)
            folds = folds + exact_event_curves(model, name, lo, hi, stations=stations)
    return StabilityMap(parameter=name, reference_speed=v0, curves=curves + folds, fold_ends=ends, si_unit=si_unit)
