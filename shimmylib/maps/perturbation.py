"""Fold-of-cycles curves of the perturbation solution in (V, p), and where they end.

The perturbation cycles are the roots A of the amplitude equation (Eq. 39)

    G(A; V, p) = beta_R(V, p) A + gamma_R(A, p) + delta_R(A, p) = 0,

stable where dG/dA > 0 (Sec. IV.C). A fold of cycles (a turning point of the branch in V)
is where a stable and an unstable root meet: G = 0 and dG/dA = 0. Here that pair of
equations is solved in (A, V) and the solution continued in p by pseudo-arclength in the
scaled unknowns z = (ln A, V / V0, p / p_unit), with the coefficients recomputed by the
general method (:class:`shimmylib.multiple_scales.MultipleScales`) at every p (V0, omega0
and the eigenvectors too, when p is a gear parameter).

The end on V = V0 (Sec. V.C, Figs. 4-5)
---------------------------------------
For 2A >> theta_fp both gated terms tend to relays: the gated Coulomb coefficient is exactly
``gamma(A) = gamma_inf (1 - theta_fp / (2A))`` (Eq. 113: the gate removes the phases
|sin psi| < theta_fp/2A, where |cos psi| ~ 1), and the freeplay describing function of
Eqs. (117)-(119), ``A psi_fp + (theta_fp/2) sqrt(1 - (theta_fp/2A)^2)``, is
``theta_fp [1 - (theta_fp/2A)^2 / 6 + O((theta_fp/2A)^4)]``. Hence, with y = 1/A,

    G(A) = beta_R A + G_inf + G_1 y + G_2 y^2 + ...,
    G_inf = gamma_inf,R + delta_inf,R,    G_1 = -gamma_inf,R theta_fp / 2.

The branch is V(y) = V0 - (G_inf y + G_1 y^2 + ...) / beta'_R with beta_R = beta'_R (V - V0),
so dV/dy = 0 at y* = -G_inf / (2 G_1) and V* - V0 = G_inf^2 / (4 beta'_R G_1): as G_inf -> 0
the fold runs to V0 (quadratically) and its amplitude to infinity (as 1/G_inf). The fold
curve ends where the relay limit of G vanishes, ``G_inf(p) = 0``. For the Appendix A gear,
with Eqs. (113), (117), (120): gamma_inf,R = 2 C_cf alpha_R / (pi |alpha|^2) and
delta_inf,R = 2 k_theta theta_fp alpha_I / (pi |alpha|^2), so the end is

    C_cf / (k_theta theta_fp) = -alpha_I / alpha_R        ("sin" normalisation, Eq. 109),

a number of the linear gear alone. :func:`fold_end` finds G_inf = 0 from the general
method (the coefficients fitted at large A), for any parameter; the closed form above is
the independent check in the tests.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ShimmyInputError
from ..multiple_scales import multiple_scales
from .curves import (
    FoldEnd,
    MapCurve,
    MapPoint,
    critical_speed_end,
    linear_shimmy_speed,
    parameter_value,
    with_parameter,
)
from .hopf import critical_near

__all__ = [
    "PerturbationFamily",
    "large_amplitude_coefficients",
    "perturbation_folds",
    "perturbation_fold_curves",
    "fold_end",
    "closed_form_fold_end_ratio",
    "fold_at",
]


class PerturbationFamily:
    """The multiple-scales solution of ``model`` as parameter ``name`` varies (cached per value).

    Parameters
    ----------
    model : ShimmyModel
    name : str
    """

    def __init__(self, model, name):
        self.model = model
        self.name = name
        self.base_critical = linear_shimmy_speed(model)
        self.reference_speed = self.base_critical.speed
        self._ms = {}
        self._crits = {parameter_value(model, name): self.base_critical}

    def solution(self, p):
        """The MultipleScales of the model at parameter value p (SI)."""
        ms = self._ms.get(p)
        if ms is None:
            mp = with_parameter(self.model, self.name, p, validate=False)
            if self.name in ("coulomb_friction", "freeplay"):
                crit = self.base_critical
            else:  # V0 and omega0 move with a gear parameter: follow the crossing from the nearest value
                near = min(self._crits, key=lambda q: abs(q - p)) if self._crits else None
                guess = self._crits[near] if near is not None else self.base_critical
                crit = critical_near(mp, guess.speed, guess.omega)
                if crit is None or crit.crossing != "destabilizing":
                    crit = linear_shimmy_speed(mp)
                self._crits[p] = crit
            if len(self._ms) > 4096:
                self._ms.clear()
            ms = self._ms[p] = multiple_scales(mp, critical=crit)
        return ms

    def G(self, A, V, p):
        """G(A) of Eq. (39) at speed V (m/s) and parameter p."""
        return self.solution(p).amplitude_function(A, V)

    def dG(self, A, V, p, rel=1e-5):
        """dG/dA (central difference)."""
        h = rel * A
        ms = self.solution(p)
        return (ms.amplitude_function(A + h, V) - ms.amplitude_function(A - h, V)) / (2 * h)


def large_amplitude_coefficients(ms, factor=1e3):
    """(G_inf, G_1, G_2) of G(A) = beta_R A + G_inf + G_1/A + G_2/A^2 + ... for 2A >> theta_fp.

    Fitted from the general method's gamma_R + delta_R at A = a, 2a, 4a with a = ``factor``
    times the largest kink amplitude (or the friction amplitude scale C_cf / k_theta); the
    fit is exact to O(1/A^3) (module docstring).
    """
    kinks = ms.kink_amplitudes()
    nl = ms.system.nonlinear
    scale = max(kinks) if kinks else max(nl.coulomb_friction / ms.system.gear.torsional_stiffness, 1e-12)
    a = factor * scale
    A = np.array([a, 2 * a, 4 * a])
    N = np.array([ms.nonlinear_coefficient(x).real for x in A])
    y = 1 / A
    X = np.column_stack([np.ones(3), y, y**2])
    return tuple(float(c) for c in np.linalg.solve(X, N))


def closed_form_fold_end_ratio(model):
    """-alpha_I / alpha_R (Eqs. 109-111, "sin" normalisation): C_cf / (k_theta theta_fp) at the fold end."""
    from ..closed_forms import alpha

    c = linear_shimmy_speed(model)
    a = alpha(model, c.speed, c.omega, "sin")
    return -a.imag / a.real


class _FoldSystem:
    """H(z) = [G, A dG/dA] / (|beta'_R| V0 A) in z = (ln A, V/V0, p/ps)."""

    def __init__(self, family, ps):
        self.f = family
        self.v0 = family.reference_speed
        self.ps = ps
        self.bscale = abs(family.solution(parameter_value(family.model, family.name)).beta_per_speed.real)

    def H(self, z):
        A, V, p = math.exp(z[0]), z[1] * self.v0, z[2] * self.ps
        s = self.bscale * self.v0 * A
        return np.array([self.f.G(A, V, p) / s, A * self.f.dG(A, V, p) / s])

    def jac(self, z, H0=None, h=1e-6):
        H0 = self.H(z) if H0 is None else H0
        J = np.empty((2, 3))
        for k in range(3):
            zk = z.copy()
            step = h * max(1.0, abs(z[k]))
            zk[k] += step
            J[:, k] = (self.H(zk) - H0) / step
        return J

    def correct(self, z_pred, t=None, fixed=None, tol=1e-12, max_iter=20, J=None):
        """Chord Newton on [H(z); t.(z - z_pred)] = 0 (or z[fixed] held): the Jacobian of the
        predictor is kept while the residual falls fast, refreshed when it does not."""
        try:
            return self._correct(z_pred, t, fixed, tol, max_iter, J)
        except (ShimmyInputError, ValueError, ZeroDivisionError, OverflowError, np.linalg.LinAlgError):
            return None  # e.g. no critical speed at this value of a gear parameter

    def _correct(self, z_pred, t, fixed, tol, max_iter, J):
        z = z_pred.copy()
        row = np.eye(3)[fixed] if fixed is not None else t
        H = self.H(z)
        J = self.jac(z, H) if J is None else J
        last = math.inf
        for k in range(max_iter):
            F = np.append(H, row @ (z - z_pred))
            norm = float(np.max(np.abs(F)))
            if norm < tol:
                return z, J
            if norm > 0.3 * last:
                J = self.jac(z, H)
            last = norm
            try:
                dz = np.linalg.solve(np.vstack([J, row]), -F)
            except np.linalg.LinAlgError:
                return None
            if abs(dz[0]) > 0.7 or abs(dz[1]) > 0.3:
                return None
            z = z + dz
            H = self.H(z)
        if np.max(np.abs(H)) < 1e-9:
            return z, J
        return None


def _tangent(J, t_prev=None):
    t = np.linalg.svd(J)[2][-1]
    if t_prev is not None and t @ t_prev < 0:
        t = -t
    return t / np.linalg.norm(t)


def perturbation_folds(model, *, samples=160, ms=None):
    """Approximate folds of the perturbation branch of ``model``: extrema of V(A), list of (V, A).

    V(A) (:meth:`~shimmylib.multiple_scales.MultipleScales.branch_speed`, Eq. 39 solved for V)
    is sampled on a logarithmic grid of A above the largest kink (of A - kink, where V(A) is
    steep) up to a peak of 1 rad; each local extremum is returned as a seed for the fold
    system, which refines it.
    """
    ms = ms or multiple_scales(model)
    kinks = ms.kink_amplitudes()
    hi = 0.5
    if kinks:
        lo = kinks[-1]
        if lo >= hi:
            return []
        grid = lo * (1 + np.geomspace(1e-7, hi / lo - 1, samples))
    else:
        grid = np.geomspace(1e-9, hi, samples)
    V = np.array([ms.branch_speed(a) for a in grid])
    d = np.diff(V)
    return [(float(V[i]), float(grid[i])) for i in range(1, len(grid) - 1) if d[i - 1] * d[i] < 0]


def perturbation_fold_curves(model, name, value_from, value_to, *, starts=7, ds=0.05, max_points=400,
                             amplitude_max=None, speed_max_ratio=20.0, stations=()):
    """Fold-of-cycles curves of the perturbation solution in (V, p) and where they end.

    The folds of the one-parameter branch at ``starts`` values of p over the range (spaced
    geometrically over a wide positive range) seed the curves, except folds beyond
    ``speed_max_ratio`` V0; each is continued both ways in p (module docstring) until the edge of the
    range, the amplitude without bound (the fold running to V = V0: the end is then
    located by :func:`fold_end`, not taken from the last point), the amplitude down to a
    kink (2A = theta_fp), or a failure of the corrector.

    Parameters
    ----------
    model : ShimmyModel
    name : str
        Any named parameter (``coulomb_friction``, ``freeplay``, ``torsional_damping``, ...).
    value_from, value_to : float
        The parameter range, SI.
    amplitude_max : float, optional
        Peak amplitude counted as without bound, rad (default 1e3 x the largest kink, or 1 rad).
    stations : sequence of float
        Values of p (SI) the curve must land on exactly (e.g. the levels of Figs. 4-5): a
        point is corrected at each one the continuation passes.

    Returns
    -------
    curves : list of MapCurve
        ``kind="fold"``, ``method="perturbation"``; amplitudes are peak theta 2A.
    ends : list of FoldEnd
    """
    p_lo, p_hi = sorted((float(value_from), float(value_to)))
    fam = PerturbationFamily(model, name)
    base = parameter_value(model, name)
    ps = max(abs(p_lo), abs(p_hi), abs(base)) or 1.0
    sysf = _FoldSystem(fam, ps)
    v0 = fam.reference_speed
    curves, ends, seeds_done = [], [], []
    n = max(int(starts), 2)
    if p_hi <= p_lo:
        grid = np.array([p_lo])
    elif p_lo > 0 and p_hi / p_lo > 10:  # a wide range of a positive parameter: seeds spaced geometrically
        grid = np.geomspace(p_lo, p_hi, n)
    else:
        grid = np.linspace(p_lo, p_hi, n)
    for p in grid:
        mp = with_parameter(model, name, float(p))
        if not (mp.nonlinear.has_friction or mp.nonlinear.has_freeplay):
            continue
        try:
            ms = fam.solution(float(p))
        except ShimmyInputError:  # no destabilizing critical speed at this value: no cycle to fold
            continue
        kinks = ms.kink_amplitudes()
        amp_max = amplitude_max if amplitude_max is not None else (2e3 * max(kinks) if kinks else 1.0)
        for V, A in perturbation_folds(mp, ms=ms):
            if V > speed_max_ratio * v0:
                continue  # a fold beyond the speed range: not a seed
            z0 = np.array([math.log(A), V / v0, p / ps])
            if any(_near(z0, pts) for pts in seeds_done):
                continue  # already on a continued curve
            out = sysf.correct(z0, fixed=2)
            if out is None:
                continue
            z, J = out
            pieces, reasons = [], []
            for direction in (-1.0, 1.0):
                pts, reason, end = _continue(sysf, z, J, direction, p_lo / ps, p_hi / ps, ds, max_points, amp_max,
                                             kinks, speed_max_ratio, sorted({v / ps for v in stations}))
                pieces.append(pts)
                reasons.append(reason)
                if end is not None:
                    ends.append(end)
            pts = pieces[0][::-1] + pieces[1][1:]
            seeds_done.append(pts)
            points = [MapPoint(speed=float(q[1] * v0), value=float(q[2] * ps), amplitude=float(2 * math.exp(q[0])),
                               omega=float(fam.solution(q[2] * ps).frequency(math.exp(q[0]), q[1] * v0)))
                      for q in pts]
            curves.append(MapCurve("fold", name, "perturbation", points, "; ".join(reasons)))
    return curves, ends


def _near(z, pts, rtol=2e-2):
    """Whether the seed z = (ln A, V/V0, p/ps) lies on the continued curve pts (V at its p)."""
    P = np.array(pts)
    for a, b in zip(P[:-1], P[1:]):
        if min(a[2], b[2]) <= z[2] <= max(a[2], b[2]) and a[2] != b[2]:
            f = (z[2] - a[2]) / (b[2] - a[2])
            q = a + f * (b - a)
            if abs(q[1] - z[1]) <= rtol * abs(z[1]) and abs(q[0] - z[0]) <= 0.2:
                return True
    return False


def _continue(sysf, z, J, direction, p_lo, p_hi, ds, max_points, amp_max, kinks, speed_max_ratio, stations=()):
    """One direction in p from z: (points, reason, FoldEnd or None)."""
    t = _tangent(J)
    if t[2] * direction < 0:
        t = -t
    pts = [z.copy()]
    h = ds
    for _ in range(max_points):
        out = sysf.correct(z + h * t, t, J=J)
        if out is None:
            h *= 0.5
            if h < 1e-6:
                why = critical_speed_end(sysf.f.model, sysf.f.name, z[2] * sysf.ps, ds * t[2] * sysf.ps)
                return pts, why or f"corrector failed at p = {z[2] * sysf.ps:.6g}, V/V0 = {z[1]:.6g}", None
            continue
        zn, Jn = out
        edge = None
        if not (p_lo <= zn[2] <= p_hi):
            edge = p_hi if zn[2] > p_hi else p_lo
            frac = (edge - z[2]) / (zn[2] - z[2])
            land = sysf.correct(z + frac * (zn - z), fixed=2, J=Jn)
            zl = None
            if land is not None:
                zl = land[0]
                zl[2] = edge
        for st in sorted((q for q in stations if min(z[2], zn[2]) < q < max(z[2], zn[2]) and p_lo <= q <= p_hi),
                         key=lambda q: abs(q - z[2])):
            frac = (st - z[2]) / (zn[2] - z[2])
            land = sysf.correct(z + frac * (zn - z), fixed=2, J=Jn)
            if land is not None:
                land[0][2] = st
                pts.append(land[0])
        if edge is not None:
            if zl is not None and abs(zl[2] - z[2]) > 1e-14:
                pts.append(zl)
            return pts, f"parameter range edge ({edge * sysf.ps:.6g} SI)", None
        z, J, t = zn, Jn, _tangent(Jn, t)
        pts.append(z.copy())
        A = math.exp(z[0])
        if 2 * A >= amp_max:
            end = fold_end(sysf.f, z[2] * sysf.ps)
            how = (f"amplitude without bound: last point 2A = {2 * A:.3g} rad at V/V0 = {z[1]:.6g}, "
                   f"p = {z[2] * sysf.ps:.6g}; end from the large-amplitude limit G_inf(p) = 0")
            if end is None:
                return pts, how + " (not located)", None
            return pts, how + f" at p = {end.value:.6g}", end
        if kinks and 2 * A <= 2 * max(kinks) * (1 + 1e-6):
            return pts, f"amplitude down to the freeplay band (2A = theta_fp) at V/V0 = {z[1]:.6g}", None
        if z[1] > speed_max_ratio:
            return pts, f"speed beyond {speed_max_ratio:g} V0", None
        h = min(10 * ds, 1.4 * h)
    return pts, f"max_points reached ({max_points})", None


def fold_end(family, p_guess, max_iter=40):
    """Where a fold curve ends on V = V0: the root p* of G_inf(p) (module docstring).

    Parameters
    ----------
    family : PerturbationFamily
    p_guess : float
        A value of p near the end (the last point continued).

    Returns
    -------
    FoldEnd or None
        ``speed`` V0(p*), ``value`` p*.
    """

    def ginf(p):
        return large_amplitude_coefficients(family.solution(p))[0]

    p0 = float(p_guess)
    p1 = p0 * (1 + 1e-3) if p0 != 0 else 1e-6
    f0, f1 = ginf(p0), ginf(p1)
    for _ in range(max_iter):
        if f1 == f0:
            break
        p2 = p1 - f1 * (p1 - p0) / (f1 - f0)
        p0, f0, p1 = p1, f1, p2
        f1 = ginf(p1)
        if abs(p1 - p0) <= 1e-13 * max(abs(p1), 1e-300):
            break
    else:
        return None
    if not math.isfinite(p1):
        return None
    ms = family.solution(p1)
    return FoldEnd(speed=float(ms.V0), value=float(p1), how="large-amplitude limit: G_inf(p) = 0")


def fold_at(model, name, value, near):
    """The perturbation fold at parameter ``value`` (SI), refined from a nearby fold point ``near`` (MapPoint).

    Returns
    -------
    MapPoint or None
    """
    fam = PerturbationFamily(model, name)
    ps = max(abs(value), abs(near.value), abs(parameter_value(model, name))) or 1.0
    sysf = _FoldSystem(fam, ps)
    z0 = np.array([math.log(near.amplitude / 2), near.speed / fam.reference_speed, value / ps])
    out = sysf.correct(z0, fixed=2)
    if out is None:
        return None
    z = out[0]
    A, V = math.exp(z[0]), z[1] * fam.reference_speed
    return MapPoint(speed=float(V), value=float(value), amplitude=float(2 * A),
                    omega=float(fam.solution(value).frequency(A, V)))
