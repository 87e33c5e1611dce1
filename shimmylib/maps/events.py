"""Grazing and sticking curves of the exact gear in (V, p) (issue 9, item 4).

Each curve is the event chain of :mod:`shimmylib.exact.grazing` (the cycle as its fixed
sequence of affine pieces, one event held at the tangency with a band edge or at
``|T| = C_cf``) continued by pseudo-arclength with the speed and the parameter free. It is
seeded where a one-parameter exact branch, continued from 0.9 V0 down in speed (the Fig. 3
branch), ends at a grazing or sticking event; a curve ends where the cycle's sequence of
events changes (another event joins in) or at the parameter range.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ShimmyInputError
from ..exact.continuation import continue_branch
from ..exact.grazing import branch_end_event, event_curve
from ..integration import ConvergenceError
from .curves import MapCurve, MapPoint, linear_shimmy_speed, parameter_value, with_parameter

__all__ = ["exact_event_curves"]


def exact_event_curves(model, name, value_from, value_to, *, seeds=None, start_ratios=(0.9, 1.05), stations=(), ds=0.05,
                       max_points=200):
    """Grazing and sticking curves of the exact gear in (V, p).

    Parameters
    ----------
    model : ShimmyModel
    name : str
        Any named parameter.
    value_from, value_to : float
        The range, SI.
    seeds : sequence of float, optional
        Values of p where the branch of the smallest cycle at ``start_ratios`` x V0 (the first
        that ends at an event) is continued down to its event; default the gear's own value
        (else the middle of the range). A seed on a curve found is skipped; a curve of another
        kind of event (e.g. the grazing from inside the band at low friction) needs its own seed.
    stations : sequence of float
        Values of p (SI) the curves land on exactly.

    Returns
    -------
    list of MapCurve
        ``kind`` ``"grazing"`` or ``"sticking"``, ``method="shooting"``, points in the order of p.
    """
    lo, hi = sorted((float(value_from), float(value_to)))
    v0 = linear_shimmy_speed(model).speed
    if seeds is None:  # the gear's own value (else the middle of the range)
        own = parameter_value(model, name)
        seeds = [own if lo <= own <= hi else 0.5 * (lo + hi)]
    curves = []
    for p in seeds:
        if any(c.points and c.points[0].value <= p <= c.points[-1].value for c in curves):
            continue
        mp = with_parameter(model, name, float(p))
        ev = None
        for ratio in start_ratios:  # the smallest cycle at each start speed, continued down to its end
            try:
                v0p = linear_shimmy_speed(mp).speed
                br = continue_branch(mp, ratio * v0p, 0.05 * v0p)
            except (ShimmyInputError, ConvergenceError):
                continue
            ev = branch_end_event(mp, br)
            if ev is not None and ev.exact:
                break
        if ev is None or not ev.exact:
            continue
        try:
            pts, why = event_curve(mp, name, lo, hi, br.points[-1], ev.kind, stations=stations, ds=ds,
                                   max_points=max_points, speed_max=8.0 * v0)
        except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError):
            continue
        points = [MapPoint(speed=q.speed, value=q.value, amplitude=q.amplitude, omega=q.omega) for q in pts
                  if math.isfinite(q.speed)]
        curves.append(MapCurve(ev.kind, name, "shooting", points, why))
    return curves
