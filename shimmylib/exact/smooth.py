"""The exact numerics for systems with a smooth (not piecewise-affine) term, such as the
orifice damper of :class:`~shimmylib.system.QuadraticDamper`.

The modes, the switching surfaces and the switching rules (reversal, stick, slip, band
edges, Eq. 99 gating) are those of :class:`~shimmylib.exact.flow.PiecewiseAffineFlow`; in
each mode the field is its affine part plus the smooth terms,
``q' = A_m q + b_m + M^-1 F_s(q)`` (with a Coulomb term stuck, the smooth force enters the
pinned equations the same way). Between switchings the motion and its variational
equations ``Phi' = J(q) Phi`` are integrated together by DOP853 (``scipy.integrate``) at a
tight tolerance, the switchings located by its event functions; saltation matrices are
applied at each switching as in the exact flow. The result has the same type
(:class:`~shimmylib.exact.flow.FlowResult`), so shooting, Floquet multipliers and
continuation run unchanged on it.
"""

import numpy as np
from scipy.integrate import solve_ivp

from ..system.nonlinearities import STUCK
from .flow import _EXIT, _PEAK, PiecewiseAffineFlow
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
        self.Minv = np.linalg.inv(self.M)
        self.rtol = rtol
        self.atol = atol
        self._aug = {}
        #: a smooth term acts on the output's rate: its extremum is the zero of the full field
        self._smooth_in_out = any(abs(self.Minv[self.out, t.row]) > 0 for t in self.smooth)

    # ---- the smooth part --------------------------------------------------------------
    def smooth_force(self, q):
        F = np.zeros(self.n)
        for t in self.smooth:
            F = F + t.force(q)
        return F

    def smooth_jacobian(self, q):
        J = np.zeros((self.n, self.n))
        for t in self.smooth:
            J[t.row] += t.jacobian_row(q)
        return J

    def _stuck_operator(self, md):
        """(P, R): the smooth force F enters the stuck field as P F and the friction forces as R F."""
        op = self._aug.get(md.key)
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
            op = (P, X[len(free):])
            self._aug[md.key] = op
        return op

    def field(self, mode, q):
        md = self.mode_data(mode)
        F = self.smooth_force(q)
        if md.stuck:
            P, _ = self._stuck_operator(md)
            return md.A @ q + md.b + P @ F
        return md.A @ q + md.b + self.Minv @ F

    def jacobian(self, md, q):
        Js = self.smooth_jacobian(q)
        if md.stuck:
            P, _ = self._stuck_operator(md)
            return md.A + P @ Js
        return md.A + self.Minv @ Js

    def static_force(self, mode, i, q):
        T = super().static_force(mode, i, q)
        m = list(mode)
        m[i] = STUCK
        md = self.mode_data(tuple(m))
        _, R = self._stuck_operator(md)
        k = list(md.stuck).index(i)
        return T - float(R[k] @ self.smooth_force(q))  # T = -lambda, lambda gains R F

    # ---- one segment ------------------------------------------------------------------
    def _segment(self, md, q0, horizon, observe_zero, sides, jacobian):
        """Integrate the mode from q0 up to its first event or the horizon."""
        n = self.n
        wt = md.watch(observe_zero)
        f0 = self.field(md.key, q0)
        scale = np.maximum(np.abs(q0), 1e-300)
        events = []
        for s in wt.surfaces:
            tag = s.tags[0]
            if tag[0] == _EXIT:
                i = tag[1]
                level = self.terms[i].level * tag[2]

                def g(_t, x, i=i, level=level):
                    return self.static_force(md.key, i, x[:n]) - level

                side = -float(tag[2])
            else:
                if any(tg[0] == _PEAK for tg in s.tags) and (s.unit is None or self._smooth_in_out):
                    def g(_t, x):
                        return float(self.field(md.key, x[:n])[self.out])
                else:
                    def g(_t, x, c=s.c, d=s.d):
                        return float(c @ x[:n]) - d
                g0 = g(0.0, q0)
                size = float(np.abs(s.c) @ np.abs(q0) + abs(s.d)) + 1e-300
                if sides and s.key in sides:
                    side = sides[s.key]
                elif abs(g0) > 1e-12 * size:
                    side = 1.0 if g0 > 0 else -1.0
                else:
                    gp = float(s.c @ f0)
                    side = 1.0 if gp > 0 else (-1.0 if gp < 0 else 0.0)
                if side == 0.0:
                    continue
            g.terminal = True
            g.direction = -side
            events.append((g, s, side))

        if jacobian:
            def rhs(_t, x):
                q = x[:n]
                Phi = x[n:].reshape(n, n)
                return np.concatenate([self.field(md.key, q), (self.jacobian(md, q) @ Phi).ravel()])

            x0 = np.concatenate([q0, np.eye(n).ravel()])
            atol = np.concatenate([self.atol * scale.max() * np.ones(n), self.atol * np.ones(n * n)])
        else:
            def rhs(_t, x):
                return self.field(md.key, x)

            x0 = q0
            atol = self.atol * scale.max()
        sol = solve_ivp(rhs, (0.0, horizon), x0, method="DOP853", rtol=self.rtol, atol=atol,
                        events=[e[0] for e in events] or None, dense_output=False)
        hit = None
        if events:
            for k, (g, s, side) in enumerate(events):
                te = sol.t_events[k]
                if len(te):
                    j = 0
                    while j < len(te) and te[j] <= 1e-14 * max(horizon, 1e-300):
                        j += 1
                    if j < len(te) and (hit is None or te[j] < hit[0]):
                        hit = (float(te[j]), s, side, sol.y_events[k][j])
        if hit is None:
            x = sol.y[:, -1]
            return None, x[:n], (x[n:].reshape(n, n) if jacobian else None)
        t, s, side, x = hit
        return (t, s, side), x[:n].copy(), (x[n:].reshape(n, n) if jacobian else None)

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
        """The state a time t after q0 in the mode (integrated)."""
        if t <= 0:
            return np.array(q0, dtype=float)
        md = self.mode_data(mode)
        sol = solve_ivp(lambda _t, x: self.field(mode, x), (0.0, t), np.asarray(q0, dtype=float), method="DOP853",
                        rtol=self.rtol, atol=self.atol * max(np.abs(q0).max(), 1e-300))
        return sol.y[:, -1]

    def transition(self, mode, t):
        raise NotImplementedError("SmoothFlow: the transition matrix comes with propagate(..., jacobian=True)")
