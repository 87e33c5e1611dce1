"""The one dispatch (shimmylib.api): the same answers as the methods it dispatches to."""

import numpy as np
import pytest

import shimmylib
from shimmylib import api
from shimmylib.errors import ShimmyInputError
from shimmylib.linear import critical_speeds
from shimmylib.multiple_scales import limit_cycles as perturbation_cycles
from shimmylib.multiple_scales import perturbation_branch


def test_reexported_from_the_package():
    assert shimmylib.limit_cycles is api.limit_cycles and shimmylib.branch is api.branch
    assert shimmylib.critical_speeds is api.critical_speeds


def test_critical_speeds_are_the_linear_ones(linear_model):
    assert api.critical_speeds(linear_model) == critical_speeds(linear_model)


def test_limit_cycles_dispatch_and_speed_with_units(case_model, V0):
    m = case_model("both")
    expected = perturbation_cycles(m, 1.32 * V0)
    assert api.limit_cycles(m, 1.32 * V0) == expected  # default method: perturbation
    got = api.limit_cycles(m, f"{1.32 * V0!r} m/s", method="perturbation")
    assert [c.amplitude for c in got] == pytest.approx([c.amplitude for c in expected], rel=1e-12)


def test_branch_dispatch(case_model, V0):
    m = case_model("both")
    a = api.branch(m, 0.5 * V0, 2.0 * V0, method="perturbation")
    b = perturbation_branch(m, 0.5 * V0, 2.0 * V0)
    assert [t.speed for t in a.turning_points] == [t.speed for t in b.turning_points]


def test_unknown_method_is_one_error_naming_the_choices(case_model):
    with pytest.raises(ShimmyInputError, match="method: got 'magic'; expected one of perturbation, shooting"):
        api.limit_cycles(case_model("both"), 5.0, method="magic")
    with pytest.raises(ShimmyInputError, match="from: got"):
        api.branch(case_model("both"), -1.0, 5.0)


def test_a_registered_method_is_dispatched(case_model, monkeypatch):
    monkeypatch.setattr(api, "CYCLE_METHODS", dict(api.CYCLE_METHODS))
    calls = []
    api.register_method("probe", cycles=lambda system, speed, **o: calls.append((speed, o)) or [])
    assert api.limit_cycles(case_model("both"), "2 m/s", method="probe", tol=1) == []
    assert calls == [(2.0, {"tol": 1})]


def test_exact_branches_follow_the_gear_to_its_folds(case_model, V0):
    """Fig. 3's fold found from seeds alone, equal to a continuation started by hand at 0.92."""
    from shimmylib.orbits import continue_branch

    m = case_model("both")
    branches = api.exact_branches(m, 0.5 * V0, 2.0 * V0)
    folds = [t for b in branches for t in b.turning_points]
    (expected,) = continue_branch(m, 0.9 * V0, 2.0 * V0).turning_points
    assert len(folds) == 1
    assert folds[0].speed == pytest.approx(expected.speed, rel=1e-6)
    assert folds[0].amplitude == pytest.approx(expected.amplitude, rel=1e-6)
    assert all(b.end_reason for b in branches)


def test_with_parameter_varies_any_named_parameter(case_model):
    m = case_model("both")
    d = api.with_parameter(m, "torsional_damping", "300 N*m*s/rad")
    assert d.gear.torsional_damping == 300.0 and d.nonlinear == m.nonlinear
    assert d.gear.torsional_stiffness == m.gear.torsional_stiffness
    assert api.reference_speed(d).speed > api.reference_speed(m).speed  # more damping, higher V0
    f = api.with_parameter(m, "freeplay", "2e-4 rad")
    assert f.nonlinear.freeplay == 2e-4 and f.nonlinear.coulomb_friction == m.nonlinear.coulomb_friction
    with pytest.raises(ShimmyInputError, match="name: got 'stiffness'"):
        api.with_parameter(m, "stiffness", "1 N*m/rad")


def test_with_parameter_on_a_system_object_uses_its_own_names():
    """api.with_parameter on a ShimmySystem is the system's with_parameter (one definition)."""
    from shimmylib.parameters import appendix_b
    from shimmylib.system import appendix_a_system

    system = appendix_a_system(appendix_b(), coulomb_friction=11.298, freeplay=1e-4)
    varied = api.with_parameter(system, "torsional_damping", "2000 lbf*in*s/rad")
    direct = system.with_parameter("torsional_damping", "2000 lbf*in*s/rad")
    assert np.array_equal(varied.mass_matrix(), direct.mass_matrix())
    # 2000 lbf*in*s/rad = 225.97 N*m*s/rad, against the paper's 256.25
    assert varied.mass_matrix()[0, 1] == pytest.approx(225.9695, rel=1e-5)
