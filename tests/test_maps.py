"""Tests of shimmylib.maps: Hopf curves, fold-of-cycles curves, the similarity law."""

import numpy as np
import pytest

from shimmylib import ShimmyInputError, ShimmyModel
from shimmylib.linear import critical_speeds
from shimmylib.maps import hopf_curves, with_parameter


# ---------------------------------------------------------------------------------------
# Hopf curves: continued, then held against independent root finds of linear.critical_speeds
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, lo, hi",
    [("torsional_damping", 0.0, 600.0), ("mechanical_trail", -0.05, 0.2), ("relaxation_length", 0.15, 0.4)],
)
def test_hopf_curves_pass_through_every_critical_speed(linear_model, name, lo, hi):
    curves = hopf_curves(linear_model, name, lo, hi)
    assert curves
    for p in np.linspace(lo, hi, 4)[1:]:  # interior and end values, not the start grid only
        ref = critical_speeds(with_parameter(linear_model, name, float(p)))
        ours = []
        for c in curves:
            P = np.array([(q.value, q.speed, q.omega) for q in c.points])
            for a, b in zip(P[:-1], P[1:]):
                if min(a[0], b[0]) <= p <= max(a[0], b[0]) and a[0] != b[0]:
                    f = (p - a[0]) / (b[0] - a[0])
                    ours.append(a + f * (b - a))
        assert len(ours) == len(ref), (p, ours, ref)
        ours.sort(key=lambda r: r[1])
        for o, r in zip(ours, ref):
            # linear interpolation between continuation points (up to 0.5 V0 apart): its chord
            # error; every point itself is a critical speed to 1e-8 (next test)
            assert o[1] == pytest.approx(r.speed, rel=3e-2)
            assert o[2] == pytest.approx(r.omega, rel=3e-2)


def test_hopf_curve_points_are_critical_speeds_to_rounding(linear_model):
    curves = hopf_curves(linear_model, "torsional_damping", 0.0, 600.0)
    for c in curves:
        for q in c.points[:: max(len(c.points) // 6, 1)]:
            ref = critical_speeds(with_parameter(linear_model, "torsional_damping", q.value), (0.5 * q.speed, 2 * q.speed))
            near = min(ref, key=lambda r: abs(r.speed - q.speed))
            assert q.speed == pytest.approx(near.speed, rel=1e-8)
            assert q.omega == pytest.approx(near.omega, rel=1e-8)


def test_hopf_curve_does_not_depend_on_friction(linear_model, V0):
    (low, high) = hopf_curves(linear_model, "coulomb_friction", 0.0, 50.0)
    assert all(q.speed == pytest.approx(V0, rel=1e-12) for q in low.points)
    assert low.points[0].value == 0.0 and low.points[-1].value == 50.0


def test_with_parameter_names_the_parameter(linear_model):
    with pytest.raises(ShimmyInputError, match="vary: unknown parameter 'stiffnes'"):
        with_parameter(linear_model, "stiffnes", 1.0)
    with pytest.raises(ShimmyInputError, match="torsional_damping"):
        with_parameter(linear_model, "torsional_damping", -1.0)
    m = with_parameter(linear_model, "coulomb_friction", 2.0)
    assert isinstance(m, ShimmyModel) and m.nonlinear.coulomb_friction == 2.0
    assert with_parameter(linear_model, "mechanical_trail", -0.01).gear.mechanical_trail == -0.01
