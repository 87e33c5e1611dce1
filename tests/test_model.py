import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.units import Q_

LBF_IN = Q_("1 lbf*in").to("N*m").magnitude


def test_coefficients_from_the_paper_lb_in_values():
    """Eqs. (A11), (A23)-(A26) evaluated by hand in the paper's lb*in units, then converted."""
    ky, Lm, Lp, h, lam, kth = 6861.4, 3.0, 5.75, 6.72, 10.24, 2.4741e6
    L = Lm + Lp
    k2 = ky * L * (1 + h / lam) * (Lm - h)  # lbf*in/rad
    k3 = -ky * L * (1 + h / lam)  # lbf*in/in = lbf
    k4 = -Lm + lam + h  # in
    m = ShimmyModel(appendix_b())
    assert m.effective_trail == pytest.approx(L * 0.0254, rel=1e-12)
    assert m.k2 == pytest.approx(k2 * LBF_IN, rel=1e-12)
    assert m.k1 == pytest.approx((k2 + kth) * LBF_IN, rel=1e-12)
    assert m.k3 == pytest.approx(k3 * Q_("1 lbf").to("N").magnitude, rel=1e-12)
    assert m.k4 == pytest.approx(k4 * 0.0254, rel=1e-12)


def test_matrices_have_the_printed_structure():
    m = ShimmyModel(appendix_b())
    g = m.gear
    M, K = m.mass_matrix(), m.stiffness_matrix(3.0)
    assert M[0, 0] == g.moment_of_inertia and M[0, 1] == g.torsional_damping and M[1, 2] == g.relaxation_length
    assert M[2, 1] == 1.0 and np.count_nonzero(M) == 4
    assert K[0, 1] == m.k1 and K[0, 2] == m.k3 and K[1, 1] == m.k4 * 3.0 and K[1, 2] == 3.0 and K[2, 0] == -1.0
    assert np.allclose(m.stiffness_matrix(5.0) - m.stiffness_matrix(3.0), 2.0 * m.stiffness_derivative())


def test_freeplay_and_friction_terms():
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    kth, ccf = m.gear.torsional_stiffness, m.nonlinear.coulomb_friction
    # outside the band: F_fp = +k_theta theta_fp (Eq. A22, A27) and friction -C_cf sgn(theta_dot)
    assert m.nonlinear_force([2.0, 3e-4, 0.0]) == pytest.approx([kth * 1e-4 - ccf, 0, 0])
    # inside the band: F_fp = k_theta theta cancels the k_theta in k1; friction gated off (Eq. 99)
    assert m.nonlinear_force([2.0, 5e-5, 0.0]) == pytest.approx([kth * 5e-5, 0, 0])
    # sgn(0) = 0 (Eq. A17)
    assert m.nonlinear_force([0.0, 3e-4, 0.0]) == pytest.approx([kth * 1e-4, 0, 0])
    ungated = m.with_nonlinear(nonlinearities_from("100 lbf*in", "1e-4 rad", friction_gated_by_freeplay=False))
    assert ungated.nonlinear_force([2.0, 5e-5, 0.0]) == pytest.approx([kth * 5e-5 - ccf, 0, 0])


def test_net_torsional_stiffness_is_the_deadzone_of_eq_a12():
    """k1 theta - F_fp_hat contributions: total restoring k2 theta + k_theta (theta - clip) (Eq. A12)."""
    m = ShimmyModel(appendix_b(), nonlinearities_from("0 lbf*in", "1e-4 rad"))
    kth = m.gear.torsional_stiffness
    for theta in (-3e-4, -1e-4, 0.0, 4e-5, 2e-4):
        q = np.array([0.0, theta, 0.0])
        restoring = m.k1 * theta - m.nonlinear_force(q)[0]
        ffp = kth * (theta - np.sign(theta) * 1e-4) if abs(theta) > 1e-4 else 0.0
        assert restoring == pytest.approx(m.k2 * theta + ffp, abs=1e-12)


@settings(deadline=None)
@given(
    st.floats(-50, 50), st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3), st.booleans()
)
def test_nonlinear_force_is_odd(rate, theta, y, gated):
    """The symmetry q -> -q of Eq. (1): F(-q) = -F(q)."""
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad", friction_gated_by_freeplay=gated))
    q = np.array([rate, theta, y])
    assert m.nonlinear_force(-q) == pytest.approx(-m.nonlinear_force(q), abs=1e-12)


def test_force_is_vectorised():
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    Q = np.array([[1.0, 2e-4, 0.0], [-1.0, 5e-5, 1e-3], [0.0, -3e-4, 0.0]])
    assert np.allclose(m.nonlinear_force(Q), [m.nonlinear_force(q) for q in Q])
