"""The shooting problem on the section ``output = 0`` (upwards), for any system.

A cycle is represented by its upward crossing of output = 0, ``q0`` with ``q0[output] = 0``
and the *pivot* state (the one that carries the output's rate, theta_dot for Appendix A)
on the upward side, and its period T; the unknowns are the other states of q0 and
``tau`` = T (full map, ``R = phi_T(q0) - q0``) or T/2 (half map, for the q -> -q symmetric
cycles of odd terms, ``R = phi_{T/2}(q0) + q0``). The Jacobian is exact: ``dR/dq0 = Phi(tau)
+- I`` with ``Phi`` the state transition matrix including the saltation matrices, and
``dR/dtau = f(phi_tau(q0))``.
"""

import numpy as np

from ..system.system import as_system
from . import kernel as _kernel
from .common import oscillatory_eigenvector
from .flow import FlowResult, PiecewiseAffineFlow

__all__ = ["ShootingProblem", "make_flow"]

#: (n, output) -> (the other states, as an index array, the flat indices of J[others, cols]) (read-only);
#: (n, output, pivot's position) -> newton_tail's idx (the pivot's position and the other states)
_INDEX = {}


def make_flow(system, speed):
    """The exact flow of a system: closed-form piecewise-affine, or the event-located DOP853 one."""
    system = as_system(system)
    if system.piecewise_affine:
        return PiecewiseAffineFlow(system, speed)
    from .smooth import SmoothFlow

    return SmoothFlow(system, speed)


class ShootingProblem:
    """Shooting residual at one speed, with component scales for relative norms."""

    def __init__(self, model, speed, half=True):
        system = as_system(model)
        self.system = self.model = system
        self.speed = float(speed)
        self.flow = make_flow(system, speed)
        self.half = half
        n = system.n_states
        self.n = n
        self.out = out = system.output
        index = _INDEX.get((n, out))
        if index is None:  # the same for every problem of this size and output
            others = [k for k in range(n) if k != out]
            _others = np.array(others)  # as an index array (no list conversion per residual)
            _diag = _others * n + np.arange(n - 1)  # flat indices of J[others, cols]
            _others.setflags(write=False)
            _diag.setflags(write=False)
            index = _INDEX[(n, out)] = (tuple(others), _others, _diag)
        self.others = list(index[0])
        self._others, self._diag = index[1], index[2]
        self._linear = None
        self._pending = None  # the last Newton evaluation, not yet made a FlowResult (see `last`)
        self._tail = None  # newton_eval's constants and work arrays (set on first use)

    def _linear_mode(self):
        """The linear oscillatory mode (computed on first use: a residual alone does not need it; once
        per speed, kept with the flow's tables of that speed)."""
        store = getattr(self.flow, "_tables", None)
        if self._linear is None and store is not None:
            self._linear = store.get("section_linear_mode")
        if self._linear is None:
            A = self.flow.linear_state_matrix()
            lam, u = oscillatory_eigenvector(self.system, self.speed, A, eig=self.flow.linear_eig())
            row, ul = A[self.out].tolist(), u.tolist()  # Python numbers: the same products, faster one by one
            pivot, best = -1, None
            for j in self.others:  # max(others, key=|row[j] u[j]|): the first of the largest
                a = abs(row[j] * ul[j])
                if best is None or a > best:
                    pivot, best = j, a
            ip = self.others.index(pivot)
            shape = np.abs(u)
            self._linear = {
                "omega_lin": float(abs(lam.imag)),
                "u": u,
                "shape": shape,  # |component| per unit output amplitude on the linear mode
                "_shape_list": shape.tolist(),
                "pivot": pivot,
                "gain": row[pivot],  # q_out' ~ gain * q_pivot on the section
                "ip": ip,
                "rest": [p for p in range(self.n - 1) if p != ip],  # positions of the non-pivot unknowns
            }
            if store is not None:
                store["section_linear_mode"] = self._linear
        self.__dict__.update(self._linear)  # plain attributes from now on (no __getattr__)
        return self._linear

    _NO_A = np.zeros((0, 0))
    _NO_B = np.zeros(0)

    #: attributes computed from the linear mode on first use (then plain attributes)
    _LINEAR = ("omega_lin", "u", "shape", "pivot", "gain", "ip", "rest", "_shape_list")

    def __getattr__(self, name):
        if name in ShootingProblem._LINEAR:
            self.__dict__.update(self._linear_mode())
            return self.__dict__[name]
        raise AttributeError(name)

    # ---- unknowns ----------------------------------------------------------------------
    def state_of(self, x):
        q0 = np.zeros(self.n)
        q0[self._others] = x[:-1]
        return q0

    def x_of(self, q0, tau):
        x = np.empty(self.n)
        x[:-1] = np.asarray(q0, dtype=float)[self._others]
        x[-1] = tau
        return x

    def x_from(self, w, y, tau):
        x = np.empty(self.n)
        x[self.ip] = w
        x[self.rest] = y
        x[-1] = tau
        return x

    def split(self, x):
        """(w, y): the pivot value and the other unknowns (a float when there is one)."""
        y = x[self.rest]
        return x[self.ip], (float(y[0]) if len(y) == 1 else y)

    def upward(self, x):
        return x[self.ip] * self.gain > 0 and x[-1] > 0

    def section_state(self, amplitude, omega=None):
        """q0 on the section of the linear mode of peak output = amplitude."""
        q = (amplitude * self.u).imag  # Re(-i a u): the phase where the output is 0 going up
        if omega is not None and omega > 0:
            q[self.pivot] = amplitude * omega / self.gain
        q[self.out] = 0.0
        return q

    # ---- residual ----------------------------------------------------------------------
    def residual(self, x, jacobian=True, speed_derivative=False):
        """R(x) and dR/dx for x = (other states, tau), tau = T or T/2.

        ``speed_derivative=True`` (piecewise-affine flows): also dR/dV, the variational
        derivative in ``res.dq_dspeed`` (R's other term, +-q0, does not depend on V).
        """
        q0 = self.state_of(x)
        res = self.flow.propagate(q0, x[-1], jacobian=jacobian, record=False, speed_derivative=speed_derivative)
        if jacobian:
            self.last = (np.array(x, dtype=float), res)
        if self.half:
            R = res.q + q0
        else:
            R = res.q - q0
        if not jacobian:
            return R, None, res
        J = np.empty((self.n, self.n))
        J[:, :-1] = res.Phi.take(self._others, axis=1)
        J.flat[self._diag] += 1.0 if self.half else -1.0  # + sign I on the other states' columns
        J[:, -1] = res.f
        return R, J, res

    @property
    def last(self):
        """(x, FlowResult) of the last evaluation with the Jacobian (residual or Newton's)."""
        d = self.__dict__
        p = d.get("_pending")
        if p is not None:
            x, q, t, Phi, f, mode, n_ev, stopped, at_rest = p
            res = FlowResult(q, t, Phi, f, self.flow.events_of(self._bufs, n_ev), [], mode, stopped, at_rest)
            d["_last"] = (x, res)
            d["_pending"] = None
        if "_last" not in d:
            raise AttributeError("last")
        return d["_last"]

    @last.setter
    def last(self, value):
        self.__dict__["_last"] = value
        self.__dict__["_pending"] = None

    def last_transition(self):
        """(x, Phi) of :attr:`last` (None if none), without making its FlowResult."""
        p = self._pending
        if p is not None:
            return p[0], p[3]
        last = self.__dict__.get("_last")
        return None if last is None else (last[0], last[1].Phi)

    def last_peak(self):
        """The largest |output| at the extrema (``SwitchEvent.peak``) of :attr:`last`'s events (NaN: none),
        without making them SwitchEvents."""
        p = self._pending
        if p is None:
            peaks = [abs(e.state[self.out]) for e in self.last[1].events if e.peak]
        else:
            n_ev = p[6]
            tr_py = self.flow._table(False).tab.tr_py
            peaks = [abs(v) for v, tr in zip(self._bufs[1][:n_ev, self.out].tolist(), self._bufs[2][:n_ev].tolist())
                     if tr_py[tr][2]]
        return max(peaks) if peaks else float("nan")

    def newton_eval(self, x):
        """The residual at x with Newton's quantities, for :func:`shimmylib.exact.shooting._newton`.

        The numbers of :meth:`residual` (the same propagation; for the exact flow its compiled
        driver alone, :meth:`PiecewiseAffineFlow.propagate_events`), then in one compiled call
        (:func:`shimmylib.exact.kernel.newton_tail`) the scaled residual ``v = R / scales(x)``, its max
        and 2-norms, the step scales ``D = step_scales(x)`` and the damped Newton step ``dz``
        (``solve((J / c) D, -v)``, at most 0.5 in its largest component). ``x``: a float array, kept
        as :attr:`last`'s (not copied: not to be changed after). Returns (max |v|, |v|_2, dz, D, dz * D,
        ok); ok False: the matrix is singular (dz undefined). Sets :attr:`last` (made a FlowResult only
        if read).
        """
        n = self.n
        q0 = np.zeros(n)
        q0[self._others] = x[:-1]
        tail = self._tail
        if tail is None:
            store = getattr(self.flow, "_tables", {})  # the tail's constants: once per speed and map
            const = store.get(("section_tail", self.half))
            if const is None:
                lin = self._linear or self._linear_mode()
                idx = _INDEX.get((n, self.out, lin["ip"]))
                if idx is None:  # (the kernel reads it, never writes)
                    idx = _INDEX[(n, self.out, lin["ip"])] = np.array([lin["ip"]] + self.others)
                consts = np.array([1.0 if self.half else -1.0, lin["gain"], lin["omega_lin"],
                                   lin["shape"][lin["pivot"]]])
                const = store[("section_tail", self.half)] = (idx, consts, lin["shape"])
            tail = self._tail = const + (np.empty((n + 3, n)),)  # S: J, R, c, v (this problem's scratch)
            self._lean = type(self.flow) is PiecewiseAffineFlow
            self._bufs = [np.empty(64), np.empty((64, n)), np.empty(64, dtype=np.int64)]
        idx, consts, shape, S = tail
        res = self.flow.propagate_events(q0, x[-1], self._bufs) if self._lean else None
        out = np.empty((4, n))  # f, D, dz, dz D (this evaluation's: the line search reads them after the next)
        if res is not None:
            q, t, Phi, mode, A, b, n_ev, stopped, at_rest = res
            have_f = False
            self._pending = (x, q, t, Phi, out[0], mode, n_ev, stopped, at_rest)
        else:
            _, _, res = self.residual(x)  # sets last
            q, Phi = res.q, res.Phi
            A, b, have_f = self._NO_A, self._NO_B, True
            out[0] = res.f
        rn, r2, status = _kernel.newton_tail(q, q0, Phi, A, b, have_f, idx, consts, x, shape, S, out)
        D, dz, dzD = out[1], out[2], out[3]
        if status == 2:  # not finite: numpy's solve (numba's refuses such a matrix)
            J, c, v = S[:n], S[n + 1], S[n + 2]
            try:
                dz = np.linalg.solve((J / c[:, None]) * D, -v)
                dz *= min(1.0, 0.5 / max(float(np.abs(dz).max()), 1e-300))
                dzD = dz * D
            except np.linalg.LinAlgError:
                status = 1
        return rn, r2, dz, D, dzD, status != 1

    def amplitude_of(self, w):
        return abs(w * self.gain) / self.omega_lin

    def scales(self, w):
        return np.maximum(self.amplitude_of(w) * self.shape, 1e-300)

    def step_scales(self, x):
        """Newton's variable scaling: each unknown's size on the linear mode, and |tau|."""
        w = abs(float(x[self.ip]))
        shape = self._shape_list
        sp = shape[self.pivot]
        D = [w if j == self.pivot else max(w * shape[j] / sp, 1e-300) for j in self.others]
        D.append(abs(float(x[-1])))
        return np.array(D)
