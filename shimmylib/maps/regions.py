"""The region map: the (V/V0, p) plane shaded by what the gear does.

Regions (from the limit cycles at each point):

* ``decays``: no limit cycle, below V0: every disturbance dies out;
* ``bounded cycle``: stable cycles only: every disturbance ends on a small bounded cycle;
* ``bistable``: an unstable cycle exists: a disturbance beyond it diverges, a smaller one
  settles to rest or to the stable cycle (the unstable cycle is the largest safe
  disturbance, :mod:`shimmylib.design`);
* ``divergent``: no cycle, above V0: every disturbance grows.

Perturbation: G is affine in V (Eq. 39), so the cycles at (V, p) are the crossings of the
level V by the branch V_b(A) of :meth:`~shimmylib.multiple_scales.MultipleScales.branch_speed`,
sampled once per p; a root is stable when dG/dA = -beta'_R A dV_b/dA > 0. Shooting: every
cycle at every grid point by :func:`shimmylib.orbits.limit_cycles` (about a second a point),
or, given the map's continued curves, once per interval between them on each row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShimmyInputError
from .curves import linear_shimmy_speed, with_parameter
from .perturbation import PerturbationFamily

__all__ = ["REGIONS", "RegionMap", "region_map", "classify"]

#: Region names, indexed by the codes of :attr:`RegionMap.codes`.
REGIONS = ("decays", "bounded cycle", "bistable", "divergent")


@dataclass
class RegionMap:
    """Region codes on a grid: ``codes[i, j]`` at ``values[i]`` (SI) and ``speed_ratios[j]`` (V / reference)."""

    parameter: str
    method: str
    values: np.ndarray
    speed_ratios: np.ndarray
    codes: np.ndarray
    reference_speed: float

    def region(self, i, j):
        return REGIONS[int(self.codes[i, j])]


def classify(n_stable, n_unstable, above_v0):
    """The region code of a point with that many stable and unstable cycles."""
    if n_unstable:
        return 2
    if n_stable:
        return 1
    return 3 if above_v0 else 0


def _crossings(curves, p):
    """Speeds (m/s) where the curves cross the parameter value p (linear between their points)."""
    out = []
    for c in curves:
        pts = c.points
        for a, b in zip(pts[:-1], pts[1:]):
            if a.value == b.value or not min(a.value, b.value) <= p <= max(a.value, b.value):
                continue
            f = (p - a.value) / (b.value - a.value)
            out.append(a.speed + f * (b.speed - a.speed))
    return out


def region_map(model, name, values, speed_ratios, method="perturbation", samples=400, curves=None):
    """Region codes on the grid ``values`` (SI) x ``speed_ratios`` (V / V0 of ``model``).

    Parameters
    ----------
    curves : sequence of MapCurve, optional
        Shooting only: the continued curves of the map (Hopf, fold, grazing, sticking, e.g.
        ``stability_map(..., "shooting").curves``). The region changes only across them, so
        each row is solved once per interval between the curves' crossings of it (at the grid
        speed nearest the interval's middle) and the interval takes that code: a few solves a
        row instead of one a grid point. A boundary missing from ``curves`` is missed; without
        ``curves`` every grid point is solved.

    Returns
    -------
    RegionMap
    """
    values = np.asarray(values, dtype=float)
    speed_ratios = np.asarray(speed_ratios, dtype=float)
    v_ref = linear_shimmy_speed(model).speed
    codes = np.zeros((values.size, speed_ratios.size), dtype=int)
    if method == "perturbation":
        fam = PerturbationFamily(model, name)
        for i, p in enumerate(values):
            mp = with_parameter(model, name, float(p))
            try:
                ms = fam.solution(float(p))
            except ShimmyInputError:  # no destabilizing critical speed: linear-unstable everywhere
                codes[i, :] = 3
                continue
            above = speed_ratios * v_ref > ms.V0
            if not (mp.nonlinear.has_friction or mp.nonlinear.has_freeplay):
                codes[i, :] = np.where(above, 3, 0)
                continue
            kinks = ms.kink_amplitudes()
            hi = 0.5
            if kinks and kinks[-1] < hi:
                grid = kinks[-1] * (1 + np.geomspace(1e-9, hi / kinks[-1] - 1, samples))
            else:
                grid = np.geomspace(1e-9, hi, samples)
            Vb = np.array([ms.branch_speed(a) for a in grid]) / v_ref
            slope_sign = -np.sign(ms.beta_per_speed.real)  # dG/dA = -beta'_R A dV_b/dA
            for j, r in enumerate(speed_ratios):
                d = Vb - r
                cross = np.nonzero(d[:-1] * d[1:] < 0)[0]
                stable = sum(1 for k in cross if slope_sign * (Vb[k + 1] - Vb[k]) > 0)
                codes[i, j] = classify(stable, len(cross) - stable, above[j])
    elif method == "shooting":
        from ..orbits import limit_cycles

        for i, p in enumerate(values):
            mp = with_parameter(model, name, float(p))
            try:
                v0 = linear_shimmy_speed(mp).speed
            except ShimmyInputError:
                codes[i, :] = 3
                continue
            if curves is None:
                groups = [[j] for j in range(speed_ratios.size)]
            else:  # the grid speeds between consecutive crossings of the row by the curves
                cuts = np.sort(np.array(_crossings(curves, float(p)) + [v0]) / v_ref)
                which = np.searchsorted(cuts, speed_ratios)
                groups = [list(np.flatnonzero(which == k)) for k in np.unique(which)]
            for group in groups:
                mid = 0.5 * (speed_ratios[group[0]] + speed_ratios[group[-1]])
                j0 = min(group, key=lambda j: abs(speed_ratios[j] - mid))
                r = speed_ratios[j0]
                cyc = limit_cycles(mp, r * v_ref)
                stable = sum(1 for c in cyc if c.stable)
                codes[i, group] = classify(stable, len(cyc) - stable, r * v_ref > v0)
    else:
        raise ShimmyInputError(f"method: got {method!r}; expected 'perturbation' or 'shooting' for a region map")
    return RegionMap(name, method, values, speed_ratios, codes, v_ref)
