import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq, fsolve

from shimmylib import ShimmyModel, nonlinearities_from
from shimmylib import closed_forms as cf
from shimmylib.multiple_scales import (
    MultipleScales,
    fourier_coefficient,
    limit_cycles,
    multiple_scales,
    perturbation_branch,
)

#: Every setting of Figs. 1-5: (coulomb friction, freeplay, speed ratios drawn).
FIGURE_SETTINGS = [
    ("100 lbf*in", "0 rad", np.linspace(1.02, 2.0, 8)),  # Fig. 1
    ("0 lbf*in", "1e-4 rad", np.linspace(0.1, 0.99, 8)),  # Fig. 2
    ("100 lbf*in", "1e-4 rad", np.linspace(0.2, 1.9, 8)),  # Fig. 3
    ("25 lbf*in", "1e-4 rad", np.linspace(0.2, 1.9, 6)),  # Fig. 4
    ("50 lbf*in", "1e-4 rad", np.linspace(0.2, 1.9, 6)),
    ("500 lbf*in", "0.0005 rad", np.linspace(0.2, 1.9, 6)),  # Fig. 5
    ("500 lbf*in", "0.00075 rad", np.linspace(0.2, 1.9, 6)),
    ("500 lbf*in", "0.0010 rad", np.linspace(0.2, 1.9, 6)),
    ("500 lbf*in", "0.0015 rad", np.linspace(0.2, 1.9, 6)),
]


def _dense_uniform(force, u, A, n=2**18):
    psi = (np.arange(n) + 0.5) * 2 * np.pi / n
    q0 = 2 * A * np.real(np.outer(np.exp(1j * psi), u))
    return (np.exp(-1j * psi) @ force(q0)) / n


@pytest.mark.parametrize("name", ["friction", "freeplay", "both"])
def test_fourier_coefficient_converges_to_the_fine_grid(case_model, name):
    """Exact switching-point quadrature against a 2^18-point midpoint rule (error O(1/n))."""
    m = case_model(name)
    ms = multiple_scales(m)
    u, _ = ms.eigenvectors
    for A in (3e-5, 5.2e-5, 2e-4, 3e-3):
        exact = fourier_coefficient(m.nonlinear_force, u, A, m.switching_surfaces())
        fine = _dense_uniform(m.nonlinear_force, u, A)
        scale = max(m.nonlinear.coulomb_friction, m.gear.torsional_stiffness * m.nonlinear.freeplay)
        assert abs(exact - fine).max() < 1e-4 * scale


def test_fourier_coefficient_of_sgn_is_2i_over_pi(case_model):
    """(1/2pi) int sgn(-sin psi) e^{-i psi} d psi = 2i/pi, the step behind Eq. (68)."""
    m = case_model("friction")
    ms = multiple_scales(m, normalization="cos")
    u, _ = ms.eigenvectors
    f = fourier_coefficient(m.friction_force, u, 1e-3, m.switching_surfaces())
    assert f[0] == pytest.approx(-m.nonlinear.coulomb_friction * 2j / np.pi, rel=1e-13)


@pytest.mark.parametrize("coulomb, freeplay, ratios", FIGURE_SETTINGS)
def test_general_method_equals_the_closed_forms(gear, V0, coulomb, freeplay, ratios):
    """(a) == (b) to 1e-8 relative: G(A), omega(A) and the roots at every setting of Figs. 1-5."""
    m = ShimmyModel(gear, nonlinearities_from(coulomb, freeplay))
    ms = multiple_scales(m)
    fp = m.nonlinear.freeplay
    amplitudes = np.geomspace(max(fp, 1e-6) / 2 * (1 + 1e-9), 0.05, 25)
    for r in ratios:
        V = r * V0
        for A in amplitudes:
            b, g, d = ms.beta(V), ms.gamma(A), ms.delta(A)
            scale = abs(b.real * A) + abs(g.real) + abs(d.real)
            assert abs(ms.amplitude_function(A, V) - cf.amplitude_function(m, A, V, ms.V0, ms.omega0)) <= 1e-8 * scale
            w = ms.frequency(A, V)
            assert cf.frequency(m, A, V, ms.V0, ms.omega0) == pytest.approx(w, rel=1e-8)
        # roots of the closed-form G found independently, by a dense scan of its own
        G = lambda a: cf.amplitude_function(m, a, V, ms.V0, ms.omega0)  # noqa: E731
        grid = np.geomspace(max(fp, 1e-7) / 2 * (1 + 1e-9), 0.5, 1500)
        vals = np.array([G(a) for a in grid])
        closed_roots = [brentq(G, grid[i], grid[i + 1], xtol=1e-16) for i in np.flatnonzero(vals[:-1] * vals[1:] < 0)]
        general_roots = [a for a in ms.amplitude_roots(V) if 2 * a >= fp]
        assert general_roots == pytest.approx(closed_roots, rel=1e-8)


def test_friction_only_amplitude_eq_46(case_model, V0):
    m = case_model("friction")
    ms = multiple_scales(m)
    for r in (1.07, 1.22, 1.83):
        (lc,) = limit_cycles(m, r * V0)
        assert lc.amplitude == pytest.approx(cf.friction_only_amplitude(m, r * V0, ms.V0, ms.omega0), rel=1e-10)


def test_section_iv_a_friction_only(case_model, V0):
    """An unstable cycle above V0, none below (Sec. IV.A, Fig. 1)."""
    m = case_model("friction")
    for r in np.linspace(0.1, 0.99, 12):
        assert limit_cycles(m, r * V0) == []
    for r in np.linspace(1.01, 3.0, 12):
        cycles = limit_cycles(m, r * V0)
        assert len(cycles) == 1 and not cycles[0].stable


def test_section_iv_b_freeplay_only(case_model, V0):
    """A stable cycle below V0, none above (Sec. IV.B, Fig. 2)."""
    m = case_model("freeplay")
    for r in np.linspace(0.1, 0.99, 12):
        cycles = limit_cycles(m, r * V0)
        assert len(cycles) == 1 and cycles[0].stable
    for r in np.linspace(1.01, 3.0, 12):
        assert limit_cycles(m, r * V0) == []


def test_section_iv_c_friction_and_freeplay(case_model, V0):
    """Stable below V0; stable and unstable above; a turning point; a finite cycle at V0 (Fig. 3)."""
    m = case_model("both")
    for r in (0.3, 0.6, 0.92):
        cycles = limit_cycles(m, r * V0)
        assert [c.stable for c in cycles] == [True]
    at_v0 = limit_cycles(m, V0)
    assert len(at_v0) == 1 and at_v0[0].stable and np.isfinite(at_v0[0].amplitude)
    for r in (1.02, 1.32, 1.63):
        cycles = limit_cycles(m, r * V0)
        assert [c.stable for c in cycles] == [True, False]
    branch = perturbation_branch(m, 0.2 * V0, 2.5 * V0)
    assert len(branch.turning_points) == 1
    tp = branch.turning_points[0]
    assert limit_cycles(m, tp.speed * 1.001) == []


def test_turning_point_solves_g_and_its_slope(case_model, V0):
    """Turning point: G = 0 and dG/dA = 0 together, solved independently with fsolve."""
    m = case_model("both")
    ms = multiple_scales(m)
    (tp,) = perturbation_branch(m, 0.2 * V0, 2.5 * V0).turning_points
    A0, V_tp = tp.amplitude / 2, tp.speed

    def eqs(x):
        A, V = x[0] * A0, x[1] * V0
        return [ms.amplitude_function(A, V) / ms.amplitude_function(A, 0.5 * V0), ms.amplitude_slope(A, V) * A / 1e-3]

    A_fs, V_fs = fsolve(eqs, [1.05, V_tp / V0 * 0.999])
    assert V_fs == pytest.approx(V_tp / V0, abs=1e-6)
    assert A_fs * A0 == pytest.approx(tp.amplitude / 2, rel=1e-3)


def test_close_roots_near_the_turning_point_are_both_found(case_model, V0):
    m = case_model("both")
    (tp,) = perturbation_branch(m, 0.2 * V0, 2.5 * V0).turning_points
    cycles = limit_cycles(m, tp.speed * (1 - 1e-5))
    assert [c.stable for c in cycles] == [True, False]
    assert cycles[0].amplitude < tp.amplitude < cycles[1].amplitude


_BOTH = None


def _both_model():
    global _BOTH
    if _BOTH is None:
        from shimmylib import appendix_b

        _BOTH = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    return _BOTH


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-4, 2e-2), st.floats(0.3, 1.9))
def test_g_and_omega_do_not_depend_on_the_normalisation(A, r):
    """u -> e^{i phi} u rotates alpha and f^(1) alike: G(A) and omega(A) are invariant."""
    m = _both_model()
    sin, cos = multiple_scales(m, "sin"), multiple_scales(m, "cos")
    V = r * sin.V0
    scale = abs(sin.beta(V).real * A) + abs(sin.nonlinear_coefficient(A).real)
    assert abs(sin.amplitude_function(A, V) - cos.amplitude_function(A, V)) <= 1e-10 * scale
    assert sin.frequency(A, V) == pytest.approx(cos.frequency(A, V), rel=1e-10)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.2, 5.0), st.floats(1.05, 2.5))
def test_friction_only_amplitude_scales_with_the_friction(scale, r):
    """Friction only, G = beta_R A + gamma_R with gamma proportional to C_cf: A_LC proportional to C_cf."""
    from shimmylib import appendix_b

    g = appendix_b()
    base = limit_cycles(ShimmyModel(g, nonlinearities_from("100 lbf*in", "0 rad")), r * 4.985013233598139)
    scaled = limit_cycles(ShimmyModel(g, nonlinearities_from(f"{100 * scale!r} lbf*in", "0 rad")), r * 4.985013233598139)
    assert scaled[0].amplitude == pytest.approx(scale * base[0].amplitude, rel=1e-9)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.2, 5.0), st.floats(0.2, 0.98))
def test_freeplay_only_amplitude_scales_with_the_freeplay(scale, r):
    """Freeplay only, the system is piecewise linear and homogeneous: A_LC proportional to theta_fp."""
    from shimmylib import appendix_b

    g = appendix_b()
    base = limit_cycles(ShimmyModel(g, nonlinearities_from("0 lbf*in", "1e-4 rad")), r * 4.985013233598139)
    scaled = limit_cycles(ShimmyModel(g, nonlinearities_from("0 lbf*in", f"{1e-4 * scale!r} rad")), r * 4.985013233598139)
    assert scaled[0].amplitude == pytest.approx(scale * base[0].amplitude, rel=1e-9)
    assert scaled[0].omega == pytest.approx(base[0].omega, rel=1e-9)


def test_general_method_for_another_system():
    """The general method needs only M, K(V), dK/dV and a force: an oscillator with Coulomb friction.

    x'' - (V - 1) x' + w^2 x = -C sgn(x') in the state q = (x', x): critical at V = 1 with
    frequency w; energy balance per cycle, (V - 1) pi w a^2 = 4 C a, gives the amplitude
    a = 4 C / (pi w (V - 1)) by hand.
    """
    w = 3.0

    class Oscillator:
        def mass_matrix(self):
            return np.array([[1.0, 0.0], [0.0, 1.0]])

        def stiffness_matrix(self, V):
            return np.array([[-(V - 1.0), w * w], [-1.0, 0.0]])  # x'' - (V - 1) x' + w^2 x = F

        def stiffness_derivative(self, V=None):
            return np.array([[-1.0, 0.0], [0.0, 0.0]])

    from shimmylib.linear import CriticalSpeed, critical_speeds
    from shimmylib.multiple_scales import NonlinearTerm

    system = Oscillator()
    (crit,) = critical_speeds(system, (0.1, 5.0))
    assert crit.speed == pytest.approx(1.0) and crit.omega == pytest.approx(w)
    C = 0.7
    term = NonlinearTerm(
        "dry friction", lambda Q: -C * np.sign(Q[..., :1]) * np.array([1.0, 0.0]), ((np.array([1.0, 0.0]), 0.0),), "gamma"
    )
    ms = MultipleScales(system, (term,), CriticalSpeed(1.0, w, "destabilizing"), "cos", reference=1)
    for V in (1.5, 2.0, 3.0):
        (A,) = ms.amplitude_roots(V)
        assert 2 * A == pytest.approx(4 * C / (np.pi * w * (V - 1.0)), rel=1e-9)
        assert ms.amplitude_slope(A, V) < 0  # unstable, as for the shimmy model with friction only
        assert ms.frequency(A, V) == pytest.approx(w, rel=1e-9)
