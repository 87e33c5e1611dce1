"""The compiled integrator of the smooth flow (:mod:`shimmylib.exact.smooth`): DOP853 with
event location, for one mode of a system with orifice dampers.

This is *the* implementation of the smooth flow's numerics between switchings: a port of
``scipy.integrate.solve_ivp(method="DOP853", events=...)`` (scipy's ``DOP853`` solver and
its event handling), compiled by numba, on the field of one mode

    q' = A q + b + P F(q),   F_row(q) = -c q_state |q_state|   (each damper term),

and, with ``jacobian``, its variational equations ``Phi' = J(q) Phi``,
``J = A + P dF/dq`` (``dF_row/dq_state = -2 c |q_state|``), integrated together as one
state ``x = (q, Phi row by row)``. ``P`` is ``M^-1`` in a mode without a stuck Coulomb term
and the stuck operator otherwise (see :meth:`SmoothFlow._stuck_operator`).

What is ported, step by step, from scipy (``scipy/integrate/_ivp``: ``rk.py``, ``common.py``,
``ivp.py``; ``scipy/optimize/Zeros/brentq.c``):

* the Butcher tableau, error estimators and dense-output coefficients: scipy's own
  (``scipy.integrate._ivp.dop853_coefficients``, read at import, :data:`TABLEAU`);
* the initial step (``select_initial_step``, Hairer, Norsett & Wanner II.4), the
  stage evaluations (``rk_step``), the error norm of ``DOP853._estimate_error_norm``
  (the 5th- and 3rd-order estimators combined), the step-size control of
  ``RungeKutta._step_impl`` (safety 0.9, factors 0.2-10, exponent -1/8, the minimum step
  10 ulps of t, no increase after a rejection) and the 7th-degree dense output of
  ``DOP853._dense_output_impl`` (three extra stages);
* the events as ``solve_ivp`` treats terminal events with a direction: the sign change
  over an accepted step (``find_active_events``), the root on the dense output by
  ``brentq`` with ``xtol = rtol = 4 eps`` (``solve_event_equation``), the earliest root
  of the step ends the integration, the state there from the dense output.

The event functions are data, not callables: every switching function of a mode is

    g_k(q) = ((C_k . q + c0_k) + R_k . F(q)) - d_k

(a surface ``c . q = d``: ``R = 0``; a stuck term's exit ``T = +-level``, T the static force:
``R = -`` the friction row of the stuck operator; the extremum of the output angle when the
smooth force acts on its rate: the output's row of the field). Each has a fixed side (an
exit), a side handed over from the event just passed, or the side of its value at the
start (its rate ``c . q'`` there when the value is at rounding level), the rule of
:meth:`SmoothFlow._segment`; a function with no side is not watched.

Bitwise scipy's: at the flow's tolerance (rtol 1e-11) the error estimate of the Phi entries
is near the rounding of the stage sums, so a sum taken in another order changes the step
sequence and the result at the integration error (1e-11 in q, 1e-8 in Phi over a cycle).
Every sum of several products is therefore numpy's own BLAS call (``np.dot`` with the same
operand layouts; numba calls the same OpenBLAS kernels), every ``x ** y`` libm's ``pow``
(as numpy's scalar power; :data:`POWERS`), and the rest is the same elementwise arithmetic
in the same order. ``tests/test_damper_kernel.py`` compares the two. Compiled once per
machine (``cache=True``, about 9 s of CPU; loading: 0.5 s), one specialisation per
function; without numba (not importable, or ``NUMBA_DISABLE_JIT=1``) the same functions
run as plain Python (:data:`COMPILED`).
"""

from __future__ import annotations

import math
import os

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

__all__ = ["COMPILED", "integrate", "field", "smooth_force", "warm", "TABLEAU", "POWERS", "OK", "EVENT", "STEP_TOO_SMALL",
           "SIGN_ERROR", "NO_CONVERGENCE", "TOO_MANY_STEPS", "SURFACE", "EXIT", "RATE"]

try:  # numba is a dependency; the fallback keeps the package importable without it
    import numba

    COMPILED = os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
    _jit = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover
    numba = None
    COMPILED = False

    def _jit(f):
        return f


#: Status codes of :func:`integrate`: reached the horizon; stopped on an event; scipy's
#: "Required step size is less than spacing between numbers"; brentq's "f(a) and f(b) must
#: have different signs"; brentq's "Failed to converge after 100 iterations".
OK, EVENT, STEP_TOO_SMALL, SIGN_ERROR, NO_CONVERGENCE, TOO_MANY_STEPS = 0, 1, -1, -2, -3, -4

# scipy's DOP853 tableau (rk.py: DOP853.A, B, C, E3, E5, D, A_EXTRA, C_EXTRA)
_NS = _dop.N_STAGES  # 12 stages
_NX = _dop.N_STAGES_EXTENDED  # 16 with the dense output's three extra stages
_NP = _dop.INTERPOLATOR_POWER  # 7
#: (A, B, E5, E3, D): the stage, weight, error-estimator and dense-output coefficients (the field
#: is autonomous: the nodes C are not needed), passed to :func:`integrate` (writable copies: one
#: specialisation of each product, whatever array it multiplies).
TABLEAU = tuple(np.array(x, dtype=np.float64, order="C") for x in (_dop.A, _dop.B, _dop.E5, _dop.E3, _dop.D))
# rk.py
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / (7 + 1)  # -1 / (error_estimator_order + 1)
_ORDER = 7  # error_estimator_order, select_initial_step's `order`
# ivp.py: solve_event_equation's brentq tolerances; optimize: brentq's default maxiter
_EPS = float(np.finfo(float).eps)
_XTOL = 4 * _EPS
_RTOL = 4 * _EPS
_MAXITER = 100


@_jit
def smooth_force(q, drow, dstate, dcoef, F):
    """F(q) of the dampers into ``F``: ``F_row = -c q_state |q_state|`` (QuadraticDamper.force)."""
    for i in range(F.shape[0]):
        F[i] = 0.0
    for k in range(drow.shape[0]):
        x = q[dstate[k]]
        F[drow[k]] += -dcoef[k] * x * abs(x)


# The products below are numpy's: a sum of several nonzero products goes through the same BLAS
# call as numpy's (np.dot with an output, no allocation), so that it is summed in the same
# order; a product with a single nonzero term (P F and P dF/dq with one damper) is that term,
# in any order, and is written out.


@_jit
def _field_into(q, A, b, P, drow, dstate, dcoef, F, Aq, PF, out):
    """``(A q + b) + P F(q)`` into ``out`` (F, Aq, PF: work arrays)."""
    n = b.shape[0]
    smooth_force(q, drow, dstate, dcoef, F)
    np.dot(A, q, Aq)
    if drow.shape[0] == 1:
        r = drow[0]
        for i in range(n):
            PF[i] = P[i, r] * F[r]
    else:
        np.dot(P, F, PF)
    for i in range(n):
        out[i] = (Aq[i] + b[i]) + PF[i]


@_jit
def field(q, A, b, P, drow, dstate, dcoef, out):
    """The mode's field ``q' = A q + b + P F(q)`` into ``out`` (:meth:`SmoothFlow.field`)."""
    n = b.shape[0]
    _field_into(q, A, b, P, drow, dstate, dcoef, np.empty(n), np.empty(n), np.empty(n), out)


@_jit
def _rhs(x, jac, A, b, P, drow, dstate, dcoef, F, Aq, PF, Js, J, out):
    """The integrated field at x = (q, Phi) into ``out``: the field, and ``J(q) Phi`` with
    ``J = A + P dF/dq`` (``dF_row/dq_state = -2 c |q_state|``, QuadraticDamper.jacobian_row)."""
    n = b.shape[0]
    if not jac:
        _field_into(x, A, b, P, drow, dstate, dcoef, F, Aq, PF, out)
        return
    q = x[:n]
    _field_into(q, A, b, P, drow, dstate, dcoef, F, Aq, PF, out[:n])
    if drow.shape[0] == 1:
        r = drow[0]
        c = dstate[0]
        g = 0.0 + -2.0 * dcoef[0] * abs(q[c])
        for i in range(n):
            for j in range(n):
                J[i, j] = A[i, j]
            J[i, c] = A[i, c] + P[i, r] * g
    else:
        for i in range(n):
            for j in range(n):
                Js[i, j] = 0.0
        for k in range(drow.shape[0]):
            Js[drow[k], dstate[k]] += -2.0 * dcoef[k] * abs(q[dstate[k]])
        np.dot(P, Js, J)
        for i in range(n):
            for j in range(n):
                J[i, j] = A[i, j] + J[i, j]
    np.dot(J, x[n:].reshape((n, n)), out[n:].reshape((n, n)))


#: Event kinds: a surface ``c . q - d``; a stuck term's exit ``((tau . q + tau0) - R . F(q)) - level``;
#: the extremum of the output angle, the output's row of the field.
SURFACE, EXIT, RATE = 0, 1, 2


@_jit
def _event(k, x, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef, F, Aq, PF, fq):
    """The switching function k at the state x (its first n entries)."""
    n = b.shape[0]
    q = x[:n]
    if etype[k] == SURFACE:
        return np.dot(EC[k], q) - Ed[k]
    if etype[k] == EXIT:
        smooth_force(q, drow, dstate, dcoef, F)
        return ((np.dot(EC[k], q) + Ec0[k]) - np.dot(ER[k], F)) - Ed[k]
    _field_into(q, A, b, P, drow, dstate, dcoef, F, Aq, PF, fq)
    return fq[out_row]


@_jit
def _dense(t_old, h, y_old, Fd, t, m, y):
    """Dop853DenseOutput._call_impl at t: its first m entries into y."""
    x = (t - t_old) / h
    for i in range(m):
        y[i] = 0.0
    for r in range(_NP):
        for i in range(m):
            y[i] += Fd[_NP - 1 - r, i]
        if r % 2 == 0:
            for i in range(m):
                y[i] *= x
        else:
            for i in range(m):
                y[i] *= 1 - x
    for i in range(m):
        y[i] += y_old[i]


@_jit
def _brentq(k, t_old, t, hd, y_old, Fd, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef,
            F, Aq, PF, fq, qe):
    """scipy.optimize.brentq (brentq.c) of g_k on the dense output over [t_old, t]: (root, status)."""
    n = b.shape[0]
    xpre = t_old
    xcur = t
    xblk = 0.0
    fblk = 0.0
    spre = 0.0
    scur = 0.0
    _dense(t_old, hd, y_old, Fd, xpre, n, qe)
    fpre = _event(k, qe, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef, F, Aq, PF, fq)
    _dense(t_old, hd, y_old, Fd, xcur, n, qe)
    fcur = _event(k, qe, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef, F, Aq, PF, fq)
    if fpre * fcur > 0:
        return 0.0, SIGN_ERROR
    if fpre == 0:
        return xpre, OK
    if fcur == 0:
        return xcur, OK
    for _ in range(_MAXITER):
        if fpre != 0 and fcur != 0 and (math.copysign(1.0, fpre) != math.copysign(1.0, fcur)):
            xblk = xpre
            fblk = fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre = xcur
            xcur = xblk
            xblk = xpre
            fpre = fcur
            fcur = fblk
            fblk = fpre
        delta = (_XTOL + _RTOL * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur, OK
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # interpolate
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):  # good short step
                spre = scur
                scur = stry
            else:  # bisect
                spre = sbis
                scur = sbis
        else:  # bisect
            spre = sbis
            scur = sbis
        xpre = xcur
        fpre = fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        _dense(t_old, hd, y_old, Fd, xcur, n, qe)
        fcur = _event(k, qe, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef, F, Aq, PF, fq)
    return xcur, NO_CONVERGENCE


@_jit
def _rms(v):
    """common.norm: np.linalg.norm(v) / v.size ** 0.5 (sqrt(N) is N ** 0.5 for every N of ours)."""
    return math.sqrt(np.dot(v, v)) / math.sqrt(v.shape[0])


@_jit
def integrate(A, b, P, drow, dstate, dcoef, q0, jac, horizon, rtol, atol_q, atol_phi,
              etype, EC, Ec0, ER, Ed, out_row, SC, SD, fixed, side_in, tableau, powers, out, stats, max_steps):
    """DOP853 from (q0, I) over [0, horizon] in one mode, to its first event (solve_ivp's).

    Parameters
    ----------
    A, b, P : numpy.ndarray
        The mode's field ``A q + b + P F(q)`` (n x n, n, n x n).
    drow, dstate, dcoef : numpy.ndarray
        The dampers: row, state and coefficient of each (int64, int64, float64).
    q0 : numpy.ndarray
        The start state.
    jac : bool
        Integrate the variational equations too (Phi(0) = I).
    horizon, rtol : float
    atol_q, atol_phi : float
        The absolute tolerances of the states and of the entries of Phi.
    etype, EC, Ec0, ER, Ed, out_row : numpy.ndarray, int
        The event functions (m of them): kind (:data:`SURFACE` ``EC_k . q - Ed_k``, :data:`EXIT`
        ``((EC_k . q + Ec0_k) - ER_k . F(q)) - Ed_k`` or :data:`RATE`, row ``out_row`` of the field).
    SC, SD : numpy.ndarray
        Their surfaces ``c . q = d`` (m x n, m): the size ``|c| . |q0| + |d|`` that tells a value at
        rounding level, and the rate ``c . q'(0)`` that gives the side then.
    fixed, side_in : numpy.ndarray
        The fixed side of each event (0: none) and the side handed over (NaN: none).
    tableau : tuple of numpy.ndarray
        :data:`TABLEAU`.
    powers : numpy.ndarray
        (2, -1/8, 1/8): the exponents of scipy's ``norm(x)**2``, the step-size factor and the initial
        step, given at run time so that the compiled ``pow`` is libm's, as numpy's (``x**2`` is
        not always ``x*x`` there).
    out : numpy.ndarray
        The state at the end (n, or n + n*n with Phi row by row), written.
    stats : numpy.ndarray
        (function evaluations, accepted steps, rejected steps), written (int64).
    max_steps : int
        The budget of steps tried (accepted and rejected): past it, :data:`TOO_MANY_STEPS`
        (solve_ivp has none; a compiled loop is not stopped by the command's time limit).

    Returns
    -------
    status, k, t, side : int, int, float, float
        :data:`OK` (t = horizon, k = -1), :data:`EVENT` (event k at time t, from its ``side``)
        or a failure.
    """
    n = q0.shape[0]
    N = n + n * n if jac else n
    m = etype.shape[0]
    two, error_exponent, initial_exponent = powers[0], powers[1], powers[2]
    rkA, rkB, rkE5, rkE3, rkD = tableau
    nfev = 0
    naccept = 0
    nreject = 0
    # work arrays
    F = np.empty(n)
    Aq = np.empty(n)
    PF = np.empty(n)
    fq = np.empty(n)
    qe = np.empty(n)
    Js = np.empty((n, n))
    J = np.empty((n, n))
    atol = np.empty(N)
    y = np.empty(N)
    y_new = np.empty(N)
    y_old = np.empty(N)
    ytmp = np.empty(N)
    dy = np.empty(N)
    scale = np.empty(N)
    e5 = np.empty(N)
    e3 = np.empty(N)
    K = np.empty((_NX, N))
    Fd = np.empty((_NP, N))
    f = np.empty(N)
    f_new = np.empty(N)
    y[:n] = q0
    atol[:n] = atol_q
    if jac:
        for i in range(n):
            for j in range(n):
                y[n + i * n + j] = 1.0 if i == j else 0.0
        atol[n:] = atol_phi

    # smooth.py's sides of the event functions (solve_ivp's direction = -side), their values at the start
    direction = np.zeros(m)
    g = np.empty(m)
    g_new = np.empty(m)
    if m > 0:
        f0 = np.empty(n)
        _field_into(q0, A, b, P, drow, dstate, dcoef, F, Aq, PF, f0)
        for k in range(m):
            g[k] = _event(k, y, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef, F, Aq, PF, fq)
            if fixed[k] != 0.0:
                side = fixed[k]
            elif not math.isnan(side_in[k]):
                side = side_in[k]
            else:
                size = (np.dot(np.abs(SC[k]), np.abs(q0)) + abs(SD[k])) + 1e-300
                if abs(g[k]) > 1e-12 * size:
                    side = 1.0 if g[k] > 0 else -1.0
                else:
                    gp = np.dot(SC[k], f0)
                    side = 1.0 if gp > 0 else (-1.0 if gp < 0 else 0.0)
            direction[k] = -side

    # RungeKutta.__init__: f0 and the initial step (common.select_initial_step, direction +1)
    t = 0.0
    t_bound = horizon
    _rhs(y, jac, A, b, P, drow, dstate, dcoef, F, Aq, PF, Js, J, f)
    nfev += 1
    interval_length = abs(t_bound - t)
    if interval_length == 0.0:
        h_abs = 0.0
    else:
        for i in range(N):
            scale[i] = atol[i] + abs(y[i]) * rtol
        for i in range(N):
            dy[i] = y[i] / scale[i]
        d0 = _rms(dy)
        for i in range(N):
            dy[i] = f[i] / scale[i]
        d1 = _rms(dy)
        if d0 < 1e-5 or d1 < 1e-5:
            h0 = 1e-6
        else:
            h0 = 0.01 * d0 / d1
        h0 = min(h0, interval_length)
        for i in range(N):
            ytmp[i] = y[i] + h0 * 1.0 * f[i]
        _rhs(ytmp, jac, A, b, P, drow, dstate, dcoef, F, Aq, PF, Js, J, f_new)
        nfev += 1
        for i in range(N):
            dy[i] = (f_new[i] - f[i]) / scale[i]
        d2 = _rms(dy) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** initial_exponent
        h_abs = min(100 * h0, h1, interval_length)

    while True:
        # OdeSolver.step, RungeKutta._step_impl (max_step = inf)
        if t == t_bound:  # pragma: no cover - solve_ivp's corner case of an empty interval
            out[:] = y
            stats[0], stats[1], stats[2] = nfev, naccept, nreject
            return OK, -1, t, 0.0
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        while not accepted:
            if naccept + nreject >= max_steps:
                out[:] = y
                stats[0], stats[1], stats[2] = nfev, naccept, nreject
                return TOO_MANY_STEPS, -1, t, 0.0
            if h_abs < min_step:
                out[:] = y
                stats[0], stats[1], stats[2] = nfev, naccept, nreject
                return STEP_TOO_SMALL, -1, t, 0.0
            h = h_abs * 1.0
            t_new = t + h
            if t_new - t_bound > 0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            # rk_step
            K[0] = f
            for s in range(1, _NS):
                np.dot(K[:s].T, rkA[s, :s], dy)
                for i in range(N):
                    ytmp[i] = y[i] + dy[i] * h
                _rhs(ytmp, jac, A, b, P, drow, dstate, dcoef, F, Aq, PF, Js, J, K[s])
            np.dot(K[:_NS].T, rkB, dy)
            for i in range(N):
                y_new[i] = y[i] + h * dy[i]
            _rhs(y_new, jac, A, b, P, drow, dstate, dcoef, F, Aq, PF, Js, J, f_new)
            nfev += _NS
            K[_NS] = f_new
            # DOP853._estimate_error_norm
            for i in range(N):
                scale[i] = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
            np.dot(K[:_NS + 1].T, rkE5, e5)
            np.dot(K[:_NS + 1].T, rkE3, e3)
            for i in range(N):
                e5[i] = e5[i] / scale[i]
                e3[i] = e3[i] / scale[i]
            n5 = math.sqrt(np.dot(e5, e5)) ** two
            n3 = math.sqrt(np.dot(e3, e3)) ** two
            if n5 == 0 and n3 == 0:
                error_norm = 0.0
            else:
                denom = n5 + 0.01 * n3
                error_norm = abs(h) * n5 / math.sqrt(denom * N)
            if error_norm < 1:
                if error_norm == 0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * error_norm ** error_exponent)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(_MIN_FACTOR, _SAFETY * error_norm ** error_exponent)
                rejected = True
                nreject += 1
        naccept += 1
        t_old = t
        y_old[:] = y
        t = t_new
        y[:] = y_new
        f[:] = f_new  # f_old stays in K[0]
        finished = t - t_bound >= 0

        # solve_ivp: the events of this step (all terminal, each with its direction)
        if m > 0:
            active = False
            for k in range(m):
                g_new[k] = _event(k, y, etype, EC, Ec0, ER, Ed, out_row, A, b, P, drow, dstate, dcoef, F, Aq, PF,
                                  fq)
                up = g[k] <= 0 and g_new[k] >= 0
                down = g[k] >= 0 and g_new[k] <= 0
                if (up and direction[k] > 0) or (down and direction[k] < 0):
                    active = True
            if active:
                # DOP853._dense_output_impl
                for s in range(_NS + 1, _NX):
                    np.dot(K[:s].T, rkA[s, :s], dy)
                    for i in range(N):
                        ytmp[i] = y_old[i] + dy[i] * h
                    _rhs(ytmp, jac, A, b, P, drow, dstate, dcoef, F, Aq, PF, Js, J, K[s])
                    nfev += 1
                for i in range(N):
                    delta_y = y[i] - y_old[i]
                    Fd[0, i] = delta_y
                    Fd[1, i] = h * K[0, i] - delta_y
                    Fd[2, i] = 2 * delta_y - h * (f[i] + K[0, i])
                np.dot(rkD, K, Fd[3:])
                for r in range(3, _NP):
                    for i in range(N):
                        Fd[r, i] = h * Fd[r, i]
                hd = t - t_old
                best = -1
                t_best = 0.0
                for k in range(m):
                    up = g[k] <= 0 and g_new[k] >= 0
                    down = g[k] >= 0 and g_new[k] <= 0
                    if (up and direction[k] > 0) or (down and direction[k] < 0):
                        root, st = _brentq(k, t_old, t, hd, y_old, Fd, etype, EC, Ec0, ER, Ed, out_row, A, b, P,
                                           drow, dstate, dcoef, F, Aq, PF, fq, qe)
                        if st != OK:
                            out[:] = y
                            stats[0], stats[1], stats[2] = nfev, naccept, nreject
                            return st, k, root, 0.0
                        if best < 0 or root < t_best:  # argsort (stable for so few): the first of equals
                            best = k
                            t_best = root
                _dense(t_old, hd, y_old, Fd, t_best, N, out)
                stats[0], stats[1], stats[2] = nfev, naccept, nreject
                return EVENT, best, t_best, -direction[best]
            for k in range(m):
                g[k] = g_new[k]
        if finished:
            out[:] = y
            stats[0], stats[1], stats[2] = nfev, naccept, nreject
            return OK, -1, t, 0.0


#: The run-time exponents of :func:`integrate` (scipy's ``**2``, ``error_exponent``, ``1 / (order + 1)``).
POWERS = np.array([2.0, _ERROR_EXPONENT, 1 / (_ORDER + 1)])


def warm():
    """Compile (or load from numba's cache) the functions, on a tiny problem; the seconds it took."""
    import time

    t0 = time.perf_counter()
    n = 2
    A = np.array([[0.0, 1.0], [-1.0, -0.1]])
    b = np.zeros(n)
    P = np.eye(n)
    drow = np.zeros(1, dtype=np.int64)
    dstate = np.zeros(1, dtype=np.int64)
    dcoef = np.ones(1)
    q0 = np.array([0.0, 1.0])
    EC = np.array([[1.0, 0.0]])
    out = np.empty(n + n * n)
    integrate(A, b, P, drow, dstate, dcoef, q0, True, 1.0, 1e-6, 1e-9, 1e-9, np.zeros(1, dtype=np.int64), EC,
              np.zeros(1), np.zeros((1, n)), np.zeros(1), 0, EC, np.zeros(1), np.zeros(1), np.full(1, np.nan), TABLEAU, POWERS,
              out, np.zeros(3, dtype=np.int64), 1000)
    field(q0, A, b, P, drow, dstate, dcoef, out[:n])
    smooth_force(q0, drow, dstate, dcoef, out[:n])
    return time.perf_counter() - t0
