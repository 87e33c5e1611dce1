"""Tests of shimmylib.integration: exact event-driven propagation, sticking, paper-style RK4,
and stable cycles by long integration."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from shimmylib import ShimmyInputError, ShimmyModel, nonlinearities_from
from shimmylib.integration import (
    PiecewiseAffineFlow,
    simulate,
    stable_limit_cycle,
    static_torque,
)
from shimmylib.model import ANGLE, RATE
from shimmylib.parameters import Nonlinearities


def _rhs(model, speed):
    """Eq. (95) as a plain right-hand side, sgn(0) = 0 (for smooth stretches only)."""
    M = model.mass_matrix()
    K = model.stiffness_matrix(speed)

    def f(t, q):
        return np.linalg.solve(M, model.nonlinear_force(q) - K @ q)

    return f


def _relative_error(trajectory, reference, ts):
    """Largest error of each state over ``ts``, relative to that state's largest reference value."""
    scale = np.abs(reference.y).max(axis=1)
    return np.abs(trajectory.sample(ts) - reference.y.T).max(axis=0) / scale


# ---------------------------------------------------------------------------------------
# exact propagation against an independent fine integration
# ---------------------------------------------------------------------------------------
def test_exact_equals_fine_solve_ivp_on_linear_gear(linear_model, V0):
    """Without nonlinear terms the exact flow is expm(A t): compare with DOP853 at 1e-13."""
    q0 = np.array([0.05, 1e-3, -2e-4])
    for ratio in (0.5, 1.3):
        V = ratio * V0
        tr = simulate(linear_model, V, q0, 0.3)
        ts = np.linspace(0.0, 0.3, 7)
        ref = solve_ivp(_rhs(linear_model, V), (0, 0.3), q0, method="DOP853", rtol=1e-13, atol=1e-16, t_eval=ts)
        err = _relative_error(tr, ref, ts)
        assert np.all(err < 1e-10), err


def test_exact_equals_fine_solve_ivp_on_a_smooth_segment(case_model, V0):
    """Within one mode (before the first switching) the exact flow matches a fine RK solve."""
    m = case_model("both")
    V = 0.92 * V0
    q0 = np.array([0.01, 5e-4, 0.0])  # outside the band, moving up: friction sgn = +1
    tr = simulate(m, V, q0, 0.05, observe_zero=False)
    t1 = tr.events[0].time
    assert tr.events[0].kind == "reversal"
    ts = np.linspace(0, 0.999 * t1, 9)
    ref = solve_ivp(_rhs(m, V), (0, ts[-1]), q0, method="DOP853", rtol=1e-13, atol=1e-16, t_eval=ts)
    err = _relative_error(tr, ref, ts)
    assert np.all(err < 1e-10), err


def test_exact_matches_solve_ivp_across_freeplay_switches(case_model, V0):
    """Freeplay only: the field is continuous, so a tight RK solve is accurate across switches."""
    m = case_model("freeplay")
    V = 0.92 * V0
    q0 = np.array([0.0, 1e-3, 0.0])
    T = 0.25
    tr = simulate(m, V, q0, T)
    assert sum(e.kind.startswith("band") for e in tr.events) >= 8
    ref = solve_ivp(_rhs(m, V), (0, T), q0, method="DOP853", rtol=1e-12, atol=1e-15, max_step=1e-4)
    scale = np.abs(ref.y).max(axis=1)
    assert np.all(np.abs(tr.states[-1] - ref.y[:, -1]) / scale < 1e-7)


@pytest.mark.parametrize("case", ["friction", "freeplay", "both"])
def test_events_lie_on_their_surfaces(case_model, V0, case):
    m = case_model(case)
    fp = m.nonlinear.freeplay
    tr = simulate(m, 1.2 * V0, [0.0, 2e-3, 0.0], 0.5)
    assert len(tr.events) > 10
    for e in tr.events:
        if e.kind in ("reversal", "stick", "extremum"):
            assert e.state[RATE] == 0.0
        elif e.kind.startswith("band"):
            assert abs(abs(e.state[ANGLE]) - fp) <= 1e-13 * fp
        elif e.kind.startswith("zero"):
            assert abs(e.state[ANGLE]) <= 1e-14 * 2e-3  # a few ulps of the exponential terms
    times = [e.time for e in tr.events]
    assert np.all(np.diff(times) > 0)


def test_state_is_continuous_across_events(case_model, V0):
    """Sampling just before and after each event: the state is continuous (it is a flow)."""
    m = case_model("both")
    tr = simulate(m, 0.92 * V0, [0.0, 1e-3, 0.0], 0.3)
    scale = np.abs(tr.states).max(axis=0)
    for e in tr.events[:20]:
        a, b = tr.sample([e.time - 1e-12, e.time + 1e-12])
        assert np.all(np.abs(a - b) <= 1e-8 * scale)


# ---------------------------------------------------------------------------------------
# sticking (Filippov convention)
# ---------------------------------------------------------------------------------------
def test_gear_released_at_rest_inside_stick_band_stays_at_rest(case_model, V0):
    m = case_model("friction")
    C = m.nonlinear.coulomb_friction
    th = 0.5 * C / (m.k1 - m.k3 * m.k4)  # |T| = C/2 with the tyre relaxed, y = -k4 theta
    q0 = np.array([0.0, th, -m.k4 * th])
    assert abs(static_torque(m, q0)) <= C
    tr = simulate(m, 0.9 * V0, q0, 1.0)
    assert tr.at_rest
    assert [e.kind for e in tr.events] == []
    assert np.allclose(tr.states[-1], q0, rtol=0, atol=1e-15)


def test_gear_released_outside_stick_band_moves(case_model, V0):
    m = case_model("friction")
    C = m.nonlinear.coulomb_friction
    th = 1.5 * C / (m.k1 - m.k3 * m.k4)
    q0 = np.array([0.0, th, -m.k4 * th])
    assert abs(static_torque(m, q0)) > C
    tr = simulate(m, 0.9 * V0, q0, 0.01)
    assert tr.sample([0.005])[0, RATE] < 0  # T < -C: it slips toward theta = 0
    assert abs(tr.states[-1, ANGLE] - th) > 1e-9


def test_stuck_gear_slips_when_tyre_torque_reaches_coulomb_moment(case_model, V0):
    """Stuck with |T| < C but |T(t -> oo)| > C: it slips when |T| = C, as the closed form says."""
    m = case_model("friction")
    C = m.nonlinear.coulomb_friction
    V = 0.9 * V0
    th = 2.0 * C / (m.k1 - m.k3 * m.k4)  # relaxed torque 2C: not an equilibrium
    y0 = (-m.k1 * th + 0.5 * C) / m.k3  # but T(0) = -C/2: stuck at first
    q0 = np.array([0.0, th, y0])
    assert abs(static_torque(m, q0) + 0.5 * C) < 1e-9 * C
    tr = simulate(m, V, q0, 0.5)
    first = tr.events[0]
    assert first.kind == "unstick"
    assert first.state[RATE] == 0 and first.state[ANGLE] == th
    assert abs(abs(static_torque(m, first.state)) - C) < 1e-9 * C
    # y relaxes as lambda y' = -V (k4 theta + y): T(t) - T_inf decays as exp(-V t / lambda)
    beta = V / m.gear.relaxation_length
    yinf = -m.k4 * th
    T_inf = static_torque(m, np.array([0.0, th, yinf]))
    t_pred = -np.log((-C - T_inf) / (static_torque(m, q0) - T_inf)) / beta
    assert first.time == pytest.approx(t_pred, rel=1e-12)


def test_friction_only_motion_below_v0_comes_to_rest(case_model, V0):
    m = case_model("friction")
    tr = simulate(m, 0.9 * V0, [0.0, 5e-4, 0.0], 2.0)
    assert tr.at_rest
    assert tr.events[-1].kind == "stick"


# ---------------------------------------------------------------------------------------
# saltation matrices: the exact state transition matrix against finite differences
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "case, ratio, q0, T, kinds",
    [
        ("friction", 1.5, [-0.003, 2e-4, 0.0], 0.09, {"reversal", "stick", "unstick"}),
        ("both", 0.92, [0.01, 5e-4, 0.0], 0.2, {"reversal", "band_entry", "band_exit"}),
        ("freeplay", 0.5, [0.01, 5e-4, 0.0], 0.2, {"extremum", "band_entry", "band_exit"}),
    ],
)
def test_transition_matrix_with_saltation_equals_finite_differences(case_model, V0, case, ratio, q0, T, kinds,
                                                                    transition_by_central_differences):
    m = case_model(case)
    flow = PiecewiseAffineFlow(m, ratio * V0)
    q0 = np.array(q0)
    res = flow.propagate(q0, T, jacobian=True)
    assert kinds <= {e.kind for e in res.events}
    Phi = res.Phi
    FD = transition_by_central_differences(flow, q0, T)
    err = np.abs(FD - Phi).max(axis=0) / np.maximum(np.abs(Phi).max(axis=0), 1e-300)
    assert np.all(err < 1e-6), err


@pytest.mark.parametrize(
    "case, ratio, q0, T, kinds",
    [
        ("friction", 1.5, [-0.003, 2e-4, 0.0], 0.09, {"reversal", "stick", "unstick"}),
        ("friction", 0.9, "stuck", 0.5, {"unstick"}),
        ("both", 0.92, [0.01, 5e-4, 0.0], 0.2, {"reversal", "band_entry", "band_exit"}),
        ("freeplay", 0.5, [0.01, 5e-4, 0.0], 0.2, {"extremum", "band_entry", "band_exit"}),
    ],
)
def test_speed_derivative_equals_central_difference(case_model, V0, case, ratio, q0, T, kinds):
    """d phi_T(q0)/dV by the variational equations (block exponential per segment, the event-time
    jump at each switching) against a central difference on flows at V +- 1e-6 V: they agree to
    1e-6 of the largest component (the central difference's own error is about 1e-8 here)."""
    m = case_model(case)
    V = ratio * V0
    if q0 == "stuck":  # stuck at first, slips when the relaxing tyre's torque reaches the level
        C = m.nonlinear.coulomb_friction
        th = 2.0 * C / (m.k1 - m.k3 * m.k4)
        q0 = [0.0, th, (-m.k1 * th + 0.5 * C) / m.k3]
    q0 = np.array(q0)
    res = PiecewiseAffineFlow(m, V).propagate(q0, T, speed_derivative=True)
    assert kinds <= {e.kind for e in res.events}
    h = 1e-6 * V
    fd = (PiecewiseAffineFlow(m, V + h).propagate(q0, T).q - PiecewiseAffineFlow(m, V - h).propagate(q0, T).q) / (2 * h)
    err = np.abs(res.dq_dspeed - fd).max() / np.abs(fd).max()
    assert err < 1e-6, err
    assert PiecewiseAffineFlow(m, V).propagate(q0, T).dq_dspeed is None  # only when asked for


# ---------------------------------------------------------------------------------------
# paper-style RK4
# ---------------------------------------------------------------------------------------
def test_paper_rk4_is_fourth_order_on_the_linear_gear(linear_model, V0):
    q0 = np.array([0.05, 1e-3, 0.0])
    T = 0.05
    exact = simulate(linear_model, 1.1 * V0, q0, T).states[-1]
    errs = [np.abs(simulate(linear_model, 1.1 * V0, q0, T, method="paper", dt=dt).states[-1] - exact).max()
            for dt in (4e-4, 2e-4, 1e-4)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.7), orders


@pytest.mark.parametrize("case", ["friction", "freeplay", "both"])
def test_paper_rk4_converges_to_exact_under_step_refinement(case_model, V0, case):
    """Through the switchings the naive RK4 converges, at first order or better.

    The error is not monotone in dt (it depends on where each switching falls within a
    step), so the test is on the least-squares slope of log(error) against log(dt) over a
    32-fold refinement (at least 0.75), and on the error falling at least tenfold. The
    error is the largest over 1000 common output times, relative to (0.1 rad/s, 1e-3 rad, 1e-3 m).
    """
    m = case_model(case)
    q0 = np.array([0.0, 1e-3, 0.0])
    T = 0.08
    V = 1.1 * V0
    ts = np.arange(1, 1001) * 8e-5
    ref = simulate(m, V, q0, T).sample(ts)
    steps = np.array([8e-5, 4e-5, 2e-5, 1e-5, 5e-6, 2.5e-6])
    errs = []
    for dt in steps:
        tr = simulate(m, V, q0, T, method="paper", dt=dt)
        idx = np.rint(ts / dt).astype(int)
        errs.append(np.max(np.abs(tr.states[idx] - ref) / [0.1, 1e-3, 1e-3]))
    errs = np.array(errs)
    slope = np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert slope >= 0.75, (slope, errs)
    assert errs[-1] < errs[0] / 10, errs


def test_paper_rk4_records_switching_events(case_model, V0):
    m = case_model("both")
    exact = simulate(m, 0.92 * V0, [0.0, 1e-3, 0.0], 0.1, observe_zero=False)
    paper = simulate(m, 0.92 * V0, [0.0, 1e-3, 0.0], 0.1, method="paper")
    t_exact = [e.time for e in exact.events if e.kind.startswith("band")]
    t_paper = [e.time for e in paper.events if e.kind == "band"]
    assert len(t_exact) == len(t_paper)
    assert np.max(np.abs(np.array(t_exact) - np.array(t_paper))) < 1e-5


# ---------------------------------------------------------------------------------------
# properties: symmetry and scale invariance
# ---------------------------------------------------------------------------------------
_state = st.tuples(
    st.floats(-0.2, 0.2), st.floats(-2e-3, 2e-3), st.floats(-5e-4, 5e-4)
).filter(lambda q: abs(q[0]) > 1e-4)


@settings(max_examples=25, deadline=None)
@given(q=_state, ratio=st.floats(0.3, 2.0), case=st.sampled_from(["friction", "freeplay", "both"]))
def test_flow_is_odd_under_q_to_minus_q(case_model, V0, q, ratio, case):
    """Eq. (95) is invariant under q -> -q (odd nonlinear terms): phi_t(-q) = -phi_t(q)."""
    m = case_model(case)
    q = np.array(q)
    a = simulate(m, ratio * V0, q, 0.1).states[-1]
    b = simulate(m, ratio * V0, -q, 0.1).states[-1]
    scale = np.abs(a).max() + np.abs(q).max()
    assert np.all(np.abs(a + b) <= 1e-10 * scale)


@settings(max_examples=20, deadline=None)
@given(q=_state, ratio=st.floats(0.3, 2.0), c=st.floats(0.1, 10.0), which=st.sampled_from(["friction", "freeplay"]))
def test_flow_scales_with_the_nonlinearity(gear, V0, q, ratio, c, which):
    """Friction only (freeplay only) the system is invariant under q -> c q, C_cf -> c C_cf
    (theta_fp -> c theta_fp): phi_t(c q; c C_cf) = c phi_t(q; C_cf)."""
    base = (11.298, 0.0) if which == "friction" else (0.0, 1e-4)
    m1 = ShimmyModel(gear, Nonlinearities(base[0], base[1]))
    mc = ShimmyModel(gear, Nonlinearities(c * base[0], c * base[1]))
    q = np.array(q)
    a = simulate(m1, ratio * V0, q, 0.1).states[-1]
    b = simulate(mc, ratio * V0, c * q, 0.1).states[-1]
    assert np.all(np.abs(b - c * a) <= 1e-9 * c * (np.abs(a).max() + np.abs(q).max()))


# ---------------------------------------------------------------------------------------
# stable cycles by long integration
# ---------------------------------------------------------------------------------------
def test_stable_cycle_by_integration_is_independent_of_the_start(case_model, V0):
    m = case_model("freeplay")
    a = stable_limit_cycle(m, 0.51 * V0, initial_amplitude=2e-4)
    b = stable_limit_cycle(m, 0.51 * V0, initial_amplitude=3e-3)
    assert a.method == "integration" and a.stable
    assert a.amplitude == pytest.approx(b.amplitude, rel=1e-9)
    assert a.omega == pytest.approx(b.omega, rel=1e-9)


def test_stable_cycle_none_when_motion_decays_or_grows(case_model, V0):
    m = case_model("friction")
    assert stable_limit_cycle(m, 0.9 * V0) is None  # comes to rest
    assert stable_limit_cycle(m, 1.2 * V0, initial_amplitude=0.01) is None  # above the unstable cycle: grows


def test_stable_cycle_paper_method_close_to_exact(case_model, V0):
    """The paper's procedure settles on the exact cycle, within its own jitter (~1e-4)."""
    m = case_model("both")
    ex = stable_limit_cycle(m, 0.92 * V0)
    pa = stable_limit_cycle(m, 0.92 * V0, method="paper", initial_amplitude=ex.amplitude, max_periods=100)
    assert pa.amplitude == pytest.approx(ex.amplitude, rel=1e-3)
    assert pa.omega == pytest.approx(ex.omega, rel=1e-3)


# ---------------------------------------------------------------------------------------
# input errors
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"speed": -1.0}, "speed"),
        ({"speed": float("nan")}, "speed"),
        ({"q0": [1.0, 2.0]}, "q0"),
        ({"t_end": -1.0}, "t_end"),
        ({"method": "euler"}, "method"),
        ({"method": "paper", "dt": 0.0}, "dt"),
    ],
)
def test_simulate_bad_input_names_the_parameter(case_model, kwargs, name):
    args = {"speed": 5.0, "q0": [0.0, 1e-3, 0.0], "t_end": 0.01}
    args.update(kwargs)
    with pytest.raises(ShimmyInputError) as exc:
        simulate(case_model("both"), args.pop("speed"), args.pop("q0"), args.pop("t_end"), **args)
    assert str(exc.value).startswith(name + ":")
    assert "\n" not in str(exc.value)


def test_stable_limit_cycle_bad_input(case_model):
    with pytest.raises(ShimmyInputError, match="^initial_amplitude:"):
        stable_limit_cycle(case_model("both"), 5.0, initial_amplitude=-1.0)
    with pytest.raises(ShimmyInputError, match="^method:"):
        stable_limit_cycle(case_model("both"), 5.0, method="rk45")


def test_ungated_friction_acts_inside_the_band(gear, V0):
    """friction_gated_by_freeplay=False: sticking can occur inside the band (Eq. A17 everywhere)."""
    nl = nonlinearities_from("100 lbf*in", "1e-4 rad", friction_gated_by_freeplay=False)
    m = ShimmyModel(gear, nl)
    th = 0.5e-4
    q0 = np.array([0.0, th, -m.k4 * th])
    assert abs(static_torque(m, q0)) <= nl.coulomb_friction
    assert simulate(m, 0.9 * V0, q0, 0.5).at_rest
    gated = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    assert not simulate(gated, 0.9 * V0, q0, 0.5).at_rest


def test_peaks_of_both_methods_agree(case_model, V0):
    m = case_model("freeplay")
    q0 = [0.0, 1e-3, 0.0]
    te, pe = simulate(m, 0.92 * V0, q0, 0.2).peaks()
    tp, pp = simulate(m, 0.92 * V0, q0, 0.2, method="paper").peaks()
    assert len(pe) == len(pp) >= 5
    assert np.allclose(te, tp, atol=1e-5)
    assert np.allclose(pe, pp, rtol=1e-6)


def test_compiled_kernel_equals_the_same_kernel_interpreted(case_model, V0):
    """The compiled kernel and its source run as plain Python give the same motion: events,
    end state, transition matrix and speed derivative (to rounding; the compiled code may
    reorder sums)."""
    from shimmylib.exact.kernel import COMPILED, interpreted

    m = case_model("both")
    q0 = np.array([0.01, 5e-4, 0.0])
    a = PiecewiseAffineFlow(m, 0.92 * V0).propagate(q0, 0.2, jacobian=True, speed_derivative=True)
    with interpreted():
        b = PiecewiseAffineFlow(m, 0.92 * V0).propagate(q0, 0.2, jacobian=True, speed_derivative=True)
    assert [e.kind for e in a.events] == [e.kind for e in b.events] and len(a.events) > 5
    assert np.allclose([e.time for e in a.events], [e.time for e in b.events], rtol=1e-12, atol=0)
    for x, y in ((a.q, b.q), (a.Phi, b.Phi), (a.dq_dspeed, b.dq_dspeed)):
        assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max()
    if COMPILED:  # the block really ran the interpreted functions
        from shimmylib.exact import flow

        with interpreted():
            assert not hasattr(flow.segment, "py_func")
        assert hasattr(flow.segment, "py_func")
