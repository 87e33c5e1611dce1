"""Harmonic balance at the true speed: quadrature, closed forms, python-control, Floquet."""

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib import harmonic_balance as hbm
from shimmylib.errors import ShimmyInputError
from shimmylib.linear import critical_speeds, linear_shimmy_speed
from shimmylib.multiple_scales import fourier_coefficient, model_terms

LBF_IN = 0.1129848290276167  # N*m


def _model(coulomb, freeplay, gated=True):
    return ShimmyModel(appendix_b(), nonlinearities_from(coulomb, freeplay, friction_gated_by_freeplay=gated))


@pytest.fixture(scope="module")
def both():
    return _model("100 lbf*in", "1e-4 rad")


@pytest.fixture(scope="module")
def v0(both):
    return linear_shimmy_speed(both).speed


@pytest.fixture(scope="module")
def setting():
    """``setting(coulomb, freeplay)``: (model, V0), each built once per module."""
    cache = {}

    def get(coulomb, freeplay):
        if (coulomb, freeplay) not in cache:
            m = _model(coulomb, freeplay)
            cache[coulomb, freeplay] = (m, linear_shimmy_speed(m).speed)
        return cache[coulomb, freeplay]

    return get


@pytest.fixture(scope="module")
def hb_cycles(setting):
    """``hb_cycles(coulomb, freeplay, ratio)``: the harmonic-balance cycles at V/V0, computed once per module."""
    cache = {}

    def get(coulomb, freeplay, ratio):
        if (coulomb, freeplay, ratio) not in cache:
            m, V0 = setting(coulomb, freeplay)
            cache[coulomb, freeplay, ratio] = hbm.limit_cycles(m, ratio * V0)
        return cache[coulomb, freeplay, ratio]

    return get


@pytest.fixture(scope="module")
def fig3(hb_cycles):
    """``fig3(ratio)``: the harmonic-balance cycles with both nonlinearities (100 lbf*in, 1e-4 rad)."""
    return lambda ratio: hb_cycles("100 lbf*in", "1e-4 rad", ratio)


@pytest.fixture(scope="module")
def exact_cycles(setting):
    """``exact_cycles(coulomb, freeplay, ratio)``: shooting cycles with Floquet stability
    (:func:`shimmylib.orbits.limit_cycles`), computed once per module."""
    from shimmylib import orbits

    cache = {}

    def get(coulomb, freeplay, ratio):
        if (coulomb, freeplay, ratio) not in cache:
            m, V0 = setting(coulomb, freeplay)
            cache[coulomb, freeplay, ratio] = orbits.limit_cycles(m, ratio * V0)
        return cache[coulomb, freeplay, ratio]

    return get


# ---------------------------------------------------------------------------------------------
# the quadrature and the describing functions
# ---------------------------------------------------------------------------------------------
@settings(deadline=None, max_examples=40)
@given(
    amp=st.floats(1e-5, 1e-2),
    re=st.floats(-2, 2),
    im=st.floats(-2, 2),
    wdot=st.floats(10, 300),
)
def test_batched_quadrature_equals_fourier_coefficient(amp, re, im, wdot):
    """first_harmonics is fourier_coefficient (Eqs. 24-25) batched: F1 = 2 f^(+1) with 2A u = Q."""
    m = _model("100 lbf*in", "1e-4 rad")
    Q = amp * np.array([1j * wdot * (1 + 0.1j), 1.0, re + 1j * im])
    for t in model_terms(m):
        ref = 2 * fourier_coefficient(t.force, Q, 0.5, t.surfaces)
        got = hbm.first_harmonics(t.force, np.array([Q, 2 * Q]), t.surfaces)[0]
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("coulomb,freeplay,gated", [
    ("100 lbf*in", "1e-4 rad", True),
    ("100 lbf*in", "1e-4 rad", False),
    ("100 lbf*in", "0 rad", True),
    ("0 lbf*in", "1e-4 rad", True),
    ("500 lbf*in", "1.5e-3 rad", True),
])
def test_general_quadrature_equals_the_closed_form_describing_functions(coulomb, freeplay, gated, v0):
    """N(X, i omega) from the switching-phase quadrature vs the dead-zone DF + 4C(1 - theta_fp/X)/(pi X omega)."""
    m = _model(coulomb, freeplay, gated)
    hb = hbm.harmonic_balance(m)
    fp = m.nonlinear.freeplay or 1e-4
    for X in fp * np.array([0.3, 0.999, 1.001, 1.7, 3.0, 10.0, 1e3]):
        for w in (30.0, 106.6, 250.0):
            got = complex(hb.describing_function(X, 1j * w, 1.3 * v0)[0])
            ref = complex(hbm.gear_describing_function(m, X, w))
            assert abs(got - ref) <= 1e-11 * m.gear.torsional_stiffness, (X, w, got, ref)
            # the root search's D on the axis (the terms' closed forms) is the quadrature's D
            fast = complex(hb.axis_balance(X, np.array([w]), 1.3 * v0)[0])
            slow = complex(hb.balance(X, 1j * w, 1.3 * v0)[0])
            assert abs(fast - slow) <= 1e-11 * m.gear.torsional_stiffness, (X, w, fast, slow)


def test_gated_coulomb_first_harmonic_by_brute_force():
    """The derivation of c_eq: a uniform 2**20-point sum of C sgn(sin psi)[|cos psi| >= r] e^{-i psi} / pi."""
    psi = (np.arange(2**20) + 0.5) * 2 * np.pi / 2**20
    C = 100 * LBF_IN
    for r in (0.0, 0.3, 0.8):
        torque = C * np.sign(np.sin(psi)) * (np.abs(np.cos(psi)) >= r)  # -C sgn(theta_dot), theta_dot = -X w sin
        F1 = np.mean(torque * np.exp(-1j * psi)) * 2
        X, w = 1e-3, 80.0
        c_eq = hbm.coulomb_equivalent_damping(X, w, C, r * X)
        # the torque's first harmonic is -c_eq * (theta_dot's phasor i w X)
        assert abs(F1 - (-c_eq * 1j * w * X)) <= 1e-5 * C


def test_dead_zone_df_limits():
    k, a = 2.0, 1e-4
    assert hbm.dead_zone_describing_function(0.5 * a, k, a) == pytest.approx(0.0, abs=1e-15)
    assert hbm.dead_zone_describing_function(a, k, a) == pytest.approx(0.0, abs=1e-15)
    # large X: N = k (1 - 4 a / (pi X) + O((a/X)^3))
    X = 1e3 * a
    assert hbm.dead_zone_describing_function(X, k, a) == pytest.approx(k * (1 - 4 * a / (np.pi * X)), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# the roots
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ratio", [0.92, 1.32, 1.63])
def test_roots_solve_the_full_vector_balance(both, v0, fig3, ratio):
    """Each root solves (i omega M + K) X u = F1(X u) in every row, not only the reduced scalar equation."""
    hb = hbm.harmonic_balance(both)
    speed = ratio * v0
    cycles = fig3(ratio)
    assert cycles
    for c in cycles:
        _, u = hb.linear_response(1j * c.omega, speed)
        Q = c.amplitude * u[0]
        assert Q[1] == pytest.approx(c.amplitude, rel=1e-14)  # theta = X cos(omega t): X is its peak
        lhs = (1j * c.omega * both.mass_matrix() + both.stiffness_matrix(speed)) @ Q
        rhs = sum(hbm.first_harmonics(t.force, Q, t.surfaces) for t in model_terms(both))
        scale = both.gear.torsional_stiffness * c.amplitude
        assert np.abs(lhs - rhs).max() <= 1e-9 * scale


def test_close_pair_near_the_turning_point_is_found(both, v0):
    """Just below the HB fold the stable and unstable cycles are close; both are found."""
    br = hbm.harmonic_balance_branch(both, 1.5 * v0, 1.75 * v0)
    assert len(br.turning_points) == 1
    tp = br.turning_points[0]
    below = hbm.limit_cycles(both, tp.speed * (1 - 1e-6))
    above = hbm.limit_cycles(both, tp.speed * (1 + 1e-6))
    assert [c.stable for c in below] == [True, False]
    assert below[0].amplitude < tp.amplitude < below[1].amplitude
    assert below[1].amplitude / below[0].amplitude - 1 < 0.02  # a close pair (the grid ratio is 1.039)
    assert above == []


def test_closed_forms_give_the_roots_of_the_general_quadrature(both, v0):
    """The root search with the built-in terms' closed forms finds the cycles the generic
    switching-phase quadrature finds (a HarmonicBalance without closed forms), to 1e-10."""
    fast = hbm.harmonic_balance(both)
    slow = hbm.HarmonicBalance(both, hbm.system_terms(both), hbm.output_index(both))
    assert len(fast._closed) == 2 and not fast._generic and len(slow._generic) == 2
    for ratio in (1.63,):  # both cycles lie in 1e-5 to 1e-2 rad (searched by both, at the default grid density)
        a, b = fast.roots(ratio * v0, (1e-5, 1e-2)), slow.roots(ratio * v0, (1e-5, 1e-2))
        assert len(a) == len(b) == 2
        for (x, w), (x2, w2) in zip(a, b):
            assert x == pytest.approx(x2, rel=1e-10)
            assert w == pytest.approx(w2, rel=1e-10)


@pytest.mark.parametrize("ratio", [1.07, 1.22, 1.83])
def test_friction_only_cycle_is_the_linear_gear_with_equivalent_damping(ratio):
    """Friction only, the DF is exactly a viscous damping c_eq = 4C/(pi X omega): the gear with
    C_theta + c_eq has a critical speed at V with frequency omega (linear.critical_speeds, eigenvalues)."""
    m = _model("100 lbf*in", "0 rad")
    V = ratio * linear_shimmy_speed(m).speed
    (c,) = hbm.limit_cycles(m, V)
    c_eq = float(hbm.coulomb_equivalent_damping(c.amplitude, c.omega, m.nonlinear.coulomb_friction))
    damped = ShimmyModel(dataclasses.replace(m.gear, torsional_damping=m.gear.torsional_damping + c_eq))
    crit = min(critical_speeds(damped, (0.5 * V, 2 * V)), key=lambda k: abs(k.speed - V))
    assert crit.speed == pytest.approx(V, rel=1e-9)
    assert crit.omega == pytest.approx(c.omega, rel=1e-9)


@settings(deadline=None, max_examples=6)
@given(eps=st.floats(3e-3, 3e-2))
def test_friction_only_tends_to_the_perturbation_solution_near_v0(eps):
    """Near V0 (large amplitude) HB and multiple scales share the leading order: their amplitude
    ratio differs from 1 by O(eps) and the frequency by O(eps) relative, eps = V/V0 - 1."""
    from shimmylib import multiple_scales

    m = _model("100 lbf*in", "0 rad")
    V0 = linear_shimmy_speed(m).speed
    (h,) = hbm.limit_cycles(m, (1 + eps) * V0)
    (p,) = multiple_scales.limit_cycles(m, (1 + eps) * V0)
    assert abs(h.amplitude / p.amplitude - 1) <= 2.0 * eps
    assert abs(h.omega / p.omega - 1) <= 0.1 * eps


def test_forces_in_two_rows_are_refused():
    class Term:
        surfaces = ()

        @staticmethod
        def force(q):
            return np.c_[np.sign(q[:, 0]), np.sign(q[:, 1]), 0 * q[:, 2]]

    m = _model("0 lbf*in", "0 rad")
    with pytest.raises(ShimmyInputError, match="one row"):
        hbm.HarmonicBalance(m, [Term()], 1)


def test_linear_gear_has_no_cycle(v0):
    assert hbm.limit_cycles(_model("0 lbf*in", "0 rad"), 1.2 * v0) == []


# ---------------------------------------------------------------------------------------------
# python-control
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ratio", [0.92, 1.02, 1.32, 1.63])
def test_same_cycles_as_python_control(both, v0, fig3, ratio):
    """control.describing_function_response on H(s) torque -> theta with the gear's dead zone +
    gated Coulomb DescribingFunctionNonlinearity: the same (X, omega) to 1e-6 relative."""
    ours = fig3(ratio)
    theirs = hbm.control_intersections(both, ratio * v0)
    assert len(theirs) == len(ours) >= 1
    for (X, w), c in zip(theirs, ours):
        assert X == pytest.approx(c.amplitude, rel=1e-6)
        assert w == pytest.approx(c.omega, rel=1e-6)


def test_control_nonlinearity_time_domain_matches_its_describing_function(both, v0):
    """python-control's own numerical DF of our __call__ (the memory nonlinearity on a sine) agrees
    with the closed form it reports, to the accuracy of its 100-point rectangle rule."""
    import control

    _, F, _, _ = hbm.control_loop(both, v0)
    for a in (1.5, 3.0, 10.0):
        numeric = control.describing_function(F, a, num_points=4000, try_method=False)
        assert abs(numeric - F.describing_function(a)) <= 2e-3 * abs(F.describing_function(a))


# ---------------------------------------------------------------------------------------------
# stability: Loeb criterion vs Floquet multipliers of the exact cycles
# ---------------------------------------------------------------------------------------------
SETTINGS = {
    "fig1": ("100 lbf*in", "0 rad", [1.07, 1.22, 1.83]),
    "fig2": ("0 lbf*in", "1e-4 rad", [0.2, 0.51, 0.92, 0.97]),
    "fig3": ("100 lbf*in", "1e-4 rad", [0.5, 0.92, 1.02, 1.32, 1.63, 1.9]),
    "fig4_cf25": ("25 lbf*in", "1e-4 rad", [0.5, 0.95, 1.05]),
    "fig4_cf50": ("50 lbf*in", "1e-4 rad", [0.5, 1.05]),
    "fig5_fp0005": ("500 lbf*in", "5e-4 rad", [0.9, 1.05]),
    "fig5_fp00075": ("500 lbf*in", "7.5e-4 rad", [0.5, 1.05]),
    "fig5_fp0010": ("500 lbf*in", "1e-3 rad", [0.9, 1.05]),
    "fig5_fp0015": ("500 lbf*in", "1.5e-3 rad", [0.5, 0.95, 1.01, 1.05]),
}

#: Where the two disagree (a finding, recorded): at Fig. 5 theta_fp = 7.5e-4 rad and V/V0 = 0.5 the
#: exact gear has a stick-slip pair (unstable 1.368e-3 rad at 5.15 Hz below a stable 1.734e-3 rad
#: at 4.42 Hz); the first harmonic sees one stable cycle (1.205e-3 rad, 6.80 Hz).
DISAGREE = {("fig5_fp00075", 0.5): ([True], [False, True])}


@pytest.mark.parametrize("key,ratio", [(k, r) for k, (_, _, rs) in SETTINGS.items() for r in rs])
def test_loeb_stability_agrees_with_floquet(key, ratio, hb_cycles, exact_cycles):
    coulomb, freeplay, _ = SETTINGS[key]
    hb = [c.stable for c in hb_cycles(coulomb, freeplay, ratio)]
    exact = [c.stable for c in exact_cycles(coulomb, freeplay, ratio)]
    assert (hb, exact) == DISAGREE.get((key, ratio), (exact, exact))


# ---------------------------------------------------------------------------------------------
# branch, scorecard helper and command line
# ---------------------------------------------------------------------------------------------
def test_branch_points_are_cycles_and_fold_is_a_fold(both, v0):
    br = hbm.harmonic_balance_branch(both, 0.9 * v0, 2.0 * v0)
    hb = hbm.harmonic_balance(both)
    for p in br.points[:: max(len(br.points) // 15, 1)]:
        d = hb.balance(p.amplitude, 1j * p.omega, p.speed)[0]
        assert abs(d) <= 1e-9 * both.gear.torsional_stiffness
    (tp,) = br.turning_points
    assert 1.5 < tp.speed / v0 < 1.8
    # the stable part below the fold, the unstable part above it in amplitude
    assert all(p.stable for p in br.points if p.amplitude < 0.98 * tp.amplitude)
    assert not any(p.stable for p in br.points if p.amplitude > 1.02 * tp.amplitude)


def test_claim_value(both, v0, fig3):
    cycles = fig3(1.32)
    assert hbm.claim_value(both, 1.32 * v0, "stable", "amplitude") == cycles[0].amplitude
    assert hbm.claim_value(both, 1.32 * v0, "unstable", "frequency") == cycles[1].frequency_hz
    assert hbm.claim_value(both, 2.0 * v0, "stable", "amplitude") is None


def test_cli_limit_cycles_and_branch(fig3):
    """--method harmonic-balance answers with the same JSON (the same keys) as the other methods
    (the perturbation method adds its own "validity" note)."""
    from shimmylib.cli import main

    def run(*argv):
        out = io.StringIO()
        assert main(list(argv), out=out) == 0
        return json.loads(out.getvalue())

    nl = ["--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--json"]
    data = run("limit-cycles", "--speed-ratio", "1.32", *nl, "--method", "harmonic-balance")
    ref = run("limit-cycles", "--speed-ratio", "1.32", *nl, "--method", "perturbation")
    ours = fig3(1.32)
    assert data["speed_ratio"] == 1.32
    assert set(data) == set(ref)
    assert [set(c) for c in data["limit_cycles"]] == [set(c) - {"validity"} for c in ref["limit_cycles"]]
    assert [c["stable"] for c in data["limit_cycles"]] == [True, False]
    assert [c["amplitude_rad"] for c in data["limit_cycles"]] == pytest.approx([c.amplitude for c in ours], rel=1e-12)
    data = run("branch", "--from", "1.5", "--to", "1.75", *nl, "--method", "harmonic-balance")
    ref = run("branch", "--from", "1.5", "--to", "1.9", *nl, "--method", "perturbation")
    assert len(data["turning_points"]) == 1 and data["points"]
    assert set(data) == set(ref)
    assert set(data["points"][0]) == set(ref["points"][0]) - {"validity"}
    assert set(data["turning_points"][0]) == set(ref["turning_points"][0]) - {"validity"}


@settings(deadline=None, max_examples=3)
@given(k=st.floats(0.2, 8.0), ratio=st.sampled_from([0.92, 1.32]))
def test_similarity_law(k, ratio):
    """The gear is piecewise linear and homogeneous: friction and freeplay scaled by k scale every
    harmonic-balance amplitude by k and leave frequencies and stability unchanged."""
    a = _model("100 lbf*in", "1e-4 rad")
    b = ShimmyModel(appendix_b(), dataclasses.replace(a.nonlinear, coulomb_friction=k * a.nonlinear.coulomb_friction,
                                                     freeplay=k * a.nonlinear.freeplay))
    V = ratio * linear_shimmy_speed(a).speed
    ca, cb = hbm.limit_cycles(a, V), hbm.limit_cycles(b, V)
    assert [c.stable for c in ca] == [c.stable for c in cb]
    for x, y in zip(ca, cb):
        assert y.amplitude == pytest.approx(k * x.amplitude, rel=1e-9)
        assert y.omega == pytest.approx(x.omega, rel=1e-9)


@pytest.mark.parametrize("ratio", [0.2, 0.92, 1.63])
def test_one_frequency_root_at_every_amplitude(both, v0, ratio):
    """The premise of following one frequency branch: Re D(X, i omega) = 0 has one root at each X."""
    hb = hbm.harmonic_balance(both)
    grid = np.geomspace(1e-9, 1.0, 200)
    counts = [len(w) for w in hb._scan(ratio * v0, grid)]
    assert counts == [1] * len(grid)


class _TwoMasses:
    """Another system: two coupled masses, negative viscous damping on the first (self-excited),
    cubic damping -c3 v1^3 as the nonlinear term. State (v1, x1, v2, x2); the force acts in row 0.
    The transfer function force -> x1 has a zero at omega^2 = (k2 + kc)/m2 = 1.1 on the axis."""

    c, c3, kc = -0.02, 0.5, 0.1

    def mass_matrix(self):
        return np.diag([1.0, 1.0, 1.0, 1.0])

    def stiffness_matrix(self, V):
        kc = self.kc
        return np.array([[self.c, 1 + kc, 0, -kc], [-1, 0, 0, 0], [0, -kc, 0, 1 + kc], [0, 0, -1, 0]], dtype=float)


def test_general_method_on_another_system():
    """HB of any single-input system: both cycles of the two-mass system, in closed form.

    Re D = 1.1 - w^2 - 0.01/(1.1 - w^2) = 0 at w^2 = 1.0 and 1.2 (not at the pole w^2 = 1.1);
    Im D = w (c + 3/4 c3 w^2 X^2) = 0 at X = sqrt(-4c / (3 c3 w^2))."""
    sys = _TwoMasses()

    class Cubic:
        surfaces = ()

        @staticmethod
        def force(q):
            out = np.zeros_like(q)
            out[:, 0] = -sys.c3 * q[:, 0] ** 3
            return out

    hb = hbm.HarmonicBalance(sys, [Cubic()], output=1, frequency_range=(0.1, 10.0))
    assert hb.input_row == 0
    roots = hb.roots(1.0, amplitude_range=(1e-3, 10.0))
    expected = sorted((np.sqrt(-4 * sys.c / (3 * sys.c3 * w2)), np.sqrt(w2)) for w2 in (1.0, 1.2))
    assert len(roots) == 2
    for (X, w), (X_ref, w_ref) in zip(roots, expected):
        assert X == pytest.approx(X_ref, rel=1e-10)
        assert w == pytest.approx(w_ref, rel=1e-12)
    # the frequency scan never returns the pole of 1/G at w^2 = 1.1, on a coarse grid or a fine one
    for points in (7, 32, 1000):
        coarse = hbm.HarmonicBalance(sys, [Cubic()], output=1, frequency_range=(0.1, 10.0), frequency_points=points)
        assert coarse.frequency_roots(0.3, 1.0) == pytest.approx([1.0, np.sqrt(1.2)], rel=1e-12)


def test_the_same_gear_in_another_coordinate_system_gives_the_same_cycles():
    """The Appendix B gear as a [state_space] file (states and rows reordered, y in mm, lbf*in,
    in/s) has the built-in gear's harmonic-balance cycles to 1e-9, with the terms' closed forms
    recognised in its geometry (the friction on the output's rate, gated on the output)."""
    from shimmylib.system import load_system

    ss = load_system(Path(__file__).parent / "data" / "appendix_b_state_space.toml")
    builtin = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    v0 = linear_shimmy_speed(builtin).speed
    assert all(f is not None for f in hbm.term_closed_forms(ss, hbm.system_terms(ss)))
    for ratio in (0.92, 1.32, 1.63):
        ours = hbm.limit_cycles(ss, ratio * v0)
        ref = hbm.limit_cycles(builtin, ratio * v0)
        assert len(ours) == len(ref) > 0
        for a, b in zip(ours, ref):
            assert a.amplitude == pytest.approx(b.amplitude, rel=1e-9)
            assert a.omega == pytest.approx(b.omega, rel=1e-9)
            assert a.stable == b.stable
