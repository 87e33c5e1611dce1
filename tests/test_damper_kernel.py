"""The compiled DOP853 of the damper flow (shimmylib.exact.smooth_kernel) against scipy's
solve_ivp DOP853 on the same field written here in numpy (from the damper's own force and
jacobian_row), against finite differences of the flow, and its events against a brentq on
scipy's dense solution."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from shimmylib import QuadraticDamper, appendix_a_system, appendix_b
from shimmylib.exact import smooth_kernel
from shimmylib.exact.smooth import SmoothFlow
from shimmylib.units import Q_

V0 = 4.985013233598139
UNIT = Q_("1 lbf*in*s**2/rad**2").to("N*m*s**2/rad**2").m
Q0 = np.array([0.01, 5e-4, 0.0])


def _gear(c):
    base = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    return base.with_nonlinearities(base.nonlinearities + (QuadraticDamper("damper", 0, 0, coefficient=c * UNIT),))


def _numpy_field(flow, mode):
    """q' = A q + b + M^-1 F(q) and J = A + M^-1 dF/dq of an unstuck mode, from the damper's methods."""
    md = flow.mode_data(mode)
    damper = flow.system.nonlinearities[-1]
    Minv = np.linalg.inv(flow.system.mass_matrix())
    n = flow.n

    def f(q):
        return md.A @ q + md.b + Minv @ damper.force(q)

    def jac(q):
        Js = np.zeros((n, n))
        Js[damper.row] = damper.jacobian_row(q)
        return md.A + Minv @ Js

    def rhs(_t, x):
        return np.concatenate([f(x[:n]), (jac(x[:n]) @ x[n:].reshape(n, n)).ravel()])

    return md, f, rhs


def _kernel(flow, md, q0, horizon, rtol, jacobian=True, events=False):
    flow.rtol = rtol
    status, surface, t, side, x = flow._integrate(md, q0, horizon, jacobian, events=events)
    return status, surface, t, x


@pytest.fixture(scope="module")
def flow():
    return SmoothFlow(_gear(1.2e4), 1.5 * V0)


@pytest.mark.parametrize("rtol, tol", [(1e-8, 1e-13), (1e-11, 1e-9)])
def test_the_kernel_is_scipys_dop853(flow, rtol, tol):
    """State and Phi after 0.05 s in one mode (theta_dot through 0: the damper's |theta_dot| kink, and
    many rejected steps): equal to solve_ivp(method="DOP853") with the same tolerances. At rtol = 1e-8
    the step sequence is set by the truncation error, so the two agree to rounding (1e-13) with the
    same number of function evaluations; at the flow's rtol = 1e-11 the error estimate of the Phi
    entries is near the rounding of the stage sums, so a BLAS that sums in another order could take
    other steps: 1e-9 is the integration error (the kernel sums through numpy's BLAS and agrees
    bitwise here)."""
    mode = flow.initial_mode(Q0)
    md, f, rhs = _numpy_field(flow, mode)
    n = flow.n
    atol = np.concatenate([flow.atol * np.abs(Q0).max() * np.ones(n), flow.atol * np.ones(n * n)])
    T = 0.05
    ref = solve_ivp(rhs, (0.0, T), np.concatenate([Q0, np.eye(n).ravel()]), method="DOP853", rtol=rtol, atol=atol)
    status, _, t, x = _kernel(flow, md, Q0, T, rtol)
    assert status == smooth_kernel.OK and t == T
    y = ref.y[:, -1]
    assert np.abs(x[:n] - y[:n]).max() <= tol * np.abs(y[:n]).max()
    assert np.abs(x[n:] - y[n:]).max() <= 1e3 * tol * np.abs(y[n:]).max()
    assert flow.stats[2] > 0  # the step control was exercised (rejections at the kink)
    if rtol == 1e-8:
        assert flow.stats[0] == ref.nfev


def test_the_kernels_event_is_a_brentq_on_the_solution(flow):
    """The first event of the mode from Q0 (located by the kernel on its dense output) is the root of the
    same switching function found by brentq on scipy's dense DOP853 solution (rtol 1e-12), and the
    state there is scipy's, to the integration error (measured: 2e-14 in time, 3e-13 in q, 1e-11 in Phi)."""
    mode = flow.initial_mode(Q0)
    md, f, rhs = _numpy_field(flow, mode)
    n = flow.n
    flow.rtol = 1e-11
    ev, q_ev, Phi = flow._segment(md, Q0, 0.5, False, None, True)
    assert ev is not None
    t_ev, surface, side = ev
    atol = np.concatenate([flow.atol * np.abs(Q0).max() * np.ones(n), flow.atol * np.ones(n * n)])
    sol = solve_ivp(rhs, (0.0, 1.5 * t_ev), np.concatenate([Q0, np.eye(n).ravel()]), method="DOP853", rtol=1e-12,
                    atol=atol * 0.1, dense_output=True)

    def g(t):
        q = sol.sol(t)[:n]
        if any(tag[0] == "peak" for tag in surface.tags) and (surface.unit is None or flow._smooth_in_out):
            return float(f(q)[flow.out])
        return float(surface.c @ q) - surface.d

    assert np.sign(g(0.0)) == side and np.sign(g(1.5 * t_ev)) == -side
    t_ref = brentq(g, 0.0, 1.5 * t_ev, xtol=1e-16, rtol=1e-15)
    assert t_ev == pytest.approx(t_ref, rel=1e-11)
    y = sol.sol(t_ev)
    assert np.abs(q_ev - y[:n]).max() <= 1e-11 * np.abs(y[:n]).max()
    assert np.abs(Phi.ravel() - y[n:]).max() <= 1e-9 * np.abs(y[n:]).max()


def test_the_variational_phi_is_the_derivative_of_the_flow(flow):
    """Phi of propagate (variational equations through DOP853, saltations at the switchings) against a
    central difference of the final state over 0.1 s and several events (steps 1e-7 of each state's size:
    truncation ~1e-14, integration noise rtol/step ~1e-5 relative)."""
    flow.rtol = 1e-11
    T = 0.1
    res = flow.propagate(Q0, T, jacobian=True)
    assert len(res.events) >= 3
    kinds = [e.kind for e in res.events]
    fd = np.empty((flow.n, flow.n))
    for j in range(flow.n):
        h = 1e-7 * max(abs(Q0[j]), 1e-3)
        e = np.zeros(flow.n)
        e[j] = h
        a = flow.propagate(Q0 + e, T)
        b = flow.propagate(Q0 - e, T)
        assert [x.kind for x in a.events] == kinds == [x.kind for x in b.events]
        fd[:, j] = (a.q - b.q) / (2 * h)
    assert np.abs(res.Phi - fd).max() <= 3e-5 * np.abs(fd).max()  # measured 6e-6


def test_the_damper_acts_in_the_kernel(flow):
    """The kernel's field is A q + b + M^-1 F(q) with the damper's own force (a sign error or a lost
    damper shows here), and its J Phi the damper's jacobian_row."""
    mode = flow.initial_mode(Q0)
    md, f, rhs = _numpy_field(flow, mode)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.standard_normal(flow.n) * np.array([0.05, 1e-3, 1e-3])
        assert np.allclose(flow.field(mode, q), f(q), rtol=1e-14, atol=0)
        x = np.concatenate([q, rng.standard_normal(flow.n ** 2)])
        out = np.empty_like(x)
        n = flow.n
        A, b, P = flow._field_arrays(md)
        smooth_kernel._rhs(x, True, A, b, P, *flow._dampers, np.empty(n), np.empty(n), np.empty(n),
                           np.empty((n, n)), np.empty((n, n)), out)
        assert np.allclose(out, rhs(0.0, x), rtol=1e-13, atol=1e-13 * np.abs(out).max())
    damper_only = flow.field(mode, Q0) - (md.A @ Q0 + md.b)
    assert damper_only[0] < 0 < Q0[0]  # the damper opposes theta_dot


def test_a_step_too_small_is_a_convergence_error_not_a_state(flow, monkeypatch):
    """The kernel's STEP_TOO_SMALL status (solve_ivp's -1) raises: before, the segment's state at an
    earlier time came back as the state at the horizon. The status is forced by a stand-in kernel
    that reports it (the real one reports it only on a pathological field)."""
    from shimmylib.exact import ConvergenceError

    real = smooth_kernel.integrate

    def too_small(*args):
        real(*args)
        return smooth_kernel.STEP_TOO_SMALL, -1, 1e-3, 0.0

    monkeypatch.setattr(smooth_kernel, "integrate", too_small)
    with pytest.raises(ConvergenceError, match="the step fell below"):
        flow.propagate(Q0, 0.05)


def test_a_segment_past_its_step_budget_stops_with_one_line(flow, monkeypatch, capsys):
    """A compiled DOP853 loop is not stopped by the command's time limit (the alarm's handler runs only
    when it returns): each segment has a budget of steps, budget.MAX_SMOOTH_STEPS. The segment of
    0.05 s (the test above) takes a known number of steps; a budget one below it stops the segment
    with a ConvergenceError there, a budget equal to it does not, and the command line says it in one line."""
    from shimmylib import budget
    from shimmylib.cli import main
    from shimmylib.exact import ConvergenceError

    flow.rtol = 1e-11
    real, per_segment = smooth_kernel.integrate, []

    def counted(*args):
        result = real(*args)
        per_segment.append(int(args[-2][1] + args[-2][2]))  # stats: accepted and rejected steps
        return result

    monkeypatch.setattr(smooth_kernel, "integrate", counted)
    r = flow.propagate(Q0, 0.05)
    monkeypatch.setattr(smooth_kernel, "integrate", real)
    steps = max(per_segment)
    assert 5 < steps < budget.MAX_SMOOTH_STEPS / 1000, per_segment  # the stated budget is far above the gear's need
    monkeypatch.setattr(budget, "MAX_SMOOTH_STEPS", steps)
    assert np.array_equal(flow.propagate(Q0, 0.05).q, r.q)  # at the budget: the same numbers
    monkeypatch.setattr(budget, "MAX_SMOOTH_STEPS", steps - 1)
    with pytest.raises(ConvergenceError, match=f"{steps - 1:.3g} steps reached t = .* s of a .* s segment"):
        flow.propagate(Q0, 0.05)
    monkeypatch.setattr(budget, "MAX_SMOOTH_STEPS", 5)
    code = main(["limit-cycles", "--params", "tests/data/appendix_b_state_space_damper.toml", "--speed-ratio", "1.2",
                 "--method", "shooting"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "the budget shimmylib.budget.MAX_SMOOTH_STEPS" in err, err
