"""Hopf curves: every linear critical speed continued along a named parameter.

A critical speed is a zero of ``Re s(V, p)`` for a complex pair ``s`` of eigenvalues of
``-M(p)^-1 K(V, p)`` (the condition det L0 = 0 of Eq. 23, with s = i omega0 there). In the
plane (V, p) the zeros form curves; each is continued by pseudo-arclength (a tangent
predictor normal to grad Re s, a Newton corrector on that hyperplane), with the crossing
pair tracked by continuity (the eigenvalue nearest the one of the previous point), so a
curve that turns back in p (two critical speeds meeting, as when damping closes the
unstable speed range) is followed through the turn. It is not a grid of root finds.
"""

from __future__ import annotations

import math

import numpy as np

from ..linear import DEFAULT_SPEED_RANGE, critical_speeds, eigenvalues
from .curves import MapCurve, MapPoint, parameter_value, with_parameter

__all__ = ["hopf_curves", "critical_near"]


class _Pair:
    """Re s(V, p) of the tracked pair, in scaled unknowns u = (V / vs, p / ps)."""

    def __init__(self, model, name, vs, ps):
        self.model, self.name, self.vs, self.ps = model, name, vs, ps
        self._models = {}

    def model_at(self, p):
        m = self._models.get(p)
        if m is None:
            if len(self._models) > 256:
                self._models.clear()
            m = self._models[p] = with_parameter(self.model, self.name, p, validate=False)
        return m

    def s(self, u, s_prev):
        lam = eigenvalues(self.model_at(u[1] * self.ps), u[0] * self.vs)
        lam = lam[lam.imag > 0]
        if lam.size == 0:
            return None
        return complex(lam[np.argmin(np.abs(lam - s_prev))])

    def residual(self, u, s_prev, fd=1e-7):
        """Re s / |s| at u, its gradient (central differences), and s."""
        s = self.s(u, s_prev)
        if s is None:
            return None
        scale = abs(s)
        grad = np.zeros(2)
        for k in range(2):
            h = fd * max(abs(u[k]), 1.0)
            up, um = u.copy(), u.copy()
            up[k] += h
            um[k] -= h
            sp, sm = self.s(up, s), self.s(um, s)
            if sp is None or sm is None:
                return None
            grad[k] = (sp.real - sm.real) / (2 * h * scale)
        return s.real / scale, grad, s


def _correct(pair, u_pred, t, s_prev, tol=1e-13, max_iter=12, fixed=None):
    """Newton on [Re s/|s| = 0; t.(u - u_pred) = 0] (or with u[fixed] held)."""
    u = u_pred.copy()
    s = s_prev
    for _ in range(max_iter):
        out = pair.residual(u, s)
        if out is None:
            return None
        F, g, s = out
        row = t if fixed is None else np.eye(2)[fixed]
        rhs = np.array([F, row @ (u - u_pred)])
        if abs(F) < tol and abs(rhs[1]) < 1e-13:
            return u, g, s
        A = np.vstack([g, row])
        try:
            du = np.linalg.solve(A, -rhs)
        except np.linalg.LinAlgError:
            return None
        if np.max(np.abs(du)) > 0.2 * max(1.0, np.max(np.abs(u))):
            return None
        u = u + du
    out = pair.residual(u, s)
    if out is not None and abs(out[0]) < 1e-11:
        return u, out[1], out[2]
    return None


def _tangent(g, t_prev):
    t = np.array([-g[1], g[0]])
    t /= np.linalg.norm(t)
    return -t if t_prev is not None and t @ t_prev < 0 else t


def _continue(pair, u0, s0, direction, p_lo, p_hi, v_lo, v_hi, ds, max_points):
    """Points from u0 in the p-direction ``direction`` until an edge; returns (points, reason)."""
    out = _correct(pair, u0, np.array([0.0, 1.0]), s0, fixed=1)
    if out is None:
        return [], "no crossing to start from"
    u, g, s = out
    t = _tangent(g, None)
    if t[1] * direction < 0 or (t[1] == 0 and direction < 0):
        t = -t
    pts = [(u.copy(), s)]
    h = ds
    bounds = np.array([[v_lo, p_lo], [v_hi, p_hi]]) / np.array([pair.vs, pair.ps])
    for _ in range(max_points):
        res = _correct(pair, u + h * t, t, s)
        if res is None:
            h *= 0.5
            if h < 1e-7:
                return pts, f"continuation failed at V = {u[0] * pair.vs:.6g} m/s, p = {u[1] * pair.ps:.6g}"
            continue
        un, gn, sn = res
        if sn.imag < 1e-6 * abs(sn):
            return pts, "the pair becomes real (no oscillatory crossing beyond)"
        outside = [k for k in range(2) if not (bounds[0, k] <= un[k] <= bounds[1, k])]
        if outside:
            k = outside[0]
            edge = bounds[1, k] if un[k] > bounds[1, k] else bounds[0, k]
            frac = (edge - u[k]) / (un[k] - u[k])
            land = _correct(pair, u + frac * (un - u), t, s, fixed=k)
            if land is not None and abs(land[0][k] - u[k]) > 1e-14 * max(abs(edge), 1.0):
                land[0][k] = edge
                pts.append((land[0].copy(), land[2]))
            what = "speed" if k == 0 else "parameter"
            return pts, f"{what} range edge ({edge * (pair.vs if k == 0 else pair.ps):.6g} SI)"
        tn = _tangent(gn, t)
        u, t, s = un, tn, sn
        pts.append((u.copy(), s))
        h = min(25 * ds, h * 1.3)
    return pts, f"max_points reached ({max_points})"


def critical_near(model, speed, omega, *, tol=1e-13):
    """The critical speed of ``model`` nearest (speed, omega) (m/s, rad/s), by Newton on Re s(V).

    Returns
    -------
    shimmylib.linear.CriticalSpeed or None
        None if Newton does not converge.
    """
    from ..linear import CriticalSpeed

    s = 1j * omega
    v = float(speed)
    for _ in range(30):
        lam = eigenvalues(model, v)
        lam = lam[lam.imag > 0]
        if lam.size == 0:
            return None
        s = complex(lam[np.argmin(np.abs(lam - s))])
        h = 1e-7 * v
        lp, lm = eigenvalues(model, v + h), eigenvalues(model, v - h)
        sp = lp[np.argmin(np.abs(lp - s))]
        sm = lm[np.argmin(np.abs(lm - s))]
        d = (sp.real - sm.real) / (2 * h)
        if d == 0:
            return None
        step = -s.real / d
        v += step
        if not v > 0:
            return None
        if abs(step) < tol * v:
            lam = eigenvalues(model, v)
            s = complex(lam[np.argmin(np.abs(lam - s))])
            return CriticalSpeed(float(v), float(s.imag), "destabilizing" if d > 0 else "stabilizing")
    return None


def hopf_curves(model, name, value_from, value_to, *, speed_range=DEFAULT_SPEED_RANGE, starts=3, ds=0.02,
                max_points=2000):
    """Every critical speed as a function of parameter ``name``: the Hopf curves of the (V, p) map.

    The crossings found by :func:`shimmylib.linear.critical_speeds` at ``starts`` values of p
    evenly spaced over the range (the ends included) are continued both ways in p by
    pseudo-arclength (module docstring); a crossing already on a curve is not continued
    again. A curve ends at the edge of the parameter or speed range, or where the pair
    becomes real.

    Parameters
    ----------
    model : ShimmyModel
    name : str
        A named parameter (:data:`shimmylib.maps.curves.PARAMETER_KINDS`).
    value_from, value_to : float
        The parameter range, SI.
    speed_range : (float, float)
        Speeds, m/s.
    starts : int
        How many values of p are searched for crossings to start from (at least 2).

    Returns
    -------
    list of MapCurve
        ``kind="hopf"``, ``method="linear"``; each point's ``omega`` is that of the crossing
        pair, ``amplitude`` 0. Points in continuation order (p need not be monotone).
    """
    p_lo, p_hi = sorted((float(value_from), float(value_to)))
    v_lo, v_hi = speed_range
    base = parameter_value(model, name)
    ps = max(abs(p_lo), abs(p_hi), abs(base)) or 1.0
    curves, taken = [], []
    grid = np.linspace(p_lo, p_hi, max(int(starts), 2)) if p_hi > p_lo else np.array([p_lo])
    found = [c.speed for c in critical_speeds(model, speed_range)]
    vs = found[0] if found else math.sqrt(v_lo * v_hi)  # speed unit of the scaled unknowns
    for p in grid:
        mp = with_parameter(model, name, float(p))
        for c in critical_speeds(mp, speed_range):
            pair = _Pair(model, name, vs, ps)
            u0 = np.array([c.speed / vs, p / ps])
            if any(_on_curve(pair, u0, 1j * c.omega, pts) for pts in taken):
                continue
            if p_hi == p_lo:
                pts, reason = [(u0, 1j * c.omega)], "a single parameter value"
            else:
                fwd, r1 = _continue(pair, u0, 1j * c.omega, +1, p_lo, p_hi, v_lo, v_hi, ds, max_points)
                bwd, r2 = _continue(pair, u0, 1j * c.omega, -1, p_lo, p_hi, v_lo, v_hi, ds, max_points)
                pts = bwd[::-1] + fwd[1:] if bwd else fwd
                reason = f"{r2}; {r1}"
            if not pts:
                continue
            taken.append([q[0] for q in pts])
            points = [MapPoint(speed=float(u[0] * vs), value=float(u[1] * ps), amplitude=0.0, omega=float(s.imag))
                      for u, s in pts]
            curves.append(MapCurve("hopf", name, "linear", points, reason))
    return curves


def _on_curve(pair, u, s, pts, rtol=1e-7):
    """Whether the scaled point u (a crossing at p = u[1]) lies on the continued curve pts.

    Every segment of pts that spans u[1] is corrected onto the curve at exactly that p,
    and the speed compared with u[0].
    """
    P = np.array(pts)
    for a, b in zip(P[:-1], P[1:]):
        if not (min(a[1], b[1]) <= u[1] <= max(a[1], b[1])):
            continue
        frac = 0.5 if b[1] == a[1] else (u[1] - a[1]) / (b[1] - a[1])
        guess = a + frac * (b - a)
        guess[1] = u[1]
        out = _correct(pair, guess, np.array([0.0, 1.0]), s, fixed=1)
        if out is not None and abs(out[0][0] - u[0]) <= rtol * abs(u[0]):
            return True
    return bool(np.any(np.all(np.abs(P - u) <= rtol * np.maximum(np.abs(u), 1e-300), axis=1)))
