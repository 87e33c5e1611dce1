"""Our interpretation of the paper's integrator (Sec. V names "a variable-step Runge-Kutta
algorithm and a time step" of 1.0e-5 s): classical RK4 with the fixed step, the nonsmooth
terms evaluated at every stage as a naive integrator does (``sgn(0) = 0``, Eq. 99; the
clipped freeplay moment, Eq. 102).

It reads the same mode data as the exact flow (one definition of the force): at each stage
every term's mode is read off the stage state and the field is that mode's affine
``A q + b`` (:meth:`shimmylib.exact.flow.PiecewiseAffineFlow.mode_data`). The step loop
(:func:`_rk4_steps`) is compiled by numba (``cache=True``, as the exact flow's kernel; plain
Python where numba is absent, with the same numbers): the terms are given to it as tables
(kind, state, half width, gate), the modes' fields as a table filled on first sight (the
loop returns at a stage whose mode has no field yet; the caller reads it off the flow and
the loop resumes at that step). Each field row is summed left to right over its nonzero
coefficients, then ``b``, as the hand-written ``a0 * x0 + a1 * x1 + ... + b`` would be. It
exists to reproduce the paper's numbers, not to be accurate.
"""

import numpy as np

from ..errors import ShimmyInputError
from ..system.nonlinearities import CoulombFriction, FreeplaySpring
from ..system.system import as_system

__all__ = ["PAPER_TIME_STEP", "rk4_paper", "paper_events", "sampled_extrema", "RATE_ZERO", "BAND"]

#: The paper's integration step, Delta t = 1.0e-5 s (Sec. V).
PAPER_TIME_STEP = 1.0e-5
#: Paper-method event kinds: the output's rate changes sign between steps; a band edge is crossed.
RATE_ZERO, BAND = "rate_zero", "band"


def sampled_extrema(x):
    """Indices of the sampled extrema of a sequence (peak detection of the paper method)."""
    x = np.asarray(x)
    return np.flatnonzero(((x[1:-1] >= x[:-2]) & (x[1:-1] > x[2:]))
                          | ((x[1:-1] <= x[:-2]) & (x[1:-1] < x[2:]))) + 1


try:  # numba is a dependency; without it the loop runs as plain Python (same numbers, slower)
    import numba

    _jit = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover
    def _jit(f):
        return f

#: Term kinds of the step loop's tables.
_FREEPLAY, _COULOMB = 0, 1
#: Status of :func:`_rk4_steps`: every step done; the event buffer is full (at step k, not taken).
_DONE, _FULL = -1, -2


@_jit
def _modes_at(s, kinds, states, halves, gate_states, gate_halves):
    """The mode index of stage state ``s``: sum of 3**i (m_i + 1), m_i in {-1, 0, 1} (sgn(0) = 0).

    Freeplay term i: +1 above its band, -1 below, 0 inside (Eq. 102); Coulomb term i: the sign of
    its rate, 0 while its gate's state is strictly inside the gate's band (Eq. 99).
    """
    index = 0
    w = 1
    for i in range(kinds.shape[0]):
        x = s[states[i]]
        if kinds[i] == _FREEPLAY:
            h = halves[i]
            m = 1 if x > h else (-1 if x < -h else 0)
        else:
            m = 1 if x > 0.0 else (-1 if x < 0.0 else 0)
            g = gate_states[i]
            if g >= 0:
                gh = gate_halves[i]
                if -gh < s[g] < gh:
                    m = 0
        index += w * (m + 1)
        w *= 3
    return index


@_jit
def _field(A, b, m, s, k):
    """k = A[m] s + b[m], each row summed left to right over its nonzero coefficients, then b."""
    n = s.shape[0]
    for i in range(n):
        acc = 0.0
        first = True
        for j in range(n):
            a = A[m, i, j]
            if a != 0.0:
                if first:
                    acc = a * s[j]
                    first = False
                else:
                    acc = acc + a * s[j]
        if b[m, i] != 0.0:
            acc = b[m, i] if first else acc + b[m, i]
        k[i] = acc


@_jit
def _rk4_steps(x, k0, n_steps, dt, record_every, kinds, states, halves, gate_states, gate_halves, peak,
               edge_states, edge_levels, A, b, have, rec_t, rec_q, n_rec, ev_step, ev_kind, ev_f0, ev_f1, n_ev):
    """RK4 steps k0 .. n_steps from ``x`` (updated in place), recording every ``record_every``-th
    state and the sign changes between steps (the peak rate; each band edge, +h then -h).

    Returns (k, n_rec, n_ev, status): status is the index of a mode without a field (``have``
    False) met in step k, :data:`_FULL` when the event buffer cannot hold step k's events, or
    :data:`_DONE`; ``x`` is then the state before step k.
    """
    n = x.shape[0]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    s = np.empty(n)
    nx = np.empty(n)
    per_step = (1 if peak >= 0 else 0) + edge_states.shape[0]
    for k in range(k0, n_steps + 1):
        if n_ev + per_step > ev_step.shape[0]:
            return k, n_rec, n_ev, _FULL
        m = _modes_at(x, kinds, states, halves, gate_states, gate_halves)
        if not have[m]:
            return k, n_rec, n_ev, m
        _field(A, b, m, x, k1)
        for j in range(n):
            s[j] = x[j] + h2 * k1[j]
        m = _modes_at(s, kinds, states, halves, gate_states, gate_halves)
        if not have[m]:
            return k, n_rec, n_ev, m
        _field(A, b, m, s, k2)
        for j in range(n):
            s[j] = x[j] + h2 * k2[j]
        m = _modes_at(s, kinds, states, halves, gate_states, gate_halves)
        if not have[m]:
            return k, n_rec, n_ev, m
        _field(A, b, m, s, k3)
        for j in range(n):
            s[j] = x[j] + dt * k3[j]
        m = _modes_at(s, kinds, states, halves, gate_states, gate_halves)
        if not have[m]:
            return k, n_rec, n_ev, m
        _field(A, b, m, s, k4)
        for j in range(n):
            nx[j] = x[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        if peak >= 0:
            if (nx[peak] > 0) != (x[peak] > 0) and x[peak] != 0.0:
                ev_step[n_ev] = k
                ev_kind[n_ev] = 0
                ev_f0[n_ev] = x[peak]
                ev_f1[n_ev] = nx[peak]
                n_ev += 1
        for e in range(edge_states.shape[0]):
            st = edge_states[e]
            lev = edge_levels[e]
            if (nx[st] > lev) != (x[st] > lev):
                ev_step[n_ev] = k
                ev_kind[n_ev] = 1
                ev_f0[n_ev] = x[st] - lev
                ev_f1[n_ev] = nx[st] - lev
                n_ev += 1
        for j in range(n):
            x[j] = nx[j]
        if k % record_every == 0 or k == n_steps:
            rec_t[n_rec] = k * dt
            for j in range(n):
                rec_q[n_rec, j] = x[j]
            n_rec += 1
    return n_steps + 1, n_rec, n_ev, _DONE


_CACHE = {}


def _tables(flow):
    """The step loop's tables of a flow (cached per system and speed; the field table is filled
    on first sight of each mode and kept)."""
    key = (flow.system, flow.speed)
    tab = _CACHE.get(key)
    if tab is not None:
        return tab
    n, terms = flow.n, flow.terms
    nt = len(terms)
    kinds = np.zeros(nt, dtype=np.int64)
    states = np.zeros(nt, dtype=np.int64)
    halves = np.zeros(nt)
    gate_states = np.full(nt, -1, dtype=np.int64)
    gate_halves = np.zeros(nt)
    for i, t in enumerate(terms):
        if isinstance(t, FreeplaySpring):
            kinds[i], halves[i] = _FREEPLAY, float(t.half_width)
        elif isinstance(t, CoulombFriction):
            kinds[i] = _COULOMB
            g = flow.gate.get(i)
            if g is not None:
                gate_states[i], gate_halves[i] = terms[g].state, float(terms[g].half_width)
        else:
            raise ShimmyInputError(f"method: the paper integrator has no rule for a {t.kind} term")
        states[i] = t.state
    # the rate whose sign change is an extremum of the output (theta_dot for Appendix A)
    md0 = flow.mode_data(tuple(0 for _ in terms))
    peak = next((s.unit for s in md0.surfaces if s.unit is not None and s.d == 0.0
                 and any(tg[0] == "peak" for tg in s.tags)), None)
    edges = [(terms[j].state, lev) for j in flow.freeplay for lev in (float(terms[j].half_width),
                                                                      -float(terms[j].half_width))]
    n_modes = 3 ** nt
    tab = {
        "terms": (kinds, states, halves, gate_states, gate_halves),
        "peak": -1 if peak is None else int(peak),
        "edge_states": np.array([e[0] for e in edges], dtype=np.int64),
        "edge_levels": np.array([e[1] for e in edges], dtype=float),
        "A": np.zeros((n_modes, n, n)), "b": np.zeros((n_modes, n)), "have": np.zeros(n_modes, dtype=np.bool_),
        "n": n, "n_terms": nt,
    }
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = tab
    return tab


def _fill(flow, tab, index):
    """Read mode ``index``'s field A q + b off the flow into the table."""
    mode, r = [], index
    for _ in range(tab["n_terms"]):
        mode.append(r % 3 - 1)
        r //= 3
    md = flow.mode_data(tuple(mode))
    tab["A"][index] = md.A
    tab["b"][index] = md.b
    tab["have"][index] = True


def _run(flow, tab, q0, n_steps, dt, record_every):
    x = np.array([float(v) for v in q0], dtype=float)
    n = tab["n"]
    n_records = 1 + n_steps // record_every + (1 if n_steps % record_every else 0)
    rec_t = np.empty(n_records)
    rec_q = np.empty((n_records, n))
    rec_t[0], rec_q[0] = 0.0, x
    cap = 256
    ev_step, ev_kind = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)
    ev_f0, ev_f1 = np.empty(cap), np.empty(cap)
    k, n_rec, n_ev = 1, 1, 0
    while True:
        k, n_rec, n_ev, status = _rk4_steps(
            x, k, n_steps, float(dt), record_every, *tab["terms"], tab["peak"], tab["edge_states"],
            tab["edge_levels"], tab["A"], tab["b"], tab["have"], rec_t, rec_q, n_rec, ev_step, ev_kind, ev_f0,
            ev_f1, n_ev)
        if status == _DONE:
            break
        if status == _FULL:
            cap *= 4
            ev_step, ev_kind = np.resize(ev_step, cap), np.resize(ev_kind, cap)
            ev_f0, ev_f1 = np.resize(ev_f0, cap), np.resize(ev_f1, cap)
        else:
            _fill(flow, tab, status)
    kinds = (RATE_ZERO, BAND)
    events = [(int(ev_step[i]), kinds[ev_kind[i]], float(ev_f0[i]), float(ev_f1[i])) for i in range(n_ev)]
    return rec_t[:n_rec], rec_q[:n_rec], events


def rk4_paper(system, speed, q0, t_end, dt, record_every):
    """Classical RK4 with a fixed step, nonsmooth terms evaluated at every stage (Sec. V).

    Returns
    -------
    times, states, events
        ``events`` are (step, kind, value before, value after) for sign changes between steps.
    """
    from .flow import PiecewiseAffineFlow

    system = as_system(system)
    flow = PiecewiseAffineFlow(system, speed)
    tab = _tables(flow)
    n_steps = int(round(t_end / dt))
    return _run(flow, tab, q0, n_steps, float(dt), max(1, int(record_every)))


def warm():
    """Compile (or load from numba's cache) the step loop now, with the types it is called with."""
    tab = {"terms": (np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), np.full(1, 0.5),
                     np.full(1, -1, dtype=np.int64), np.zeros(1)),
           "peak": 0, "edge_states": np.zeros(2, dtype=np.int64), "edge_levels": np.array([0.5, -0.5]),
           "A": np.zeros((3, 1, 1)), "b": np.zeros((3, 1)), "have": np.ones(3, dtype=np.bool_), "n": 1, "n_terms": 1}
    _run(None, tab, [0.0], 2, 0.1, 1)


def paper_events(events, dt, n):
    """SwitchEvents of the paper method, times by linear interpolation within the step."""
    from .flow import SwitchEvent

    out = []
    for k, kind, f0, f1 in events:
        frac = f0 / (f0 - f1) if f1 != f0 else 0.0
        out.append(SwitchEvent((k - 1 + frac) * dt, np.full(n, np.nan), kind))
    return out
