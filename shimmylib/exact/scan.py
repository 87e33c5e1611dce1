"""The reduced section map and its scan over amplitude: where the cycles are."""

import math

import numpy as np

from .flow import STOP_REST, ZERO_DOWN, ZERO_UP
from .section import ShootingProblem

__all__ = ["scan_section_map", "section_return", "reduced_map", "bracket_refine", "continued_scan",
           "rest_boundaries"]


def section_return(problem, w, y, jacobian=True):
    """Return to the section output = 0 from q0 = (pivot w, others y).

    Half map (``problem.half``): P(q0) = -q at the next downward crossing; full map:
    P(q0) = q at the next upward crossing. DP = -+(I - f n^T / n^T f) Phi, n = e_output.

    Returns (P_w, P_y, DP over the unknowns, tau) or None when the gear comes to rest first.
    """
    flow = problem.flow
    q0 = problem.state_of(problem.x_from(w, y, 0.0))
    stop = ZERO_DOWN if problem.half else ZERO_UP
    res = flow.propagate(q0, 40 * np.pi / problem.omega_lin, jacobian=jacobian, observe_zero=True,
                         stop_on=(stop, STOP_REST), record=False)
    if res.stopped != stop:
        return None
    sign = -1.0 if problem.half else 1.0
    q = res.q
    DP = None
    if jacobian:
        f = res.f
        e = np.eye(problem.n)[problem.out]
        Pj = (np.eye(problem.n) - np.outer(f, e) / f[problem.out]) @ res.Phi
        DP = sign * Pj[np.ix_(problem.others, problem.others)]
    x = sign * np.append(q[problem.others], 0.0)
    Pw, Py = problem.split(x)
    return Pw, Py, DP, res.t


def reduced_map(problem, w, y_guess, max_iter=30):
    """G(w) = P_w(w, y*(w)) - w where P_y(w, y*) = y*; returns (G, y*, tau) or None.

    With one other unknown (the Appendix A gear) the Newton iteration on y is scalar
    (:func:`_reduced_map_scalar`: the same arithmetic, without the arrays of the general form
    :func:`_reduced_map_general`; ``tests/test_scan_paths.py`` holds the two equal).
    """
    if len(problem.rest) == 1:
        return _reduced_map_scalar(problem, w, y_guess, max_iter)
    return _reduced_map_general(problem, w, y_guess, max_iter)


def _reduced_map_general(problem, w, y_guess, max_iter=30):
    """:func:`reduced_map` through :func:`section_return` and its full DP, for any number of unknowns."""
    y = y_guess
    rest = problem.rest
    for _ in range(max_iter):
        r = section_return(problem, w, y)
        if r is None:
            return None
        Pw, Py, DP, tau = r
        F = np.atleast_1d(np.asarray(Py, dtype=float) - y)
        ya = np.atleast_1d(np.asarray(y, dtype=float))
        if np.all(np.abs(F) <= 1e-12 * np.maximum(np.abs(ya), 1e-300) + 1e-300):
            return Pw - w, y, tau
        D = DP[np.ix_(rest, rest)] - np.eye(len(rest))
        if len(rest) == 1:
            d = D[0, 0]
            if d == 0:
                return None
            step = -F / d
        else:
            try:
                step = -np.linalg.solve(D, F)
            except np.linalg.LinAlgError:
                return None
        ya = ya + step
        y = float(ya[0]) if len(rest) == 1 else ya
        if np.all(np.abs(step) <= 1e-13 * np.abs(ya)):
            r = section_return(problem, w, y, jacobian=False)
            if r is None:
                return None
            return r[0] - w, y, r[3]
    return None


class _ScalarReturn:
    """:func:`section_return` for one other unknown (y a float), with only the one entry of DP
    that :func:`reduced_map` uses: the same arithmetic as the general form, without its arrays.

    DP = sign (I - f e^T / f_out) Phi restricted to the unknowns; its entry on y (state r) is
    sign (Phi[r, r] - (f[r] / f[out]) Phi[out, r]).
    """

    __slots__ = ("propagate", "n", "pivot", "r", "out", "sign", "t_end", "stop_on")

    def __init__(self, problem):
        self.propagate = problem.flow.propagate
        self.n = problem.n
        self.pivot = problem.pivot
        self.r = problem.others[problem.rest[0]]
        self.out = problem.out
        self.sign = -1.0 if problem.half else 1.0
        self.t_end = 40 * np.pi / problem.omega_lin
        self.stop_on = ((ZERO_DOWN if problem.half else ZERO_UP), STOP_REST)

    def __call__(self, w, y, jacobian=True):
        """(P_w, P_y, dP_y/dy, tau) or None when the gear comes to rest first."""
        q0 = np.zeros(self.n)
        q0[self.pivot] = w
        q0[self.r] = y
        res = self.propagate(q0, self.t_end, jacobian=jacobian, observe_zero=True, stop_on=self.stop_on,
                             record=False)
        if res.stopped != self.stop_on[0]:
            return None
        sign = self.sign
        q = res.q
        d = None
        if jacobian:
            r, out = self.r, self.out
            f, Phi = res.f, res.Phi
            d = sign * (Phi[r, r] - (f[r] / f[out]) * Phi[out, r])
        return sign * q[self.pivot], float(sign * q[self.r]), d, res.t


def _scalar_return(problem):
    sr = problem.__dict__.get("_scan_scalar_return")
    if sr is None:
        sr = problem.__dict__["_scan_scalar_return"] = _ScalarReturn(problem)
    return sr


def _reduced_map_scalar(problem, w, y_guess, max_iter):
    """:func:`reduced_map` with one other unknown (the Appendix A gear: y = the lateral state)."""
    ret = _scalar_return(problem)
    y = y_guess
    for _ in range(max_iter):
        r = ret(w, y)
        if r is None:
            return None
        Pw, Py, dP, tau = r
        F = Py - y
        if abs(F) <= 1e-12 * max(abs(y), 1e-300) + 1e-300:
            return Pw - w, y, tau
        d = dP - 1.0
        if d == 0:
            return None
        step = -F / d
        y = float(y + step)
        if abs(step) <= 1e-13 * abs(y):
            r = ret(w, y, jacobian=False)
            if r is None:
                return None
            return r[0] - w, y, r[3]
    return None


def scan_section_map(model, speed, amplitudes, half_period=True):
    """The reduced half-period Poincare map on an amplitude grid.

    For each trial amplitude ``a`` the pivot state on the section is fixed at its value on
    the linear mode of peak ``a``, the other states y* are solved so that the half return
    map P (output = 0 upwards -> downwards, then q -> -q) fixes them, and ``G = P_w - w``
    is the growth of the pivot (theta_dot) over half a period. A sign change of G brackets
    a symmetric cycle: from - to + going up in amplitude an unstable one, from + to - a
    stable one. With ``half_period=False`` the full return map is used, and G brackets
    every cycle that crosses output = 0 once each way per period, symmetric or not.

    Returns
    -------
    list of (w, G or None, y*, tau)
        G is None where the gear comes to rest within the half period.
    """
    problem = ShootingProblem(model, speed, half=half_period)
    out = []
    for a in amplitudes:
        q = problem.section_state(a)
        w, y0 = problem.split(problem.x_of(q, 0.0))
        w = a * problem.omega_lin / problem.gain
        r = reduced_map(problem, w, y0)
        out.append((w, None, y0, None) if r is None else (w, r[0], r[1], r[2]))
    return out


def continued_scan(model, speed, amplitudes, half_period=True):
    """:func:`scan_section_map` with y* followed down the amplitude grid.

    The grid is walked from the largest amplitude down, each y* guessed from the last one
    found (scaled by the pivot), the linear mode's y only where no earlier one converged.
    Near the freeplay band the cycles (stick-slip cycles above all) are far from the linear
    mode, and its y makes the trial come to rest although a cycle passes through that w
    (issue 8: the nose gear at 0.61 and 4.0 V0). Returns the table in ascending order.
    """
    problem = ShootingProblem(model, speed, half=half_period)
    out = []
    prev = None
    for a in sorted(amplitudes, reverse=True):
        q = problem.section_state(a)
        w, y0 = problem.split(problem.x_of(q, 0.0))
        w = a * problem.omega_lin / problem.gain
        r = reduced_map(problem, w, prev[1] * (w / prev[0])) if prev is not None else None
        if r is None:
            r = reduced_map(problem, w, y0)
        if r is not None:
            prev = (w, r[1])
        out.append((w, None, y0, None) if r is None else (w, r[0], r[1], r[2]))
    return out[::-1]


def rest_boundaries(problem, table, iters=48, rtol=1e-12):
    """Where the trials start coming to rest, between neighbours of a scan table.

    For each pair of neighbours of which one comes to rest (G None) and the other returns,
    the boundary is bisected in log w, y* followed from the returning side, to ``rtol``.
    A cycle with a stick phase sits on such a boundary: the trials on one side stick for
    ever, on the other they decay onto it, so G has no sign change to bracket it
    (the nose gear at 4.0 V0). Returns (w, G, y*, tau) at the returning side of each boundary.
    """
    out = []
    for lo, hi in zip(table[:-1], table[1:]):
        if (lo[1] is None) == (hi[1] is None):
            continue
        good, bad = (hi, lo) if lo[1] is None else (lo, hi)
        wg, wb = good[0], bad[0]
        best = good
        for _ in range(iters):
            if abs(wg / wb - 1) <= rtol:
                break
            w = math.copysign(math.sqrt(wg * wb), wg)
            r = reduced_map(problem, w, best[2] * (w / best[0]))
            if r is None:
                wb = w
            else:
                wg, best = w, (w, r[0], r[1], r[2])
        out.append(best)
    return out


def bracket_refine(problem, w_lo, g_lo, w_hi, g_hi, y_guess, iters=40):
    """Bisection-secant (Illinois) in log w on G between a sign change; returns (w, y, tau)."""
    sgn = 1.0 if w_lo > 0 else -1.0  # the pivot's sign on the upward side
    a, b = math.log(sgn * w_lo), math.log(sgn * w_hi)
    fa, fb = g_lo / w_lo, g_hi / w_hi
    y = y_guess
    best = None
    side = 0
    for _ in range(iters):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        w = sgn * math.exp(c)
        r = reduced_map(problem, w, y * (w / (sgn * math.exp(b))))
        if r is None:
            fc = -1.0
        else:
            fc = r[0] / w
            y = r[1]
            best = (w, r[1], r[2])
        if (fc > 0) == (fb > 0):
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
        if abs(b - a) < 1e-7 or abs(fc) < 1e-9:
            break
    return best
