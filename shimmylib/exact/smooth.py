"""The exact numerics for systems with a smooth (not piecewise-affine) term, such as the
orifice damper of :class:`~shimmylib.system.QuadraticDamper`.

The modes, the switching surfaces and the switching rules (reversal, stick, slip, band
edges, Eq. 99 gating) are those of :class:`~shimmylib.exact.flow.PiecewiseAffineFlow`; in
each mode the field is its affine part plus the smooth terms,
``q' = A_m q + b_m + M^-1 F_s(q)`` (with a Coulomb term stuck, the smooth force enters the
pinned equations the same way). Between switchings the motion and its variational
equations ``Phi' = J(q) Phi`` are integrated together by DOP853 at a tight tolerance, the
switchings located on its dense output (the compiled port of ``scipy.integrate.solve_ivp``'s
DOP853 and event location, :mod:`shimmylib.exact.smooth_kernel`, fed with the mode's field
and its switching functions as arrays); saltation matrices are applied at each switching
as in the exact flow. The result has the same type
(:class:`~shimmylib.exact.flow.FlowResult`), so shooting, Floquet multipliers and
continuation run unchanged on it.
"""

import numpy as np

from .. import budget
from ..system.nonlinearities import STUCK, QuadraticDamper
from . import smooth_kernel
from .flow import _EXIT, _PEAK, PiecewiseAffineFlow
from .simulation import ConvergenceError
from .tolerances import SMOOTH_ATOL, SMOOTH_RTOL

__all__ = ["SmoothFlow"]


class SmoothFlow(PiecewiseAffineFlow):
    """The flow of a system with smooth terms, by DOP853 between located switchings.

    Parameters
    ----------
    system : ShimmySystem
    speed : float
        m/s.
    rtol, atol : float
        DOP853 tolerances (relative; absolute per unit of each state's scale).
    """

    def __init__(self, system, speed, rtol=SMOOTH_RTOL, atol=SMOOTH_ATOL):
        super().__init__(system, speed, _smooth_ok=True)
        self.smooth = [t for t in self.terms if not t.piecewise_affine]
        for t in self.smooth:
            if not isinstance(t, QuadraticDamper):  # the compiled field knows the orifice damper only
                raise NotImplementedError(f"SmoothFlow: no compiled field for the term {t.name!r} ({t.kind})")
        #: the dampers as the kernel's arrays: row, state, coefficient of each
        self._dampers = (np.array([t.row for t in self.smooth], dtype=np.int64),
                         np.array([t.state for t in self.smooth], dtype=np.int64),
                         np.array([float(t.coefficient) for t in self.smooth], dtype=np.float64))
        none = np.zeros((0, self.n))
        self._no_events = (np.zeros(0, dtype=np.int64), none, np.zeros(0), none, np.zeros(0), self.out, none,
                           np.zeros(0), np.zeros(0))
        #: the kernel's counts of its last integration: function evaluations, accepted and rejected steps
        self.stats = np.zeros(3, dtype=np.int64)
        #: DOP853 steps (accepted and rejected) of every integration of this flow so far
        self.steps_taken = 0
        self.Minv = np.linalg.inv(self.M)
        self.rtol = rtol
        self.atol = atol
        #: a smooth term acts on the output's rate: its extremum is the zero of the full field
        self._smooth_in_out = any(abs(self.Minv[self.out, t.row]) > 0 for t in self.smooth)

    # ---- the smooth part --------------------------------------------------------------
    def smooth_force(self, q):
        """F(q), the sum of the smooth terms' forces (the compiled :func:`smooth_kernel.smooth_force`)."""
        F = np.empty(self.n)
        smooth_kernel.smooth_force(np.ascontiguousarray(q, dtype=float), *self._dampers, F)
        return F

    def _stuck_operator(self, md):
        """(P, R): the smooth force F enters the stuck field as P F and the friction forces as R F."""
        op = getattr(md, "smooth_stuck", None)
        if op is None:
            n = self.n
            stuck = list(md.stuck)
            pinned = [self.terms[i].state for i in stuck]
            free = [k for k in range(n) if k not in pinned]
            aug = np.zeros((n, n))
            aug[:, : len(free)] = self.M[:, free]
            for k, i in enumerate(stuck):
                aug[self.terms[i].row, len(free) + k] = -1.0
            X = np.linalg.inv(aug)
            P = np.zeros((n, n))
            P[free] = X[: len(free)]
            op = md.smooth_stuck = (P, X[len(free):])
        return op

    def _field_arrays(self, md):
        """(A, b, P) of the mode's field ``A q + b + P F(q)`` (P = M^-1, or the stuck operator)."""
        arr = getattr(md, "smooth_field", None)
        if arr is None:
            P = self._stuck_operator(md)[0] if md.stuck else self.Minv
            arr = md.smooth_field = tuple(np.ascontiguousarray(x, dtype=float) for x in (md.A, md.b, P))
        return arr

    def field(self, mode, q):
        """The field ``q' = A_m q + b_m + P F(q)`` of the mode at q (the compiled :func:`smooth_kernel.field`)."""
        out = np.empty(self.n)
        smooth_kernel.field(np.ascontiguousarray(q, dtype=float), *self._field_arrays(self.mode_data(mode)),
                            *self._dampers, out)
        return out

    def static_force(self, mode, i, q):
        T = super().static_force(mode, i, q)
        m = list(mode)
        m[i] = STUCK
        md = self.mode_data(tuple(m))
        _, R = self._stuck_operator(md)
        k = list(md.stuck).index(i)
        return T - float(R[k] @ self.smooth_force(q))  # T = -lambda, lambda gains R F

    # ---- one segment ------------------------------------------------------------------
    def _event_table(self, md, observe_zero):
        """The switching functions of the mode as the kernel's arrays (see :mod:`smooth_kernel`).

        A surface ``c . q - d``; a stuck term's exit ``static_force - level`` (:meth:`static_force`:
        ``T = (tau . q + tau0) - R_i . F(q)``); the extremum of the output angle, where the smooth
        force acts on its rate (or the surface is not a single state), the output's row of the
        full field :meth:`field`.
        """
        tables = md.__dict__.setdefault("smooth_events", {})
        tab = tables.get(observe_zero)
        if tab is None:
            n = self.n
            surfaces = md.watch(observe_zero).surfaces
            m = len(surfaces)
            etype = np.full(m, smooth_kernel.SURFACE, dtype=np.int64)
            EC, ER, SC = np.zeros((m, n)), np.zeros((m, n)), np.zeros((m, n))
            Ec0, Ed, SD, fixed = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
            index = {}
            for k, s in enumerate(surfaces):
                tag = s.tags[0]
                SC[k], SD[k] = s.c, s.d
                index[s.key] = k
                if tag[0] == _EXIT:
                    i = tag[1]
                    etype[k] = smooth_kernel.EXIT
                    EC[k], Ec0[k] = md.static[i]
                    ER[k] = self._stuck_operator(md)[1][list(md.stuck).index(i)]
                    Ed[k] = self.terms[i].level * tag[2]
                    fixed[k] = -float(tag[2])
                elif any(tg[0] == _PEAK for tg in s.tags) and (s.unit is None or self._smooth_in_out):
                    etype[k] = smooth_kernel.RATE
                else:
                    EC[k], Ed[k] = s.c, s.d
            tab = tables[observe_zero] = (surfaces, index, (etype, EC, Ec0, ER, Ed, self.out, SC, SD, fixed),
                                          np.full(m, np.nan))
        return tab

    def _integrate(self, md, q0, horizon, jacobian, observe_zero=False, sides=None, events=True):
        """The kernel from q0 over [0, horizon]: (status, surface or None, t, its side, final x)."""
        n = self.n
        q0 = np.ascontiguousarray(q0, dtype=float)
        if events:
            surfaces, index, ev, side_in = self._event_table(md, observe_zero)
            if sides:
                side_in = side_in.copy()
                for key, sd in sides.items():
                    k = index.get(key)
                    if k is not None:
                        side_in[k] = sd
        else:
            surfaces, ev, side_in = (), self._no_events, self._no_events[2]
        x = np.empty(n + n * n if jacobian else n)
        atol = self.atol * max(float(np.abs(q0).max()), 1e-300)
        status, k, t, side = smooth_kernel.integrate(*self._field_arrays(md), *self._dampers, q0, bool(jacobian),
                                                     float(horizon), float(self.rtol), atol, float(self.atol),
                                                     *ev, side_in, smooth_kernel.TABLEAU, smooth_kernel.POWERS, x,
                                                     self.stats, int(budget.MAX_SMOOTH_STEPS))
        self.steps_taken += int(self.stats[1] + self.stats[2])
        if status == smooth_kernel.SIGN_ERROR:  # as scipy's brentq in solve_ivp
            raise ValueError("f(a) and f(b) must have different signs")
        if status == smooth_kernel.NO_CONVERGENCE:
            raise RuntimeError(f"Failed to converge after 100 iterations, value is {t}")
        if status == smooth_kernel.STEP_TOO_SMALL:  # solve_ivp's status -1, which the old path ignored
            raise ConvergenceError(f"DOP853 (damper flow): the step fell below the spacing of floats at t = {t:.6g} s "
                                   f"of a {horizon:.6g} s segment")
        if status == smooth_kernel.TOO_MANY_STEPS:
            raise ConvergenceError(f"DOP853 (damper flow): {budget.MAX_SMOOTH_STEPS:.3g} steps reached t = {t:.6g} s of a "
                                   f"{horizon:.6g} s segment (the budget shimmylib.budget.MAX_SMOOTH_STEPS)")
        return status, (surfaces[k] if status == smooth_kernel.EVENT else None), t, side, x

    def accuracy(self, steps):
        """The relative accuracy of a propagation of ``steps`` DOP853 steps: each step's local error
        is held to ``rtol |q| + atol`` (relative to the state's size), and over the steps of one
        propagation those add up at most (a shooting residual computed from it cannot be trusted
        below this)."""
        return steps * (self.rtol + self.atol)

    def _segment(self, md, q0, horizon, observe_zero, sides, jacobian):
        """Integrate the mode from q0 up to its first event or the horizon: ((t, surface, side) or
        None, q, the segment's Phi or None). An event at t <= 1e-14 horizon is not one (the state is
        the kernel's there)."""
        n = self.n
        status, s, t, side, x = self._integrate(md, q0, horizon, jacobian, observe_zero, sides)
        Phi = x[n:].reshape(n, n) if jacobian else None
        if s is None or t <= 1e-14 * max(horizon, 1e-300):
            return None, x[:n], Phi
        return (t, s, side), x[:n].copy(), Phi

    def _step(self, md, q, horizon, observe_zero, sides, Phi):
        """One segment of the driver :meth:`PiecewiseAffineFlow.propagate`, by DOP853."""
        ev, q_new, Phi_seg = self._segment(md, q, horizon, observe_zero, sides, Phi is not None)
        return ev, q_new, (None if Phi is None else Phi_seg @ Phi)

    def _rests(self, md, q_start, q_end):
        """At rest for ever from the end of a stuck segment (no exit within many decay times)."""
        return self.next_event_static_never(md, q_end)

    def next_event_static_never(self, md, q):
        """A stuck mode stays stuck for ever: no exit within many decay times (as the exact flow)."""
        re = md.lam.real
        nz = np.abs(md.lam) > 1e-13 * (np.abs(md.lam).max() + 1e-300)
        if np.any(re[nz] >= 0):
            return False
        horizon = 40.0 / np.abs(re[nz]).min() if np.any(nz) else 1.0
        ev, _, _ = self._segment(md, q, horizon, False, None, False)
        return ev is None

    def state_in_mode(self, mode, q0, t):
        """The state a time t after q0 in the mode (integrated, no events)."""
        if t <= 0:
            return np.array(q0, dtype=float)
        return self._integrate(self.mode_data(mode), q0, t, False, events=False)[4]

    def transition(self, mode, t):
        raise NotImplementedError("SmoothFlow: the transition matrix comes with propagate(..., jacobian=True)")

