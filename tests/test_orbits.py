"""Tests of shimmylib.orbits: shooting, Floquet multipliers, all cycles at a speed, continuation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyInputError, ShimmyModel
from shimmylib.exact.section import ShootingProblem
from shimmylib.integration import PiecewiseAffineFlow, oscillatory_eigenvector, simulate, stable_limit_cycle
from shimmylib.orbits import (
    END_AMPLITUDE_UNBOUNDED,
    END_GRAZING,
    END_RANGE,
    continue_branch,
    grazing_margins,
    limit_cycles,
    periodic_orbit,
    scan_section_map,
)
from shimmylib.parameters import Nonlinearities

# (case, V/V0) of stable cycles: the paper's quoted speeds and the low-speed stick-slip regime
STABLE = [("freeplay", 0.51), ("freeplay", 0.92), ("both", 0.92), ("both", 1.32), ("both", 0.5), ("freeplay", 0.15)]


@pytest.fixture(scope="module")
def fig3_branch(case_model, V0):
    return continue_branch(case_model("both"), 0.9 * V0, 2.0 * V0)


# ---------------------------------------------------------------------------------------
# shooting against long integration
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("case, ratio", STABLE)
def test_shooting_equals_long_integration_for_stable_cycles(case_model, V0, case, ratio):
    m = case_model(case)
    V = ratio * V0
    lc_int = stable_limit_cycle(m, V)
    lc = periodic_orbit(m, V, lc_int)
    assert lc.method == "shooting" and lc.stable
    assert lc.amplitude == pytest.approx(lc_int.amplitude, rel=1e-6)
    assert lc.omega == pytest.approx(lc_int.omega, rel=1e-6)


def test_shooting_from_amplitude_and_frequency_guess(case_model, V0):
    """A rough (amplitude, omega) guess, 20 % off, converges to the same cycle."""
    m = case_model("freeplay")
    ref = stable_limit_cycle(m, 0.92 * V0)
    lc = periodic_orbit(m, 0.92 * V0, (1.2 * ref.amplitude, 0.9 * ref.omega))
    assert lc.amplitude == pytest.approx(ref.amplitude, rel=1e-6)


@pytest.mark.parametrize("case, ratio", [("friction", 1.22), ("both", 1.32), ("both", 0.92), ("freeplay", 0.51)])
def test_half_and_full_period_maps_agree(case_model, V0, case, ratio):
    m = case_model(case)
    cycles = limit_cycles(m, ratio * V0, use_perturbation=False)
    assert cycles
    for c in cycles:
        half, ih = periodic_orbit(m, ratio * V0, c, half_period=True, full_output=True)
        # the full map from a perturbed guess, so that it does its own Newton iterations
        guess = (c.amplitude * 1.05, c.omega * 0.97)
        full, inf = periodic_orbit(m, ratio * V0, guess, half_period=False, full_output=True)
        assert inf.residual <= 1e-10 and ih.residual <= 1e-10
        assert full.amplitude == pytest.approx(half.amplitude, rel=1e-9)
        assert full.omega == pytest.approx(half.omega, rel=1e-9)
        assert full.stable == half.stable


def test_symmetric_cycle_half_period_image_is_minus_state(case_model, V0):
    m = case_model("both")
    lc = limit_cycles(m, 1.32 * V0, use_perturbation=False)[0]
    q0 = np.array(lc.state)
    q_half = simulate(m, lc.speed, q0, lc.period / 2).states[-1]
    assert np.all(np.abs(q_half + q0) <= 1e-10 * np.abs(q0).max())


# ---------------------------------------------------------------------------------------
# Floquet multipliers
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("case, ratio", [("friction", 1.22), ("freeplay", 0.51), ("both", 1.32), ("both", 0.5)])
def test_multipliers_with_saltation_agree_with_finite_differences(case_model, V0, case, ratio):
    m = case_model(case)
    V = ratio * V0
    for lc in limit_cycles(m, V, use_perturbation=False):
        _, info = periodic_orbit(m, V, lc, full_output=True)
        flow = PiecewiseAffineFlow(m, V)
        q0 = np.array(lc.state)
        T = lc.period
        FD = np.zeros((3, 3))
        sc = np.array([abs(q0[0]), lc.amplitude, abs(q0[2])])
        for j in range(3):
            d = np.zeros(3)
            d[j] = 1e-7 * sc[j]
            FD[:, j] = (flow.propagate(q0 + d, T).q - flow.propagate(q0 - d, T).q) / (2 * d[j])
        Phi = info.monodromy
        assert np.abs(FD - Phi).max() <= 1e-5 * np.abs(Phi).max()
        mu_fd = np.sort(np.abs(np.linalg.eigvals(FD)))
        mu = np.sort(np.abs(lc.multipliers))
        assert np.allclose(mu_fd, mu, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("case, ratio", [("friction", 1.22), ("both", 0.92), ("both", 0.3)])
def test_half_period_monodromy_squared_equals_full_period_monodromy(case_model, V0, case, ratio):
    """The symmetry shortcut Phi(T) = Phi(T/2)^2 against integrating the whole period."""
    m = case_model(case)
    lc = limit_cycles(m, ratio * V0, use_perturbation=False)[0]
    _, a = periodic_orbit(m, ratio * V0, lc, half_period=True, full_output=True)
    _, b = periodic_orbit(m, ratio * V0, lc, half_period=True, full_output=True, full_period_monodromy=True)
    assert np.abs(a.monodromy - b.monodromy).max() <= 1e-8 * np.abs(b.monodromy).max()


@pytest.mark.parametrize("case, ratio", [("friction", 1.07), ("freeplay", 0.2), ("both", 1.63), ("both", 0.3)])
def test_one_multiplier_is_one(case_model, V0, case, ratio):
    for lc in limit_cycles(case_model(case), ratio * V0, use_perturbation=False):
        assert abs(lc.multipliers[0] - 1.0) < 1e-8
        assert lc.stable == (max(abs(m) for m in lc.multipliers[1:]) < 1)


def test_stability_from_multipliers_matches_the_flow(case_model, V0):
    """Friction only at 1.22 V0 the cycle is unstable: inside it decays to rest, outside it grows."""
    m = case_model("friction")
    V = 1.22 * V0
    (lc,) = limit_cycles(m, V, use_perturbation=False)
    assert not lc.stable
    q0 = np.array(lc.state)
    inside = simulate(m, V, 0.9 * q0, 4.0)
    outside = simulate(m, V, 1.1 * q0, 3.0)
    assert inside.at_rest
    assert np.abs(outside.states[:, 1]).max() > 2 * lc.amplitude


def test_stick_slip_cycle_has_zero_multiplier(case_model, V0):
    """A stick phase collapses theta_dot and theta: a multiplier is 0 (Filippov sliding)."""
    m = case_model("both")
    cycles = limit_cycles(m, 0.5 * V0, use_perturbation=False)
    lc, info = periodic_orbit(m, 0.5 * V0, cycles[0], full_output=True)
    assert "stick" in {e.kind for e in info.events}
    assert min(abs(x) for x in lc.multipliers) < 1e-12


# ---------------------------------------------------------------------------------------
# all cycles at a speed
# ---------------------------------------------------------------------------------------
def test_limit_cycles_both_case_has_stable_and_unstable_above_v0(case_model, V0):
    cycles = limit_cycles(case_model("both"), 1.32 * V0)
    assert [c.stable for c in cycles] == [True, False]
    assert cycles[0].amplitude < cycles[1].amplitude
    assert all(c.method == "shooting" for c in cycles)


def test_limit_cycles_scan_alone_finds_them(case_model, V0):
    """Without the perturbation guesses the scan finds the same cycles."""
    m = case_model("both")
    a = limit_cycles(m, 1.63 * V0, use_perturbation=False)
    b = limit_cycles(m, 1.63 * V0)
    assert len(a) == 2
    assert [c.amplitude for c in a] == pytest.approx([c.amplitude for c in b], rel=1e-9)


def test_limit_cycles_none_above_the_turning_point(case_model, V0):
    assert limit_cycles(case_model("both"), 2.2 * V0) == []


def test_limit_cycles_linear_gear_has_none(linear_model, V0):
    assert limit_cycles(linear_model, 1.2 * V0) == []


def test_section_map_sign_change_brackets_the_cycle(case_model, V0):
    m = case_model("freeplay")
    (lc,) = limit_cycles(m, 0.92 * V0, use_perturbation=False)
    rows = scan_section_map(m, 0.92 * V0, [0.8 * lc.amplitude, 1.25 * lc.amplitude])
    (w1, g1, _, _), (w2, g2, _, _) = rows
    assert w1 < lc.state[0] < w2
    assert g1 > 0 > g2  # a stable cycle: + below, - above


# ---------------------------------------------------------------------------------------
# scale invariance of the piecewise-linear system
# ---------------------------------------------------------------------------------------
@settings(max_examples=6, deadline=None)
@given(c=st.floats(0.2, 5.0), which=st.sampled_from(["friction", "freeplay"]))
def test_cycle_amplitude_proportional_to_the_nonlinearity(case_model, gear, V0, c, which):
    """Friction only (freeplay only) the amplitude scales with C_cf (theta_fp), the frequency not."""
    ratio = 1.22 if which == "friction" else 0.92
    base = case_model(which)
    (lc,) = limit_cycles(base, ratio * V0, use_perturbation=False)
    nl = base.nonlinear
    mc = ShimmyModel(gear, Nonlinearities(c * nl.coulomb_friction, c * nl.freeplay))
    lcc = periodic_orbit(mc, ratio * V0, (c * lc.amplitude * 1.1, lc.omega))
    assert lcc.amplitude == pytest.approx(c * lc.amplitude, rel=1e-9)
    assert lcc.omega == pytest.approx(lc.omega, rel=1e-9)


# ---------------------------------------------------------------------------------------
# continuation
# ---------------------------------------------------------------------------------------
def test_fig3_branch_turning_point_and_stability(fig3_branch, V0):
    br = fig3_branch
    assert br.reference_speed == V0
    assert len(br.turning_points) == 1
    tp = br.turning_points[0]
    ratios = np.array([p.speed for p in br.points]) / V0
    k = int(np.argmax(ratios))
    assert tp.speed / V0 >= ratios.max() - 1e-12
    # stable up to the fold, unstable after it
    assert all(p.stable for p in br.points[: k - 1])
    assert not any(p.stable for p in br.points[k + 2:])
    assert br.end_reason.startswith(END_AMPLITUDE_UNBOUNDED)


def test_fig3_turning_point_located_to_1e_4(fig3_branch, case_model, V0):
    """Independent check: just below the fold two cycles exist; just above, none.

    The two cycles near the fold are found by shooting from the fold cycle; above it the
    reduced section map, on a fine grid around the fold amplitude, has no sign change.
    """
    m = case_model("both")
    tp = fig3_branch.turning_points[0]
    below = tp.speed - 1e-4 * V0
    above = tp.speed + 1e-4 * V0
    # the scan's grid is in theta_dot at theta = 0 over the linear frequency: centre it on the fold cycle
    k = int(np.argmax([p.speed for p in fig3_branch.points]))
    a_f = fig3_branch.points[k].state[0] / oscillatory_eigenvector(m, tp.speed)[0].imag
    grid = np.geomspace(0.8 * a_f, 1.25 * a_f, 120)
    g_below = [r[1] for r in scan_section_map(m, below, grid)]
    g_above = [r[1] for r in scan_section_map(m, above, grid)]
    assert np.sum(np.diff(np.sign(g_below)) != 0) == 2
    assert np.sum(np.diff(np.sign(g_above)) != 0) == 0  # above the fold no cycle: all motion grows
    assert np.all(np.array(g_above) > 0)


def test_branch_range_end_friction_only(case_model, V0):
    br = continue_branch(case_model("friction"), 1.5 * V0, 1.1 * V0)
    assert br.end_reason.startswith(END_RANGE)
    assert br.points[-1].speed == pytest.approx(1.1 * V0, rel=1e-12)
    assert not any(p.stable for p in br.points)
    amps = [p.amplitude for p in br.points]
    assert np.all(np.diff(amps) > 0)  # grows toward V0 (amplitude ~ C_cf / (V - V0))


def test_branch_progress_callback_sees_every_point_and_changes_nothing(case_model, V0):
    """The progress callback is called once per point, in order, with the point's speed; the
    branch is the same with and without it; a bar off a terminal draws nothing."""
    seen = []
    br = continue_branch(case_model("friction"), 1.5 * V0, 1.1 * V0,
                         progress=lambda n, total, value: seen.append((n, total, value)))
    assert [s[0] for s in seen] == list(range(1, len(br.points) + 1))
    assert all(s[1] == 400 for s in seen)
    assert [s[2] for s in seen] == pytest.approx([p.speed for p in br.points], rel=1e-12)
    quiet = continue_branch(case_model("friction"), 1.5 * V0, 1.1 * V0, progress=True)  # stderr is not a tty
    assert [p.amplitude for p in quiet.points] == [p.amplitude for p in br.points]


def test_branch_dR_dV_variational_equals_central_difference(case_model, V0):
    """The continuation's Jacobian column dR/dV by the variational equations against the central
    difference (two flows at V/V0 +- 1e-7): they agree to 1e-6 relative (the difference's error)."""
    from shimmylib.exact.continuation import _Continuation

    m = case_model("both")
    br = continue_branch(m, 0.92 * V0, 1.2 * V0, max_points=3)
    ref = ShootingProblem(m, V0)
    cont = _Continuation(m, V0, ref.omega_lin, ref.shape, V0)
    for p in br.points:
        z = cont.z_of(ref.x_of(np.array(p.state), p.period / 2), p.speed)
        _, J, _ = cont.residual(z)
        x = cont.x_of(z)
        fd = cont.dR_dp_central(z, x, cont.rscale(x[cont.ip]))
        assert np.abs(J[:, -1] - fd).max() <= 1e-6 * np.abs(fd).max()


def test_branch_freeplay_only_grows_without_bound_at_v0(case_model, V0):
    br = continue_branch(case_model("freeplay"), 0.8 * V0, 1.2 * V0)
    assert br.end_reason.startswith(END_AMPLITUDE_UNBOUNDED)
    assert all(p.stable for p in br.points)
    assert br.points[-1].speed < V0


def test_branch_both_ends_by_grazing_below_v0(case_model, V0):
    """Going down in speed the symmetric Fig. 3 branch ends where an extremum of theta
    touches the band edge (a grazing bifurcation), near V/V0 = 0.77."""
    m = case_model("both")
    br = continue_branch(m, 0.9 * V0, 0.3 * V0)
    assert br.end_reason.startswith(END_GRAZING)
    last = br.points[-1]
    _, info = periodic_orbit(m, last.speed, last, full_output=True)
    assert grazing_margins(m, info.events)["band"] < 1e-2


def test_continue_branch_no_cycle_is_an_input_error(case_model, V0):
    with pytest.raises(ShimmyInputError, match=r"^speed_ratio: no limit cycle to continue at V/V0 = 3\b"):
        continue_branch(case_model("both"), 3.0 * V0, 3.5 * V0)


def test_bad_input(case_model):
    m = case_model("both")
    with pytest.raises(ShimmyInputError, match="^speed:"):
        periodic_orbit(m, -1.0, (1e-3, 100.0))
    with pytest.raises(ShimmyInputError, match="^guess:"):
        periodic_orbit(m, 5.0, (1e-3, 100.0, 1.0, 2.0))
    with pytest.raises(ShimmyInputError, match="^amplitude_range:"):
        limit_cycles(m, 5.0, amplitude_range=(1e-3, 1e-4))


@pytest.mark.parametrize("ratio", [0.6, 0.92, 1.4])
def test_flow_shared_eigendecomposition_is_the_state_matrix_one(case_model, V0, ratio):
    """The flow's one eigendecomposition per speed (shared by its modes and the linear mode) is that of the
    system's own A(V) (independent: M, K(V) from the system, not A0 + V dA/dV), and each mode's closed form
    solves its field: q(t) from the shared P, Lambda against expm of [[A, b], [0, 0]]."""
    import scipy.linalg

    from shimmylib.exact.flow import clear_caches

    model = case_model("both")
    V = ratio * V0
    clear_caches(systems=False)
    flow = PiecewiseAffineFlow(model, V)
    A_sys = model.system.state_matrix(V)
    lam_s, u_s = oscillatory_eigenvector(model, V)
    lam_f, u_f = oscillatory_eigenvector(model, V, eig=flow.linear_eig())
    assert abs(lam_f - lam_s) <= 1e-10 * abs(lam_s)
    assert np.max(np.abs(u_f - u_s)) <= 1e-9 * np.max(np.abs(u_s))
    assert np.max(np.abs(flow.linear_state_matrix() - A_sys)) <= 1e-12 * np.max(np.abs(A_sys))
    q0 = np.array([1.5e-4, 2e-3, -1e-5])[: flow.n]
    for mode in [(1, 1), (-1, 1), (1, -1), (0, 0)]:
        md = flow.mode_data(mode)
        n = flow.n
        B = np.zeros((n + 1, n + 1))
        B[:n, :n] = md.A
        B[:n, n] = md.b
        t = 0.013
        want = (scipy.linalg.expm(B * t) @ np.append(q0, 1.0))[:n]
        assert np.max(np.abs(md.state(q0, t) - want)) <= 1e-10 * np.max(np.abs(want))


def test_branch_reference_speed_is_v0_on_every_call(case_model, V0):
    """V0 is computed once per system for continue_branch: every call still reports the gear's V0."""
    model = case_model("both")
    for _ in range(2):
        br = continue_branch(model, 1.3 * V0, 1.35 * V0, max_points=3)
        assert abs(br.reference_speed / V0 - 1) <= 1e-12
