"""Time integration of the nonsmooth shimmy equations, Eq. (95) (Appendix A, Eq. A30).

Two methods are offered by :func:`simulate`:

``"exact"``
    Event-driven, piecewise-exact propagation. Between switchings the equations are
    affine, ``q' = A_m q + b_m`` (Eq. 95 with the mode's constant friction sign and
    freeplay region), so the motion is the closed form
    ``q(t) = q*_m + P exp(Lambda t) P^-1 (q(0) - q*_m)`` of the eigendecomposition
    ``A_m = P Lambda P^-1``. Every switching is a root of a sum of exponentials: it is
    bracketed on a sampling grid a fraction of the fastest oscillation period apart,
    together with the extrema of the switching function, so that a double crossing
    or a grazing within one sample interval is not missed, and it is polished by a
    safeguarded Newton iteration to machine precision. The state transition matrix
    is ``P exp(Lambda t) P^-1`` on each piece, and the saltation matrix
    ``S = I + (f+ - f-) n^T / (n^T f-)`` is applied at each switching, so the
    monodromy matrix of a periodic orbit comes out exactly.

``"paper"``
    The paper's procedure (Sec. V): classical fourth-order Runge-Kutta with the fixed
    step ``dt = 1.0e-5 s``, the nonsmooth terms (``sgn`` of Eq. 99 and the clipped
    freeplay moment of Eq. 102) being evaluated at every stage, as a naive integrator
    does. It exists to reproduce the paper's numbers, not to be accurate.

Modes (exact method)
--------------------
A mode is a freeplay region ``r`` (-1: theta < -theta_fp, 0: inside the band, +1:
theta > theta_fp; 0 always when there is no freeplay) with a friction state: sliding
with ``sgn(theta_dot) = +1`` or ``-1``, friction off (no friction, or gated off inside
the band by Eq. 99), or *stuck*.

Sticking convention
-------------------
``sgn(0) = 0`` as printed (Eqs. 2, 56, A17) is resolved by Filippov's convention. At
``theta_dot = 0`` with friction active, the static torque on the gear is::

    T = -k1 theta - k3 y + k_theta clip(theta, -theta_fp, theta_fp)

(row 1 of Eq. 95 with ``theta_dot = 0``). If ``|T| <= C_cf`` the Coulomb moment holds the
gear: it *sticks* (theta_dot stays 0, theta stays fixed, the tyre deflection y relaxes by
row 2, ``lambda y' = -V (k4 theta + y)``) until ``|T|`` reaches ``C_cf``, when it slips in
the direction of ``T``. If ``|T| > C_cf`` it reverses through ``theta_dot = 0``. A gear at
rest with ``|T| <= C_cf`` as ``t -> oo`` stays at rest for ever (:attr:`Trajectory.at_rest`).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field

import numpy as np

from .cycles import LimitCycle
from .errors import ShimmyInputError
from .model import ANGLE, RATE, TYRE

__all__ = [
    "SwitchEvent",
    "Trajectory",
    "ConvergenceError",
    "simulate",
    "stable_limit_cycle",
    "static_torque",
    "PAPER_TIME_STEP",
    "PEAK_KINDS",
    "amplitude_scale",
]

#: The paper's integration step, Delta t = 1.0e-5 s (Sec. V).
PAPER_TIME_STEP = 1.0e-5

#: Event kinds at which theta_dot = 0, i.e. extrema (peaks) of theta.
PEAK_KINDS = ("reversal", "stick", "extremum", "graze")

_STUCK = 9  # friction state code of the stuck mode
_EPS = np.finfo(float).eps


class ConvergenceError(RuntimeError):
    """A numerical procedure did not meet its stated convergence test."""


@dataclass(frozen=True)
class SwitchEvent:
    """One located event of the exact integration.

    Attributes
    ----------
    time : float
        s.
    state : numpy.ndarray
        (theta_dot, theta, y) at the event.
    kind : str
        ``"reversal"`` (friction sign change at theta_dot = 0), ``"stick"``, ``"unstick"``,
        ``"extremum"`` (theta_dot = 0 with friction off), ``"graze"`` (theta_dot touches 0
        and turns back), ``"band_exit"``, ``"band_entry"`` (theta = +-theta_fp),
        ``"zero_up"``, ``"zero_down"`` (theta = 0, observed only).
    """

    time: float
    state: np.ndarray
    kind: str


@dataclass
class Trajectory:
    """A time history of Eq. (95).

    Attributes
    ----------
    times : numpy.ndarray
        Output times, s. Exact method: the start, every event and the end; paper method:
        every ``record_every``-th Runge-Kutta step.
    states : numpy.ndarray
        ``(len(times), 3)`` array of (theta_dot, theta, y).
    events : list of SwitchEvent
        Exact method: every switching, located to machine precision. Paper method:
        sign changes of theta_dot and of theta -+ theta_fp between steps, with times
        by linear interpolation.
    method : str
    speed : float
        m/s.
    at_rest : bool
        The gear ended stuck for ever (exact method).
    """

    times: np.ndarray
    states: np.ndarray
    events: list
    method: str
    speed: float
    at_rest: bool = False
    _segments: list = field(default_factory=list, repr=False)
    _flow: object = field(default=None, repr=False)

    @property
    def theta(self):
        """theta at :attr:`times`."""
        return self.states[:, ANGLE]

    def peaks(self):
        """(times, theta) of the extrema of theta.

        Exact method: the theta_dot = 0 events (and the start of each stick phase).
        Paper method: the sampled extrema of :attr:`states`.
        """
        if self.method == "exact":
            ev = [e for e in self.events if e.kind in PEAK_KINDS]
            return np.array([e.time for e in ev]), np.array([e.state[ANGLE] for e in ev])
        th = self.states[:, ANGLE]
        k = np.flatnonzero(((th[1:-1] >= th[:-2]) & (th[1:-1] > th[2:]))
                           | ((th[1:-1] <= th[:-2]) & (th[1:-1] < th[2:]))) + 1
        return self.times[k], th[k]

    def sample(self, t):
        """The state at times ``t`` (s), exact for the exact method, linear between steps otherwise.

        Returns
        -------
        numpy.ndarray
            ``(len(t), 3)``.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.method != "exact":
            return np.column_stack([np.interp(t, self.times, self.states[:, i]) for i in range(3)])
        starts = np.array([s[0] for s in self._segments])
        out = np.empty((len(t), 3))
        for j, tj in enumerate(t):
            k = max(0, int(np.searchsorted(starts, tj, side="right")) - 1)
            t0, mode, q0 = self._segments[k]
            out[j] = self._flow.state_in_mode(mode, q0, tj - t0)
        return out


def static_torque(model, q):
    """The static torque T = -k1 theta - k3 y + k_theta clip(theta, -theta_fp, theta_fp).

    Row 1 of Eq. (95) at theta_dot = 0 without the Coulomb term: the torque that the
    Coulomb moment C_cf must balance for the gear to stick (module docstring).
    """
    fp = model.nonlinear.freeplay
    th, y = q[ANGLE], q[TYRE]
    return -model.k1 * th - model.k3 * y + model.gear.torsional_stiffness * min(max(th, -fp), fp)


# ======================================================================================
# exact propagation
# ======================================================================================
class _ModeData:
    __slots__ = ("A", "b", "qs", "lam", "P", "Pinv", "laml")

    def __init__(self, A, b):
        self.A = A
        self.b = b
        self.qs = -np.linalg.solve(A, b)
        lam, P = np.linalg.eig(A)
        self.lam = lam.astype(complex)
        self.P = P.astype(complex)
        self.Pinv = np.linalg.inv(self.P)
        self.laml = [complex(x) for x in self.lam]


class _Flow:
    """The piecewise-affine flow of Eq. (95) at one ground speed (exact method)."""

    def __init__(self, model, speed):
        g, nl = model.gear, model.nonlinear
        self.model = model
        self.speed = float(speed)
        self.I = g.moment_of_inertia
        self.ktheta = g.torsional_stiffness
        self.k1, self.k3, self.k4 = model.k1, model.k3, model.k4
        self.relax = g.relaxation_length
        self.beta = self.speed / self.relax  # tyre relaxation rate V / lambda (row 2)
        self.ccf = nl.coulomb_friction
        self.fp = nl.freeplay
        self.has_fp = nl.has_freeplay
        self.has_cf = nl.has_friction
        self.gated = bool(nl.friction_gated_by_freeplay and self.has_fp)
        M = model.mass_matrix()
        K = model.stiffness_matrix(self.speed)
        self.M = M
        A_out = -np.linalg.solve(M, K)
        K_in = K.copy()
        K_in[0, 1] = model.k2  # inside the band the torque links carry nothing: k1 - k_theta (Eq. A26)
        A_in = -np.linalg.solve(M, K_in)
        self._A = {0: A_in, 1: A_out, -1: A_out} if self.has_fp else {0: A_out}
        self._modes = {}
        lam_max = max(np.abs(np.linalg.eigvals(A_out)).max(), np.abs(np.linalg.eigvals(A_in)).max() if self.has_fp else 0)
        #: sampling step for event bracketing: 1/(2.5 |lambda|_max), i.e. about 1/16 of the
        #: fastest oscillation period (see module docstring).
        self.h = 0.4 / lam_max
        self._grid = self.h * np.arange(25)
        self.A_stuck = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, -self.beta * self.k4, -self.beta]])

    # ---- modes ------------------------------------------------------------------------
    def friction_active(self, r):
        """Friction acts in region r (Eq. 99 gating: not inside the band)."""
        return self.has_cf and not (self.gated and r == 0)

    def mode_data(self, r, s):
        key = (r, s)
        md = self._modes.get(key)
        if md is None:
            F0 = -self.ccf * s + (self.ktheta * self.fp * r if r else 0.0)  # Eqs. (100)-(102)
            b = np.linalg.solve(self.M, np.array([F0, 0.0, 0.0]))
            md = _ModeData(self._A[r], b)
            self._modes[key] = md
        return md

    def field(self, mode, q):
        """The vector field q' of the mode at q."""
        r, s = mode
        if s == _STUCK:
            return np.array([0.0, 0.0, -self.beta * (self.k4 * q[ANGLE] + q[TYRE])])
        md = self.mode_data(r, s)
        return md.A @ q + md.b

    def torque(self, q):
        th = q[ANGLE]
        fp = self.fp
        return -self.k1 * th - self.k3 * q[TYRE] + self.ktheta * min(max(th, -fp), fp)

    def region(self, th, direction):
        if not self.has_fp:
            return 0
        fp = self.fp
        tol = 8 * _EPS * fp
        if th > fp + tol:
            return 1
        if th < -fp - tol:
            return -1
        if abs(th - fp) <= tol:
            return 1 if direction > 0 else 0
        if abs(th + fp) <= tol:
            return -1 if direction < 0 else 0
        return 0

    def initial_mode(self, q):
        """The mode of a state q (Filippov convention at theta_dot = 0).

        Returns (mode, side_rate, side_acc).
        """
        rate = q[RATE]
        if rate != 0.0:
            d = 1.0 if rate > 0 else -1.0
            r = self.region(q[ANGLE], d)
            s = int(d) if self.friction_active(r) else 0
            return (r, s), d, None
        r = self.region(q[ANGLE], 0.0)
        if self.friction_active(r):
            T = self.torque(q)
            if T > self.ccf:
                return (r, 1), 1.0, 1.0
            if T < -self.ccf:
                return (r, -1), -1.0, -1.0
            return (r, _STUCK), 0.0, None
        md = self.mode_data(r, 0)
        acc = float((md.A @ q + md.b)[RATE])
        d = 1.0 if acc >= 0 else -1.0
        return (r, 0), d, d

    def state_in_mode(self, mode, q0, t):
        r, s = mode
        if s == _STUCK:
            e = math.exp(-self.beta * t)
            yinf = -self.k4 * q0[ANGLE]
            return np.array([0.0, q0[ANGLE], yinf + (q0[TYRE] - yinf) * e])
        md = self.mode_data(r, s)
        c = md.Pinv @ (q0 - md.qs)
        return md.qs + (md.P @ (c * np.exp(md.lam * t))).real

    def transition(self, mode, t):
        """State transition matrix of the mode over a time t (exact)."""
        r, s = mode
        if s == _STUCK:
            e = math.exp(-self.beta * t)
            return np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -self.k4 * (1 - e), e]])
        md = self.mode_data(r, s)
        return ((md.P * np.exp(md.lam * t)) @ md.Pinv).real

    # ---- one affine segment: find the first event -------------------------------------
    def _levels(self, r, th, side_rate, observe_zero, crossed=None, coef_scale=0.0):
        """Switching levels of theta in region r, with the side the motion starts on.

        ``crossed`` names the level the motion has just crossed (its side is then the
        direction of motion, whatever the rounding of theta).
        """
        levels = []
        if self.has_fp:
            fp = self.fp
            if r == 0:
                levels += [(fp, "band+"), (-fp, "band-")]
            elif r == 1:
                levels.append((fp, "band+"))
            else:
                levels.append((-fp, "band-"))
        if observe_zero and r == 0:
            levels.append((0.0, "zero"))
        out = []
        scale = max(self.fp, abs(th), coef_scale, 1e-300)
        for lev, name in levels:
            d = th - lev
            if name == crossed or abs(d) <= 64 * _EPS * scale:
                side = side_rate
            else:
                side = 1.0 if d > 0 else -1.0
            out.append((lev, name, side))
        return out

    def next_event(self, mode, q0, horizon, side_rate, side_acc, observe_zero, crossed=None):
        """First event of an affine mode from q0 within ``horizon`` s.

        Returns (t, name) or (None, None); name is "rate" (theta_dot = 0) or a level name.
        """
        md = self.mode_data(*mode)
        c = md.Pinv @ (q0 - md.qs)
        W0 = md.P[RATE] * c
        W1 = md.P[ANGLE] * c
        Wm = np.empty((3, 3), dtype=complex)
        Wm[:, 0] = W0
        Wm[:, 1] = W0 * md.lam
        Wm[:, 2] = W1
        qs0, qs1 = float(md.qs[RATE]), float(md.qs[ANGLE])
        lam = md.lam
        laml = md.laml
        w0 = W0.tolist()
        w1 = W1.tolist()

        def f_rate(t):
            e0, e1, e2 = cmath.exp(laml[0] * t), cmath.exp(laml[1] * t), cmath.exp(laml[2] * t)
            a, b, cc = w0[0] * e0, w0[1] * e1, w0[2] * e2
            return qs0 + (a + b + cc).real, (a * laml[0] + b * laml[1] + cc * laml[2]).real

        def f_acc(t):
            e0, e1, e2 = cmath.exp(laml[0] * t), cmath.exp(laml[1] * t), cmath.exp(laml[2] * t)
            a, b, cc = w0[0] * laml[0] * e0, w0[1] * laml[1] * e1, w0[2] * laml[2] * e2
            return (a + b + cc).real, (a * laml[0] + b * laml[1] + cc * laml[2]).real

        def make_f_theta(lev):
            def f(t):
                e0, e1, e2 = cmath.exp(laml[0] * t), cmath.exp(laml[1] * t), cmath.exp(laml[2] * t)
                a, b, cc = w1[0] * e0, w1[1] * e1, w1[2] * e2
                return qs1 - lev + (a + b + cc).real, (a * laml[0] + b * laml[1] + cc * laml[2]).real

            return f

        levels = self._levels(mode[0], float(q0[ANGLE]), side_rate, observe_zero, crossed,
                              float(np.abs(W1).sum() + abs(qs1)))
        lev_arr = np.array([lv[0] for lv in levels])
        side_arr = np.array([lv[2] for lv in levels])
        h = self.h
        n = 24
        grid = self._grid
        t0 = 0.0
        first = True
        acc_prev_sign = None
        while t0 < horizon:
            if t0 + n * h >= horizon:
                m = int((horizon - t0) / h) + 1  # samples strictly below the horizon
                while m > 1 and t0 + grid[m - 1] >= horizon:
                    m -= 1
                ts = np.empty(m + 1)
                ts[:m] = t0 + grid[:m]
                ts[m] = horizon
            else:
                ts = t0 + grid
            vals = (np.exp(ts[:, None] * lam) @ Wm).real
            rate = vals[:, 0] + qs0
            acc = vals[:, 1]
            theta = vals[:, 2] + qs1
            acc_sign = np.sign(acc)
            if first:
                if side_acc is not None:
                    acc_sign[0] = side_acc
                elif acc_sign[0] == 0:
                    acc_sign[0] = side_rate
                first = False
            elif acc_prev_sign is not None:
                acc_sign[0] = acc_prev_sign
            flags = (rate[1:] * side_rate <= 0) | (acc_sign[1:] != acc_sign[:-1])
            if levels:
                flags |= (((theta[1:, None] - lev_arr) * side_arr) <= 0).any(axis=1)
            idx = np.flatnonzero(flags)
            for i in idx + 1:
                a, b = float(ts[i - 1]), float(ts[i])
                t_rate = None
                if acc_sign[i] != acc_sign[i - 1]:
                    te = _root(f_acc, a, b, acc_sign[i - 1], acc[i - 1], acc[i])
                    re = f_rate(te)[0]
                    if re * side_rate <= 0:
                        t_rate = _root(f_rate, a, te, side_rate, rate[i - 1], re)
                    elif rate[i] * side_rate <= 0:
                        t_rate = _root(f_rate, te, b, side_rate, re, rate[i])
                elif rate[i] * side_rate <= 0:
                    t_rate = _root(f_rate, a, b, side_rate, rate[i - 1], rate[i])
                tc = t_rate if t_rate is not None else b
                best_t, best_name = t_rate, ("rate" if t_rate is not None else None)
                for lev, name, side in levels:
                    fth = make_f_theta(lev)
                    thc = theta[i] - lev if tc == b else fth(tc)[0]
                    if thc * side <= 0:
                        tl = _root(fth, a, tc, side, theta[i - 1] - lev, thc)
                        if best_t is None or tl < best_t:
                            best_t, best_name = tl, name
                if best_t is not None:
                    return best_t, best_name
            acc_prev_sign = acc_sign[-1]
            t0 = float(ts[-1])
        return None, None

    # ---- the event-driven loop --------------------------------------------------------
    def propagate(self, q0, t_end, *, jacobian=False, observe_zero=False, stop_on=(), max_events=1_000_000, record=True):
        """Propagate q0 over [0, t_end] (or to the first event whose kind is in ``stop_on``).

        Returns
        -------
        dict with keys ``q`` (final state), ``t`` (final time), ``Phi`` (state transition
        matrix with saltations, if ``jacobian``), ``f`` (vector field at the end),
        ``events``, ``segments``, ``mode``, ``stopped`` (the stopping event kind or None),
        ``at_rest``.
        """
        q = np.array(q0, dtype=float)
        mode, side_rate, side_acc = self.initial_mode(q)
        t = 0.0
        Phi = np.eye(3) if jacobian else None
        events = []
        segments = []
        stopped = None
        at_rest = False
        n_ev = 0
        crossed = None
        while t < t_end:
            if record:
                segments.append((t, mode, q.copy()))
            r, s = mode
            if s == _STUCK:
                dt, target = self._stick_exit(q)
                if dt is None or t + dt >= t_end:
                    tau = t_end - t
                    if jacobian:
                        Phi = self.transition(mode, tau) @ Phi
                    q = self.state_in_mode(mode, q, tau)
                    t = t_end
                    at_rest = dt is None
                    if at_rest and "rest" in stop_on:
                        stopped = "rest"
                    break
                q_new = self.state_in_mode(mode, q, dt)
                new_mode = (r, int(target))
                if jacobian:
                    Phi = self.transition(mode, dt) @ Phi
                    # exit surface T(q) = +-C_cf; f+ = f- there, so S = I up to rounding
                    fm = self.field(mode, q_new)
                    fpl = self.field(new_mode, q_new)
                    kth = self.k1 - (self.ktheta if abs(q_new[ANGLE]) < self.fp else 0.0)
                    n = np.array([0.0, -kth, -self.k3])
                    Phi = (np.eye(3) + np.outer(fpl - fm, n) / (n @ fm)) @ Phi
                t += dt
                q = q_new
                mode, side_rate, side_acc = new_mode, float(target), float(target)
                crossed = None
                events.append(SwitchEvent(t, q.copy(), "unstick"))
                n_ev += 1
                if "unstick" in stop_on:
                    stopped = "unstick"
                    break
                continue
            dt, name = self.next_event(mode, q, t_end - t, side_rate, side_acc, observe_zero, crossed)
            if dt is None:
                tau = t_end - t
                if jacobian:
                    Phi = self.transition(mode, tau) @ Phi
                q = self.state_in_mode(mode, q, tau)
                t = t_end
                break
            q_new = self.state_in_mode(mode, q, dt)
            if jacobian:
                Phi = self.transition(mode, dt) @ Phi
            t += dt
            kind, new_mode, nside_rate, nside_acc = self._switch(mode, q_new, name, side_rate)
            if kind in ("reversal", "stick", "graze", "extremum"):
                q_new[RATE] = 0.0
            if jacobian and new_mode != mode:
                fm = self.field(mode, q_new)
                fpl = self.field(new_mode, q_new)
                n = np.zeros(3)
                n[RATE if name == "rate" else ANGLE] = 1.0
                Phi = (np.eye(3) + np.outer(fpl - fm, n) / (n @ fm)) @ Phi
            q = q_new
            mode, side_rate, side_acc = new_mode, nside_rate, nside_acc
            crossed = name if name != "rate" else None
            events.append(SwitchEvent(t, q.copy(), kind))
            n_ev += 1
            if kind in stop_on:
                stopped = kind
                break
            if n_ev >= max_events:
                stopped = "max_events"
                break
        f_end = self.field(mode, q)
        return {
            "q": q,
            "t": t,
            "Phi": Phi,
            "f": f_end,
            "events": events,
            "segments": segments,
            "mode": mode,
            "stopped": stopped,
            "at_rest": at_rest,
        }

    def _stick_exit(self, q):
        """Time after which a stuck gear slips, and the direction; (None, 0) if never."""
        th, y = q[ANGLE], q[TYRE]
        yinf = -self.k4 * th
        T0 = self.torque(q)
        Tinf = self.torque(np.array([0.0, th, yinf]))
        C = self.ccf
        if abs(Tinf) <= C:
            return None, 0
        target = C if Tinf > 0 else -C
        ratio = (target - Tinf) / (T0 - Tinf)
        if ratio >= 1.0:
            return 0.0, math.copysign(1.0, target)
        return -math.log(ratio) / self.beta, math.copysign(1.0, target)

    def _switch(self, mode, q, name, side_rate):
        """The event kind and the new mode at an event (Filippov convention at theta_dot = 0)."""
        r, s = mode
        if name == "rate":
            if self.friction_active(r):
                T = self.torque(q)
                s_new = -s
                if s_new * T > self.ccf:
                    return "reversal", (r, s_new), float(s_new), float(s_new)
                if abs(T) <= self.ccf:
                    return "stick", (r, _STUCK), 0.0, None
                return "graze", mode, float(s), float(s)
            md = self.mode_data(r, s)
            acc = float((md.A @ q + md.b)[RATE])
            d = math.copysign(1.0, acc) if acc != 0 else -side_rate
            return "extremum", mode, d, d
        if name == "zero":
            return ("zero_up" if side_rate > 0 else "zero_down"), mode, side_rate, None
        # band edge theta = +-theta_fp, crossed with theta_dot of sign side_rate
        if name == "band+":
            r_new = 1 if side_rate > 0 else 0
        else:
            r_new = -1 if side_rate < 0 else 0
        s_new = int(side_rate) if self.friction_active(r_new) else 0
        kind = "band_exit" if r_new != 0 else "band_entry"
        return kind, (r_new, s_new), side_rate, None


def _root(F, a, b, sa, ga=None, gb=None):
    """Root of F on [a, b] where F has the sign ``sa`` at a and the other sign at b.

    Safeguarded Newton iteration (F returns value and derivative), bisection when a step
    leaves the bracket; converges to a few ulps of t. ``ga``, ``gb`` (sampled values at
    the ends, if known) give a secant starting point.
    """
    x = 0.5 * (a + b)
    if ga is not None and gb is not None and ga * sa > 0 and gb * sa < 0:
        xs = a - ga * (b - a) / (gb - ga)
        if a < xs < b:
            x = xs
    for _ in range(200):
        g, dg = F(x)
        if g == 0.0:
            return x
        if (g > 0) == (sa > 0):
            a = x
        else:
            b = x
        if b - a <= 4 * _EPS * max(abs(b), 1e-300):
            return x
        xn = x - g / dg if dg != 0.0 else a - 1.0
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 2 * _EPS * abs(x):
            return xn
        x = xn
    return x


# ======================================================================================
# paper-style Runge-Kutta
# ======================================================================================
def _rk4_paper(model, speed, q0, t_end, dt, record_every):
    """Classical RK4 with a fixed step, nonsmooth terms evaluated at every stage (Sec. V)."""
    g, nl = model.gear, model.nonlinear
    inv_i = 1.0 / g.moment_of_inertia
    C = g.torsional_damping
    k1, k3, k4, kth = model.k1, model.k3, model.k4, g.torsional_stiffness
    beta = float(speed) / g.relaxation_length
    ccf, fp = nl.coulomb_friction, nl.freeplay
    gated = nl.friction_gated_by_freeplay and fp > 0

    def acc(a, th, y):
        if ccf > 0 and not (gated and -fp < th < fp):
            s = 1.0 if a > 0 else (-1.0 if a < 0 else 0.0)  # sgn(0) = 0, Eq. (99)
        else:
            s = 0.0
        cl = fp if th > fp else (-fp if th < -fp else th)
        return (-C * a - k1 * th - k3 * y - ccf * s + kth * cl) * inv_i

    a, th, y = (float(x) for x in q0)
    n_steps = int(round(t_end / dt))
    times = [0.0]
    states = [(a, th, y)]
    events = []
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for k in range(1, n_steps + 1):
        ka1 = acc(a, th, y)
        kt1 = a
        ky1 = -beta * (k4 * th + y)
        a2, t2, y2 = a + h2 * ka1, th + h2 * kt1, y + h2 * ky1
        ka2 = acc(a2, t2, y2)
        kt2 = a2
        ky2 = -beta * (k4 * t2 + y2)
        a3, t3, y3 = a + h2 * ka2, th + h2 * kt2, y + h2 * ky2
        ka3 = acc(a3, t3, y3)
        kt3 = a3
        ky3 = -beta * (k4 * t3 + y3)
        a4, t4, y4 = a + dt * ka3, th + dt * kt3, y + dt * ky3
        ka4 = acc(a4, t4, y4)
        kt4 = a4
        ky4 = -beta * (k4 * t4 + y4)
        an = a + h6 * (ka1 + 2 * ka2 + 2 * ka3 + ka4)
        tn = th + h6 * (kt1 + 2 * kt2 + 2 * kt3 + kt4)
        yn = y + h6 * (ky1 + 2 * ky2 + 2 * ky3 + ky4)
        if (an > 0) != (a > 0) and a != 0.0:
            events.append((k, "rate_zero", a, an))
        if fp > 0:
            for lev in (fp, -fp):
                if (tn > lev) != (th > lev):
                    events.append((k, "band", th - lev, tn - lev))
        a, th, y = an, tn, yn
        if k % record_every == 0 or k == n_steps:
            times.append(k * dt)
            states.append((a, th, y))
    return np.array(times), np.array(states), events


def _paper_events(events, dt, times, states, record_every):
    out = []
    for k, kind, f0, f1 in events:
        frac = f0 / (f0 - f1) if f1 != f0 else 0.0
        t = (k - 1 + frac) * dt
        out.append(SwitchEvent(t, np.full(3, np.nan), kind))
    return out


# ======================================================================================
# public API
# ======================================================================================
def _check_speed(speed):
    if not (isinstance(speed, (int, float, np.floating)) and math.isfinite(speed) and speed > 0):
        raise ShimmyInputError(f"speed: got {speed!r}; expected a finite ground speed above 0 m/s")
    return float(speed)


def simulate(model, speed, q0, t_end, *, method="exact", dt=PAPER_TIME_STEP, observe_zero=True,
             record_every=1, stop_on=(), max_events=1_000_000):
    """Integrate Eq. (95) from the state q0 over [0, t_end].

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        Ground speed V, m/s.
    q0 : array_like
        Initial state (theta_dot, theta, y) in rad/s, rad, m.
    t_end : float
        s.
    method : {"exact", "paper"}
        ``"exact"``: event-driven piecewise-exact propagation (module docstring);
        ``"paper"``: fixed-step RK4 with step ``dt``, nonsmooth terms at every stage.
    dt : float
        Runge-Kutta step for ``"paper"`` (default the paper's 1.0e-5 s); unused by ``"exact"``.
    observe_zero : bool
        Exact method: also locate the crossings theta = 0 (``zero_up``/``zero_down`` events).
    record_every : int
        Paper method: keep every n-th step in :attr:`Trajectory.states`.
    stop_on : tuple of str
        Exact method: stop at the first event of one of these kinds (``"rest"`` stops
        when the gear sticks for ever).
    max_events : int
        Exact method: stop after this many events.

    Returns
    -------
    Trajectory
    """
    speed = _check_speed(speed)
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (3,) or not np.all(np.isfinite(q0)):
        raise ShimmyInputError(f"q0: got {q0!r}; expected three finite numbers (theta_dot, theta, y)")
    if not (math.isfinite(t_end) and t_end >= 0):
        raise ShimmyInputError(f"t_end: got {t_end!r}; expected a finite time of at least 0 s")
    if method == "exact":
        flow = _Flow(model, speed)
        res = flow.propagate(q0, float(t_end), observe_zero=observe_zero, stop_on=tuple(stop_on),
                             max_events=max_events)
        times = [0.0] + [e.time for e in res["events"]] + [res["t"]]
        states = [q0] + [e.state for e in res["events"]] + [res["q"]]
        return Trajectory(np.array(times), np.array(states), res["events"], "exact", speed,
                          res["at_rest"], res["segments"], flow)
    if method == "paper":
        if not (math.isfinite(dt) and dt > 0):
            raise ShimmyInputError(f"dt: got {dt!r}; expected a time step above 0 s")
        times, states, ev = _rk4_paper(model, speed, q0, float(t_end), float(dt), max(1, int(record_every)))
        return Trajectory(times, states, _paper_events(ev, dt, times, states, record_every), "paper", speed)
    raise ShimmyInputError(f"method: got {method!r}; expected 'exact' or 'paper'")


def _oscillatory_eigenvector(model, speed):
    """Eigenvalue and eigenvector (u[theta] = 1) of the linear pair with positive frequency."""
    lam, vec = np.linalg.eig(model.state_matrix(speed))
    osc = np.flatnonzero(lam.imag > 1e-9)
    if len(osc) == 0:
        raise ShimmyInputError(f"speed: the linear gear has no oscillatory mode at {speed:g} m/s")
    k = osc[np.argmax(lam[osc].imag)]
    u = vec[:, k] / vec[ANGLE, k]
    return lam[k], u


def amplitude_scale(model):
    """The natural amplitude scale of the nonlinearities, rad: max(theta_fp, C_cf / k_theta).

    In the friction-only and the freeplay-only cases the piecewise-linear system is
    invariant under q -> c q, C_cf -> c C_cf (resp. theta_fp -> c theta_fp), so every
    amplitude is a multiple of this scale.
    """
    nl = model.nonlinear
    return max(nl.freeplay, nl.coulomb_friction / model.gear.torsional_stiffness)


def stable_limit_cycle(model, speed, *, initial_amplitude=None, method="exact", rtol=None, n_cycles=5,
                       max_periods=4000, dt=PAPER_TIME_STEP, growth_factor=1e3, full_output=False):
    """The stable limit cycle reached by long integration from a given initial amplitude.

    The gear is released at theta = ``initial_amplitude`` on the linear oscillatory
    mode and integrated until the motion settles. Cycle k runs from one upward crossing
    of theta = 0 to the next; its period T_k is their time difference and its peak
    theta_k the largest |theta| at an extremum within it (so that cycles with several
    extrema per period, as in stick-slip and relaxation oscillations, are handled).

    Convergence test (stated): the last ``n_cycles`` successive differences satisfy
    ``|theta_k - theta_{k-1}| <= rtol theta_k`` and ``|T_k - T_{k-1}| <= rtol T_k``,
    *and* the geometric tail bound ``|d_k| rho / (1 - rho) <= rtol`` (relative) holds,
    where ``rho < 1`` is the largest ratio ``|d_k / d_{k-1}|`` over those cycles (an
    estimate of the distance still to go, which protects against slow convergence when a
    Floquet multiplier is close to 1). Successive differences below ``100 eps`` pass as
    rounding noise.

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        m/s.
    initial_amplitude : float, optional
        rad; default 10 x :func:`amplitude_scale`, or 1e-3 rad for a linear gear.
    method : {"exact", "paper"}
    rtol : float, optional
        Default 1e-11 (exact), 1e-3 (paper: with its fixed step the switchings fall
        anywhere within a step, and the peaks jitter by about 1e-4 relative at dt = 1e-5 s).
    n_cycles : int
        N of the convergence test.
    max_periods : int
        Give up (:class:`ConvergenceError`) after this many linear periods.
    dt : float
        RK step of the paper method.
    growth_factor : float
        Motion "grows without bound" when a peak exceeds this times the larger of the
        initial amplitude and the amplitude scale.
    full_output : bool
        Also return a dict saying what was tried and what happened (issue 12):
        ``outcome`` (``"cycle"``, ``"rest"`` (came to rest, stuck), ``"decayed"`` (to zero),
        ``"grew"`` (past ``bound``) or ``"unsettled"`` (no convergence within ``max_periods``;
        then no ConvergenceError is raised)), ``initial_amplitude`` (rad), ``time`` (s
        integrated), ``bound`` (rad), ``last_peak`` (rad), ``max_time`` (s), ``rtol``.

    Returns
    -------
    LimitCycle or None
        ``method="integration"``, amplitude = the largest |theta| over the last cycle,
        omega = 2 pi / T; None if the motion decays to rest (or to zero) or grows without
        bound. Integration finds only stable cycles.
    info : dict
        Only with ``full_output``.

    Raises
    ------
    ConvergenceError
        If the convergence test is not met within ``max_periods``.
    """
    speed = _check_speed(speed)
    if method not in ("exact", "paper"):
        raise ShimmyInputError(f"method: got {method!r}; expected 'exact' or 'paper'")
    scale = amplitude_scale(model)
    a0 = float(initial_amplitude) if initial_amplitude is not None else (10 * scale if scale > 0 else 1e-3)
    if not (math.isfinite(a0) and a0 > 0):
        raise ShimmyInputError(f"initial_amplitude: got {initial_amplitude!r}; expected an angle above 0 rad")
    if rtol is None:
        rtol = 1e-11 if method == "exact" else 1e-3
    lam, u = _oscillatory_eigenvector(model, speed)
    q = (a0 * u).real
    period0 = 2 * np.pi / abs(lam.imag)
    chunk = 20 * period0
    big = growth_factor * max(a0, scale)
    extrema = []  # (time, theta) of every extremum of theta
    zeros = []  # times of the upward crossings of theta = 0
    t_off = 0.0
    flow = _Flow(model, speed) if method == "exact" else None

    def done(cycle, outcome, t_end=None):  # issue 12: say what was tried and what happened
        if not full_output:
            return cycle
        last = max((abs(p) for _, p in extrema[-4:]), default=0.0)
        return cycle, {"outcome": outcome, "initial_amplitude": a0, "time": t_off if t_end is None else t_end, "bound": big,
                       "last_peak": float(last), "max_time": max_periods * period0, "rtol": rtol}
    while t_off < max_periods * period0:
        if method == "exact":
            res = flow.propagate(q, chunk, observe_zero=True, stop_on=("rest",), record=False)
            for e in res["events"]:
                if e.kind in PEAK_KINDS:
                    extrema.append((t_off + e.time, e.state[ANGLE]))
                elif e.kind == "zero_up":
                    zeros.append(t_off + e.time)
            q = res["q"]
            if res["at_rest"]:
                return done(None, "rest", t_off + res["t"])
        else:
            times, states, _ = _rk4_paper(model, speed, q, chunk, dt, 1)
            th = states[:, ANGLE]
            d2 = th[:-2] - 2 * th[1:-1] + th[2:]
            ext = np.flatnonzero(((th[1:-1] >= th[:-2]) & (th[1:-1] > th[2:]))
                                 | ((th[1:-1] <= th[:-2]) & (th[1:-1] < th[2:]))) + 1
            for k in ext:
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
        if len(zeros) > n_cycles + 3:
            # one cycle = from one upward crossing of theta = 0 to the next
            z = np.array(zeros[-(n_cycles + 3):])
            per = np.diff(z)
            et = np.array([t for t, _ in extrema])
            ev = np.array([p for _, p in extrema])
            amp = np.array([np.max(np.abs(ev[(et >= a) & (et < b)]), initial=0.0) for a, b in zip(z[:-1], z[1:])])
            if np.all(amp > 0) and _converged(amp, rtol) and _converged(per, rtol):
                return done(LimitCycle(speed=speed, amplitude=float(amp[-1]), omega=float(2 * np.pi / per[-1]),
                                       stable=True, method="integration", multipliers=(),
                                       state=tuple(float(x) for x in q)), "cycle")
    if full_output:
        return done(None, "unsettled")
    raise ConvergenceError(
        f"stable_limit_cycle: no convergence to rtol={rtol:g} within {max_periods} periods at V = {speed:g} m/s"
    )


def _converged(x, rtol):
    """The stated convergence test on a sequence of per-cycle peaks or periods.

    Passes when (a) every successive difference is below ``rtol`` relative and the
    values agree within ``rtol`` (max - min <= rtol |last|), and (b) if the differences
    decay geometrically (largest ratio rho < 1), the tail bound ``|d_last| rho/(1 - rho)``
    is below ``rtol |last|`` too. Differences below 100 eps pass as rounding noise.
    When the differences do not decay (rho >= 1: a noisy sequence, as from the paper's
    fixed-step scheme, whose switchings fall anywhere within a step), (a) alone decides.
    """
    d = np.abs(np.diff(x))
    ref = np.abs(x[1:])
    if np.all(d <= 100 * _EPS * ref):
        return True
    if not (np.all(d <= rtol * ref) and np.ptp(x) <= rtol * abs(x[-1])):
        return False
    ratios = d[1:] / np.maximum(d[:-1], 1e-300)
    rho = float(np.max(ratios))
    if rho >= 1.0:
        return True
    return bool(d[-1] * rho / (1 - rho) <= rtol * ref[-1])
