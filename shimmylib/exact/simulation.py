"""Time histories of a system: :func:`simulate` (exact or the paper's RK4) and the stable
cycle reached by long integration (:func:`stable_limit_cycle`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..cycles import LimitCycle
from ..errors import ShimmyInputError
from ..system.nonlinearities import CoulombFriction, FreeplaySpring
from ..system.system import as_system
from .common import amplitude_scale, check_speed, converged, oscillatory_eigenvector
from .flow import STOP_REST, ZERO_UP, PiecewiseAffineFlow
from .paper import PAPER_TIME_STEP, paper_events, rk4_paper, sampled_extrema
from .tolerances import CYCLE_RTOL_EXACT, CYCLE_RTOL_PAPER

__all__ = ["Trajectory", "ConvergenceError", "simulate", "stable_limit_cycle", "in_band_for_ever", "METHODS"]

#: Integrators of :func:`simulate`.
METHODS = ("exact", "paper")


class ConvergenceError(RuntimeError):
    """A numerical procedure did not meet its stated convergence test."""


@dataclass
class Trajectory:
    """A time history of the system.

    Attributes
    ----------
    times : numpy.ndarray
        Output times, s. Exact method: the start, every event and the end; paper method:
        every ``record_every``-th Runge-Kutta step.
    states : numpy.ndarray
        ``(len(times), n)`` array of the states.
    events : list of SwitchEvent
        Exact method: every switching, located to machine precision. Paper method: sign
        changes between steps, with times by linear interpolation.
    method : str
    speed : float
        m/s.
    at_rest : bool
        The gear ended stuck for ever (exact method).
    output : int
        Index of the output angle.
    """

    times: np.ndarray
    states: np.ndarray
    events: list
    method: str
    speed: float
    at_rest: bool = False
    _segments: list = field(default_factory=list, repr=False)
    _flow: object = field(default=None, repr=False)
    output: int = 1

    @property
    def theta(self):
        """The output angle at :attr:`times`."""
        return self.states[:, self.output]

    def peaks(self):
        """(times, output) at the extrema of the output angle.

        Exact method: the events where its rate vanishes. Paper method: the sampled extrema.
        """
        if self.method == "exact":
            ev = [e for e in self.events if e.peak]
            return np.array([e.time for e in ev]), np.array([e.state[self.output] for e in ev])
        k = sampled_extrema(self.states[:, self.output])
        return self.times[k], self.states[k, self.output]

    def sample(self, t):
        """The state at times ``t`` (s), exact for the exact method, linear between steps otherwise."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = self.states.shape[1]
        if self.method != "exact":
            return np.column_stack([np.interp(t, self.times, self.states[:, i]) for i in range(n)])
        starts = np.array([s[0] for s in self._segments])
        out = np.empty((len(t), n))
        for j, tj in enumerate(t):
            k = max(0, int(np.searchsorted(starts, tj, side="right")) - 1)
            t0, mode, q0 = self._segments[k]
            out[j] = self._flow.state_in_mode(mode, q0, tj - t0)
        return out


#: Largest condition number of the in-band eigenvector matrix for which :func:`in_band_for_ever`
#: trusts its bound (past it the eigenvectors are nearly parallel and the modal bound is not computed).
IN_BAND_MAX_CONDITION = 1e8


def in_band_for_ever(system, speed):
    """A test that the motion from a state stays inside every freeplay band for ever, and decays to rest.

    Inside the bands (every freeplay spring disengaged, ``|q_j| < h_j``, and every friction
    term gated off by its freeplay spring: Eq. 99) the equations are linear and homogeneous,
    M q' + K(V) q = 0 with K(V) the system's stiffness without the freeplay springs. If
    A = -M^-1 K(V) = P diag(lam) P^-1 has every Re lam < 0, then while the motion stays inside,
    q(t) = sum_i c_i exp(lam_i t) p_i with c = P^-1 q(0), so that for every t >= 0

        |q_j(t)| <= B_j = sum_i |c_i| |P_ji|        (|exp(lam_i t)| <= 1).

    If B_j < h_j for each band coordinate j, the motion cannot reach a band edge (at the first
    time it did, |q_j| = h_j > B_j), so it stays inside for ever and decays exponentially to
    q = 0: the gear comes to rest, and no limit cycle is reached from there. The test asks
    B_j <= h_j / 2, a margin far above the rounding of c (cond(P) eps, with cond(P) below
    :data:`IN_BAND_MAX_CONDITION`). No assumption on amplitudes or a decay fraction is made.

    Returns
    -------
    callable or None
        ``q -> bool`` (True: the motion from q stays in the bands and decays to rest); None when
        the test does not apply: a linear gear, a nonlinearity other than a freeplay spring with a
        band (h > 0) or a friction term gated by one (an ungated friction acts at rest and sticks:
        :data:`~shimmylib.exact.flow.STOP_REST`), in-band eigenvalues not all in the left
        half-plane, or an ill-conditioned eigenvector matrix.
    """
    terms = system.nonlinearities
    springs = [t for t in terms if isinstance(t, FreeplaySpring)]
    if not springs or any(t.half_width <= 0 for t in springs):
        return None
    for t in terms:
        if isinstance(t, CoulombFriction):
            if not t.gate and t.level != 0:
                return None
        elif not isinstance(t, FreeplaySpring):
            return None
    bands = [(t.state, t.half_width) for t in springs] + [t.gate for t in terms if isinstance(t, CoulombFriction) and t.gate]
    A = -np.linalg.solve(system.mass_matrix(), system.stiffness_matrix(speed))
    lam, P = np.linalg.eig(A)
    if not (np.all(np.isfinite(lam)) and np.all(lam.real < 0)):
        return None
    if not np.linalg.cond(P) < IN_BAND_MAX_CONDITION:
        return None
    P_inv = np.linalg.inv(P)
    states = np.array([j for j, _ in bands])
    half_widths = np.array([h for _, h in bands])
    P_abs = np.abs(P[states, :])

    def decays_in_band(q):
        bound = P_abs @ np.abs(P_inv @ np.asarray(q, dtype=float))
        return bool(np.all(bound <= 0.5 * half_widths))

    return decays_in_band


def simulate(model, speed, q0, t_end, *, method="exact", dt=PAPER_TIME_STEP, observe_zero=True,
             record_every=1, stop_on=(), max_events=1_000_000):
    """Integrate the system from the state q0 over [0, t_end].

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed : float
        Ground speed V, m/s.
    q0 : array_like
        Initial state (SI, in the system's state order).
    t_end : float
        s.
    method : {"exact", "paper"}
        ``"exact"``: event-driven piecewise-exact propagation (:mod:`shimmylib.exact.flow`);
        ``"paper"``: fixed-step RK4 with step ``dt``, nonsmooth terms at every stage.
    dt : float
        Runge-Kutta step for ``"paper"`` (default the paper's 1.0e-5 s).
    observe_zero : bool
        Exact method: also locate the crossings of the output through 0.
    record_every : int
        Paper method: keep every n-th step in :attr:`Trajectory.states`.
    stop_on : tuple of str
        Exact method: stop at the first event of one of these kinds (``"rest"``: when the
        gear sticks for ever).
    max_events : int
        Exact method: stop after this many events.

    Returns
    -------
    Trajectory
    """
    system = as_system(model)
    speed = check_speed(speed)
    n = system.n_states
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise ShimmyInputError(f"q0: got {q0!r}; expected {n} finite numbers ({', '.join(system.states)})")
    if not (math.isfinite(t_end) and t_end >= 0):
        raise ShimmyInputError(f"t_end: got {t_end!r}; expected a finite time of at least 0 s")
    if method == "exact":
        if not system.piecewise_affine:
            from .smooth import SmoothFlow

            flow = SmoothFlow(system, speed)
        else:
            flow = PiecewiseAffineFlow(system, speed)
        res = flow.propagate(q0, float(t_end), observe_zero=observe_zero, stop_on=tuple(stop_on),
                             max_events=max_events)
        times = [0.0] + [e.time for e in res.events] + [res.t]
        states = [q0] + [e.state for e in res.events] + [res.q]
        return Trajectory(np.array(times), np.array(states), res.events, "exact", speed,
                          res.at_rest, res.segments, flow, system.output)
    if method == "paper":
        if not (math.isfinite(dt) and dt > 0):
            raise ShimmyInputError(f"dt: got {dt!r}; expected a time step above 0 s")
        times, states, ev = rk4_paper(system, speed, q0, float(t_end), float(dt), max(1, int(record_every)))
        return Trajectory(times, states, paper_events(ev, dt, n), "paper", speed, output=system.output)
    raise ShimmyInputError(f"method: got {method!r}; expected 'exact' or 'paper'")


def stable_limit_cycle(model, speed, *, initial_amplitude=None, method="exact", rtol=None, n_cycles=5,
                       max_periods=4000, dt=PAPER_TIME_STEP, growth_factor=1e3, full_output=False):
    """The stable limit cycle reached by long integration from a given initial amplitude.

    The gear is released at output = ``initial_amplitude`` on the linear oscillatory
    mode and integrated until the motion settles. Cycle k runs from one upward crossing
    of output = 0 to the next; its period T_k is their time difference and its peak the
    largest |output| at an extremum within it (so that cycles with several extrema per
    period, as in stick-slip and relaxation oscillations, are handled).

    Convergence test (stated): the last ``n_cycles`` successive differences satisfy
    ``|theta_k - theta_{k-1}| <= rtol theta_k`` and ``|T_k - T_{k-1}| <= rtol T_k``,
    *and* the geometric tail bound ``|d_k| rho / (1 - rho) <= rtol`` (relative) holds,
    where ``rho < 1`` is the largest ratio ``|d_k / d_{k-1}|`` over those cycles (an
    estimate of the distance still to go, which protects against slow convergence when a
    Floquet multiplier is close to 1). Successive differences below ``100 eps`` pass as
    rounding noise.

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed : float
        m/s.
    initial_amplitude : float, optional
        Default 10 x :func:`~shimmylib.exact.common.amplitude_scale`, or 1e-3 for a linear gear.
    method : {"exact", "paper"}
    rtol : float, optional
        Default 1e-11 (exact), 1e-3 (paper: with its fixed step the switchings fall
        anywhere within a step, and the peaks jitter by about 1e-4 relative at dt = 1e-5 s).
    n_cycles : int
    max_periods : int
        Give up (:class:`ConvergenceError`) after this many linear periods.
    dt : float
        RK step of the paper method.
    growth_factor : float
        Motion "grows without bound" when a peak exceeds this times the larger of the
        initial amplitude and the amplitude scale.
    full_output : bool
        Also return a dict saying what was tried and what happened (issue 12):
        ``outcome`` (``"cycle"``, ``"rest"`` (came to rest, stuck), ``"decayed"`` (to zero: a
        linear gear's peaks below 1e-9 of the start, or a state the in-band flow keeps inside
        every freeplay band for ever, :func:`in_band_for_ever`),
        ``"grew"`` (past ``bound``) or ``"unsettled"`` (no convergence within ``max_periods``;
        then no ConvergenceError is raised)), ``initial_amplitude`` (rad), ``time`` (s
        integrated), ``bound`` (rad), ``last_peak`` (rad), ``max_time`` (s), ``rtol``.

    Returns
    -------
    LimitCycle or None
        ``method="integration"``; None if the motion decays to rest (or to zero) or grows
        without bound. Integration finds only stable cycles.
    info : dict
        Only with ``full_output``.

    Raises
    ------
    ConvergenceError
        If the convergence test is not met within ``max_periods``.
    """
    system = as_system(model)
    speed = check_speed(speed)
    if method not in METHODS:
        raise ShimmyInputError(f"method: got {method!r}; expected 'exact' or 'paper'")
    out = system.output
    scale = amplitude_scale(system)
    a0 = float(initial_amplitude) if initial_amplitude is not None else (10 * scale if scale > 0 else 1e-3)
    if not (math.isfinite(a0) and a0 > 0):
        raise ShimmyInputError(f"initial_amplitude: got {initial_amplitude!r}; expected an angle above 0 rad")
    if rtol is None:
        rtol = CYCLE_RTOL_EXACT if method == "exact" else CYCLE_RTOL_PAPER
    lam, u = oscillatory_eigenvector(system, speed)
    q = (a0 * u).real
    period0 = 2 * np.pi / abs(lam.imag)
    chunk = 20 * period0
    big = growth_factor * max(a0, scale)
    stays_at_rest = in_band_for_ever(system, speed)
    extrema = []  # (time, output) of every extremum of the output
    zeros = []  # times of its upward crossings of 0
    t_off = 0.0
    if method == "exact":
        if system.piecewise_affine:
            flow = PiecewiseAffineFlow(system, speed)
        else:
            from .smooth import SmoothFlow

            flow = SmoothFlow(system, speed)

    def done(cycle, outcome, t_end=None):  # issue 12: say what was tried and what happened
        if not full_output:
            return cycle
        last = max((abs(p) for _, p in extrema[-4:]), default=0.0)
        return cycle, {"outcome": outcome, "initial_amplitude": a0, "time": t_off if t_end is None else t_end,
                       "bound": big, "last_peak": float(last), "max_time": max_periods * period0, "rtol": rtol}
    while t_off < max_periods * period0:
        if method == "exact":
            res = flow.propagate(q, chunk, observe_zero=True, stop_on=(STOP_REST,), record=False)
            for e in res.events:
                if e.peak:
                    extrema.append((t_off + e.time, e.state[out]))
                elif e.kind == ZERO_UP:
                    zeros.append(t_off + e.time)
            q = res.q
            if res.at_rest:
                return done(None, "rest", t_off + res.t)
        else:
            times, states, _ = rk4_paper(system, speed, q, chunk, dt, 1)
            th = states[:, out]
            d2 = th[:-2] - 2 * th[1:-1] + th[2:]
            for k in sampled_extrema(th):
                dd = d2[k - 1]
                x = 0.5 * (th[k - 1] - th[k + 1]) / dd if dd != 0 else 0.0
                # quadratic interpolation of the sampled extremum
                extrema.append((t_off + times[k], th[k] - 0.25 * (th[k - 1] - th[k + 1]) * x))
            up = np.flatnonzero((th[:-1] < 0) & (th[1:] >= 0))
            for k in up:
                zeros.append(t_off + times[k] + dt * (-th[k]) / (th[k + 1] - th[k]))
            q = states[-1]
        t_off += chunk
        recent = [abs(p) for _, p in extrema[-4:]]
        if recent and max(recent) > big:
            return done(None, "grew")
        if recent and max(recent) < 1e-9 * a0 and scale == 0:
            return done(None, "decayed")
        if stays_at_rest is not None and stays_at_rest(q):  # inside the bands for ever, decaying
            return done(None, "decayed")
        if len(zeros) > n_cycles + 3:
            z = np.array(zeros[-(n_cycles + 3):])
            per = np.diff(z)
            et = np.array([t for t, _ in extrema])
            ev = np.array([p for _, p in extrema])
            amp = np.array([np.max(np.abs(ev[(et >= a) & (et < b)]), initial=0.0) for a, b in zip(z[:-1], z[1:])])
            if np.all(amp > 0) and converged(amp, rtol) and converged(per, rtol):
                return done(LimitCycle(speed=speed, amplitude=float(amp[-1]), omega=float(2 * np.pi / per[-1]),
                                       stable=True, method="integration", multipliers=(),
                                       state=tuple(float(x) for x in q)), "cycle")
    if full_output:
        return done(None, "unsettled")
    raise ConvergenceError(
        f"stable_limit_cycle: no convergence to rtol={rtol:g} within {max_periods} periods at V = {speed:g} m/s"
    )
