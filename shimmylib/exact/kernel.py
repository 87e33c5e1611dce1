"""The compiled segment kernel of the exact flow: one affine piece, from its start to its first event.

This is *the* implementation of the event search of :mod:`shimmylib.exact.flow` (there is
no second copy in Python; only a defective mode, whose motion comes from ``expm`` and whose
switching functions are no sums of exponentials, is searched by the flow's generic
bisection-Newton on sampled states): in a mode with the eigendecomposition ``A = P Lambda P^-1`` every
watched switching function is a sum of exponentials

    g_k(t) = S0_k + Re sum_j w_kj exp(lambda_j t),   w_kj = (C P)_kj c_j,   c = P^-1 (q0 - q*),

sampled on a grid a fraction of the fastest period apart (with the extrema of the
functions whose derivative is not itself watched, so that a double crossing within one
sample interval is not missed), the first bracketed root polished by a safeguarded Newton
iteration that stops at the rounding noise of the function. The kernel then advances the
state, ``q(t) = q* + Re P exp(Lambda t) c``, and the state transition matrix,
``Phi <- Re(P exp(Lambda t) P^-1) Phi`` (the saltation at the event is the caller's).

The functions are compiled by numba (``cache=True``: compiled once per machine, then
loaded from the cache) with a single signature each (float64 / complex128 / bool arrays,
C-contiguous). Without numba (not importable, or ``NUMBA_DISABLE_JIT=1``) the very same
functions run as plain Python on numpy arrays: every result is the same, only slower
(:data:`COMPILED` says which).
"""

from __future__ import annotations

import cmath
import contextlib
import os
import sys

import numpy as np

from .tolerances import CONSTANT_TOL, EPS, ROOT_NOISE, SIDE_TOL

__all__ = ["COMPILED", "segment", "first_event", "saltate", "speed_step", "drive", "newton_tail", "interpreted",
           "warm"]

try:  # numba is a dependency; the fallback keeps the package importable without it
    import numba

    COMPILED = os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
    _jit = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover - exercised by the bench's pure-Python line
    numba = None
    COMPILED = False

    def _jit(f):
        return f


@_jit
def _expsum(w, lam, s0, t):
    """(g(t), g'(t)) of g(t) = s0 + Re sum_j w_j exp(lam_j t)."""
    v = 0j
    dv = 0j
    for j in range(w.shape[0]):
        e = w[j] * cmath.exp(lam[j] * t)
        v += e
        dv += e * lam[j]
    return s0 + v.real, dv.real


@_jit
def _root(w, lam, s0, a, b, sa, ga, gb, noise):
    """Root of g = s0 + Re sum w exp(lam t) on [a, b], g of sign ``sa`` at a and the other at b.

    Safeguarded Newton iteration from the secant point of the sampled end values ``ga``,
    ``gb``, bisection when a step leaves the bracket. Stops when |g| is at the rounding
    ``noise`` of the function (no point bisecting further), when the bracket is a few
    ulps wide, or when the Newton step is.
    """
    x = 0.5 * (a + b)
    if ga * sa > 0 and gb * sa < 0:
        xs = a - ga * (b - a) / (gb - ga)
        if a < xs < b:
            x = xs
    for _ in range(200):
        g, dg = _expsum(w, lam, s0, x)
        if g == 0.0 or abs(g) <= noise:
            return x
        if (g > 0) == (sa > 0):
            a = x
        else:
            b = x
        if b - a <= 4 * EPS * max(abs(b), 1e-300):
            return x
        xn = x - g / dg if dg != 0.0 else a - 1.0
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 2 * EPS * abs(x):
            return xn
        x = xn
    return x


@_jit
def _sign(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


@_jit
def first_event(lam, abslam, lam_max, c, CP, S0, absS0D, fixedside, track, side_in, grid, grid_exp, h, horizon):
    """The first event of a mode within ``horizon``: (surface index k or -1, time, side).

    Parameters
    ----------
    lam, abslam : eigenvalues of the mode and their moduli; lam_max: the largest modulus.
    c : coefficients of the start state on the eigenvectors.
    CP, S0, absS0D : the surfaces' rows times P, their values at q* (C q* - D), and
        |S0| + |D| (scales).
    fixedside : the side a stuck term's exit surface starts on (0: none).
    track : the surface's extrema are tracked (its derivative is not watched).
    side_in : the side each surface moves to after the event just passed (NaN: unknown).
    grid, grid_exp : sampling offsets h * (0..N) and exp(grid lam).
    """
    m = CP.shape[0]
    ne = lam.shape[0]
    n_s = grid.shape[0] - 1
    W = np.empty((m, ne), dtype=np.complex128)
    WL = np.empty((m, ne), dtype=np.complex128)
    live = np.empty(m, dtype=np.int64)
    sidel = np.empty(m)
    S0l = np.empty(m)
    size = np.empty(m)
    rate = np.empty(m)
    tracked = np.empty(m, dtype=np.int64)
    on_first = np.zeros(m, dtype=np.bool_)
    n_live = 0
    n_tr = 0
    for k in range(m):
        sz = 0.0
        rt = 0.0
        sw = 0j
        swl = 0j
        swll = 0j
        for j in range(ne):  # g_k(t) = S0_k + Re sum_j w_j exp(lam_j t)
            wkj = CP[k, j] * c[j]
            W[n_live, j] = wkj
            WL[n_live, j] = wkj * lam[j]
            sz += abs(wkj)
            rt += abs(wkj) * abslam[j]
        sz += absS0D[k]
        if rt <= CONSTANT_TOL * sz * lam_max:
            continue  # constant in this mode: never crossed
        for j in range(ne):
            sw += W[n_live, j]
        g0 = sw.real + S0[k]
        if fixedside[k] != 0.0:
            sd = fixedside[k]  # a stuck term starts inside its exit surfaces
        elif not np.isnan(side_in[k]):
            sd = side_in[k]
        elif abs(g0) > SIDE_TOL * sz:
            sd = 1.0 if g0 > 0 else -1.0
        else:
            for j in range(ne):
                swl += WL[n_live, j]
                swll += WL[n_live, j] * lam[j]
            gp = swl.real
            gpp = swll.real
            if gp != 0.0:
                sd = 1.0 if gp > 0 else -1.0
            elif gpp != 0.0:
                sd = 1.0 if gpp > 0 else -1.0
            else:
                continue
        live[n_live] = k
        sidel[n_live] = sd
        S0l[n_live] = S0[k]
        size[n_live] = sz
        rate[n_live] = rt
        if track[k]:
            tracked[n_tr] = n_live
            on_first[n_tr] = abs(g0) <= SIDE_TOL * sz
            n_tr += 1
        n_live += 1
    if n_live == 0:
        return -1, horizon, 0.0
    ncol = n_live + n_tr
    Wm = np.empty((ne, ncol), dtype=np.complex128)  # the live rows, then the tracked ones' derivatives
    for j in range(ne):
        for col in range(n_live):
            Wm[j, col] = W[col, j]
        for jt in range(n_tr):
            Wm[j, n_live + jt] = WL[tracked[jt], j]
    e0 = np.empty(ne, dtype=np.complex128)
    vals = np.empty((n_s + 2, ncol))
    ts = np.empty(n_s + 2)
    dsg = np.empty((n_s + 2, max(n_tr, 1)))
    dprev = np.empty(max(n_tr, 1))
    first_chunk = True
    t0 = 0.0
    while t0 < horizon:
        if t0 + n_s * h >= horizon:
            npt = int((horizon - t0) / h) + 1  # samples strictly below the horizon
            while npt > 1 and t0 + grid[npt - 1] >= horizon:
                npt -= 1
            for i in range(npt):
                ts[i] = t0 + grid[i]
            ts[npt] = horizon
            npt += 1
            for i in range(npt):
                for j in range(ne):
                    e0[j] = cmath.exp(ts[i] * lam[j])
                for col in range(ncol):
                    v = 0j
                    for j in range(ne):
                        v += e0[j] * Wm[j, col]
                    vals[i, col] = v.real
        else:
            npt = n_s + 1
            for i in range(npt):
                ts[i] = t0 + grid[i]
            for j in range(ne):
                e0[j] = cmath.exp(t0 * lam[j]) if t0 != 0.0 else 1.0
            for i in range(npt):
                for col in range(ncol):
                    v = 0j
                    for j in range(ne):
                        v += grid_exp[i, j] * (e0[j] * Wm[j, col])
                    vals[i, col] = v.real
        for i in range(npt):
            for jt in range(n_tr):
                dsg[i, jt] = _sign(vals[i, n_live + jt])
        if first_chunk:
            for jt in range(n_tr):
                if on_first[jt] or dsg[0, jt] == 0:
                    dsg[0, jt] = sidel[tracked[jt]]
            first_chunk = False
        else:
            for jt in range(n_tr):
                dsg[0, jt] = dprev[jt]
        for jt in range(n_tr):
            dprev[jt] = dsg[npt - 1, jt]
        for i in range(1, npt):
            flag = False
            for j in range(n_live):
                if vals[i, j] * sidel[j] + S0l[j] * sidel[j] <= 0:
                    flag = True
                    break
            if not flag:
                for jt in range(n_tr):
                    if dsg[i, jt] != dsg[i - 1, jt]:
                        flag = True
                        break
            if not flag:
                continue
            a = ts[i - 1]
            b = ts[i]
            best_t = 0.0
            best_k = -1
            best_sd = 0.0
            # tracked surfaces first: an untracked one is monotone until the first of their roots
            for jt in range(n_tr):
                j = tracked[jt]
                sd = sidel[j]
                ext_here = dsg[i, jt] != dsg[i - 1, jt]
                crossed = vals[i, j] * sd + S0l[j] * sd <= 0
                if not (ext_here or crossed):
                    continue
                noise = ROOT_NOISE * size[j]
                ga = vals[i - 1, j] + S0l[j]
                gb = vals[i, j] + S0l[j]
                found = False
                tr = 0.0
                if ext_here:
                    d0 = dsg[i - 1, jt]
                    te = _root(WL[j], lam, 0.0, a, b, d0 if d0 != 0 else -dsg[i, jt], vals[i - 1, n_live + jt],
                               vals[i, n_live + jt], ROOT_NOISE * rate[j])
                    ge = _expsum(W[j], lam, S0l[j], te)[0]
                    if ge * sd <= 0:
                        tr = _root(W[j], lam, S0l[j], a, te, sd, ga, ge, noise)
                        found = True
                    elif gb * sd <= 0:
                        tr = _root(W[j], lam, S0l[j], te, b, sd, ge, gb, noise)
                        found = True
                elif gb * sd <= 0:
                    tr = _root(W[j], lam, S0l[j], a, b, sd, ga, gb, noise)
                    found = True
                if found and (best_k < 0 or tr < best_t):
                    best_t, best_k, best_sd = tr, live[j], sd
            tc = best_t if best_k >= 0 else b
            for j in range(n_live):
                if track[live[j]]:
                    continue
                sd = sidel[j]
                gc = vals[i, j] + S0l[j] if tc == b else _expsum(W[j], lam, S0l[j], tc)[0]
                if gc * sd <= 0:
                    tr = _root(W[j], lam, S0l[j], a, tc, sd, vals[i - 1, j] + S0l[j], gc, ROOT_NOISE * size[j])
                    if best_k < 0 or tr < best_t:
                        best_t, best_k, best_sd = tr, live[j], sd
            if best_k >= 0:
                return best_k, best_t, best_sd
        t0 = ts[npt - 1]
    return -1, horizon, 0.0


@_jit
def _coeffs(Pinv, qs, aug, q0):
    ne = Pinv.shape[0]
    n = q0.shape[0]
    c = np.empty(ne, dtype=np.complex128)
    for i in range(ne):
        v = 0j
        for j in range(n):
            v += Pinv[i, j] * (q0[j] - qs[j])
        if aug:
            v += Pinv[i, n]
        c[i] = v
    return c


@_jit
def segment(lam, abslam, lam_max, P, Pinv, qs, aug, fixed, CP, S0, absS0D, fixedside, track, side_in, grid,
            grid_exp, h, q0, horizon, Phi, jacobian, advance, q_out):
    """One affine segment: its first event (k, dt, side) as :func:`first_event` and, if ``advance``,
    the state at the event (or at the horizon) in ``q_out`` and ``Phi`` (in place) times the
    segment's transition matrix when ``jacobian``.

    ``P`` (n, ne), ``Pinv`` (ne, n or n + 1 for an augmented mode), ``qs`` the fixed point
    (0 for an augmented mode), ``fixed`` the states held fixed in the mode.
    """
    n = q0.shape[0]
    ne = lam.shape[0]
    c = _coeffs(Pinv, qs, aug, q0)
    k, t, side = first_event(lam, abslam, lam_max, c, CP, S0, absS0D, fixedside, track, side_in, grid,
                             grid_exp, h, horizon)
    if advance:
        e = np.empty(ne, dtype=np.complex128)
        for j in range(ne):
            e[j] = cmath.exp(lam[j] * t)
        for i in range(n):
            if fixed[i]:
                q_out[i] = q0[i]
                continue
            v = 0j
            for j in range(ne):
                v += P[i, j] * (c[j] * e[j])
            q_out[i] = qs[i] + v.real
        if jacobian:
            T = np.empty((n, n))
            for i in range(n):
                for j2 in range(n):
                    if fixed[i]:
                        T[i, j2] = 1.0 if i == j2 else 0.0
                        continue
                    v = 0j
                    for j in range(ne):
                        v += (P[i, j] * e[j]) * Pinv[j, j2]
                    T[i, j2] = v.real
            Pn = T @ Phi if n > 0 else T
            for i in range(n):
                for j2 in range(n):
                    Phi[i, j2] = Pn[i, j2]
    return k, t, side


@_jit
def saltate(Phi, fm, fp, c):
    """Phi <- S Phi (in place) with the saltation matrix S = I + (f+ - f-) c^T / (c^T f-)."""
    n = Phi.shape[0]
    s = 0.0
    for j in range(n):
        s += c[j] * fm[j]
    cPhi = np.zeros(n)
    for i in range(n):
        for j in range(n):
            cPhi[j] += c[i] * Phi[i, j]
    for i in range(n):
        d = (fp[i] - fm[i]) / s
        for j in range(n):
            Phi[i, j] += d * cPhi[j]


@_jit
def _e1(z):
    """(exp(z) - 1) / z, by its series near 0."""
    if abs(z) < 1e-3:
        return 1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0)))
    return (cmath.exp(z) - 1.0) / z


@_jit
def speed_step(lam, P, Pinv, qs, aug, fixed, q0, s0, Ap, bp, t):
    """s(t) of the variational equation s' = A s + Ap x(t) + bp, s(0) = s0, over one affine segment.

    In the eigenbasis (``y = P^-1 s``; an augmented mode's ``[s; 0]``) it reads
    ``y' = Lambda y + g0 + G exp(Lambda t) c`` with ``G = P^-1 Ap P``, ``g0 = P^-1 (Ap q* + bp)``
    and ``c`` the coefficients of q0, so
    ``y_i(t) = e^(l_i t) y_i(0) + g0_i t E1(l_i t) + sum_j G_ij c_j t e^(l_i t) E1((l_j - l_i) t)``
    with ``E1(z) = (e^z - 1)/z`` (exact, and without cancellation for close eigenvalues).
    """
    n = q0.shape[0]
    ne = lam.shape[0]
    c = _coeffs(Pinv, qs, aug, q0)
    v = np.empty(n)  # Ap q* + bp
    for i in range(n):
        acc = bp[i]
        for k in range(n):
            acc += Ap[i, k] * qs[k]
        v[i] = acc
    ApP = np.zeros((n, ne), dtype=np.complex128)
    for i in range(n):
        for j in range(ne):
            acc = 0j
            for k in range(n):
                acc += Ap[i, k] * P[k, j]
            ApP[i, j] = acc
    y = np.empty(ne, dtype=np.complex128)
    for i in range(ne):
        y0 = 0j
        g0 = 0j
        for k in range(n):
            y0 += Pinv[i, k] * s0[k]
            g0 += Pinv[i, k] * v[k]
        ei = cmath.exp(lam[i] * t)
        acc = ei * y0 + g0 * t * _e1(lam[i] * t)
        for j in range(ne):
            Gij = 0j
            for k in range(n):
                Gij += Pinv[i, k] * ApP[k, j]
            if Gij != 0:
                acc += Gij * c[j] * t * ei * _e1((lam[j] - lam[i]) * t)
        y[i] = acc
    s = np.empty(n)
    for i in range(n):
        if fixed[i]:
            s[i] = s0[i]
            continue
        acc = 0j
        for j in range(ne):
            acc += P[i, j] * y[j]
        s[i] = acc.real
    return s


#: :func:`drive`'s return status: at ``t_end`` (DONE; DONE_STUCK in a stuck mode, whose start state is in
#: ``q_start`` for the at-rest test); stopped on an event kind of ``stop_mask`` or at ``max_events``
#: (STOPPED); the switching of a pending event is not tabulated yet (MISS: ``q`` is the state at the
#: event, before it); the current mode is not closed-form (PYSEG: a defective mode, or one without
#: surfaces); the event or segment buffers are full (FULL); the current mode lacks its speed
#: derivative data (NEED_DSPEED). Every status but DONE and STOPPED is resumed by the caller.
DONE, DONE_STUCK, STOPPED, MISS, PYSEG, FULL, NEED_DSPEED = range(7)


@_jit
def _outcome(rule, tau, tau0, level, s_new, gate, unit, A, b, c, q):
    """The discrete outcome of an event on a surface, the one input of its switching besides
    (mode, surface, side): a Coulomb state through 0 (rule 1, the sgn of Eq. (56) at q_1 = 0, with
    sticking) reverses (0) if the static force ``T = tau . q + tau0`` pushes past the level in the new
    direction, sticks (1) if ``|T| <= level``, else grazes (2); a freeplay edge (rule 2, the gate of
    Eq. (99): friction off inside the band) encodes the signs of the Coulomb states it gates; an
    extremum of the output (rule 3) the sign of its second derivative, the rate of the surface
    (0: +, 1: -, 2: 0)."""
    if rule == 1:
        T = np.dot(tau, q) + tau0
        if s_new * T > level:
            return 0
        if abs(T) <= level:
            return 1
        return 2
    if rule == 2:
        code = 0
        mult = 1
        for g in range(gate.shape[0]):
            j = gate[g]
            if j < 0:
                break
            x = q[j]
            code += mult * (2 if x > 0 else (0 if x < 0 else 1))
            mult *= 3
        return code
    if rule == 3:
        f = A @ q + b
        acc = f[unit] if unit >= 0 else np.dot(c, f)  # g' of the surface g = c . q - d = the output's rate
        return 0 if acc > 0 else (1 if acc < 0 else 2)
    return 0


@_jit
def drive(m_flags, m_ints, m_reals, m_lam, m_abslam, m_P, m_Pinv, m_vecs, m_fixed, m_grid, m_gexp, m_mats, m_CP,
          m_surf, m_surf_flags, m_surf_ints, m_surf_vecs, m_rgate,
          tr_id, tr_target, tr_kind, tr_snap, tr_side,
          mode, q, t, t_end, Phi, jac, sv, want_sv, side_cur, pend_k, pend_side, pend_code,
          stop_mask, n_before, max_events, ev_t, ev_q, ev_tr, rec, seg_t, seg_m, seg_q, q_start):
    """The event-driven loop of the exact flow over the closed-form modes of a table (``m_*``: one row
    per mode; ``tr_*``: the switchings met so far, ``tr_id[mode, surface, side > 0, outcome]``).

    From ``q`` at time ``t`` in ``mode`` (``side_cur``: the sides after the last event, NaN
    unknown; ``pend_k >= 0``: first apply that pending event), segment after segment
    (:func:`segment`), with the speed derivative (:func:`speed_step`, and its jump at each switching)
    if ``want_sv``; at each event the outcome (:func:`_outcome`), the tabulated switching (the exact
    surface value of a unit surface, the saltation (:func:`saltate`), the record in ``ev_*``) until
    ``t_end``, a stop or a status the caller resolves. ``q``, ``Phi``, ``sv``, ``side_cur`` are updated
    in place. Returns (status, mode, t, events recorded, segments recorded, k, side, outcome, last switching).

    The row arrays of one shape and dtype come as one array, a row each (``flow._DRIVE_PACKS``: fewer
    arguments to unbox per call); here they are the ``m_*`` arrays again (C-contiguous views).
    """
    m_py, m_aug, m_stuck, m_hassv = m_flags[0], m_flags[1], m_flags[2], m_flags[3]
    m_ne, m_ms = m_ints[0], m_ints[1]
    m_lammax, m_h = m_reals[0], m_reals[1]
    m_qs, m_b, m_bp = m_vecs[0], m_vecs[1], m_vecs[2]
    m_A, m_Ap = m_mats[0], m_mats[1]
    m_S0, m_absS0D, m_fixside, m_rtau0, m_rlevel, m_rs = m_surf[0], m_surf[1], m_surf[2], m_surf[3], m_surf[4], m_surf[5]
    m_track, m_hasdc = m_surf_flags[0], m_surf_flags[1]
    m_rule, m_runit = m_surf_ints[0], m_surf_ints[1]
    m_C, m_rtau, m_dcq = m_surf_vecs[0], m_surf_vecs[1], m_surf_vecs[2]
    n = q.shape[0]
    advance = n >= 0  # True, as a computed bool: segment's one specialization with segment_row's (not a literal)
    n_ev = 0
    n_seg = 0
    k = pend_k
    side = pend_side
    code = pend_code
    last = -1
    while True:
        if k < 0:
            if not (t < t_end):
                return DONE, mode, t, n_ev, n_seg, -1, 0.0, 0, last
            if m_py[mode]:
                return PYSEG, mode, t, n_ev, n_seg, -1, 0.0, 0, last
            if want_sv and not m_hassv[mode]:
                return NEED_DSPEED, mode, t, n_ev, n_seg, -1, 0.0, 0, last
            if n_ev >= ev_t.shape[0] or (rec and n_seg >= seg_t.shape[0]):
                return FULL, mode, t, n_ev, n_seg, -1, 0.0, 0, last
            if rec:
                seg_t[n_seg] = t
                seg_m[n_seg] = mode
                for r in range(n):
                    seg_q[n_seg, r] = q[r]
                n_seg += 1
            ne = m_ne[mode]
            ms = m_ms[mode]
            q_new = np.empty(n)
            horizon = t_end - t
            kk, dt, sd = segment(m_lam[mode, :ne], m_abslam[mode, :ne], m_lammax[mode], m_P[mode, :, :ne],
                                 m_Pinv[mode, :ne, :], m_qs[mode], m_aug[mode], m_fixed[mode], m_CP[mode, :ms, :ne],
                                 m_S0[mode, :ms], m_absS0D[mode, :ms], m_fixside[mode, :ms], m_track[mode, :ms],
                                 side_cur[:ms], m_grid[mode], m_gexp[mode, :, :ne], m_h[mode], q, horizon, Phi, jac,
                                 advance, q_new)
            if want_sv:
                s_new = speed_step(m_lam[mode, :ne], m_P[mode, :, :ne], m_Pinv[mode, :ne, :], m_qs[mode], m_aug[mode],
                                   m_fixed[mode], q, sv, m_Ap[mode], m_bp[mode], horizon if kk < 0 else dt)
                for r in range(n):
                    sv[r] = s_new[r]
            if kk < 0:
                for r in range(n):
                    q_start[r] = q[r]
                    q[r] = q_new[r]
                return DONE_STUCK if m_stuck[mode] else DONE, mode, t_end, n_ev, n_seg, -1, 0.0, 0, last
            t += dt
            for r in range(n):
                q[r] = q_new[r]
            k = kk
            side = sd
            code = _outcome(m_rule[mode, k], m_rtau[mode, k], m_rtau0[mode, k], m_rlevel[mode, k], m_rs[mode, k],
                            m_rgate[mode, k], m_runit[mode, k], m_A[mode], m_b[mode], m_C[mode, k], q)
        tid = tr_id[mode, k, 1 if side > 0 else 0, code]
        if tid < 0:
            return MISS, mode, t, n_ev, n_seg, k, side, code, last
        target = tr_target[tid]
        u = tr_snap[tid]
        if u >= 0:
            q[u] = 0.0
        if target != mode and (jac or want_sv):
            fm = m_A[mode] @ q + m_b[mode]
            fp = m_A[target] @ q + m_b[target]
            c = m_C[mode, k]
            if jac:
                saltate(Phi, fm, fp, c)
            if want_sv:
                num = np.dot(c, sv)
                if m_hasdc[mode, k]:
                    num += np.dot(m_dcq[mode, k], q)
                s_new = sv + (fp - fm) * (num / np.dot(c, fm))
                for r in range(n):
                    sv[r] = s_new[r]
        ev_t[n_ev] = t
        for r in range(n):
            ev_q[n_ev, r] = q[r]
        ev_tr[n_ev] = tid
        n_ev += 1
        for r in range(side_cur.shape[0]):
            side_cur[r] = tr_side[tid, r]
        mode = target
        k = -1
        last = tid
        if stop_mask[tr_kind[tid]] or n_before + n_ev >= max_events:
            return STOPPED, mode, t, n_ev, n_seg, -1, 0.0, 0, last


@_jit
def segment_row(m_py, m_ne, m_lam, m_abslam, m_lammax, m_P, m_Pinv, m_qs, m_aug, m_fixed, m_h, m_grid, m_gexp,
                m_A, m_b, m_ms, m_CP, m_S0, m_absS0D, m_fixside, m_track, m_C, m_stuck, i, side_in, q0, horizon,
                Phi, jacobian, advance, q_out):
    """:func:`segment` on the mode in row i of :func:`drive`'s table (the driver's own types: one
    compiled specialization of the segment arithmetic serves both)."""
    ne = m_ne[i]
    ms = m_ms[i]
    return segment(m_lam[i, :ne], m_abslam[i, :ne], m_lammax[i], m_P[i, :, :ne], m_Pinv[i, :ne, :], m_qs[i], m_aug[i],
                   m_fixed[i], m_CP[i, :ms, :ne], m_S0[i, :ms], m_absS0D[i, :ms], m_fixside[i, :ms], m_track[i, :ms],
                   side_in[:ms], m_grid[i], m_gexp[i, :, :ne], m_h[i], q0, horizon, Phi, jacobian, advance, q_out)


@_jit
def speed_step_row(m_ne, m_lam, m_P, m_Pinv, m_qs, m_aug, m_fixed, m_Ap, m_bp, i, q0, s0, t):
    """:func:`speed_step` on the mode in row i of :func:`drive`'s table."""
    ne = m_ne[i]
    return speed_step(m_lam[i, :ne], m_P[i, :, :ne], m_Pinv[i, :ne, :], m_qs[i], m_aug[i], m_fixed[i], q0, s0, m_Ap[i],
                      m_bp[i], t)


@_jit
def fill_row(m_py, m_ne, m_lam, m_abslam, m_lammax, m_P, m_Pinv, m_qs, m_aug, m_fixed, m_h, m_grid, m_gexp,
             m_A, m_b, m_ms, m_CP, m_S0, m_absS0D, m_fixside, m_track, m_C, m_stuck, i,
             lam, abslam, lam_max, P, Pinv, qs, aug, fixed, h, grid, gexp, A, b, CP, S0, absS0D, fixside, track, C,
             stuck):
    """Copy one mode's closed form, field and surfaces into row i of :func:`drive`'s table (no arithmetic;
    plain loops, which numba compiles much faster than slice assignments)."""
    ne = lam.shape[0]
    ms = CP.shape[0]
    n = qs.shape[0]
    m_py[i] = False
    m_ne[i] = ne
    m_lammax[i] = lam_max
    m_aug[i] = aug
    m_h[i] = h
    m_ms[i] = ms
    m_stuck[i] = stuck
    for j in range(ne):
        m_lam[i, j] = lam[j]
        m_abslam[i, j] = abslam[j]
        for r in range(Pinv.shape[1]):
            m_Pinv[i, j, r] = Pinv[j, r]
        for g in range(grid.shape[0]):
            m_gexp[i, g, j] = gexp[g, j]
    for r in range(n):
        m_qs[i, r] = qs[r]
        m_fixed[i, r] = fixed[r]
        m_b[i, r] = b[r]
        for j in range(ne):
            m_P[i, r, j] = P[r, j]
        for j in range(n):
            m_A[i, r, j] = A[r, j]
    for g in range(grid.shape[0]):
        m_grid[i, g] = grid[g]
    for k in range(ms):
        m_S0[i, k] = S0[k]
        m_absS0D[i, k] = absS0D[k]
        m_fixside[i, k] = fixside[k]
        m_track[i, k] = track[k]
        for j in range(ne):
            m_CP[i, k, j] = CP[k, j]
        for r in range(n):
            m_C[i, k, r] = C[k, r]


def _numpy_solve(M, rhs):
    """(numpy.linalg.solve(M, rhs), 0), or (rhs, 1) where M is singular: :func:`lapack_solve` as plain Python."""
    try:
        return np.linalg.solve(M, rhs), 0
    except np.linalg.LinAlgError:
        return rhs.copy(), 1


if COMPILED:
    import llvmlite.binding as _llvm
    from numba.core import types as _types
    from numba.extending import get_cython_function_address as _cython_address

    # LAPACK's dgesv (scipy's, the one numba's np.linalg.solve calls) by name: a call numba compiles in
    # well under a second and caches, where np.linalg.solve in compiled code costs ~5 s of compiling
    _llvm.add_symbol("shimmylib_dgesv", _cython_address("scipy.linalg.cython_lapack", "dgesv"))
    _dgesv = _types.ExternalFunction("shimmylib_dgesv", _types.void(*([_types.voidptr] * 8)))

    @_jit
    def lapack_solve(M, rhs):
        """(x, info) of M x = rhs by LAPACK's dgesv (n x n, one right-hand side): numpy's solve bit for bit
        (the same routine); info > 0: M is singular (x undefined)."""
        n = M.shape[0]
        a = np.empty((n, n))  # M in Fortran order
        for i in range(n):
            for j in range(n):
                a[j, i] = M[i, j]
        x = rhs.copy()
        ints = np.empty(3, dtype=np.int32)  # n (also nrhs's lda and ldb), nrhs, info
        ints[0] = n
        ints[1] = 1
        ints[2] = 0
        ipiv = np.empty(n, dtype=np.int32)
        _dgesv(ints[0:].ctypes, ints[1:].ctypes, a.ctypes, ints[0:].ctypes, ipiv.ctypes, x.ctypes, ints[0:].ctypes,
               ints[2:].ctypes)
        return x, ints[2]
else:
    lapack_solve = _numpy_solve


@_jit
def newton_tail(q, q0, Phi, A, b, have_f, idx, consts, x, shape, S, out):
    """The shooting residual and its Newton step from one propagation (:mod:`shimmylib.exact.section`).

    From the final state ``q`` (in the mode of field ``A q + b``) and state transition matrix
    ``Phi`` of the propagation of ``q0`` over tau, with x = (the states ``others = idx[1:]`` of q0,
    tau) and ``consts = (sign, gain, omega_lin, sp)``: ``R = q + sign q0``,
    ``J = [Phi[:, others] + sign I, f]`` with ``f = A q + b`` (or given in ``out[0]``, ``have_f``);
    the scales ``c = max(|x[ip] gain| / omega_lin * shape, 1e-300)`` (``ip = idx[0]``, the pivot's
    position), ``v = R / c``; Newton's variable scaling ``D`` (each unknown's size on the linear
    mode, and |tau|; ``sp`` the pivot's shape) and the damped Newton step
    ``dz = solve((J / c) D, -v)`` scaled to at most 0.5. The operations (and so the rounding) are
    those of the numpy expressions they replace, NaN propagation included.
    Returns (max |v|, |v|_2, status): 0, 1 (the solve's matrix is singular; dz undefined), 2 (it is
    not finite: the caller solves; dz undefined). Outputs: ``S`` (n + 3, n) holds J, R, c, v;
    ``out`` (4, n) holds f, D, dz and dz * D (the full Newton step's change of x).
    """
    n = q.shape[0]
    ip = idx[0]
    others = idx[1:]
    sign, gain, omega_lin, sp = consts[0], consts[1], consts[2], consts[3]
    J, R, c, v = S[:n], S[n], S[n + 1], S[n + 2]
    f, D, dz, dzD = out[0], out[1], out[2], out[3]
    if not have_f:
        fv = A @ q
        for i in range(n):
            f[i] = fv[i] + b[i]
    for i in range(n):
        R[i] = q[i] + sign * q0[i]
    for i in range(n):
        for j in range(n - 1):
            J[i, j] = Phi[i, others[j]]
        J[i, n - 1] = f[i]
    for j in range(n - 1):
        J[others[j], j] += sign
    amp = abs(x[ip] * gain) / omega_lin
    rn = 0.0
    for i in range(n):
        s = amp * shape[i]
        c[i] = s if (s >= 1e-300 or s != s) else 1e-300  # np.maximum(s, 1e-300)
        v[i] = R[i] / c[i]
        a = abs(v[i])
        if a > rn or a != a:  # np.max, NaN first
            if rn == rn:
                rn = a
    r2 = np.sqrt(np.dot(v, v))
    w = abs(x[ip])
    for p in range(n - 1):
        if p == ip:
            D[p] = w
        else:
            s = w * shape[others[p]] / sp
            D[p] = 1e-300 if 1e-300 > s else s  # Python's max(s, 1e-300)
    D[n - 1] = abs(x[n - 1])
    M = np.empty((n, n))
    rhs = np.empty(n)
    finite = True
    for i in range(n):
        rhs[i] = -v[i]
        if not np.isfinite(rhs[i]):
            finite = False
        for j in range(n):
            M[i, j] = (J[i, j] / c[i]) * D[j]
            if not np.isfinite(M[i, j]):
                finite = False
    if not finite:
        return rn, r2, 2
    d, info = lapack_solve(M, rhs)
    if info != 0:  # singular
        return rn, r2, 1
    m = 0.0
    for i in range(n):
        a = abs(d[i])
        if a > m or a != a:
            if m == m:
                m = a
    m = 1e-300 if 1e-300 > m else m  # Python's max(m, 1e-300)
    fac = 0.5 / m
    fac = fac if fac < 1.0 else 1.0  # Python's min(1.0, fac)
    for i in range(n):
        dz[i] = d[i] * fac
        dzD[i] = dz[i] * D[i]
    return rn, r2, 0



@_jit
def fill_rows(m_flags, m_ints, m_reals, m_lam, m_abslam, m_P, m_Pinv, m_vecs, m_fixed, m_grid, m_gexp, m_mats, m_CP,
              m_surf, m_surf_flags, m_surf_ints, m_surf_vecs, m_rgate,
              tr_id, tr_target, tr_kind, tr_snap, tr_side,
              rows, template, pattern, lam, abslam, lam_max, P, Pinv, h, grid, gexp, A, qs, CP, S0, absS0D,
              rtau, rtau0, sw_ints, sw_side, n_tr):
    """New rows ``rows`` of modes off the sticking at a new speed, as their rows ``template`` at another
    speed (what does not depend on the speed: b, the surfaces, the outcome rules) with this speed's
    spring patterns' eigendecompositions (row r: pattern ``pattern[r]``'s lam, P, P^-1, h, grid, A), q*,
    surface products and static forces (``rtau``, ``rtau0``; zero off rule 1); then the switchings
    between them (switching e: from ``rows[sw_from[e]]`` on surface ``sw_k[e]`` to ``rows[sw_to[e]]``)
    as new switchings from ``n_tr`` on. The table's row arrays come as :func:`drive` takes them; the
    switchings' integers as the rows of ``sw_ints`` (from, k, side, outcome, to, kind, snap)."""
    m_py, m_aug, m_stuck = m_flags[0], m_flags[1], m_flags[2]
    m_ne, m_ms = m_ints[0], m_ints[1]
    m_lammax, m_h = m_reals[0], m_reals[1]
    m_qs, m_b = m_vecs[0], m_vecs[1]
    m_A = m_mats[0]
    m_S0, m_absS0D, m_fixside, m_rtau0, m_rlevel, m_rs = m_surf[0], m_surf[1], m_surf[2], m_surf[3], m_surf[4], m_surf[5]
    m_track = m_surf_flags[0]
    m_rule, m_runit = m_surf_ints[0], m_surf_ints[1]
    m_C, m_rtau = m_surf_vecs[0], m_surf_vecs[1]
    sw_from, sw_k, sw_s, sw_code, sw_to, sw_kind, sw_snap = (sw_ints[0], sw_ints[1], sw_ints[2], sw_ints[3], sw_ints[4],
                                                             sw_ints[5], sw_ints[6])
    n = qs.shape[1]
    S = m_S0.shape[1]
    for r in range(rows.shape[0]):
        i = rows[r]
        t = template[r]
        p = pattern[r]
        m = m_ms[t]
        fill_row(m_py, m_ne, m_lam, m_abslam, m_lammax, m_P, m_Pinv, m_qs, m_aug, m_fixed, m_h, m_grid, m_gexp,
                 m_A, m_b, m_ms, m_CP, m_S0, m_absS0D, m_fixside, m_track, m_C, m_stuck, i,
                 lam[p], abslam[p], lam_max[p], P[p], Pinv[p], qs[r], False, m_fixed[t], h[p], grid[p], gexp[p],
                 A[p], m_b[t], CP[r, :m], S0[r, :m], absS0D[r, :m], m_fixside[t, :m], m_track[t, :m], m_C[t, :m],
                 False)
        for k in range(S):
            m_rule[i, k] = m_rule[t, k]
            m_rtau0[i, k] = rtau0[r, k]
            m_rlevel[i, k] = m_rlevel[t, k]
            m_rs[i, k] = m_rs[t, k]
            m_runit[i, k] = m_runit[t, k]
            for j in range(n):
                m_rtau[i, k, j] = rtau[r, k, j]
            for g in range(m_rgate.shape[2]):
                m_rgate[i, k, g] = m_rgate[t, k, g]
    for e in range(sw_from.shape[0]):
        tt = n_tr + e
        tr_target[tt] = rows[sw_to[e]]
        tr_kind[tt] = sw_kind[e]
        tr_snap[tt] = sw_snap[e]
        for k in range(S):
            tr_side[tt, k] = sw_side[e, k]
        tr_id[rows[sw_from[e]], sw_k[e], sw_s[e], sw_code[e]] = tt


@_jit
def stuck_split(X, free, tol):
    """The solution X = [derivatives of the free states; friction forces] of
    :func:`shimmylib.exact.flow.stuck_field`, its rounding (entries below ``tol`` times their column's
    largest) set to 0, as (A, b, tau, tau0): the field's rows of the free states and the static forces."""
    n = X.shape[0]
    nf = free.shape[0]
    for c in range(n + 1):
        big = 0.0
        for r in range(n):
            big = max(big, abs(X[r, c]))
        lim = tol * big
        for r in range(n):
            if abs(X[r, c]) <= lim:
                X[r, c] = 0.0
    A = np.zeros((n, n))
    b = np.zeros(n)
    tau = np.empty((n - nf, n))
    tau0 = np.empty(n - nf)
    for r in range(nf):
        for c in range(n):
            A[free[r], c] = -X[r, c]
        b[free[r]] = X[r, n]
    for k in range(n - nf):
        for c in range(n):
            tau[k, c] = X[nf + k, c]
        tau0[k] = -X[nf + k, n]
    return A, b, tau, tau0



_KERNELS = ("_expsum", "_root", "_sign", "first_event", "_coeffs", "segment", "saltate", "_e1", "speed_step",
            "_outcome", "drive", "fill_row", "fill_rows", "stuck_split", "segment_row", "speed_step_row", "newton_tail",
            "lapack_solve")


@contextlib.contextmanager
def interpreted():
    """Run the kernel as plain Python (the source of the compiled functions) inside the block.

    For the bench's same-process comparison of the compiled and the interpreted kernel, and
    to check that both give the same numbers; a no-op without numba.
    """
    if not COMPILED:
        yield
        return
    mod = sys.modules[__name__]
    users = [mod] + [m for m in (sys.modules.get("shimmylib.exact.flow"),) if m is not None]
    saved = [(m, name, getattr(m, name)) for m in users for name in _KERNELS if hasattr(m, name)]
    try:
        for m, name, f in saved:
            setattr(m, name, _numpy_solve if name == "lapack_solve" else getattr(f, "py_func", f))
        yield
    finally:
        for m, name, f in saved:
            setattr(m, name, f)


def warm():
    """Compile (or load from numba's cache) every kernel function now, with its one signature.

    A cold compile takes about 21 s (2-core machine); run this once before starting parallel
    workers (``python -c "import shimmylib.exact.kernel as k; k.warm()"``) so that they load
    the cache (about 0.4 s each) instead of each compiling the same code.
    """
    n = 2
    q = np.array([1.0, 0.0])
    saltate(np.eye(n), q, q + 1.0, q)
    # Newton's tail of the shooting residual (shimmylib.exact.section), with the types it is called with
    n = 3
    newton_tail(np.ones(n), np.zeros(n), np.eye(n), np.eye(n), np.zeros(n), False, np.arange(n), np.ones(4), np.ones(n),
                np.ones(n), np.empty((n + 3, n)), np.empty((4, n)))
    # the driver and its table with the types the flow passes them: one period of a stick-slip cycle
    from . import flow

    flow.warm_driver()
