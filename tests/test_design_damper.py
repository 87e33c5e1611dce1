"""The orifice-damper design answer (issue 8, item 3): the least quadratic-damper coefficient
with no divergent shimmy (no fold of the small stable cycles) up to V/V0 = 2 on the Fig. 3 gear
(100 lbf*in, 1e-4 rad), by perturbation and by shooting, each checked by an independent method."""

import math

import pytest

from shimmylib import QuadraticDamper, appendix_a_system, appendix_b
from shimmylib import multiple_scales as ms
from shimmylib.design import branch_divergence_speed, design_limit
from shimmylib.exact import continue_branch
from shimmylib.exact import limit_cycles as exact_cycles
from shimmylib.units import Q_

#: One xdist worker for the module: the perturbation answer (the module fixture, ~8 s) is computed
#: once, not once per worker that gets one of its tests.
pytestmark = pytest.mark.xdist_group("design_damper")

V0 = 4.985013233598139
#: 1 lbf*in*s**2/rad**2 in SI (N*m*s**2/rad**2).
UNIT = Q_("1 lbf*in*s**2/rad**2").to("N*m*s**2/rad**2").m


@pytest.fixture(scope="module")
def fig3_damper():
    base = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    return base.with_nonlinearities(base.nonlinearities + (QuadraticDamper("damper", 0, 0, coefficient=50 * UNIT),))


@pytest.fixture(scope="module")
def answer(fig3_damper):
    return design_limit(fig3_damper, "damper.coefficient", 2 * V0, 1e2 * UNIT, 1e6 * UNIT)


def test_without_the_damper_the_first_fold_is_the_fig3_turning_point(fig3_damper):
    # 1.804671 is the perturbation turning point of Fig. 3 (closing note, issue 9 table)
    v = branch_divergence_speed(fig3_damper, "damper.coefficient", 0.0, 2 * V0)
    assert v / V0 == pytest.approx(1.804671, abs=1e-6)


def test_perturbation_damper_answer_by_the_roots_at_2V0(fig3_damper, answer):
    """Just above the answer the small stable cycle still exists at 2 V0 (three roots of G there,
    the smallest stable, near the fold amplitude); just below it, the only cycle at 2 V0 is the large
    damper-limited one (the gear has jumped). The roots of G at one speed (Brent on a grid) are
    independent of the turning points of the branch V_b(A) the answer is computed from."""
    assert answer.bound == "minimum" and 1e3 * UNIT < answer.value < 1e5 * UNIT
    above = ms.limit_cycles(fig3_damper.with_parameter("damper.coefficient", answer.value * (1 + 1e-3)), 2 * V0)
    below = ms.limit_cycles(fig3_damper.with_parameter("damper.coefficient", answer.value * (1 - 1e-3)), 2 * V0)
    assert [c.stable for c in above] == [True, False, True]
    assert len(below) == 1 and below[0].stable
    # the small cycle of "above" is gone in "below": the one left is larger than the unstable one was
    assert below[0].amplitude > above[1].amplitude
    # and the answer converged: the fold speed there is 2 V0 to 1e-9
    v = branch_divergence_speed(fig3_damper, "damper.coefficient", answer.value, 2 * V0)
    assert v / V0 == pytest.approx(2.0, abs=1e-7)


def test_the_damper_bounds_the_motion_past_the_fold(fig3_damper):
    """Physics: with any damper the divergence of Fig. 3 past its fold becomes a jump to a large
    cycle bounded by the damper (c theta_dot |theta_dot| grows with amplitude): at 50 lbf*in*s**2/rad**2
    there is one stable cycle at 1.9 V0 (the gear without the damper has none)."""
    base = fig3_damper.with_parameter("damper.coefficient", 0.0)
    assert ms.limit_cycles(base, 1.9 * V0) == []
    (big,) = ms.limit_cycles(fig3_damper, 1.9 * V0)
    assert big.stable and big.amplitude > 0.1  # rad: far outside the 10 deg model range


@pytest.mark.parametrize("coefficient, folds", [(1.2e4, True), (1.3e4, False)])
def test_shooting_first_fold_against_the_section_map_scan(fig3_damper, coefficient, folds):
    """The exact answer lies between 1.2e4 and 1.3e4 lbf*in*s**2/rad**2 (README): at 1.2e4 the
    continued exact branch folds below 2 V0, and a scan of the section map (an independent method)
    finds the three cycles (stable, unstable, stable) between its two folds; at 1.3e4 it has no fold
    and the scan finds one stable cycle."""
    s = fig3_damper.with_parameter("damper.coefficient", coefficient * UNIT)
    v = branch_divergence_speed(s, "damper.coefficient", coefficient * UNIT, 2 * V0, "shooting")
    if folds:
        assert v < 2 * V0
        b = continue_branch(s, V0, 2 * V0, start=ms.limit_cycles(s, V0)[0])
        upper, lower = b.turning_points[:2]
        assert upper.speed == pytest.approx(v, rel=1e-12) and lower.speed < upper.speed
        found = exact_cycles(s, 0.5 * (upper.speed + lower.speed), amplitude_range=(1.5e-4, 2e-3), n_scan=40)
        assert [c.stable for c in found] == [True, False, True]
        assert found[0].amplitude < upper.amplitude < found[1].amplitude < lower.amplitude < found[2].amplitude
    else:
        assert math.isinf(v)
        for r in (1.85, 2.0):
            found = exact_cycles(s, r * V0, amplitude_range=(1.5e-4, 2e-3), n_scan=40)
            assert len(found) == 1 and found[0].stable


def _run_cli(capsys, *argv):
    from shimmylib.cli import main

    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


DAMPER_FILE = str(__import__("pathlib").Path(__file__).parent / "data" / "appendix_b_state_space_damper.toml")


def test_cli_design_vary_on_the_state_space_gear_gives_the_same_answer(capsys, answer):
    """`shimmy design --vary damper.coefficient` on the Appendix B gear written as a [state_space]
    file (states reordered, y in mm, lbf*in rows) equals the answer on the built-in gear plus the
    damper term (the same gear in two coordinate systems) to 1e-8."""
    import json

    status, out, err = _run_cli(capsys, "design", "--params", DAMPER_FILE, "--max-speed-ratio", "2", "--vary",
                                "damper.coefficient", "--from", "1e2 lbf*in*s**2/rad**2", "--to",
                                "1e6 lbf*in*s**2/rad**2", "--json")
    assert status == 0, err
    (limit,) = json.loads(out)["limits"]
    assert limit["unit"] == "lbf*in*s**2/rad**2" and limit["bound"] == "minimum"
    assert limit["value"] == pytest.approx(answer.value / UNIT, rel=1e-8)


@pytest.mark.parametrize(
    "argv, fragment",
    [(["--vary", "damper.coefficient", "--max-speed-ratio", "2"], "vary: damper.coefficient needs"),
     (["--vary", "damper.coef", "--max-speed-ratio", "2", "--from", "1e3 lbf*in*s**2/rad**2", "--to",
       "1e4 lbf*in*s**2/rad**2"], "'damper' has no field 'coef'"),
     (["--vary", "damper.coefficient", "--max-speed-ratio", "2", "--from", "1e3 lbf*in", "--to",
       "1e4 lbf*in*s**2/rad**2"], "damper.coefficient: got '1e3 lbf*in'")],
)
def test_cli_design_vary_bad_input(capsys, argv, fragment):
    status, out, err = _run_cli(capsys, "design", "--params", DAMPER_FILE, *argv)
    assert status == 2 and out == "" and fragment in err and err.count("\n") == 1
