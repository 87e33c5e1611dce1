"""Exact periodic orbits of Eq. (95): shooting, Floquet stability, all cycles at a speed,
and pseudo-arclength continuation in ground speed.

Everything here is built on the piecewise-exact flow of :mod:`shimmylib.integration`
(matrix exponentials between located switchings, saltation matrices at each switching),
so residuals and monodromy matrices are exact to rounding.

Section and unknowns
--------------------
A cycle is represented by its upward crossing of theta = 0, ``q0 = (w, 0, y0)`` with
``w = theta_dot > 0``, and its period T. The phase condition is theta(0) = 0 (built in).

* Full-period map: ``R = phi_T(q0) - q0 = 0`` (3 equations in w, y0, T).
* Half-period map, for cycles with the symmetry of Eq. (95) under q -> -q (the
  nonlinear terms are odd): ``R = phi_{T/2}(q0) + q0 = 0``.

The Jacobian is exact: ``dR/dq0 = Phi(tau) +- I`` with ``Phi`` the state transition matrix
including the saltation matrices ``S = I + (f+ - f-) n^T / (n^T f-)`` at every switching,
and ``dR/dtau = f(phi_tau(q0))``.

Floquet multipliers are the eigenvalues of the monodromy matrix ``Phi(T)`` of the full
period (computed by integrating the full period even when the half map is used for the
solve). One of them is 1 (the direction of the flow); the cycle is stable when the
others lie inside the unit circle. A cycle with a stick phase has a zero multiplier
(the sliding phase collapses theta_dot and theta).

Residuals are reported relative: the largest component of ``|R|`` divided by the
amplitude of that component over the cycle.
"""

from __future__ import annotations

import math

import numpy as np

from .cycles import Branch, LimitCycle, TurningPoint
from .errors import ShimmyInputError
from .integration import PEAK_KINDS, ConvergenceError, _Flow, _oscillatory_eigenvector, amplitude_scale
from .linear import linear_shimmy_speed
from .model import ANGLE, RATE, TYRE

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

#: Reasons a branch ends (:attr:`shimmylib.cycles.Branch.end_reason` starts with one).
END_RANGE = "range asked for"
END_GRAZING = "grazing the freeplay band"
END_AMPLITUDE_ZERO = "amplitude to zero"
END_AMPLITUDE_UNBOUNDED = "amplitude without bound"
END_MAX_POINTS = "max_points reached"
END_FAILED = "continuation failed"
END_STICKING = "onset of sticking"

#: Newton may stall at rounding level short of ``tol`` on an ill-conditioned cycle (near a
#: grazing); a residual below this is accepted (and reported).
_STALL_TOL = 1e-10


# ======================================================================================
# residual of the shooting problem
# ======================================================================================
class _Problem:
    """Shooting residual at one speed, with component scales for relative norms."""

    def __init__(self, model, speed, half=True):
        self.model = model
        self.speed = float(speed)
        self.flow = _Flow(model, speed)
        self.half = half
        lam, u = _oscillatory_eigenvector(model, speed)
        self.omega_lin = float(abs(lam.imag))
        self.u = u
        # |component| per unit theta amplitude on the linear mode
        self.shape = np.abs(u)

    def section_state(self, amplitude, omega=None):
        """q0 on the section theta = 0, theta_dot > 0 of the linear mode of peak theta = amplitude."""
        q = (amplitude * self.u).imag  # Re(-i a u): the phase where theta = 0 going up
        if omega is not None and omega > 0:
            q[RATE] = amplitude * omega
        q[ANGLE] = 0.0
        return q

    def residual(self, x, jacobian=True):
        """R(x) and dR/dx for x = (w, y0, tau), tau = T or T/2."""
        w, y0, tau = x
        q0 = np.array([w, 0.0, y0])
        res = self.flow.propagate(q0, tau, jacobian=jacobian, record=False)
        if jacobian:
            self.last = (np.array(x, dtype=float), res)
        sign = 1.0 if self.half else -1.0
        R = res["q"] + sign * q0
        if not jacobian:
            return R, None, res
        Phi = res["Phi"]
        J = np.column_stack([Phi[:, RATE] + sign * np.eye(3)[:, RATE], Phi[:, TYRE] + sign * np.eye(3)[:, TYRE], res["f"]])
        return R, J, res

    def scales(self, w):
        a = w / self.omega_lin
        return np.maximum(a * self.shape, 1e-300)


def _newton(problem, x, tol=1e-12, max_iter=40):
    """Damped Newton iteration on the shooting residual; returns (x, relative residual)."""
    x = np.array(x, dtype=float)
    R, J, _ = problem.residual(x)
    c = problem.scales(x[0])
    rn = float(np.max(np.abs(R) / c))
    r2 = float(np.linalg.norm(R / c))  # merit function of the line search
    for _ in range(max_iter):
        if rn <= tol:
            return x, rn
        D = np.array([abs(x[0]), max(abs(x[0]) * problem.shape[TYRE] / problem.shape[RATE], 1e-300), abs(x[2])])
        try:
            dz = np.linalg.solve((J / c[:, None]) * D[None, :], -R / c)
        except np.linalg.LinAlgError:
            break
        dz *= min(1.0, 0.5 / max(np.max(np.abs(dz)), 1e-300))  # at most 50 % change per step
        lam = 1.0
        for _ in range(12):
            xn = x + lam * dz * D
            if xn[0] > 0 and xn[2] > 0:
                Rn, Jn, _ = problem.residual(xn)
                cn = problem.scales(xn[0])
                rnn = float(np.max(np.abs(Rn) / cn))
                r2n = float(np.linalg.norm(Rn / cn))
                if r2n < r2 or rnn <= tol:
                    break
            lam *= 0.5
        else:
            break
        x, R, J, c, rn, r2 = xn, Rn, Jn, cn, rnn, r2n
    if rn <= tol or rn <= _STALL_TOL:
        return x, rn  # converged, or stalled at the rounding floor of an ill-conditioned cycle
    raise ConvergenceError(f"periodic_orbit: Newton did not converge (relative residual {rn:.3g}) at V = {problem.speed:g} m/s")


def floquet_multipliers(monodromy):
    """Eigenvalues of the monodromy matrix, ordered by distance from 1 (the trivial one first)."""
    mu = np.linalg.eigvals(monodromy)
    return tuple(complex(m) for m in sorted(mu, key=lambda m: abs(m - 1.0)))


def _finish(problem, x, residual, full_period=False):
    """Amplitude, monodromy matrix and multipliers at the solution.

    Full map: the monodromy matrix is the state transition matrix of the last Newton
    evaluation (or of a fresh full-period integration). Half map: Eq. (95) is odd, so
    D phi_t(-q) = D phi_t(q) and phi_{T/2}(q0) = -q0 give ``Phi(T) = Phi(T/2)^2``, the
    shown equivalent of integrating the second half (tests hold the two against each
    other); ``full_period=True`` integrates the whole period instead. The amplitude is the
    largest |theta| at an extremum, over the half period for a symmetric cycle.
    """
    w, y0, tau = x
    T = 2 * tau if problem.half else tau
    q0 = np.array([w, 0.0, y0])
    last = getattr(problem, "last", None)
    if not full_period and last is not None and np.array_equal(last[0], x):
        res = last[1]
        Phi = res["Phi"] @ res["Phi"] if problem.half else res["Phi"]
    else:
        res = problem.flow.propagate(q0, T, jacobian=True, record=False)
        Phi = res["Phi"]
    peaks = [abs(e.state[ANGLE]) for e in res["events"] if e.kind in PEAK_KINDS]
    amp = max(peaks) if peaks else float("nan")
    mult = floquet_multipliers(Phi)
    stable = bool(max((abs(m) for m in mult[1:]), default=0.0) < 1.0)
    lc = LimitCycle(speed=problem.speed, amplitude=float(amp), omega=float(2 * np.pi / T), stable=stable,
                    method="shooting", multipliers=mult, state=tuple(float(v) for v in q0))
    info = {"x": np.array(x), "residual": residual, "monodromy": Phi, "events": res["events"],
            "period": T, "half": problem.half}
    return lc, info


def grazing_margins(model, events):
    """How close a cycle is to a discontinuity-induced (grazing) bifurcation.

    Parameters
    ----------
    model : ShimmyModel
    events : list of SwitchEvent
        The events of one full period (``periodic_orbit(..., full_output=True)[1]["events"]``).

    Returns
    -------
    dict
        ``band``: the smallest |theta_dot| at a crossing of theta = +-theta_fp, relative to the
        largest |theta_dot| at an event (0: an extremum of theta touches the band edge,
        the orbit grazes the freeplay band); ``stick``: the smallest ``(|T| - C_cf)/C_cf`` of
        the static torque at a friction reversal (0: the reversal turns into a stick, the
        onset of sticking). ``inf`` where the cycle has no such event.
    """
    rates = [abs(e.state[RATE]) for e in events]
    wmax = max(rates, default=0.0)
    band = [abs(e.state[RATE]) for e in events if e.kind in ("band_exit", "band_entry")]
    margins = {"band": min(band) / wmax if band and wmax > 0 else math.inf, "stick": math.inf}
    C = model.nonlinear.coulomb_friction
    rev = [e for e in events if e.kind == "reversal"]
    if rev and C > 0:
        from .integration import static_torque

        margins["stick"] = min((abs(static_torque(model, e.state)) - C) / C for e in rev)
    return margins


def _guess_to_x(problem, guess):
    """Turn a guess (LimitCycle, (amplitude, omega), or a state) into x = (w, y0, tau)."""
    flow = problem.flow
    period_lin = 2 * np.pi / problem.omega_lin
    state = None
    omega = None
    amp = None
    if isinstance(guess, LimitCycle):
        amp, omega = guess.amplitude, guess.omega
        if len(guess.state) == 3:
            state = np.array(guess.state, dtype=float)
    else:
        g = np.asarray(guess, dtype=float).ravel()
        if g.shape == (2,):
            amp, omega = float(g[0]), float(g[1])
        elif g.shape == (3,):
            state = g
        else:
            raise ShimmyInputError(f"guess: got {guess!r}; expected a LimitCycle, (amplitude, omega) or a state")
    if state is not None and not (state[ANGLE] == 0.0 and state[RATE] > 0):
        # move the state to the section: next upward crossing of theta = 0
        res = flow.propagate(state, 20 * period_lin, observe_zero=True, stop_on=("zero_up", "rest"), record=False)
        if res["stopped"] != "zero_up":
            raise ConvergenceError("periodic_orbit: the guessed state does not cross theta = 0 upwards")
        state = res["q"].copy()
        state[ANGLE] = 0.0
    if state is not None and omega is None:
        res = flow.propagate(state, 20 * period_lin, observe_zero=True, stop_on=("zero_up", "rest"), record=False)
        if res["stopped"] != "zero_up":
            raise ConvergenceError("periodic_orbit: the guessed state does not return to theta = 0")
        omega = 2 * np.pi / res["t"]
    if state is None:
        if not (amp is not None and amp > 0 and math.isfinite(amp)):
            raise ShimmyInputError(f"guess: amplitude {amp!r}; expected an angle above 0 rad")
        if not (omega is not None and omega > 0 and math.isfinite(omega)):
            omega = problem.omega_lin
        state = problem.section_state(amp, omega)
    T = 2 * np.pi / omega
    return np.array([state[RATE], state[TYRE], T / 2 if problem.half else T])


def periodic_orbit(model, speed, guess, *, half_period=None, tol=1e-12, max_iter=40, full_output=False,
                   full_period_monodromy=False):
    """A periodic orbit of Eq. (95) by Newton shooting from a guess, with Floquet multipliers.

    The guess is placed on the section theta = 0 (theta_dot > 0) and Newton's method is
    applied to the half- or full-period residual with its exact Jacobian (module
    docstring). If that fails from a poor guess, the reduced section map is bracketed near
    the guess and refined first (:func:`scan_section_map`).

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        Ground speed V, m/s.
    guess : LimitCycle or (amplitude, omega) or array_like of 3
        A LimitCycle (its ``state`` is used when present, else amplitude and omega, as
        from :func:`shimmylib.multiple_scales.limit_cycles`); a pair (peak theta in rad,
        angular frequency in rad/s), placed on the linear oscillatory mode; or a state
        (theta_dot, theta, y) on or near the cycle.
    half_period : bool or None
        True: solve the half-period map with the q -> -q symmetry (``phi_{T/2}(q0) = -q0``);
        False: the full-period map ``phi_T(q0) = q0`` (any cycle, symmetric or not);
        None (default): the half map, then the full map if that fails.
    tol : float
        Relative residual to reach (module docstring).
    full_output : bool
        Also return a dict with the residual, the monodromy matrix and the events.
    full_period_monodromy : bool
        Integrate the whole period for the monodromy matrix even for the half map
        (default: ``Phi(T) = Phi(T/2)^2`` by the symmetry, see ``_finish``).

    Returns
    -------
    LimitCycle
        ``method="shooting"``, multipliers of the full-period monodromy matrix (the trivial
        one first), ``state`` the point (theta_dot, 0, y) where theta crosses 0 upwards.

    Raises
    ------
    ConvergenceError
        If Newton's method does not converge.
    """
    speed = _check_speed(speed)
    tries = (True, False) if half_period is None else (bool(half_period),)
    err = None
    for half in tries:
        problem = _Problem(model, speed, half=half)
        try:
            x0 = _guess_to_x(problem, guess)
        except ConvergenceError as exc:
            err = exc
            continue
        for attempt in (_newton_direct, _newton_after_reduced_map):
            try:
                x, rn = attempt(problem, x0, tol, max_iter)
            except ConvergenceError as exc:
                err = exc
                continue
            lc, info = _finish(problem, x, rn, full_period=full_period_monodromy)
            return (lc, info) if full_output else lc
    raise err


def _newton_direct(problem, x0, tol, max_iter):
    return _newton(problem, x0, tol=tol, max_iter=max_iter)


def _newton_after_reduced_map(problem, x0, tol, max_iter, widen=1.25, max_steps=8):
    """Fallback for a poor guess: the root of the reduced section map G(w) near w0.

    y and tau are made consistent with w by the reduced map (y*(w), return time); then
    G is bracketed by geometric steps from w0 (factor ``widen``, up to ``max_steps`` each
    way, nearest bracket first) and the Illinois iteration refines it before Newton.
    """
    w0, y0 = x0[0], x0[1]
    base = _reduced_map(problem, w0, y0)
    if base is None:
        raise ConvergenceError("periodic_orbit: the guess comes to rest before returning to theta = 0")
    g0, y_0, _ = base
    prev = {1: (w0, g0, y_0), -1: (w0, g0, y_0)}
    for k in range(1, max_steps + 1):
        for d in (1, -1):
            w_prev, g_prev, y_prev = prev[d]
            if g_prev is None:
                continue
            w = w0 * widen ** (d * k)
            r = _reduced_map(problem, w, y_prev * w / w_prev)
            if r is None:
                prev[d] = (w, None, y_prev)
                continue
            if np.sign(r[0]) != np.sign(g_prev):
                lo, hi = sorted([(w_prev, g_prev, y_prev), (w, r[0], r[1])])
                best = _bracket_refine(problem, lo[0], lo[1], hi[0], hi[1], hi[2])
                if best is None:
                    break
                return _newton(problem, np.array(best), tol=tol, max_iter=max_iter)
            prev[d] = (w, r[0], r[1])
    raise ConvergenceError("periodic_orbit: no cycle found near the guess (reduced section map has no sign change)")


def _check_speed(speed):
    if not (isinstance(speed, (int, float, np.floating)) and math.isfinite(speed) and speed > 0):
        raise ShimmyInputError(f"speed: got {speed!r}; expected a finite ground speed above 0 m/s")
    return float(speed)


# ======================================================================================
# all cycles at one speed: a scan of the half-period Poincare map
# ======================================================================================
def _section_return(problem, w, y, jacobian=True):
    """Return to the section theta = 0 from q0 = (w, 0, y).

    Half map (``problem.half``): P(q0) = -q at the next downward crossing; full map:
    P(q0) = q at the next upward crossing. DP = -+(I - f n^T / n^T f) Phi, n = e_theta.

    Returns (P_w, P_y, DP (2x2), tau) or None when the gear comes to rest first.
    """
    flow = problem.flow
    q0 = np.array([w, 0.0, y])
    stop = "zero_down" if problem.half else "zero_up"
    res = flow.propagate(q0, 40 * np.pi / problem.omega_lin, jacobian=jacobian, observe_zero=True,
                         stop_on=(stop, "rest"), record=False)
    if res["stopped"] != stop:
        return None
    sign = -1.0 if problem.half else 1.0
    q = res["q"]
    DP = None
    if jacobian:
        f = res["f"]
        Pj = (np.eye(3) - np.outer(f, np.eye(3)[ANGLE]) / f[ANGLE]) @ res["Phi"]
        DP = sign * Pj[np.ix_([RATE, TYRE], [RATE, TYRE])]
    return sign * q[RATE], sign * q[TYRE], DP, res["t"]


def _reduced_map(problem, w, y_guess, max_iter=30):
    """G(w) = P_w(w, y*(w)) - w where P_y(w, y*) = y*; returns (G, y*, tau) or None."""
    y = y_guess
    for _ in range(max_iter):
        r = _section_return(problem, w, y)
        if r is None:
            return None
        Pw, Py, DP, tau = r
        F = Py - y
        if abs(F) <= 1e-12 * max(abs(y), 1e-300) + 1e-300:
            return Pw - w, y, tau
        d = DP[1, 1] - 1.0
        if d == 0:
            return None
        step = -F / d
        y = y + step
        if abs(step) <= 1e-13 * abs(y):
            r = _section_return(problem, w, y, jacobian=False)
            if r is None:
                return None
            return r[0] - w, y, r[3]
    return None


def scan_section_map(model, speed, amplitudes, half_period=True):
    """The reduced half-period Poincare map on an amplitude grid.

    For each trial amplitude ``a`` the section point ``w = a omega_lin`` is fixed, the tyre
    coordinate y* is solved so that the half return map P (theta = 0 upwards ->
    downwards, then q -> -q) fixes it, and ``G = P_w - w`` is the growth of theta_dot over
    half a period. A sign change of G brackets a symmetric cycle: from - to + going up
    in amplitude an unstable one, from + to - a stable one. With ``half_period=False``
    the full return map (theta = 0 upwards to upwards) is used, and G brackets every
    cycle that crosses theta = 0 once each way per period, symmetric or not.

    Returns
    -------
    list of (w, G or None, y*, tau)
        G is None where the gear comes to rest within the half period.
    """
    problem = _Problem(model, speed, half=half_period)
    out = []
    for a in amplitudes:
        w = a * problem.omega_lin
        y0 = problem.section_state(a)[TYRE]
        r = _reduced_map(problem, w, y0)
        out.append((w, None, y0, None) if r is None else (w, r[0], r[1], r[2]))
    return out


def _bracket_refine(problem, w_lo, g_lo, w_hi, g_hi, y_guess, iters=40):
    """Bisection-secant (Illinois) in log w on G between a sign change; returns (w, y, tau)."""
    a, b = math.log(w_lo), math.log(w_hi)
    fa, fb = g_lo / w_lo, g_hi / w_hi
    y = y_guess
    best = None
    side = 0
    for _ in range(iters):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        w = math.exp(c)
        r = _reduced_map(problem, w, y * w / math.exp(b))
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


def limit_cycles(model, speed, *, guesses=None, scan=True, amplitude_range=None, n_scan=72,
                 use_perturbation=True, tol=1e-12):
    """Every limit cycle at one speed, stable and unstable, by shooting.

    Cycles are found two ways, and each is polished by :func:`periodic_orbit`:

    1. scans of the reduced half-period and full-period Poincare maps over a logarithmic
       amplitude grid (:func:`scan_section_map`), whose sign changes bracket the
       symmetric cycles and the asymmetric ones (stick-slip cycles at low speed break
       the q -> -q symmetry), refined by an Illinois iteration; this stands on its own,
       outside the range of validity of the perturbation method;
    2. the guesses given, or else the perturbation method's cycles
       (:func:`shimmylib.multiple_scales.limit_cycles`) when that module is available.

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        m/s.
    guesses : list, optional
        Guesses as accepted by :func:`periodic_orbit`.
    scan : bool
        Do the scan (1).
    amplitude_range : (float, float), optional
        Peak theta range of the scan, rad. Default: from theta_fp (or 1e-2 of the
        amplitude scale C_cf/k_theta) to 1e4 times :func:`amplitude_scale`, capped at 1 rad.
    n_scan : int
        Grid points of the scan.
    use_perturbation : bool
        Add the perturbation cycles as guesses when ``guesses`` is None.

    Returns
    -------
    list of LimitCycle
        Sorted by amplitude, none twice (cycles closer than 1e-6 relative in amplitude
        and frequency are the same; an asymmetric cycle stands for itself and its
        mirror image -q(t), which has the same amplitude max|theta| and frequency).
    """
    speed = _check_speed(speed)
    nl = model.nonlinear
    if not (nl.has_friction or nl.has_freeplay):
        return []  # the linear gear has no isolated cycle
    scale = amplitude_scale(model)
    if amplitude_range is None:
        lo = nl.freeplay * 1.0001 if nl.has_freeplay else 1e-2 * scale
        amplitude_range = (lo, min(1.0, 1e4 * scale))
    lo, hi = amplitude_range
    if not (0 < lo < hi):
        raise ShimmyInputError(f"amplitude_range: got {amplitude_range!r}; expected 0 < low < high (rad)")
    trial = []
    if guesses is None and use_perturbation:
        try:
            from . import multiple_scales

            guesses = multiple_scales.limit_cycles(model, speed)
        except Exception:  # the perturbation method is only a source of guesses here
            guesses = []
    for g in guesses or []:
        trial.append(("guess", g))
    problems = {True: _Problem(model, speed, half=True), False: _Problem(model, speed, half=False)}
    if scan:
        # the grid is in w = theta_dot at theta = 0, as a peak on the linear mode; relaxation
        # cycles cross theta = 0 much slower than that, so the grid starts 100x lower
        grid = np.geomspace(1e-2 * lo, hi, n_scan)
        for half in (True, False):
            problem = problems[half]
            table = scan_section_map(model, speed, grid, half_period=half)
            for (w1, g1, y1, t1), (w2, g2, y2, t2) in zip(table[:-1], table[1:]):
                s1 = -1.0 if g1 is None else np.sign(g1)
                s2 = -1.0 if g2 is None else np.sign(g2)
                if s1 == s2 or s1 == 0 or s2 == 0:
                    continue
                gl = g1 if g1 is not None else -w1
                gh = g2 if g2 is not None else -w2
                y_start = y2 if g2 is not None else y1
                best = _bracket_refine(problem, w1, gl, w2, gh, y_start)
                if best is not None:
                    w, y, tau = best
                    trial.append(("scan", half, np.array([w, y, tau])))
    found = []
    for item in trial:
        try:
            if item[0] == "scan":
                _, half, x0 = item
                x, rn = _newton(problems[half], x0, tol=tol)
                lc, _ = _finish(problems[half], x, rn)
            else:
                lc = periodic_orbit(model, speed, item[1], tol=tol)
        except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError, FloatingPointError):
            continue
        if not (math.isfinite(lc.amplitude) and lc.amplitude > 0):
            continue
        if any(abs(lc.amplitude - o.amplitude) <= 1e-6 * o.amplitude and abs(lc.omega - o.omega) <= 1e-6 * o.omega
               for o in found):
            continue
        found.append(lc)
    return sorted(found, key=lambda c: c.amplitude)


# ======================================================================================
# pseudo-arclength continuation in ground speed
# ======================================================================================
class _Continuation:
    """Scaled unknowns z = (ln w, y0 / (w ys), tau omega0 / pi, V / V0) and residual R(z)."""

    def __init__(self, model, v0, omega0, ys, fd_rel=1e-7, half=True):
        self.model = model
        self.half = half
        self.v0 = v0
        self.omega0 = omega0
        self.ys = ys
        self.fd = fd_rel
        self._problems = {}

    def problem(self, v):
        p = self._problems.get(v)
        if p is None:
            if len(self._problems) > 64:
                self._problems.clear()
            p = _Problem(self.model, v * self.v0, half=self.half)
            self._problems[v] = p
        return p

    def x_of(self, z):
        w = math.exp(z[0])
        return np.array([w, z[1] * w * self.ys, z[2] * self._tau_unit])

    def z_of(self, x, speed):
        w = x[0]
        return np.array([math.log(w), x[1] / (w * self.ys), x[2] / self._tau_unit, speed / self.v0])

    @property
    def _tau_unit(self):
        return (1.0 if self.half else 2.0) * math.pi / self.omega0

    def rscale(self, w):
        return w * np.array([1.0, 1.0 / self.omega0, self.ys])

    def residual(self, z, jacobian=True):
        """R(z) (3,) and dR/dz (3, 4)."""
        x = self.x_of(z)
        w = x[0]
        p = self.problem(z[3])
        R, J, res = p.residual(x, jacobian=jacobian)
        c = self.rscale(w)
        Rs = R / c
        if not jacobian:
            return Rs, None, res
        dx_dz = np.array([[w, 0.0, 0.0], [x[1], w * self.ys, 0.0], [0.0, 0.0, self._tau_unit]])
        Jz = (J @ dx_dz) / c[:, None]
        Jz[:, 0] -= Rs  # d(1/w)/d ln w
        h = self.fd * max(abs(z[3]), 1.0)
        zp, zm = z.copy(), z.copy()
        zp[3] += h
        zm[3] -= h
        Rp = self.problem(zp[3]).residual(x, jacobian=False)[0] / c
        Rm = self.problem(zm[3]).residual(x, jacobian=False)[0] / c
        Jv = (Rp - Rm) / (2 * h)
        return Rs, np.column_stack([Jz, Jv]), res

    def tangent(self, Jfull, t_prev=None):
        _, _, vt = np.linalg.svd(Jfull)
        t = vt[-1]
        if t_prev is not None and t @ t_prev < 0:
            t = -t
        return t / np.linalg.norm(t)

    def correct(self, z_pred, t, tol=1e-11, max_iter=10, fixed_v=None):
        """Newton on [R(z); t.(z - z_pred)] = 0 (or on R with V fixed)."""
        z = z_pred.copy()
        last = math.inf
        for k in range(max_iter):
            R, J, res = self.residual(z)
            rn = float(np.max(np.abs(R)))
            if fixed_v is None:
                F = np.append(R, t @ (z - z_pred))
                A = np.vstack([J, t])
            else:
                F = np.append(R, z[3] - fixed_v)
                A = np.vstack([J, np.eye(4)[3]])
            if rn <= tol and abs(F[3]) <= 1e-12:
                return z, J, k
            if k >= 3 and rn > 0.5 * last:
                return None, None, k
            last = rn
            try:
                dz = np.linalg.solve(A, -F)
            except np.linalg.LinAlgError:
                return None, None, k
            if np.max(np.abs(dz[:3])) > 0.5:
                return None, None, k
            z = z + dz
        R, J, res = self.residual(z)
        if float(np.max(np.abs(R))) <= tol:
            return z, J, max_iter
        return None, None, max_iter

    def cycle(self, z, J=None):
        p = self.problem(z[3])
        x = self.x_of(z)
        R, _, _ = p.residual(x, jacobian=True)
        rn = float(np.max(np.abs(R) / p.scales(x[0])))
        lc, info = _finish(p, x, rn)
        return lc, info


def continue_branch(model, speed_from, speed_to, *, start=None, max_points=400, ds=0.05, ds_min=1e-6,
                    ds_max=0.25, amplitude_max=None, amplitude_min=None, tol=1e-11, half_period=None,
                    graze_tol=1e-4, speed_range=None):
    """Pseudo-arclength continuation of a branch of limit cycles in ground speed.

    The branch is continued in the scaled unknowns ``z = (ln w, y0/(w ys), tau omega0/pi,
    V/V0)`` of the half-period shooting problem (module docstring): a tangent predictor
    (the null vector of ``[dR/dz]``, ``dR/dV`` by central differences of the exact flow),
    a Newton corrector on the hyperplane normal to the tangent, and step-size control.
    Stability along the branch comes from the Floquet multipliers of each point.
    A turning point (fold) is a sign change of the speed component of the tangent; it is
    located by a secant iteration on the arclength for the zero of that component, to
    ``|dV/ds| < 1e-9`` (far better than 1e-4 in V/V0, since V is stationary there).

    Parameters
    ----------
    model : ShimmyModel
    speed_from, speed_to : float
        Ground speeds, m/s. The branch starts at ``speed_from`` and moves toward ``speed_to``.
    start : LimitCycle or (amplitude, omega) or int, optional
        The cycle to start from (refined by shooting at ``speed_from``); an int picks that
        index of :func:`limit_cycles` at ``speed_from``; default the smallest-amplitude cycle.
    max_points : int
    ds, ds_min, ds_max : float
        Initial, smallest and largest arclength step in the scaled unknowns.
    amplitude_max : float, optional
        Amplitude counted as "without bound", rad; default min(1, 1e4 x amplitude scale).
    amplitude_min : float, optional
        Amplitude counted as "to zero", rad; default 1e-3 x amplitude scale.
    half_period : bool or None
        Continue the half-period (symmetric) or the full-period problem; None: the half
        problem if the start cycle is symmetric, else the full one.
    graze_tol : float
        The branch ends at a grazing when a :func:`grazing_margins` value falls below this;
        when the corrector fails, margins below 1e-2 name the cause.
    speed_range : (float, float), optional
        Ground speeds (m/s) the branch stays within; default ``(speed_from, speed_to)``.
        A wider range lets the branch run on through a fold (issue 12: continue until the
        branch folds or leaves the range).

    Without a destabilizing critical speed (a gear stable at every speed) the unknowns are
    scaled by ``speed_from`` and its linear frequency instead of V0, omega0, messages give
    speeds in m/s, and ``reference_speed`` is NaN.

    Returns
    -------
    Branch
        ``points`` in branch order, ``turning_points``, ``end_reason`` (starting with one of
        :data:`END_RANGE`, :data:`END_GRAZING` (an extremum of theta touches the band edge,
        including amplitude -> theta_fp), :data:`END_STICKING` (a friction reversal turns
        into a stick), :data:`END_AMPLITUDE_ZERO`, :data:`END_AMPLITUDE_UNBOUNDED`,
        :data:`END_MAX_POINTS`, :data:`END_FAILED`, with details), ``reference_speed`` V0.
        At a grazing the cycle's event sequence changes and its Floquet multipliers
        diverge (a discontinuity-induced bifurcation); the branch is not continued through.

    Raises
    ------
    ShimmyInputError
        For a bad speed, or no limit cycle to continue at ``speed_from``.
    """
    speed_from = _check_speed(speed_from)
    speed_to = _check_speed(speed_to)
    if speed_from == speed_to:
        raise ShimmyInputError("speed_ratio: the branch needs two different speeds (from and to)")
    nl = model.nonlinear
    # ---- issue 12: a gear without V0 is continued at absolute speeds ------------------
    try:
        crit = linear_shimmy_speed(model)
        v0, omega0, has_v0 = crit.speed, crit.omega, True
    except ShimmyInputError:
        v0, omega0, has_v0 = speed_from, float(abs(_oscillatory_eigenvector(model, speed_from)[0].imag)), False

    def at(r):  # a scaled speed z[3] = V / v0 in words
        return f"V/V0 = {r:.6g}" if has_v0 else f"V = {r * v0:.6g} m/s"
    # ---- end issue 12 -----------------------------------------------------------------
    if not (nl.has_friction or nl.has_freeplay):
        raise ShimmyInputError("coulomb/freeplay: both are zero; a branch needs at least one nonlinearity")
    scale = amplitude_scale(model)
    amp_max = amplitude_max if amplitude_max is not None else min(1.0, 1e4 * scale)
    amp_min = amplitude_min if amplitude_min is not None else 1e-3 * scale
    # ---- the starting cycle -----------------------------------------------------------
    lc0 = None
    if isinstance(start, (int, np.integer)) and not isinstance(start, bool) or start is None:
        cycles = limit_cycles(model, speed_from)
        idx = 0 if start is None else int(start)
        if not cycles or not (-len(cycles) <= idx < len(cycles)):
            raise ShimmyInputError(f"speed_ratio: no limit cycle to continue at {at(speed_from / v0)}")
        lc0 = cycles[idx]
    else:
        try:
            lc0 = periodic_orbit(model, speed_from, start)
        except ConvergenceError:
            raise ShimmyInputError(
                f"speed_ratio: no limit cycle to continue at {at(speed_from / v0)} from the start given"
            ) from None
    p0 = _Problem(model, v0, half=True)
    ys = p0.shape[TYRE] / p0.shape[RATE]
    q0 = np.array(lc0.state)
    if half_period is None:  # symmetric start cycle: phi_{T/2}(q0) = -q0
        ps = _Problem(model, speed_from, half=True)
        R = ps.residual(np.array([q0[RATE], q0[TYRE], lc0.period / 2]), jacobian=False)[0]
        half_period = bool(np.max(np.abs(R) / ps.scales(q0[RATE])) < 1e-6)
    cont = _Continuation(model, v0, omega0, ys, half=half_period)
    z = cont.z_of(np.array([q0[RATE], q0[TYRE], lc0.period / (2 if half_period else 1)]), speed_from)
    zc, J, _ = cont.correct(z, None, tol=tol, fixed_v=z[3])
    if zc is None:
        raise ShimmyInputError(f"speed_ratio: no limit cycle to continue at {at(speed_from / v0)}")
    z = zc
    t = cont.tangent(J)
    direction = 1.0 if speed_to > speed_from else -1.0
    if t[3] * direction < 0:
        t = -t
    v_lo, v_hi = sorted(np.array(speed_range if speed_range is not None else (speed_from, speed_to), float) / v0)
    v_target = speed_to / v0
    lc, info = cont.cycle(z)
    margins = grazing_margins(model, info["events"])
    points = [lc]
    turning = []
    end_reason = ""
    h = ds
    while True:
        if len(points) >= max_points:
            end_reason = f"{END_MAX_POINTS} ({max_points})"
            break
        zn, Jn, its = cont.correct(z + h * t, t, tol=tol)
        if zn is None:
            h *= 0.5
            if h < ds_min:
                where = f"at {at(z[3])}, amplitude {points[-1].amplitude:.6g} rad"
                if margins["band"] < 1e-2:
                    end_reason = f"{END_GRAZING} ({where}; band margin {margins['band']:.2g})"
                elif margins["stick"] < 1e-2:
                    end_reason = f"{END_STICKING} ({where}; stick margin {margins['stick']:.2g})"
                else:
                    end_reason = f"{END_FAILED} (no convergence {where}, step {h:.3g})"
                break
            continue
        tn = cont.tangent(Jn, t)
        # ---- leaving the speed range: land exactly on its end ------------------------
        if zn[3] > v_hi or zn[3] < v_lo:
            edge = v_hi if zn[3] > v_hi else v_lo
            zt, _, _ = cont.correct(z + (zn - z) * (edge - z[3]) / (zn[3] - z[3]), t, tol=tol, fixed_v=edge)
            if zt is not None:
                lc, _ = cont.cycle(zt)
                points.append(lc)
            where = "reached" if edge == v_target else "left the range at"
            end_reason = f"{END_RANGE} ({where} {at(edge)})"
            break
        # ---- a fold between z and zn --------------------------------------------------
        n_turning = len(turning)
        if t[3] * tn[3] < 0:
            zf = _locate_fold(cont, z, t, h, tol)
            if zf is not None:
                lcf, _ = cont.cycle(zf)
                turning.append(TurningPoint(speed=lcf.speed, amplitude=lcf.amplitude))
        lc, info = cont.cycle(zn)
        # ---- issue 12: a step that lands inside the freeplay band found no isolated cycle ----
        if nl.has_freeplay and lc.amplitude < nl.freeplay * (1 - graze_tol):
            del turning[n_turning:]  # a fold "found" on the way there is no fold of the branch
            end_reason = (f"{END_GRAZING} (amplitude {points[-1].amplitude:.6g} rad at {at(z[3])}; the next step "
                          f"fell inside the freeplay band)")
            break
        # ---- end issue 12 -------------------------------------------------------------
        margins = grazing_margins(model, info["events"])
        z, t = zn, tn
        points.append(lc)
        if margins["band"] < graze_tol or (nl.has_freeplay and lc.amplitude <= nl.freeplay * (1 + graze_tol)):
            end_reason = (f"{END_GRAZING} (amplitude {lc.amplitude:.6g} rad at {at(z[3])}; "
                          f"band margin {margins['band']:.2g})")
            break
        if margins["stick"] < graze_tol:
            end_reason = f"{END_STICKING} (amplitude {lc.amplitude:.6g} rad at {at(z[3])})"
            break
        if lc.amplitude >= amp_max:
            end_reason = f"{END_AMPLITUDE_UNBOUNDED} (amplitude {lc.amplitude:.4g} rad at {at(z[3])})"
            break
        if lc.amplitude <= amp_min:
            end_reason = f"{END_AMPLITUDE_ZERO} (amplitude {lc.amplitude:.4g} rad at {at(z[3])})"
            break
        if its <= 3:
            h = min(ds_max, h * 1.5)
        elif its >= 6:
            h = max(ds_min, h * 0.5)
    return Branch(points=points, turning_points=turning, end_reason=end_reason,
                  reference_speed=v0 if has_v0 else float("nan"))


def _locate_fold(cont, z, t, h, tol, max_iter=30):
    """Secant iteration on the arclength s in (0, h) from z for the zero of dV/ds."""

    def tv(s):
        zs, Js, _ = cont.correct(z + s * t, t, tol=tol)
        if zs is None:
            return None, None
        return cont.tangent(Js, t)[3], zs

    a, fa = 0.0, t[3]
    b = h
    fb, zb = tv(b)
    if fb is None:
        return None
    best = zb
    for _ in range(max_iter):
        s = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < s < max(a, b)):
            s = 0.5 * (a + b)
        fs, zs = tv(s)
        if fs is None:
            return best
        best = zs
        if abs(fs) < 1e-9:
            return zs
        if (fs > 0) == (fb > 0):
            b, fb = s, fs
            fa *= 0.5
        else:
            a, fa = b, fb
            b, fb = s, fs
    return best
