"""The exact fold curves (shimmylib.maps.exact) on a user's own gear: the section's layout of the
gear, not the Appendix A state order. Before, FoldShooting read the states by the Appendix A
indices: on a [state_space] gear file it stopped with "math domain error" (and, first, with a
TypeError from the file's rebuild), so `shimmy map --method shooting` answered no user gear."""

from pathlib import Path

import pytest

from shimmylib import ShimmyModel, api, appendix_b, nonlinearities_from
from shimmylib.api import system_from_file
from shimmylib.exact.continuation import continue_branch
from shimmylib.maps import exact_fold_curves

DATA = Path(__file__).parent / "data"
LBFIN = 0.112984829027617  # N*m
V0 = 4.985013233598139


def _fold_points_at(system, value, lo, hi):
    curves, _ = exact_fold_curves(system, "coulomb_friction", lo, hi, stations=[value], seeds=[value])
    return sorted((p for c in curves for p in c.at(value)), key=lambda p: p.speed)


def test_the_same_gear_in_other_coordinates_has_the_same_exact_fold_curve():
    """tests/data/appendix_b_state_space.toml is Appendix B with the states reordered (theta, y,
    theta_dot), y in mm and the torque row in lbf*in: the fold at 100 lbf*in agrees with the built-in
    gear's to 1e-9 relative (the file's stated claim; measured: 4e-15 in speed)."""
    built_in = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    file_gear, _ = system_from_file(DATA / "appendix_b_state_space.toml")
    (a,) = _fold_points_at(built_in, 100 * LBFIN, 95 * LBFIN, 105 * LBFIN)
    (b,) = _fold_points_at(file_gear, 100 * LBFIN, 95 * LBFIN, 105 * LBFIN)
    assert a.speed / V0 == pytest.approx(1.6867, abs=1e-4)  # the Fig. 3 turning point (exact: 1.686689 V0)
    assert b.speed == pytest.approx(a.speed, rel=1e-9)
    assert b.amplitude == pytest.approx(a.amplitude, rel=1e-9)
    assert b.omega == pytest.approx(a.omega, rel=1e-9)


@pytest.fixture(scope="module")
def damper_gear_and_turning_points():
    gear, _ = system_from_file(DATA / "appendix_b_state_space_damper.toml")
    return gear, sorted(continue_branch(gear, 0.9 * V0, 2 * V0).turning_points, key=lambda p: p.speed)


def test_a_map_in_a_term_field_of_the_users_gear(damper_gear_and_turning_points):
    """`shimmy map --vary damper.coefficient` (any <entry>.<field>, in the file's units): before, the
    maps knew the Appendix A names only. At c = 50 lbf*in*s^2/rad^2 (a station) the fold curves pass
    through the two turning points of the branch in V at that c (1e-8, the DOP853 flow's accuracy);
    the Hopf curve is V = V0 for every c (the damper, -c theta_dot |theta_dot|, has no linear part)."""
    gear, turning = damper_gear_and_turning_points
    unit = "lbf*in*s**2/rad**2"
    c50 = api.with_parameter(gear, "damper.coefficient", f"50 {unit}").parameters["damper.coefficient"]
    assert c50 == pytest.approx(gear.parameters["damper.coefficient"], rel=1e-15)  # the file's own value
    m = api.stability_map(gear, "damper.coefficient", f"45 {unit}", f"55 {unit}", method="shooting",
                          stations=[c50], events=False)
    folds = sorted((p for c in m.curves if c.kind == "fold" for p in c.at(c50)), key=lambda p: p.speed)
    assert [f.speed for f in folds] == pytest.approx([t.speed for t in turning], rel=1e-8)
    hopf = [p for c in m.curves if c.kind == "hopf" for p in c.points if p.speed < 2 * V0]
    assert hopf and all(p.speed / V0 == pytest.approx(1.0, rel=1e-9) for p in hopf)
    data = m.as_dict(unit)
    assert data["unit"] == unit and data["parameter"] == "damper.coefficient"
    values = [p["value"] for c in data["curves"] if c["kind"] == "fold" for p in c["points"]]
    assert min(values) == pytest.approx(45.0, rel=1e-12) and max(values) == pytest.approx(55.0, rel=1e-12)
    assert values.count(pytest.approx(50.0, rel=1e-12)) == 2  # the station, on both curves


def test_the_damper_gears_fold_curve_meets_the_turning_points_of_its_branch(damper_gear_and_turning_points):
    """The README's gear file with the orifice damper (c = 50 lbf*in*s^2/rad^2, its DOP853 flow): at
    100 lbf*in the two folds of the two-parameter curves are the two turning points of the
    one-parameter branch in V (an independent computation: pseudo-arclength in V alone), to 1e-8
    relative (the flow's accuracy is a few 1e-10; measured: 9e-13 and 5e-10 in speed)."""
    gear, turning = damper_gear_and_turning_points
    folds = _fold_points_at(gear, 100 * LBFIN, 95 * LBFIN, 105 * LBFIN)
    assert len(folds) == 2 and len(turning) == 2
    for f, t in zip(folds, turning):
        assert f.speed == pytest.approx(t.speed, rel=1e-8)
        assert f.amplitude == pytest.approx(t.amplitude, rel=1e-7)
    # the damper's own fold (the large cycle it limits) and the small cycles' fold near Fig. 3's
    assert folds[0].speed / V0 == pytest.approx(1.0614, abs=1e-3) and folds[1].speed / V0 == pytest.approx(1.6873, abs=1e-3)
