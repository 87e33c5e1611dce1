"""Fold-of-cycles curves of the exact gear: an augmented shooting system continued in (V, p).

A symmetric cycle of Eq. (95) is a zero of the half-period shooting residual
``R(x; V, p) = phi_{T/2}(q0) + q0`` with x = (the states other than the output angle at
its zero crossing, T/2), e.g. x = (w, y0, T/2), q0 = (w, 0, y0) for the Appendix A gear (see
:class:`shimmylib.exact.section.ShootingProblem`, which sets the layout for any gear: w is
its pivot; the Jacobian dR/dx is exact, from the piecewise-exact flow with saltation
matrices). A fold of cycles in V (a turning point) is a cycle where dR/dx is
singular, i.e. where the tangent of the branch has no V component. Here that condition is
the minimally augmented scalar g of the bordered system

    [ dR/dx  b ] [phi]   [0]
    [ c^T    0 ] [ g ] = [1],        g(x; V, p) = 0  <=>  det dR/dx = 0,

with b, c the left and right singular vectors of dR/dx at the last point (refreshed along
the curve). F = (R, g) = 0 is n + 1 equations in n + 2 unknowns (x, V, p) for n states: its
zero set is the fold curve, continued by pseudo-arclength in the scaled unknowns
z = (ln w, each other state / (w s), T omega0 / 2 pi, V / V0, p / p_unit) (s: its size relative
to the pivot on the linear mode at V0), with a tangent predictor
(the null vector of dF/dz) and a chord-Newton corrector on the normal hyperplane. It is
not a sweep of one-parameter branches: each point is one solve of F = 0.

dR/dx is exact; dR/dV, dR/dp (central differences of the exact flow) and dg/dz (forward
differences of g, each one exact Jacobian) only steer Newton, so they do not limit the
accuracy of the points, which solve R = 0 to 1e-11 relative and g = 0 to 1e-10.

Where the curve runs to V0 and infinite amplitude (as C_cf / (k_theta theta_fp) falls), the
relative size of the nonlinear terms is O(1/A), so the first-order (perturbation) balance
becomes exact and the end is the same ratio as for the perturbation curve
(:func:`shimmylib.maps.perturbation.fold_end`); the continued exact curve, extrapolated to
1/A -> 0, confirms it (:func:`extrapolated_end`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ShimmyInputError
from ..exact.continuation import ScaledSection
from ..exact.section import ShootingProblem
from ..exact.shooting import finish
from ..integration import ConvergenceError
from ..orbits import continue_branch, grazing_margins
from ..system import FreeplaySpring, as_system
from .curves import (
    FoldEnd,
    MapCurve,
    MapPoint,
    critical_speed_end,
    linear_shimmy_speed,
    parameter_value,
    with_parameter,
)

__all__ = ["exact_fold_curves", "extrapolated_end", "FoldShooting", "fold_at"]


class FoldShooting:
    """R(z) and g(z) of the augmented shooting system (module docstring), for one model and parameter.

    Parameters
    ----------
    model : ShimmyModel
    name : str
        The parameter continued along with V.
    ps : float
        Its unit in the scaled unknowns (SI).
    """

    def __init__(self, model, name, ps, fd_rel=1e-7):
        self.model = model
        self.name = name
        self.ps = ps
        crit = linear_shimmy_speed(model)
        self.v0, self.omega0 = crit.speed, crit.omega
        p0 = self.reference = ShootingProblem(model, self.v0, half=True)
        #: the scaled unknowns of x (the section's layout; sizes on the linear mode at V0), as the branch's
        self.section = ScaledSection(p0, p0.shape, math.pi / self.omega0)
        self.ip, self.n = p0.ip, p0.n
        #: the places in z of V / V0 and of p / ps
        self.kv, self.kp = self.n, self.n + 1
        self.fd = fd_rel
        self._models = {}
        self._problems = {}
        self.b = self.c = None

    # ---- problems at (V, p) -------------------------------------------------------------
    def model_at(self, p):
        m = self._models.get(p)
        if m is None:
            if len(self._models) > 64:
                self._models.clear()
            m = self._models[p] = with_parameter(self.model, self.name, p, validate=False)
        return m

    def problem(self, v, pz):
        key = (v, pz)
        pr = self._problems.get(key)
        if pr is None:
            if len(self._problems) > 128:
                self._problems.clear()
            pr = self._problems[key] = ShootingProblem(self.model_at(pz * self.ps), v * self.v0, half=True)
        return pr

    # ---- scaled residual --------------------------------------------------------------
    def x_of(self, z):
        return self.section.x_of(z)

    def z_of(self, x, speed, p):
        return self.section.z_of(x, (speed / self.v0, p / self.ps))

    def x_from_state(self, q0, half_period):
        """x of a state on the section and the half period (the section's layout)."""
        return self.reference.x_of(q0, half_period)

    def _scale(self, w):
        return self.section.scale(w)

    def R_Jx(self, z):
        """Scaled R (n,) and its exact Jacobian in z[:n] (n, n)."""
        x = self.x_of(z)
        R, J, _ = self.problem(z[self.kv], z[self.kp]).residual(x, jacobian=True)
        c = self._scale(x[self.ip])
        Rs = R / c
        return Rs, self.section.scaled_jacobian(J, x, Rs, c)

    def R_only(self, z):
        x = self.x_of(z)
        return self.problem(z[self.kv], z[self.kp]).residual(x, jacobian=False)[0] / self._scale(x[self.ip])

    def border(self, Jx):
        """Take b, c from the singular vectors of the smallest singular value of Jx."""
        U, _, Vt = np.linalg.svd(Jx)
        self.b, self.c = U[:, -1], Vt[-1]

    def g(self, Jx):
        """The bordered scalar g: zero where Jx is singular."""
        n = self.n
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = Jx
        A[:n, n] = self.b
        A[n, :n] = self.c
        e = np.zeros(n + 1)
        e[n] = 1.0
        return float(np.linalg.solve(A, e)[n])

    def F(self, z):
        Rs, Jx = self.R_Jx(z)
        return np.append(Rs, self.g(Jx)), Jx

    def jacobian(self, z, F0=None, Jx0=None, h=1e-6):
        """dF/dz (n + 1, n + 2): exact in z[:n] for R, central differences in V and p, forward for g."""
        n = self.n
        if F0 is None:
            F0, Jx0 = self.F(z)
        J = np.zeros((n + 1, n + 2))
        J[:n, :n] = Jx0
        for k in (self.kv, self.kp):
            step = self.fd * max(abs(z[k]), 1.0)
            zp, zm = z.copy(), z.copy()
            zp[k] += step
            zm[k] -= step
            J[:n, k] = (self.R_only(zp) - self.R_only(zm)) / (2 * step)
        for k in range(n + 2):
            step = h * max(abs(z[k]), 1.0)
            zk = z.copy()
            zk[k] += step
            J[n, k] = (self.g(self.R_Jx(zk)[1]) - F0[n]) / step
        return J

    def correct(self, z_pred, t=None, fixed=None, J=None, tol=1e-11, max_iter=14):
        """Chord Newton on [F(z); t.(z - z_pred)] = 0 (or z[fixed] held); returns (z, J) or None."""
        n = self.n
        z = z_pred.copy()
        row = np.eye(n + 2)[fixed] if fixed is not None else t
        try:
            F, Jx = self.F(z)
            if J is None:
                J = self.jacobian(z, F, Jx)
            last = math.inf
            for _ in range(max_iter):
                E = np.append(F, row @ (z - z_pred))
                norm = float(np.max(np.abs(E[:n])))
                if norm < tol and abs(E[n]) < 1e-10 and abs(E[n + 1]) < 1e-12:
                    return z, J
                if norm > 0.25 * last:
                    J = self.jacobian(z, F, Jx)
                last = norm
                dz = np.linalg.solve(np.vstack([J, row]), -E)
                if np.max(np.abs(dz[:n + 1])) > 0.3:
                    return None
                z = z + dz
                if not (z[self.ip] < 50 and z[n - 1] > 0 and z[self.kv] > 0):
                    return None
                F, Jx = self.F(z)
        except (np.linalg.LinAlgError, ConvergenceError, FloatingPointError, ValueError):
            return None
        if float(np.max(np.abs(F[:n]))) < 10 * tol and abs(F[n]) < 1e-9:
            return z, J
        return None

    def cycle(self, z):
        """The LimitCycle at z (amplitude, frequency, multipliers) and its grazing margins."""
        pr = self.problem(z[self.kv], z[self.kp])
        x = self.x_of(z)
        R, _, _ = pr.residual(x, jacobian=True)
        lc, info = finish(pr, x, float(np.max(np.abs(R) / pr.scales(x[self.ip]))))
        return lc, grazing_margins(pr.model, info["events"])


def _tangent(J, t_prev=None):
    t = np.linalg.svd(J)[2][-1]
    if t_prev is not None and t @ t_prev < 0:
        t = -t
    return t / np.linalg.norm(t)


def _seed(model, fs, p, v_hi_ratio):
    """The exact fold of a one-parameter branch at p, solved on F = 0 with p held.

    The branch is continued (:func:`shimmylib.orbits.continue_branch`) from the largest
    (unstable) cycle at 1.05 V0 up in speed, then, if it has no turning point, from the
    smallest cycle at 0.92 V0.
    """
    mp = with_parameter(model, fs.name, p)
    br = None
    for start_ratio, start in ((1.05, -1), (0.92, None)):
        try:
            br = continue_branch(mp, start_ratio * fs.v0, v_hi_ratio * fs.v0, start=start)
        except (ShimmyInputError, ConvergenceError):
            continue
        if br.turning_points:
            break
    if br is None:
        return []
    out = []
    for tp in br.turning_points:
        near = min(br.points, key=lambda c: abs(c.speed - tp.speed) / fs.v0 + abs(math.log(c.amplitude / tp.amplitude)))
        z0 = fs.z_of(fs.x_from_state(near.state, near.period / 2), near.speed, p)
        _, Jx = fs.R_Jx(z0)
        fs.border(Jx)
        res = fs.correct(z0, fixed=fs.kp)
        if res is not None:
            out.append(res)
    return out


def exact_fold_curves(model, name, value_from, value_to, *, seeds=None, ds=0.05, max_points=200,
                      amplitude_max=None, speed_max_ratio=8.0, stations=(), graze_tol=1e-4):
    """Fold-of-cycles curves of the exact gear in (V, p), by the augmented shooting system.

    Parameters
    ----------
    model : ShimmyModel
    name : str
        Any named parameter.
    value_from, value_to : float
        The parameter range, SI.
    seeds : sequence of float, optional
        Values of p where a one-parameter branch (continued from 0.92 V0) is searched for a
        turning point to start from; default five values over the range, from the middle out.
    amplitude_max : float, optional
        Peak amplitude counted as without bound (the curve running to V0), rad; default
        300 theta_fp (or 1 rad).
    stations : sequence of float
        Values of p (SI) the curve lands on exactly.

    Returns
    -------
    curves : list of MapCurve
        ``kind="fold"``, ``method="shooting"``; ``omega`` and ``amplitude`` of the fold cycle.
    ends : list of FoldEnd
        Where a curve runs to V0 and infinite amplitude: the root of the large-amplitude
        limit G_inf(p) = 0 (module docstring), with the exact curve's own extrapolation to
        1/A = 0 quoted in ``how``.
    """
    p_lo, p_hi = sorted((float(value_from), float(value_to)))
    base = parameter_value(model, name)
    ps = max(abs(p_lo), abs(p_hi), abs(base)) or 1.0
    fs = FoldShooting(model, name, ps)
    system = as_system(model)  # the freeplay of the output angle (amplitudes are of it, in rad)
    fp = max((t.half_width for t in system.terms_of(FreeplaySpring) if t.state == system.output), default=0.0)
    amp_max = amplitude_max if amplitude_max is not None else (300 * fp if fp > 0 else 1.0)
    if seeds is None:  # from the middle outward
        grid = np.linspace(p_lo, p_hi, 5)
        seeds = sorted(grid, key=lambda q: abs(q - 0.5 * (p_lo + p_hi)))
    stz = sorted({s / ps for s in stations if p_lo <= s <= p_hi})
    curves, ends = [], []
    for p in seeds:
        if any(min(c.points[0].value, c.points[-1].value) <= p <= max(c.points[0].value, c.points[-1].value)
               for c in curves):
            continue  # a seed inside a curve already continued
        for z0, J0 in _seed(model, fs, float(p), speed_max_ratio):
            pieces, reasons = [], []
            for direction in (-1.0, 1.0):
                pts, reason = _continue(fs, z0, J0, direction, p_lo / ps, p_hi / ps, ds, max_points, amp_max,
                                        speed_max_ratio, stz, graze_tol)
                pieces.append(pts)
                reasons.append(reason)
            pts = pieces[0][::-1] + pieces[1][1:]
            points = [MapPoint(speed=float(lc.speed), value=float(z[fs.kp] * ps), amplitude=float(lc.amplitude),
                               omega=float(lc.omega), state=tuple(float(v) for v in fs.x_of(z))) for z, lc in pts]
            curve = MapCurve("fold", name, "shooting", points, "; ".join(reasons))
            curves.append(curve)
            if any(r.startswith("amplitude without bound") for r in reasons):
                ends.append(_end(model, name, curve))
    return curves, ends


def _end(model, name, curve):
    from .perturbation import PerturbationFamily, fold_end

    ext = extrapolated_end(curve)
    asym = fold_end(PerturbationFamily(model, name), ext.value)
    if asym is None:
        return ext
    return FoldEnd(speed=asym.speed, value=asym.value,
                   how=f"large-amplitude limit G_inf(p) = 0 (exact as A -> infinity); the shooting curve "
                       f"extrapolated to 1/A = 0 gives p = {ext.value:.6g} (V = {ext.speed:.6g} m/s)")


def _continue(fs, z, J, direction, p_lo, p_hi, ds, max_points, amp_max, speed_max_ratio, stations, graze_tol):
    kv, kp = fs.kv, fs.kp
    t = _tangent(J)
    if t[kp] * direction < 0:
        t = -t
    lc, _ = fs.cycle(z)
    pts = [(z.copy(), lc)]
    h = ds
    for _ in range(max_points):
        out = fs.correct(z + h * t, t, J=J)
        if out is None:
            h *= 0.5
            if h < 1e-5:
                why = critical_speed_end(fs.model, fs.name, z[kp] * fs.ps, ds * t[kp] * fs.ps)
                return pts, why or f"corrector failed at p = {z[kp] * fs.ps:.6g}, V/V0 = {z[kv]:.6g}"
            continue
        zn, Jn = out
        edge = None
        if not (p_lo <= zn[kp] <= p_hi):
            edge = p_hi if zn[kp] > p_hi else p_lo
        # (a station the last point already is, to rounding, is not landed on again: a seed there)
        between = (q for q in stations if min(z[kp], zn[kp]) < q < max(z[kp], zn[kp]) and abs(q - z[kp]) > 1e-12 * abs(q))
        for st in sorted(between, key=lambda q: abs(q - z[kp])):
            land = fs.correct(z + (st - z[kp]) / (zn[kp] - z[kp]) * (zn - z), fixed=kp, J=Jn)
            if land is not None:
                land[0][kp] = st
                pts.append((land[0], fs.cycle(land[0])[0]))
        if edge is not None:
            land = fs.correct(z + (edge - z[kp]) / (zn[kp] - z[kp]) * (zn - z), fixed=kp, J=Jn)
            if land is not None and abs(land[0][kp] - z[kp]) > 1e-14:
                land[0][kp] = edge
                pts.append((land[0], fs.cycle(land[0])[0]))
            return pts, f"parameter range edge ({edge * fs.ps:.6g} SI)"
        lc, margins = fs.cycle(zn)
        _, Jx = fs.R_Jx(zn)
        fs.border(Jx)
        z, J, t = zn, Jn, _tangent(Jn, t)
        pts.append((z.copy(), lc))
        if lc.amplitude >= amp_max:
            return pts, (f"amplitude without bound: last point {lc.amplitude:.3g} rad at V/V0 = {z[kv]:.6g}, "
                         f"p = {z[kp] * fs.ps:.6g}")
        if margins["band"] < graze_tol:
            return pts, f"grazing the freeplay band at V/V0 = {z[kv]:.6g}, p = {z[kp] * fs.ps:.6g}"
        if margins["stick"] < graze_tol:
            return pts, f"onset of sticking at V/V0 = {z[kv]:.6g}, p = {z[kp] * fs.ps:.6g}"
        if z[kv] > speed_max_ratio:
            return pts, f"speed beyond {speed_max_ratio:g} V0"
        h = min(8 * ds, 1.4 * h)
    return pts, f"max_points reached ({max_points})"


def extrapolated_end(curve, points=4):
    """The end of a fold curve running to V0, extrapolated from its last points to 1/A -> 0.

    Near the end p - p* is proportional to 1/A (module docstring of
    :mod:`shimmylib.maps.perturbation`); a straight line through the ``points`` points of
    largest amplitude, in (1/A, p), gives p* at 1/A = 0.

    Returns
    -------
    FoldEnd
    """
    pts = sorted(curve.points, key=lambda q: -q.amplitude)[:points]
    y = np.array([1 / q.amplitude for q in pts])
    p = np.array([q.value for q in pts])
    v = np.array([q.speed for q in pts])
    _, p_end = np.polyfit(y, p, 1)
    return FoldEnd(speed=float(np.polyval(np.polyfit(y, v, 2), 0.0)), value=float(p_end),
                   how=f"{curve.method} curve extrapolated to 1/A = 0 from its {len(pts)} largest cycles")


def fold_at(model, name, value, near):
    """The exact fold at parameter ``value`` (SI), refined from a nearby fold point ``near``.

    Parameters
    ----------
    near : MapPoint
        A point of an exact fold curve (with its ``state``).

    Returns
    -------
    MapPoint or None
    """
    ps = max(abs(value), abs(near.value), abs(parameter_value(model, name))) or 1.0
    fs = FoldShooting(model, name, ps)
    z0 = fs.z_of(np.array(near.state), near.speed, value)
    try:
        _, Jx = fs.R_Jx(z0)
    except (ConvergenceError, ValueError, np.linalg.LinAlgError):
        return None
    fs.border(Jx)
    out = fs.correct(z0, fixed=fs.kp)
    if out is None:
        return None
    z = out[0]
    lc, _ = fs.cycle(z)
    return MapPoint(speed=float(lc.speed), value=float(value), amplitude=float(lc.amplitude), omega=float(lc.omega),
                    state=tuple(float(v) for v in fs.x_of(z)))
