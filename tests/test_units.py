import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import Q_, ShimmyInputError, ureg
from shimmylib.units import to_si


def test_one_registry_for_the_package():
    import shimmylib.parameters as p
    import shimmylib.units as u

    assert p.Q_ is u.Q_ and Q_("1 m")._REGISTRY is ureg


@pytest.mark.parametrize(
    "value, kind, expected",
    [
        ("100 lbf*in", "torque", 11.298482902761672),
        ("1 N*m", "torque", 1.0),
        ("189 lbf*in*s**2", "moment_of_inertia", 21.354132686219558),
        ("1 in", "length", 0.0254),
        ("1 deg", "angle", 0.017453292519943295),
        ("196.26 in/s", "speed", 4.985004),
    ],
)
def test_conversions_to_si(value, kind, expected):
    assert to_si(value, kind, "x") == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "value, kind, fragment",
    [
        ("5 N", "torsional_stiffness", "expected a torsional stiffness"),
        ("100 lbf", "torque", "expected a torque"),
        ("3 furlongz", "length", "unknown unit"),
        ("189 lb*in*s**2", "moment_of_inertia", "pint's 'lb' is a mass"),
        ("1 mm", "angle", "expected a angle"),
        (5.0, "length", "bare number"),
        ("oops oops", "length", "x:"),
    ],
)
def test_bad_input_is_one_line_naming_the_parameter(value, kind, fragment):
    with pytest.raises(ShimmyInputError) as err:
        to_si(value, kind, "x")
    message = str(err.value)
    assert message.startswith("x:") and fragment in message and "\n" not in message


def test_sign_checks():
    with pytest.raises(ShimmyInputError, match="greater than zero"):
        to_si("0 in", "length", "relaxation_length", strictly_positive=True)
    with pytest.raises(ShimmyInputError, match="at least 0"):
        to_si("-1 lbf*in", "torque", "coulomb_friction", minimum=0.0)


@settings(deadline=None)
@given(st.floats(min_value=1e-6, max_value=1e6))
def test_round_trip_lbf_in_and_si(x):
    si = to_si(f"{x!r} lbf*in", "torque", "t")
    assert to_si(f"{si!r} N*m", "torque", "t") == pytest.approx(si, rel=1e-12)
