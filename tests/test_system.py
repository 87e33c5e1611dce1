"""The system object: the Appendix A gear as one ShimmySystem, named parameters, the term protocol."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import (
    CoulombFriction,
    FreeplaySpring,
    ShimmyInputError,
    ShimmyModel,
    appendix_a_system,
    appendix_b,
    nonlinearities_from,
)
from shimmylib.exact import continue_branch, periodic_orbit
from shimmylib.linear import linear_shimmy_speed
from shimmylib.system import deadzone

V0 = 4.985013233598139


def test_the_model_wrapper_hands_over_one_system():
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    s = m.system
    assert s.states == ("theta_dot", "theta", "y") and s.output == 1
    assert [type(t) for t in s.nonlinearities] == [CoulombFriction, FreeplaySpring]
    # K0 holds k2 (the torsional spring is the freeplay term), the linear analysis k1 (Eq. A26)
    assert s.stiffness[0, 1] == m.k2
    assert s.linear_stiffness_matrix(3.0)[0, 1] == m.k1
    assert np.array_equal(m.stiffness_matrix(3.0), s.linear_stiffness_matrix(3.0))
    assert np.array_equal(s.stiffness_matrix(3.0), s.stiffness + 3.0 * s.stiffness_per_speed)
    assert np.array_equal(s.stiffness_derivative(), s.stiffness_per_speed)


@settings(max_examples=30, deadline=None)
@given(st.floats(-50, 50), st.floats(-1e-3, 1e-3), st.floats(-1e-3, 1e-3))
def test_raw_and_linear_pairs_are_the_same_equations(rate, theta, y):
    """M q' = -K q + F (raw: -k deadzone) equals M q' = -K_lin q + F_lin (engaged: +k clip), for all q."""
    s = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    q = np.array([rate, theta, y])
    raw = -s.stiffness_matrix(4.0) @ q + s.nonlinear_force(q)
    lin = -s.linear_stiffness_matrix(4.0) @ q + s.linear_residual_force(q)
    assert raw == pytest.approx(lin, rel=1e-12, abs=1e-9)


def test_freeplay_force_is_minus_k_deadzone():
    s = appendix_a_system(appendix_b(), "0 lbf*in", "1e-4 rad")
    (fp,) = s.nonlinearities
    Q = np.array([[0.0, 3e-4, 0.0], [0.0, -5e-5, 0.0], [0.0, -2e-4, 0.0]])
    assert fp.force(Q)[:, 0] == pytest.approx(-fp.stiffness * deadzone(Q[:, 1], 1e-4))
    assert fp.force(Q)[:, 0] == pytest.approx(-fp.stiffness * np.array([2e-4, 0.0, -1e-4]))
    assert [d for _, d in fp.surfaces] == [1e-4, -1e-4]


def test_with_parameter_takes_si_floats_quantities_and_strings():
    s = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    a = s.with_parameter("torsional_damping", "2268 lbf*in*s/rad")
    assert a.parameters["torsional_damping"] == pytest.approx(s.parameters["torsional_damping"], rel=1e-14)
    b = s.with_parameter("torsional_damping", 300.0)
    assert b.mass[0, 1] == 300.0 and b.parameters["torsional_damping"] == 300.0
    c = s.with_parameter("coulomb_friction", "50 lbf*in")
    assert c.parameters["strut_friction.level"] == pytest.approx(50 * 0.1129848290276167, rel=1e-12)
    assert s.with_parameter("torque_link.half_width", 2e-4).parameters["freeplay"] == 2e-4
    assert not appendix_a_system(appendix_b()).with_parameter("freeplay", "1e-4 rad").has_friction
    with pytest.raises(ShimmyInputError, match="^torsional_damping: "):
        s.with_parameter("torsional_damping", "3 m")
    with pytest.raises(ShimmyInputError, match="^parameter: no nonlinearity named 'nope'"):
        s.with_parameter("nope.level", 1.0)


def test_continuation_in_a_named_parameter_meets_shooting():
    """Each point of a branch continued in C_cf at fixed V is a cycle of the gear with that C_cf."""
    s = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    V = 1.32 * V0
    br = continue_branch(s, 11.298482902761672, 16.0, parameter="coulomb_friction", speed=V, max_points=6)
    assert br.parameter == "coulomb_friction" and len(br.values) == len(br.points) >= 3
    assert br.values[1] != br.values[0]
    for c, lc in zip(br.values[1:3], br.points[1:3]):
        ref = periodic_orbit(s.with_parameter("coulomb_friction", c), V, (1.05 * lc.amplitude, lc.omega))
        assert lc.amplitude == pytest.approx(ref.amplitude, rel=1e-8)
        assert lc.omega == pytest.approx(ref.omega, rel=1e-8)
    assert linear_shimmy_speed(s).speed == pytest.approx(V0, rel=1e-12)
