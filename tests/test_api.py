"""The one dispatch (shimmylib.api): the same answers as the methods it dispatches to."""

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
