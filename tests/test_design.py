"""Tests of shimmylib.design: the largest safe disturbance and the design limits."""

import math

import pytest

from shimmylib import Q_, ShimmyModel, nonlinearities_from
from shimmylib.design import design_limit, largest_safe_disturbance
from shimmylib.maps import with_parameter
from shimmylib.multiple_scales import limit_cycles as perturbation_cycles
from shimmylib.multiple_scales import perturbation_branch
from shimmylib.orbits import continue_branch

LBFIN = Q_(1, "lbf*in").to("N*m").m


@pytest.fixture(scope="module")
def fig3(gear):
    return ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))


def test_safe_disturbance_is_the_unstable_cycle(fig3, V0):
    s = largest_safe_disturbance(fig3, 1.32 * V0)
    unstable = [c for c in perturbation_cycles(fig3, 1.32 * V0) if not c.stable]
    assert len(unstable) == 1 and s.amplitude == unstable[0].amplitude
    assert s.amplitude == pytest.approx(1.1917e-3, rel=1e-4)  # the closing note's table (issue 2)
    assert largest_safe_disturbance(fig3, 0.9 * V0).amplitude == math.inf  # only the small stable cycle
    assert largest_safe_disturbance(fig3, 1.9 * V0).amplitude == 0.0  # beyond the turning point 1.8047


def test_safe_disturbance_by_shooting(fig3, V0):
    s = largest_safe_disturbance(fig3, 1.32 * V0, method="shooting")
    assert s.amplitude == pytest.approx(1.1840e-3, rel=1e-4)  # the closing note's shooting table
    assert largest_safe_disturbance(fig3, 1.8 * V0, method="shooting").amplitude == 0.0  # beyond 1.6867


@pytest.mark.parametrize("ratio", [1.3, 2.0])
def test_least_friction_puts_the_turning_point_at_the_max_speed(fig3, V0, ratio):
    d = design_limit(fig3, "coulomb_friction", ratio * V0, 20 * LBFIN, 400 * LBFIN)
    assert d.bound == "minimum"
    m = with_parameter(fig3, "coulomb_friction", d.value)
    (tp,) = perturbation_branch(m, 0.92 * V0, 3 * V0).turning_points
    assert tp.speed / V0 == pytest.approx(ratio, abs=1e-6)


def test_most_freeplay_follows_from_least_friction_by_similarity(fig3, V0):
    """theta_fp,max at C_cf = 100 lbf*in equals 1e-4 rad x 100 lbf*in / C_cf,min at theta_fp = 1e-4 rad."""
    c = design_limit(fig3, "coulomb_friction", 1.5 * V0, 20 * LBFIN, 400 * LBFIN)
    f = design_limit(fig3, "freeplay", 1.5 * V0, 2e-5, 1e-3)
    assert f.bound == "maximum"
    assert f.value == pytest.approx(1e-4 * 100 * LBFIN / c.value, rel=1e-7)


def test_least_damping(fig3, V0):
    base = fig3.gear.torsional_damping
    d = design_limit(fig3, "torsional_damping", 1.5 * V0, 0.4 * base, 2.5 * base)
    assert d.bound == "minimum" and 0.4 * base < d.value < base  # the Appendix B gear has margin at 1.5 V0
    m = with_parameter(fig3, "torsional_damping", d.value)
    (tp,) = perturbation_branch(m, 0.5 * V0, 4 * V0).turning_points
    assert tp.speed / V0 == pytest.approx(1.5, abs=1e-6)


def test_no_limit_in_range_is_an_answer(fig3, V0):
    d = design_limit(fig3, "coulomb_friction", 1.5 * V0, 1 * LBFIN, 10 * LBFIN)  # all below the fold end
    assert d.bound == "none" and math.isnan(d.value) and "divergent" in d.note


def test_least_friction_by_shooting(fig3, V0):
    d = design_limit(fig3, "coulomb_friction", 1.5 * V0, 60 * LBFIN, 120 * LBFIN, method="shooting")
    assert d.bound == "minimum"
    m = with_parameter(fig3, "coulomb_friction", d.value)
    tps = continue_branch(m, 0.92 * V0, 2 * V0).turning_points
    assert max(t.speed for t in tps) / V0 == pytest.approx(1.5, abs=1e-6)


def _run_cli(capsys, *argv):
    from shimmylib.cli import main

    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_cli_design_json(capsys, fig3, V0):
    import json

    status, out, err = _run_cli(capsys, "design", "--speed-ratio", "1.32", "--max-speed-ratio", "1.5", "--coulomb",
                                "100 lbf*in", "--freeplay", "1e-4 rad", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["largest_safe_disturbance_rad"] == pytest.approx(1.1917e-3, rel=1e-4)
    limits = {d["parameter"]: d for d in data["limits"]}
    assert set(limits) == {"torsional_damping", "coulomb_friction", "freeplay"}
    c = limits["coulomb_friction"]
    assert c["unit"] == "lbf*in" and c["bound"] == "minimum"
    m = ShimmyModel(fig3.gear, nonlinearities_from(f"{c['value']!r} lbf*in", "1e-4 rad"))
    (tp,) = perturbation_branch(m, 0.92 * V0, 3 * V0).turning_points  # independent: the one-parameter branch
    assert tp.speed / V0 == pytest.approx(1.5, abs=1e-6)
    assert limits["freeplay"]["bound"] == "maximum" and limits["freeplay"]["unit"] == "rad"
    assert limits["freeplay"]["value"] == pytest.approx(1e-4 * 100 / c["value"], rel=1e-7)  # similarity law


@pytest.mark.parametrize(
    "argv, fragment",
    [([], "design: give"), (["--speed-ratio", "-1"], "speed-ratio"), (["--max-speed", "3 kg"], "max-speed")],
)
def test_cli_design_bad_input(capsys, argv, fragment):
    status, out, err = _run_cli(capsys, "design", *argv)
    assert status == 2 and out == "" and fragment in err and err.count("\n") == 1
