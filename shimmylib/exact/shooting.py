"""Exact periodic orbits: Newton shooting, Floquet multipliers (with saltation), all cycles at a speed.

Everything here is built on the exact flow of :mod:`shimmylib.exact.flow` (matrix
exponentials between located switchings, saltation matrices at each switching) or, for
smooth terms, the event-located DOP853 flow with its variational equations
(:mod:`shimmylib.exact.smooth`), so residuals and monodromy matrices are exact to rounding
(resp. to the integrator's tolerance). The section and unknowns are those of
:mod:`shimmylib.exact.section`.

Floquet multipliers are the eigenvalues of the monodromy matrix ``Phi(T)`` of the full
period. One of them is 1 (the direction of the flow); the cycle is stable when the
others lie inside the unit circle. A cycle with a stick phase has a zero multiplier
(the sliding phase collapses the stuck state and the output).

Residuals are reported relative: the largest component of ``|R|`` divided by the
amplitude of that component over the cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..cycles import LimitCycle
from ..errors import ShimmyInputError
from ..system.nonlinearities import FreeplaySpring
from ..system.system import as_system
from .common import amplitude_scale, check_speed, eigvals, static_force
from .flow import BAND_ENTRY, BAND_EXIT, REVERSAL, STOP_REST, ZERO_UP, _switch_events
from .scan import bracket_refine, continued_scan, reduced_map, rest_boundaries, scan_section_map
from .section import ShootingProblem
from .simulation import ConvergenceError
from .tolerances import NEWTON_TOL, SAME_CYCLE_RTOL, STALL_TOL

__all__ = ["periodic_orbit", "limit_cycles", "floquet_multipliers", "grazing_margins", "ShootingResult"]


@dataclass
class ShootingResult:
    """The details of a shooting solution (``periodic_orbit(..., full_output=True)[1]``).

    Attributes
    ----------
    x : numpy.ndarray
        The unknowns (other states on the section, tau).
    residual : float
        Relative residual.
    monodromy : numpy.ndarray
        Full-period monodromy matrix.
    events : list of SwitchEvent
        The events of the period (half period for the half map); from a Newton evaluation's
        arrays they are made when first read (the same events).
    period : float
        s.
    half : bool
        Solved with the half-period map.
    """

    x: np.ndarray
    residual: float
    monodromy: np.ndarray
    events: list = field(default_factory=list)
    period: float = float("nan")
    half: bool = True

    def __getitem__(self, key):  # the dict-style access of earlier versions
        return getattr(self, key)

    @classmethod
    def _events_later(cls, x, residual, monodromy, flow, bufs, n_ev, period, half):
        """A result whose events are ``flow.events_of(bufs, n_ev)``, made on first read (``bufs``: the
        caller's copies of the event arrays). It keeps the flow's list of switchings (only ever
        appended to), not the flow."""
        r = object.__new__(cls)
        r.__dict__.update(x=x, residual=residual, monodromy=monodromy, period=period, half=half,
                          _events_of=(flow.switchings(), bufs, n_ev))
        return r

    def __getattr__(self, name):
        if name == "events":
            d = self.__dict__
            src = d.get("_events_of")
            if src is not None:
                d["events"] = _switch_events(src[0], *src[1], src[2])
                d.pop("_events_of", None)
            if "events" in d:  # (made here or by another thread meanwhile)
                return d["events"]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}", name=name, obj=self)

    def __getstate__(self):  # the events made (a flow is not pickled)
        self.events  # noqa: B018
        d = dict(self.__dict__)
        d.pop("_events_of", None)
        return d


def _newton(problem, x, tol=NEWTON_TOL, max_iter=40):
    """Damped Newton iteration on the shooting residual; returns (x, relative residual).

    The residual is scaled by :meth:`ShootingProblem.scales` (its merit function the 2-norm of
    the scaled residual), the unknowns by :meth:`ShootingProblem.step_scales`; a step changes
    them by at most 50 % and is halved (up to 12 times) until the merit function decreases.
    Each evaluation is :meth:`ShootingProblem.newton_eval` (the residual with its Newton step).
    """
    x = np.array(x, dtype=float)
    rn, r2, dz, D, dzD, ok = problem.newton_eval(x)
    for _ in range(max_iter):
        if rn <= tol:
            return x, rn
        if not ok:
            break  # a singular Jacobian
        step = 1.0
        for _ in range(12):
            xn = x + step * dz * D if step != 1.0 else x + dzD  # (1.0 * dz is dz)
            if problem.upward(xn):
                rnn, r2n, dzn, Dn, dzDn, okn = problem.newton_eval(xn)
                if r2n < r2 or rnn <= tol:
                    break
            step *= 0.5
        else:
            break
        x, rn, r2, dz, D, dzD, ok = xn, rnn, r2n, dzn, Dn, dzDn, okn
    if rn <= tol or rn <= STALL_TOL:
        return x, rn  # converged, or stalled at the rounding floor of an ill-conditioned cycle
    raise ConvergenceError(f"periodic_orbit: Newton did not converge (relative residual {rn:.3g}) at V = {problem.speed:g} m/s")


def floquet_multipliers(monodromy):
    """Eigenvalues of the monodromy matrix, ordered by distance from 1 (the trivial one first)."""
    mu = eigvals(monodromy).tolist()  # numpy.linalg.eigvals bit for bit; Python numbers: faster arithmetic
    mu.sort(key=_distance_from_1)
    return tuple(map(complex, mu))


def _distance_from_1(m):
    return abs(m - 1.0)


def finish(problem, x, residual, full_period=False, info=True):
    """Amplitude, monodromy matrix and multipliers at the solution: (LimitCycle, ShootingResult or
    None if not ``info``).

    Full map: the monodromy matrix is the state transition matrix of the last Newton
    evaluation (or of a fresh full-period integration). Half map: the terms are odd, so
    D phi_t(-q) = D phi_t(q) and phi_{T/2}(q0) = -q0 give ``Phi(T) = Phi(T/2)^2``, the
    shown equivalent of integrating the second half (tests hold the two against each
    other); ``full_period=True`` integrates the whole period instead. The amplitude is the
    largest |output| at an extremum, over the half period for a symmetric cycle.
    """
    tau = x[-1]
    T = 2 * tau if problem.half else tau
    xl = x.tolist() if type(x) is np.ndarray else np.asarray(x, dtype=float).tolist()
    state = [0.0] * problem.n  # state_of(x).tolist(): 0 on the output, x's others
    for j, v in zip(problem.others, xl):
        state[j] = v
    last = problem.last_transition()
    # the last evaluation is at x: the same array (_newton's solution; NaN-free, as array_equal wants), or equal
    if not full_period and last is not None and ((last[0] is x and all(v == v for v in xl))
                                                 or np.array_equal(last[0], x)):
        res = None  # the last evaluation's (its events made SwitchEvents only when a ShootingResult's are read)
        Phi = last[1] @ last[1] if problem.half else last[1]
        amp = problem.last_peak()
    else:
        res = problem.flow.propagate(problem.state_of(x), T, jacobian=True, record=False)
        Phi = res.Phi
        peaks = [abs(e.state[problem.out]) for e in res.events if e.peak]
        amp = max(peaks) if peaks else float("nan")
    mult = floquet_multipliers(Phi)
    largest = max((abs(m) for m in mult[1:]), default=0.0)  # the nontrivial multipliers
    lc = _limit_cycle(problem.speed, float(amp), float(2 * np.pi / T), largest < 1.0, mult, tuple(state))
    if not info:
        return lc, None
    pending = problem._pending
    if res is None and pending is not None:  # the events of the last evaluation's arrays, made when read
        n_ev = pending[6]
        bufs = [b[:n_ev].copy() for b in problem._bufs]  # (the problem's are rewritten by its next evaluation)
        return lc, ShootingResult._events_later(np.array(x), residual, Phi, problem.flow, bufs, n_ev, T, problem.half)
    events = (problem.last[1] if res is None else res).events
    info = ShootingResult(np.array(x), residual, Phi, events, T, problem.half)
    return lc, info


_LC_FIELDS = ("speed", "amplitude", "omega", "stable", "method", "multipliers", "state")


def _limit_cycle(speed, amplitude, omega, stable, multipliers, state):
    """``LimitCycle(speed=..., ..., method="shooting", ...)``: a frozen dataclass without __post_init__, its
    fields set directly (what its __init__ does, faster; tests/test_shooting_lean.py holds the two equal)."""
    lc = object.__new__(LimitCycle)
    lc.__dict__.update(speed=speed, amplitude=amplitude, omega=omega, stable=stable, method="shooting",
                       multipliers=multipliers, state=state)
    return lc


def grazing_margins(model, events):
    """How close a cycle is to a discontinuity-induced (grazing) bifurcation.

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    events : list of SwitchEvent
        The events of one full period (``periodic_orbit(..., full_output=True)[1].events``).

    Returns
    -------
    dict
        ``band``: the smallest |rate| (the pivot state, theta_dot) at a crossing of a freeplay
        band edge, relative to the largest |rate| at an event (0: an extremum touches the
        band edge, the orbit grazes the band); ``stick``: the smallest ``(|T| - level)/level``
        of the static force at a friction reversal (0: the reversal turns into a stick, the
        onset of sticking). ``inf`` where the cycle has no such event.
    """
    system = as_system(model)
    row = system.state_matrix(1.0)[system.output]
    k = int(np.argmax(np.abs(row)))
    rates = [abs(e.state[k]) for e in events]
    wmax = max(rates, default=0.0)
    band = [abs(e.state[k]) for e in events if e.kind in (BAND_EXIT, BAND_ENTRY)]
    margins = {"band": min(band) / wmax if band and wmax > 0 else math.inf, "stick": math.inf}
    rev = [e for e in events if e.kind == REVERSAL]
    if rev:
        vals = []
        for e in rev:
            t = system.term(e.term)
            if t.level > 0:
                vals.append((abs(static_force(system, e.state, e.term)) - t.level) / t.level)
        if vals:
            margins["stick"] = min(vals)
    return margins


def _guess_to_x(problem, guess):
    """Turn a guess (LimitCycle, (amplitude, omega), or a state) into x = (others, tau)."""
    flow = problem.flow
    lin = problem._linear_mode()
    period_lin = 2 * np.pi / lin["omega_lin"]
    state = None
    omega = None
    amp = None
    n = problem.n
    out = problem.out
    if type(guess) is tuple and len(guess) == 2 and isinstance(guess[0], float) and isinstance(guess[1], float):
        amp, omega = float(guess[0]), float(guess[1])  # (amplitude, omega) as floats: what the array gives
    elif isinstance(guess, LimitCycle):
        amp, omega = guess.amplitude, guess.omega
        if len(guess.state) == n:
            state = np.array(guess.state, dtype=float)
    else:
        g = np.asarray(guess, dtype=float).ravel()
        if g.shape == (2,):
            amp, omega = float(g[0]), float(g[1])
        elif g.shape == (n,):
            state = g
        else:
            raise ShimmyInputError(f"guess: got {guess!r}; expected a LimitCycle, (amplitude, omega) or a state")
    if state is not None and not (state[out] == 0.0 and state[problem.pivot] * problem.gain > 0):
        # move the state to the section: next upward crossing of output = 0
        res = flow.propagate(state, 20 * period_lin, observe_zero=True, stop_on=(ZERO_UP, STOP_REST), record=False)
        if res.stopped != ZERO_UP:
            raise ConvergenceError("periodic_orbit: the guessed state does not cross theta = 0 upwards")
        state = res.q.copy()
        state[out] = 0.0
    if state is not None and omega is None:
        res = flow.propagate(state, 20 * period_lin, observe_zero=True, stop_on=(ZERO_UP, STOP_REST), record=False)
        if res.stopped != ZERO_UP:
            raise ConvergenceError("periodic_orbit: the guessed state does not return to theta = 0")
        omega = 2 * np.pi / res.t
    if state is None:
        if not (amp is not None and amp > 0 and math.isfinite(amp)):
            raise ShimmyInputError(f"guess: amplitude {amp!r}; expected an angle above 0 rad")
        if not (omega is not None and omega > 0 and math.isfinite(omega)):
            omega = problem.omega_lin
        # x_of(section_state(amp, omega), tau) from Python floats: the same numbers
        q = (amp * lin["u"]).imag.tolist()
        q[lin["pivot"]] = amp * omega / lin["gain"]
        x = [q[j] for j in problem.others]
        T = 2 * np.pi / omega
        x.append(T / 2 if problem.half else T)
        return np.array(x)
    T = 2 * np.pi / omega
    return problem.x_of(state, T / 2 if problem.half else T)


def periodic_orbit(model, speed, guess, *, half_period=None, tol=NEWTON_TOL, max_iter=40, full_output=False,
                   full_period_monodromy=False):
    """A periodic orbit by Newton shooting from a guess, with Floquet multipliers.

    The guess is placed on the section output = 0 (upwards) and Newton's method is
    applied to the half- or full-period residual with its exact Jacobian. If that fails
    from a poor guess, the reduced section map is bracketed near the guess and refined
    first (:func:`shimmylib.exact.scan.scan_section_map`).

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed : float
        Ground speed V, m/s.
    guess : LimitCycle or (amplitude, omega) or array_like of n
        A LimitCycle (its ``state`` is used when present, else amplitude and omega); a pair
        (peak output, angular frequency in rad/s), placed on the linear oscillatory mode;
        or a state on or near the cycle.
    half_period : bool or None
        True: the half-period map with the q -> -q symmetry; False: the full-period map
        (any cycle); None (default): the half map, then the full map if that fails.
    tol : float
        Relative residual to reach.
    full_output : bool
        Also return a :class:`ShootingResult`.
    full_period_monodromy : bool
        Integrate the whole period for the monodromy matrix even for the half map.

    Returns
    -------
    LimitCycle
        ``method="shooting"``, multipliers of the full-period monodromy matrix (the trivial
        one first), ``state`` the point where the output crosses 0 upwards.

    Raises
    ------
    ConvergenceError
        If Newton's method does not converge.
    """
    speed = check_speed(speed)
    tries = (True, False) if half_period is None else (bool(half_period),)
    err = None
    for half in tries:
        problem = ShootingProblem(model, speed, half=half)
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
            lc, info = finish(problem, x, rn, full_period=full_period_monodromy, info=full_output)
            return (lc, info) if full_output else lc
    raise err


def _newton_direct(problem, x0, tol, max_iter):
    return _newton(problem, x0, tol=tol, max_iter=max_iter)


def _newton_after_reduced_map(problem, x0, tol, max_iter, widen=1.25, max_steps=8):
    """Fallback for a poor guess: the root of the reduced section map G(w) near w0.

    The other unknowns and tau are made consistent with w by the reduced map; then G is
    bracketed by geometric steps from w0 (factor ``widen``, up to ``max_steps`` each way,
    nearest bracket first) and the Illinois iteration refines it before Newton.
    """
    w0, y0 = problem.split(x0)
    base = reduced_map(problem, w0, y0)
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
            r = reduced_map(problem, w, y_prev * w / w_prev)
            if r is None:
                prev[d] = (w, None, y_prev)
                continue
            if np.sign(r[0]) != np.sign(g_prev):
                lo, hi = sorted([(w_prev, g_prev, y_prev), (w, r[0], r[1])], key=lambda v: abs(v[0]))
                best = bracket_refine(problem, lo[0], lo[1], hi[0], hi[1], hi[2])
                if best is None:
                    break
                return _newton(problem, problem.x_from(*best), tol=tol, max_iter=max_iter)
            prev[d] = (w, r[0], r[1])
    raise ConvergenceError("periodic_orbit: no cycle found near the guess (reduced section map has no sign change)")


def default_amplitude_range(system):
    """Peak output range searched for cycles: from the band edge of a freeplay on the output
    (or 1e-2 of the amplitude scale) to 1e4 times the amplitude scale, capped at 1."""
    scale = amplitude_scale(system)
    fp = [t.half_width for t in system.terms_of(FreeplaySpring) if t.state == system.output]
    lo = max(fp) * 1.0001 if fp else 1e-2 * scale
    return (lo, min(1.0, 1e4 * scale))


def limit_cycles(model, speed, *, guesses=None, scan=True, amplitude_range=None, n_scan=None,
                 use_perturbation=True, tol=NEWTON_TOL):
    """Every limit cycle at one speed, stable and unstable, by shooting.

    Cycles are found two ways, and each is polished by :func:`periodic_orbit`:

    1. scans of the reduced half-period and full-period Poincare maps over a logarithmic
       amplitude grid (:func:`~shimmylib.exact.scan.scan_section_map`), whose sign changes
       bracket the symmetric cycles and the asymmetric ones (stick-slip cycles at low
       speed break the q -> -q symmetry), refined by an Illinois iteration; this stands on
       its own, outside the range of validity of the perturbation method;
    2. the guesses given, or else the perturbation method's cycles
       (:func:`shimmylib.multiple_scales.limit_cycles`).

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed : float
        m/s.
    guesses : list, optional
        Guesses as accepted by :func:`periodic_orbit`.
    scan : bool
        Do the scan (1).
    amplitude_range : (float, float), optional
        Peak output range of the scan; default :func:`default_amplitude_range`.
    n_scan : int, optional
        Grid points of the scan; default 72 (18 for a system with smooth terms, whose flow
        is integrated numerically).
    use_perturbation : bool
        Add the perturbation cycles as guesses when ``guesses`` is None.

    Returns
    -------
    list of LimitCycle
        Sorted by amplitude, none twice (cycles closer than 1e-6 relative in amplitude
        and frequency are the same; an asymmetric cycle stands for itself and its
        mirror image -q(t), which has the same amplitude and frequency).
    """
    speed = check_speed(speed)
    system = as_system(model)
    if not system.nonlinearities:
        return []  # the linear gear has no isolated cycle
    if amplitude_range is None:
        amplitude_range = default_amplitude_range(system)
        if not amplitude_range[0] < amplitude_range[1]:
            # the nonlinear amplitude scale is above the 1 rad cap (e.g. C_cf / k_theta = 4e5 rad at
            # C_cf = 1e12 lbf*in): no cycle within the model's range, as by perturbation
            return []
    if n_scan is None:
        n_scan = 72 if system.piecewise_affine else 18
    lo, hi = amplitude_range
    if not (0 < lo < hi):
        raise ShimmyInputError(f"amplitude_range: got {amplitude_range!r}; expected 0 < low < high (rad)")
    trial = []
    if guesses is None and use_perturbation:
        try:
            from .. import multiple_scales

            guesses = multiple_scales.limit_cycles(system, speed)
        except Exception:  # the perturbation method is only a source of guesses here
            guesses = []
    for g in guesses or []:
        trial.append(("guess", g))
    problems = {True: ShootingProblem(system, speed, half=True), False: ShootingProblem(system, speed, half=False)}
    if scan:
        # the grid is in w = pivot at output = 0, as a peak on the linear mode; relaxation
        # cycles cross output = 0 much slower than that, so the grid starts 100x lower
        grid = np.geomspace(1e-2 * lo, hi, n_scan)
        tables = [(half, scan_section_map(system, speed, grid, half_period=half)) for half in (True, False)]
        band = [t.half_width for t in system.terms_of(FreeplaySpring) if t.state == system.output]
        near = grid[grid <= 10 * max(band)] if band else grid[:0]
        # trials that come to rest just below trials that decay: a stable cycle hides between
        hidden = any(table[k][1] is None and table[k + 1][1] is not None and table[k + 1][1] < 0
                     for _, table in tables for k in range(len(near) - 1))
        if len(near) > 1 and hidden:
            # near the freeplay band: y* followed down the grid from 10 band widths, and the
            # boundaries where the trials start to stick for ever (scan.continued_scan,
            # scan.rest_boundaries); the stick-slip cycles there are far from the linear mode
            for half in (True, False):
                table = continued_scan(system, speed, near, half_period=half)
                table = sorted(table + rest_boundaries(problems[half], table), key=lambda row: abs(row[0]))
                tables.append((half, table))
        for half, table in tables:
            problem = problems[half]
            for (w1, g1, y1, t1), (w2, g2, y2, t2) in zip(table[:-1], table[1:]):
                s1 = -1.0 if g1 is None else np.sign(g1)
                s2 = -1.0 if g2 is None else np.sign(g2)
                if s1 == s2 or s1 == 0 or s2 == 0:
                    continue
                gl = g1 if g1 is not None else -w1
                gh = g2 if g2 is not None else -w2
                y_start = y2 if g2 is not None else y1
                best = bracket_refine(problem, w1, gl, w2, gh, y_start)
                if best is not None:
                    trial.append(("scan", half, problem.x_from(*best)))
    found = []
    for item in trial:
        try:
            if item[0] == "scan":
                _, half, x0 = item
                x, rn = _newton(problems[half], x0, tol=tol)
                lc, _ = finish(problems[half], x, rn, info=False)
            else:
                lc = periodic_orbit(system, speed, item[1], tol=tol)
        except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError, FloatingPointError):
            continue
        if not (math.isfinite(lc.amplitude) and lc.amplitude > 0):
            continue
        if any(abs(lc.amplitude - o.amplitude) <= SAME_CYCLE_RTOL * o.amplitude
               and abs(lc.omega - o.omega) <= SAME_CYCLE_RTOL * o.omega for o in found):
            continue
        found.append(lc)
    return sorted(found, key=lambda c: c.amplitude)
