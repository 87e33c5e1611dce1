"""One with_parameter path (issue 8): ShimmySystem.with_parameter is the one place a named
parameter changes; ShimmyModel, api and the maps' helper delegate to it."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import QuadraticDamper, ShimmyModel, api, appendix_a_system, appendix_b, nonlinearities_from
from shimmylib.errors import ShimmyInputError
from shimmylib.maps.curves import PARAMETER_KINDS
from shimmylib.maps.curves import with_parameter as maps_with_parameter
from shimmylib.parameters import _SI_UNITS
from shimmylib.system import ShimmySystem

BASE = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
NONLINEAR = ("coulomb_friction", "freeplay")


def _old(model, name, v):
    """The maps' former implementation: a dataclass replace of the gear or of the levels."""
    if name in NONLINEAR:
        return model.with_nonlinear(dataclasses.replace(model.nonlinear, **{name: v}))
    return ShimmyModel(dataclasses.replace(model.gear, **{name: v}), model.nonlinear)


def _base(name):
    return getattr(BASE.nonlinear if name in NONLINEAR else BASE.gear, name)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(sorted(PARAMETER_KINDS)), factor=st.floats(0.3, 3.0))
def test_maps_and_api_equal_the_former_replace_bit_for_bit(name, factor):
    v = _base(name) * factor
    new = maps_with_parameter(BASE, name, v)
    assert isinstance(new, ShimmyModel) and new == _old(BASE, name, v)
    assert maps_with_parameter(BASE, name, v, validate=False) == _old(BASE, name, v)
    assert api.with_parameter(BASE, name, f"{v!r} {_SI_UNITS[name]}") == new


def test_validate_false_is_for_finite_differences_past_a_bound():
    assert maps_with_parameter(BASE, "torsional_damping", -1e-6, validate=False).gear.torsional_damping == -1e-6
    assert maps_with_parameter(BASE, "coulomb_friction", -1e-6, validate=False).nonlinear.coulomb_friction == 0.0
    with pytest.raises(ShimmyInputError, match="torsional_damping"):
        maps_with_parameter(BASE, "torsional_damping", -1e-6)


def test_every_entry_point_goes_through_the_system(monkeypatch):
    calls = []
    original = ShimmySystem.with_parameter

    def spy(self, name, value, **kw):
        calls.append(name)
        return original(self, name, value, **kw)

    monkeypatch.setattr(ShimmySystem, "with_parameter", spy)
    BASE.with_parameter("freeplay", 2e-4)
    api.with_parameter(BASE, "torsional_damping", "300 N*m*s/rad")
    maps_with_parameter(BASE, "coulomb_friction", 5.0)
    assert calls == ["freeplay", "torsional_damping", "coulomb_friction"]


def test_a_term_added_to_the_appendix_a_gear_survives_a_gear_change():
    s = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    s = s.with_nonlinearities(s.nonlinearities + (QuadraticDamper("damper", 0, 0, coefficient=2.0),))
    for name, value in (("torsional_damping", "2000 lbf*in*s/rad"), ("coulomb_friction", "50 lbf*in")):
        t = s.with_parameter(name, value)
        assert t.term("damper").coefficient == 2.0 and not t.piecewise_affine
    assert s.with_parameter("damper.coefficient", 3.0).term("damper").coefficient == 3.0
    assert np.array_equal(s.with_parameter("damper.coefficient", 3.0).mass_matrix(), s.mass_matrix())
