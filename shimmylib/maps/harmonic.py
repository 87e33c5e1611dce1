"""Fold-of-cycles curves by harmonic balance: the third opinion on a map (issues 9 and 11).

The harmonic-balance turning points (:func:`shimmylib.harmonic_balance.harmonic_balance_branch`,
the extrema of V(X) of the first-harmonic balance at the true speed) are found at each value of
the parameter on a grid (plus the ``stations``), and joined into curves in order of the
parameter. Unlike the perturbation and exact fold curves (continued in two parameters), this is
a sweep of one-parameter branches: each costs about half a second, so a 24-point curve takes
about 10 s. A value with no turning point in the speed range ends a curve; the curve pieces are
kept apart.
"""

from __future__ import annotations

import numpy as np

from .curves import MapCurve, MapPoint, linear_shimmy_speed, with_parameter

__all__ = ["harmonic_balance_fold_curves"]


def harmonic_balance_fold_curves(model, name, value_from, value_to, *, stations=(), points=24,
                                 speed_max_ratio=8.0, speed_min_ratio=0.2):
    """The harmonic-balance fold curves of parameter ``name`` over [value_from, value_to] (SI).

    Parameters
    ----------
    model : ShimmyModel or ShimmySystem
    name : str
        Any named parameter.
    value_from, value_to : float
        The range, SI.
    stations : sequence of float
        Values of p the curve is evaluated at exactly (added to the grid).
    points : int
        Grid values of p (geometric when the range is positive, else linear).
    speed_max_ratio, speed_min_ratio : float
        The speed range searched for turning points, in units of the gear's V0.

    Returns
    -------
    (list of MapCurve, list)
        The fold curves (kind ``"fold"``, method ``"harmonic-balance"``) and no fold ends (the
        large-amplitude end of a fold curve is located by the perturbation method, whose
        amplitude equation has a closed large-amplitude limit).
    """
    from ..harmonic_balance import harmonic_balance_branch

    lo, hi = sorted((float(value_from), float(value_to)))
    if lo == hi:
        grid = np.array([lo])
    elif lo > 0:
        grid = np.geomspace(lo, hi, max(int(points), 2))
    else:
        grid = np.linspace(lo, hi, max(int(points), 2))
    grid = np.unique(np.r_[grid, [s for s in stations if lo <= s <= hi]])
    v0 = linear_shimmy_speed(model).speed
    pieces, current = [], []
    for p in grid:
        varied = with_parameter(model, name, float(p))
        branch = harmonic_balance_branch(varied, speed_min_ratio * v0, speed_max_ratio * v0)
        turning = branch.turning_points
        if not turning:
            if current:
                pieces.append(current)
            current = []
            continue
        current.append([MapPoint(speed=t.speed, value=float(p), amplitude=t.amplitude) for t in turning])
    if current:
        pieces.append(current)
    curves = []
    for piece in pieces:
        n_folds = max(len(row) for row in piece)
        for k in range(n_folds):  # the k-th turning point (by amplitude order) of each value, joined
            pts = [row[k] for row in piece if len(row) > k]
            curves.append(MapCurve(
                kind="fold", parameter=name, method="harmonic-balance", points=pts,
                end_reason=(f"harmonic-balance turning points at {len(pts)} values of {name} "
                            f"(one-parameter branches over {speed_min_ratio:g}-{speed_max_ratio:g} V0)"),
            ))
    return curves, []
