import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyInputError, ShimmyModel, appendix_b
from shimmylib import closed_forms as cf
from shimmylib.linear import (
    characteristic_matrix,
    critical_speeds,
    eigenvalues,
    eigenvectors,
    linear_shimmy_speed,
)
from shimmylib.parameters import gear_from_mapping
from shimmylib.units import Q_


def test_eigen_critical_speeds_equal_the_closed_form(linear_model):
    eig = critical_speeds(linear_model)
    closed = cf.critical_speeds(linear_model)
    assert len(eig) == len(closed) == 2
    for c, v in zip(eig, closed):
        assert c.speed == pytest.approx(v, rel=1e-10)
        assert c.omega == pytest.approx(cf.shimmy_frequency(linear_model, c.speed), rel=1e-10)
    assert [c.crossing for c in eig] == ["destabilizing", "stabilizing"]


def test_printed_eq_61_differs_from_the_eigen_solution(linear_model):
    """Erratum E1: Eq. (61) as printed (k_theta) is not the eigen-solution; k1 is."""
    c = linear_shimmy_speed(linear_model)
    printed = cf.shimmy_frequency(linear_model, c.speed, printed=True)
    assert abs(printed / c.omega - 1) > 0.05


def test_crossing_directions_seen_in_the_eigenvalues(linear_model):
    for c in critical_speeds(linear_model):
        below = eigenvalues(linear_model, c.speed * (1 - 1e-4)).real.max()
        above = eigenvalues(linear_model, c.speed * (1 + 1e-4)).real.max()
        assert (below < 0 < above) if c.crossing == "destabilizing" else (above < 0 < below)
        at = eigenvalues(linear_model, c.speed)
        pair = at[np.argmin(abs(at - 1j * c.omega))]
        assert abs(pair.real) < 1e-9 * c.omega


def test_eigenvalues_are_roots_of_the_characteristic_polynomial(linear_model):
    """det(sM + K(V)) = I lam s^3 + (I V + C lam) s^2 + (C V + k1 lam) s + (k1 - k3 k4) V, by hand."""
    m = linear_model
    g = m.gear
    for V in (1.0, 4.985, 30.0, 151.0):
        I, C, lam = g.moment_of_inertia, g.torsional_damping, g.relaxation_length
        poly = [I * lam, I * V + C * lam, C * V + m.k1 * lam, (m.k1 - m.k3 * m.k4) * V]
        assert np.sort_complex(np.roots(poly)) == pytest.approx(np.sort_complex(eigenvalues(m, V)), rel=1e-9)
        for s in eigenvalues(m, V):
            scale = np.linalg.norm(s * m.mass_matrix()) * np.linalg.norm(m.stiffness_matrix(V)) ** 2
            assert abs(np.linalg.det(s * m.mass_matrix() + m.stiffness_matrix(V))) < 1e-9 * scale


@pytest.mark.parametrize("normalization", ["cos", "sin"])
def test_eigenvectors_equal_the_closed_forms(linear_model, normalization):
    c = linear_shimmy_speed(linear_model)
    u, v = eigenvectors(linear_model, c.speed, c.omega, normalization)
    L0 = characteristic_matrix(linear_model, c.speed, c.omega)
    assert np.linalg.norm(L0 @ u) < 1e-10 * np.linalg.norm(L0) * np.linalg.norm(u)
    assert np.linalg.norm(L0.T @ v) < 1e-10 * np.linalg.norm(L0) * np.linalg.norm(v)
    uc, vc = cf.eigenvectors(linear_model, c.speed, c.omega, normalization)  # Eqs. (62)-(63), (82)-(83)
    assert u == pytest.approx(uc, rel=1e-10, abs=1e-12 * abs(uc).max())
    assert v == pytest.approx(vc, rel=1e-10, abs=1e-12 * abs(vc).max())


def test_no_critical_speed_is_a_clear_error(gear):
    stiff = ShimmyModel(gear.with_values(torsional_damping="1e7 N*m*s/rad"))
    with pytest.raises(ShimmyInputError, match="no destabilizing critical speed"):
        linear_shimmy_speed(stiff)
    with pytest.raises(ShimmyInputError, match="speed_range"):
        critical_speeds(stiff, speed_range=(5.0, 1.0))


PAPER_LB_IN = {
    "moment_of_inertia": (189.0, "lbf*in*s**2"),
    "torsional_damping": (2268.0, "lbf*in*s/rad"),
    "torsional_stiffness": (2.4741e6, "lbf*in/rad"),
    "lateral_stiffness": (6861.4, "lbf/in"),
    "mechanical_trail": (3.0, "in"),
    "pneumatic_trail": (5.75, "in"),
    "contact_half_length": (6.72, "in"),
    "relaxation_length": (10.24, "in"),
}
SI = {name: f"{appendix_b().quantity(name).units:~}" for name in PAPER_LB_IN}


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.7, 1.4), min_size=8, max_size=8))
def test_unit_invariance_of_v0(scales):
    """The same gear given in lb*in and in SI has the same critical speeds."""
    lb_in, si = {}, {}
    for s, (name, (value, unit)) in zip(scales, PAPER_LB_IN.items()):
        lb_in[name] = f"{value * s!r} {unit}"
        si[name] = f"{Q_(value * s, unit).to(SI[name]).magnitude!r} {SI[name]}"
    a = critical_speeds(ShimmyModel(gear_from_mapping(lb_in)))
    b = critical_speeds(ShimmyModel(gear_from_mapping(si)))
    assert [c.speed for c in a] == pytest.approx([c.speed for c in b], rel=1e-9)
    assert [c.omega for c in a] == pytest.approx([c.omega for c in b], rel=1e-9)


def test_contract_dict(linear_model):
    d = linear_shimmy_speed(linear_model).as_dict()
    assert d["speed_in_s"] == pytest.approx(d["speed_m_s"] / 0.0254)
    assert d["frequency_hz"] == pytest.approx(d["omega_rad_s"] / (2 * np.pi))
    assert d["crossing"] == "destabilizing"
