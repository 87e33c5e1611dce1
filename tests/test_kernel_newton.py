"""The warm shooting path against the arithmetic it replaces, bit for bit.

Newton's evaluations (:meth:`ShootingProblem.newton_eval`) propagate through the compiled driver
alone (:meth:`PiecewiseAffineFlow.propagate_events`, events left in arrays) and assemble the
residual, its scales, norms, step scales and the damped Newton step in one compiled call
(:func:`shimmylib.exact.kernel.newton_tail`, numba's LAPACK solve). Each is held here against the
numpy expressions of the Newton iteration as it was written before (kept below as the reference:
``residual`` -> ``scales`` -> ``np.linalg.solve``), to the last bit, on the three gears, the half
and the full map, around cycles and off them, on a fresh speed (every switching tabulated on the
way: the driver's MISS round trips) and with event buffers that must grow. ``initial_mode``'s
shortcut off the band edges is held against the algorithm that always builds the provisional
field. Mutations of the tail (a wrong sign, a wrong scale) must be caught.
"""

import math

import numpy as np
import pytest
from band_edge_states import state_near_band_edge
from hypothesis import example, given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.exact import flow as flow_module
from shimmylib.exact import kernel, shooting
from shimmylib.exact.flow import STUCK, PiecewiseAffineFlow
from shimmylib.exact.section import ShootingProblem
from shimmylib.exact.simulation import ConvergenceError
from shimmylib.exact.tolerances import NEWTON_TOL, STALL_TOL

CASES = {"friction": ("100 lbf*in", "0 rad"), "freeplay": ("0 lbf*in", "1e-4 rad"), "both": ("100 lbf*in", "1e-4 rad")}
V0 = 4.985013  # near the Appendix B gear's linear shimmy speed (m/s)
#: (case, V/V0, guess (amplitude rad, omega rad/s)) of cycles the bench and the figures solve
SOLVES = [("both", 0.92, (2 * 1.276e-4, 44.6)), ("freeplay", 0.92, (2 * 3.3e-4, 44.6)),
          ("both", 1.32, (2.0e-3, 50.0)), ("freeplay", 0.51, (6e-4, 40.0)), ("friction", 1.5, (1e-3, 50.0))]


def _model(case):
    return ShimmyModel(appendix_b(), nonlinearities_from(*CASES[case]))


def _reference_step(p, x):
    """The Newton quantities as the iteration computed them with numpy (before the compiled tail)."""
    R, J, res = p.residual(x)
    c = p.scales(x[p.ip])
    v = R / c
    rn = float(np.abs(v).max())
    r2 = math.sqrt(float(v.dot(v)))
    D = p.step_scales(x)
    try:
        dz = np.linalg.solve((J / c[:, None]) * D, -v)
    except np.linalg.LinAlgError:
        return rn, r2, None, D, res
    dz *= min(1.0, 0.5 / max(float(np.abs(dz).max()), 1e-300))
    return rn, r2, dz, D, res


def _reference_newton(problem, x, tol=NEWTON_TOL, max_iter=40):
    """shooting._newton as it was written on problem.residual (the reference of the lean one)."""
    x = np.array(x, dtype=float)
    rn, r2, dz, D, _ = _reference_step(problem, x)
    for _ in range(max_iter):
        if rn <= tol:
            return x, rn
        if dz is None:
            break
        step = 1.0
        for _ in range(12):
            xn = x + step * dz * D
            if problem.upward(xn):
                rnn, r2n, dzn, Dn, _ = _reference_step(problem, xn)
                if r2n < r2 or rnn <= tol:
                    break
            step *= 0.5
        else:
            break
        x, rn, r2, dz, D = xn, rnn, r2n, dzn, Dn
    if rn <= tol or rn <= STALL_TOL:
        return x, rn
    raise ConvergenceError("reference Newton did not converge")


def _same_flow_result(a, b):
    """Two FlowResults, bit for bit."""
    assert [(e.kind, e.term, e.peak, e.time) for e in a.events] == [(e.kind, e.term, e.peak, e.time) for e in b.events]
    for ea, eb in zip(a.events, b.events):
        assert np.array_equal(ea.state, eb.state)
    for name in ("q", "Phi", "f"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.t, a.mode, a.stopped, a.at_rest, a.segments, a.dq_dspeed) == (b.t, b.mode, b.stopped, b.at_rest,
                                                                              b.segments, b.dq_dspeed)


def _trial_points(p, lc, n=6, seed=0):
    """x on the cycle, and off it by up to 30 % in each unknown (the Newton iterates' range)."""
    x0 = p.x_of(np.array(lc.state), lc.period / 2 if p.half else lc.period)
    rng = np.random.default_rng(seed)
    return [x0] + [x0 * (1.0 + 0.3 * rng.uniform(-1.0, 1.0, x0.shape)) for _ in range(n)]


@pytest.mark.parametrize("case, ratio, guess", SOLVES)
@pytest.mark.parametrize("half", [True, False])
def test_newton_eval_is_the_numpy_newton_step_bit_for_bit(case, ratio, guess, half):
    m = _model(case)
    V = ratio * V0
    lc = shooting.periodic_orbit(m, V, guess, half_period=None)
    p, ref = ShootingProblem(m, V, half=half), ShootingProblem(m, V, half=half)
    points = [x for x in _trial_points(p, lc) if p.upward(x)]
    assert len(points) >= 4
    for x in points:
        rn, r2, dz, D, dzD, ok = p.newton_eval(x)
        rn_r, r2_r, dz_r, D_r, res = _reference_step(ref, x)
        assert (rn, r2) == (rn_r, r2_r)
        assert np.array_equal(D, D_r)
        assert ok == (dz_r is not None)
        if ok:
            assert np.array_equal(dz, dz_r) and np.array_equal(dzD, dz_r * D_r)
        _same_flow_result(p.last[1], res)  # the events, made SwitchEvents when read
        assert p.last[0] is x


@pytest.mark.parametrize("case, ratio, guess", SOLVES)
def test_newton_iteration_is_the_reference_iteration_bit_for_bit(case, ratio, guess):
    """The whole iteration from the guess (every iterate, the line search's halvings) as on residual()."""
    m = _model(case)
    V = ratio * V0
    converged = 0
    for half in (True, False):
        p, ref = ShootingProblem(m, V, half=half), ShootingProblem(m, V, half=half)
        x0 = shooting._guess_to_x(p, guess)
        try:
            want = _reference_newton(ref, x0)
        except ConvergenceError:
            with pytest.raises(ConvergenceError):
                shooting._newton(p, x0)
            continue
        converged += 1
        x, rn = shooting._newton(p, x0)
        assert np.array_equal(x, want[0]) and rn == want[1]
        # finish from the last evaluation's arrays (lean) and from its FlowResult (reference)
        (lc, info), (lc_r, info_r) = shooting.finish(p, x, rn), shooting.finish(ref, x, rn)
        assert lc == lc_r and np.array_equal(info.monodromy, info_r.monodromy)
        assert [(e.kind, e.time, e.term, e.peak) for e in info.events] == [(e.kind, e.time, e.term, e.peak)
                                                                           for e in info_r.events]
        assert shooting.finish(p, x, rn, info=False) == (lc, None)
    assert converged


def test_a_first_solve_at_a_new_speed_equals_the_warm_one_bit_for_bit():
    """At a new speed every switching is tabulated on the way (the driver's MISS round trips, in
    propagate_events): the solve is the same as on the filled table, and as the reference."""
    m = _model("both")
    V = 0.92 * V0
    guess = (2.55e-4, 44.6)
    flow_module.clear_caches(systems=False)
    first, info1 = shooting.periodic_orbit(m, V, guess, full_output=True)
    warm, info2 = shooting.periodic_orbit(m, V, guess, full_output=True)
    flow_module.clear_caches(systems=False)
    p = ShootingProblem(m, V)
    ref_x, _ = _reference_newton(p, shooting._guess_to_x(p, guess))
    assert first == warm
    assert np.array_equal(info1.x, ref_x) and np.array_equal(info1.monodromy, info2.monodromy)
    assert [(e.kind, e.time) for e in info1.events] == [(e.kind, e.time) for e in info2.events]


def test_propagate_events_grows_its_buffers_and_equals_propagate():
    """More events than the buffers hold (FULL: grown and resumed), and on a fresh speed (MISS)."""
    m = _model("both")
    V = 0.92 * V0
    q0 = np.array([0.01, 5e-4, 0.0])
    for fresh in (True, False):
        if fresh:
            flow_module.clear_caches(systems=False)
        flow = PiecewiseAffineFlow(m, V)
        bufs = [np.empty(1), np.empty((1, 3)), np.empty(1, dtype=np.int64)]
        q, t, Phi, mode, A, b, n_ev, stopped, at_rest = flow.propagate_events(q0, 2.0, bufs)
        ref = PiecewiseAffineFlow(m, V).propagate(q0, 2.0, jacobian=True, record=False)
        assert n_ev == len(ref.events) > 20 and len(bufs[0]) >= n_ev
        got = flow_module.FlowResult(q, t, Phi, A @ q + b, flow.events_of(bufs, n_ev), [], mode, stopped, at_rest)
        _same_flow_result(got, ref)


def test_propagate_events_leaves_the_python_segments_to_propagate():
    """None (nothing propagated) where the Python loop is needed: a flow overriding the segment,
    t_end <= 0, a defective (expm) mode; the Newton evaluation then goes through residual()."""

    class Loop(PiecewiseAffineFlow):
        def _step(self, md, q, horizon, observe_zero, sides, Phi):
            return PiecewiseAffineFlow._step(self, md, q, horizon, observe_zero, sides, Phi)

    m = _model("both")
    bufs = [np.empty(4), np.empty((4, 3)), np.empty(4, dtype=np.int64)]
    q0 = np.array([0.0, 0.01, 2e-4])
    assert Loop(m, 4.6).propagate_events(q0, 0.1, bufs) is None
    assert PiecewiseAffineFlow(m, 4.6).propagate_events(q0, 0.0, bufs) is None
    assert PiecewiseAffineFlow(m, 4.6).propagate_events(q0, float("nan"), bufs) is None


def _tail_inputs(n=3, seed=1):
    rng = np.random.default_rng(seed)
    q, q0, b = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
    Phi, A = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    x = rng.uniform(0.1, 1.0, n)
    return q, q0, Phi, A, b, x


def _tail(q, q0, Phi, A, b, x, half=True, ip=0, gain=-2.5, omega=44.0, shape=(1.0, 3.0, 0.2), have_f=False, f=None):
    """newton_tail on the Appendix A layout (others = states 1, 2): (max |v|, |v|_2, status, [R, J, f, c, v, D, dz])."""
    n = len(q)
    others = [1, 2]
    shape = np.array(shape)
    S, out = np.empty((n + 3, n)), np.empty((4, n))
    if f is not None:
        out[0] = f
    consts = np.array([1.0 if half else -1.0, gain, omega, shape[others[ip]]])
    rn, r2, status = kernel.newton_tail(q, q0, Phi, A, b, have_f, np.array([ip] + others), consts, x, shape, S, out)
    return rn, r2, status, [S[n], S[:n], out[0], S[n + 1], S[n + 2], out[1], out[2], out[3]]


def _tail_reference(q, q0, Phi, A, b, x, half=True, ip=0, gain=-2.5, omega=44.0, shape=(1.0, 3.0, 0.2), f=None):
    n = len(q)
    others = [1, 2]
    shape = np.array(shape)
    f = A @ q + b if f is None else f
    R = q + q0 if half else q - q0
    J = np.empty((n, n))
    J[:, :-1] = Phi[:, others]
    J[others, [0, 1]] += 1.0 if half else -1.0
    J[:, -1] = f
    c = np.maximum(abs(x[ip] * gain) / omega * shape, 1e-300)
    v = R / c
    w = abs(float(x[ip]))
    sp = shape[others[ip]]
    D = np.array([w if p == ip else max(w * shape[j] / sp, 1e-300) for p, j in enumerate(others)] + [abs(float(x[-1]))])
    dz = np.linalg.solve((J / c[:, None]) * D, -v)
    dz *= min(1.0, 0.5 / max(float(np.abs(dz).max()), 1e-300))
    return float(np.abs(v).max()), math.sqrt(float(v.dot(v))), R, J, f, c, v, D, dz, dz * D


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 10**6), half=st.booleans(), ip=st.integers(0, 1), scale=st.floats(-12, 12),
       given_f=st.booleans())
def test_newton_tail_is_numpys_arithmetic_bit_for_bit(seed, half, ip, scale, given_f):
    q, q0, Phi, A, b, x = _tail_inputs(seed=seed)
    Phi = Phi * 10.0 ** scale
    f = np.random.default_rng(seed + 1).standard_normal(3) if given_f else None
    rn, r2, status, out = _tail(q, q0, Phi, A, b, x, half, ip, have_f=given_f, f=f)
    want = _tail_reference(q, q0, Phi, A, b, x, half, ip, f=f)
    assert status == 0 and (rn, r2) == want[:2]
    for got, ref in zip(out, want[2:]):
        assert np.array_equal(got, ref)


def test_newton_tail_singular_and_not_finite():
    q, q0, Phi, A, b, x = _tail_inputs()
    Phi = -np.eye(3)  # half map: Phi + I vanishes on the states' columns -> singular
    assert _tail(q, q0, Phi, A, b, x, half=True)[2] == 1
    with pytest.raises(np.linalg.LinAlgError):
        _tail_reference(q, q0, Phi, A, b, x, half=True)
    Phi = np.full((3, 3), np.inf)
    rn, r2, status, _ = _tail(q, q0, Phi, A, b, x)
    assert status == 2  # the caller solves with numpy
    Phi = np.full((3, 3), np.nan)
    q = np.full(3, np.nan)
    rn, r2, status, _ = _tail(q, q0, Phi, A, b, x)
    assert status == 2 and math.isnan(rn) and math.isnan(r2)  # NaN propagates as numpy's max does


@pytest.mark.parametrize("mutation", ["sign", "scale"])
def test_a_wrong_tail_is_caught(monkeypatch, mutation):
    """Mutation (interpreted, so the mutated source is what runs): R with the wrong sign of q0, or the
    scales without the pivot's gain: the reference comparison fails."""
    q, q0, Phi, A, b, x = _tail_inputs()
    want = _tail_reference(q, q0, Phi, A, b, x)
    py = kernel.newton_tail.py_func if hasattr(kernel.newton_tail, "py_func") else kernel.newton_tail

    def mutated(q, q0, Phi, A, b, have_f, idx, consts, x, shape, S, out):
        consts = consts.copy()
        if mutation == "sign":
            consts[0] = -consts[0]
        else:
            consts[1] = 1.0  # the gain
        return py(q, q0, Phi, A, b, have_f, idx, consts, x, shape, S, out)

    monkeypatch.setattr(kernel, "newton_tail", mutated)
    rn, r2, status, out = _tail(q, q0, Phi, A, b, x)
    assert (rn, r2) != want[:2] or not np.array_equal(out[-1], want[-1])


# ---------------------------------------------------------------------------------------
# initial_mode: the shortcut off the band edges
# ---------------------------------------------------------------------------------------
def _initial_mode_reference(flow, q):
    """initial_mode as it was written: the provisional mode's field always built."""
    terms = flow.terms
    mode = [0] * len(terms)
    for i in flow.coulomb:
        mode[i] = int(flow_module._sgn(q[terms[i].state]))
    for j in flow.freeplay:
        t = terms[j]
        x = q[t.state]
        mode[j] = 1 if x > t.half_width else (-1 if x < -t.half_width else 0)
    for i in flow.coulomb:
        if not flow.active(mode, i):
            mode[i] = 0
    f = flow.mode_data(tuple(mode)).field(q)
    for j in flow.freeplay:
        t = terms[j]
        mode[j] = t.region(float(q[t.state]), flow_module._sgn(f[t.state]), flow.region_tol(j))
    for i in flow.coulomb:
        t = terms[i]
        if not flow.active(mode, i):
            mode[i] = 0
        elif q[t.state] == 0.0:
            mode[i] = 0
            T = flow.static_force(tuple(mode), i, q)
            mode[i] = STUCK if t.sticks(T) else t.slip_mode(T)
    return tuple(mode)


_FLOWS = {}


def _flow(case, V):
    key = (case, V)
    if key not in _FLOWS:
        _FLOWS[key] = PiecewiseAffineFlow(_model(case), V)
    return _FLOWS[key]


@settings(max_examples=400, deadline=None)
@given(case=st.sampled_from(sorted(CASES)), V=st.sampled_from([0.5 * V0, 0.92 * V0, 1.5 * V0]),
       edge=st.sampled_from([-1.0, 1.0, 0.0]), ulps=st.integers(-3, 3), tol_mult=st.sampled_from([0.0, 0.5, 1.0, 2.0]),
       rate=st.one_of(st.just(0.0), st.floats(-1.0, 1.0)), y=st.floats(-1e-3, 1e-3))
@example(case="both", V=0.92 * V0, edge=1.0, ulps=0, tol_mult=1.0, rate=0.0, y=0.0)
def test_initial_mode_equals_the_algorithm_with_the_provisional_field(case, V, edge, ulps, tol_mult, rate, y):
    """States on, next to (a few ulps, a tolerance) and off the band edges, with the rate 0 (a
    Coulomb state at 0: the static force decides) or not."""
    flow = _flow(case, V)
    q = state_near_band_edge(flow, edge, ulps, tol_mult, rate, y)  # (theta_dot, theta, y) of the Appendix A gear
    assert flow.initial_mode(q) == _initial_mode_reference(flow, q)


def test_the_interpreted_kernel_gives_the_same_solve():
    """kernel.interpreted(): the tail and the driver as plain Python (numpy's solve and products):
    the same solve, bit for bit."""
    m = _model("both")
    V = 0.92 * V0
    a, info_a = shooting.periodic_orbit(m, V, (2.55e-4, 44.6), full_output=True)
    with kernel.interpreted():
        b, info_b = shooting.periodic_orbit(m, V, (2.55e-4, 44.6), full_output=True)
    assert a == b and np.array_equal(info_a.x, info_b.x) and np.array_equal(info_a.monodromy, info_b.monodromy)


def test_lapack_solve_is_numpys_solve_bit_for_bit():
    """kernel.lapack_solve (LAPACK's dgesv called by name from compiled code) against numpy.linalg.solve
    on 2000 random systems of 2-5 unknowns over 9 decades of row scale: the same bits; a singular
    matrix gives info > 0."""
    rng = np.random.default_rng(11)
    for _ in range(2000):
        n = int(rng.integers(2, 6))
        M = rng.standard_normal((n, n)) * 10 ** rng.uniform(-3, 6, (n, 1))
        rhs = rng.standard_normal(n)
        x, info = kernel.lapack_solve(M, rhs)
        assert info == 0 and np.array_equal(x, np.linalg.solve(M, rhs))
    _, info = kernel.lapack_solve(np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [1.0, 1.0, 1.0]]), np.ones(3))
    assert info > 0
