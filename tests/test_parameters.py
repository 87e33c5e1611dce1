import tomllib
from decimal import Decimal

import pytest

from shimmylib import ShimmyInputError, appendix_b, load_gear, nonlinearities_from
from shimmylib.parameters import APPENDIX_B_FILE, load_nonlinearities, paper_si_values
from shimmylib.units import Q_


def _resolution(printed):
    """Half a unit in the last digit the paper prints, e.g. '256.25 N*m' -> 0.005."""
    number = printed.split()[0]
    exponent = Decimal(number).as_tuple().exponent
    return 0.5 * 10.0**exponent


def test_every_parameter_matches_the_paper_si_value_to_the_printed_digits():
    doc = tomllib.load(open(APPENDIX_B_FILE, "rb"))
    source = {**doc["gear"], **doc["nonlinear"]}
    printed = paper_si_values()
    assert set(printed) == set(source), "every Appendix B parameter has its printed SI value"
    mismatches = []
    for name, si_text in printed.items():
        ours = Q_(source[name]).to(Q_(si_text).units).magnitude
        paper = Q_(si_text).magnitude
        if abs(ours - paper) > _resolution(si_text):
            mismatches.append(f"{name}: {source[name]} = {ours:.8g}, paper prints {si_text}")
    assert not mismatches, "; ".join(mismatches)


def test_resolution_rule():
    assert _resolution("256.25 N*m") == pytest.approx(0.005)
    assert _resolution("2.7954e5 N*m/rad") == pytest.approx(5.0)
    assert _resolution("0.170688 m") == pytest.approx(5e-7)


def test_appendix_b_loads_with_friction():
    g = appendix_b()
    assert g.moment_of_inertia == pytest.approx(21.354132686, rel=1e-9)
    assert load_nonlinearities().coulomb_friction == pytest.approx(11.2984829, rel=1e-7)




def test_gear_in_si_equals_gear_in_lb_in(si_gear_file):
    a, b = appendix_b(), load_gear(si_gear_file)
    for field in a.__dataclass_fields__:
        assert getattr(b, field) == pytest.approx(getattr(a, field), rel=1e-12), field


@pytest.mark.parametrize(
    "name, value, fragment",
    [
        ("torsional_stiffness", "5 N", "torsional_stiffness: got '5 N'"),
        ("moment_of_inertia", "0 kg*m**2", "moment_of_inertia: got '0 kg*m**2'; expected a value greater than zero"),
        ("moment_of_inertia", "-3 kg*m**2", "greater than zero"),
        ("relaxation_length", "0 m", "relaxation_length"),
        ("contact_half_length", "-1 in", "contact_half_length"),
        ("lateral_stiffness", "-1 N/m", "lateral_stiffness"),
        ("torsional_damping", "-1 N*m*s/rad", "torsional_damping"),
        ("pneumatic_trail", "1 parsecz", "unknown unit"),
    ],
)
def test_bad_gear_file_names_the_parameter(tmp_path, si_gear_file, name, value, fragment):
    lines = [line if not line.startswith(name) else f'{name} = "{value}"' for line in si_gear_file.read_text().splitlines()]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines))
    with pytest.raises(ShimmyInputError) as err:
        load_gear(path)
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_missing_and_unknown_parameters(tmp_path, si_gear_file):
    path = tmp_path / "g.toml"
    path.write_text(si_gear_file.read_text().replace('relaxation_length   = "0.260096 m"', 'relaxation_lenght = "0.26 m"'))
    with pytest.raises(ShimmyInputError, match="unknown parameter 'relaxation_lenght'"):
        load_gear(path)
    with pytest.raises(ShimmyInputError, match="no gear file"):
        load_gear(tmp_path / "absent.toml")
    path.write_text("not = [toml")
    with pytest.raises(ShimmyInputError, match="not valid TOML"):
        load_gear(path)


def test_nonlinearities_validation():
    nl = nonlinearities_from("100 lbf*in", "1e-4 rad")
    assert nl.has_friction and nl.has_freeplay and nl.friction_gated_by_freeplay
    with pytest.raises(ShimmyInputError, match="coulomb_friction: got '100 lbf'"):
        nonlinearities_from("100 lbf", "0 rad")
    with pytest.raises(ShimmyInputError, match="freeplay"):
        nonlinearities_from("0 lbf*in", "-1e-4 rad")
    with pytest.raises(ShimmyInputError, match="freeplay"):
        nonlinearities_from("0 lbf*in", "1 mm")


def test_with_values_changes_one_parameter():
    g = appendix_b().with_values(relaxation_length="12 in")
    assert g.relaxation_length == pytest.approx(0.3048)
    assert g.moment_of_inertia == appendix_b().moment_of_inertia
