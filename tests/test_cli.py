import json
import subprocess
import sys

import pytest

from shimmylib.cli import main
from shimmylib.linear import critical_speeds
from shimmylib.multiple_scales import limit_cycles, perturbation_branch


def run(capsys, *argv):
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_critical_json_is_the_contract(capsys, linear_model):
    status, out, _ = run(capsys, "critical", "--json")
    assert status == 0
    data = json.loads(out)
    expected = [c.as_dict() for c in critical_speeds(linear_model)]
    assert data == {"critical_speeds": expected}
    assert [c["speed_m_s"] for c in data["critical_speeds"]] == sorted(c["speed_m_s"] for c in data["critical_speeds"])
    assert set(data["critical_speeds"][0]) == {"speed_m_s", "speed_in_s", "omega_rad_s", "frequency_hz", "crossing"}


def test_limit_cycles_perturbation_json(capsys, case_model, V0):
    status, out, _ = run(
        capsys, "limit-cycles", "--speed-ratio", "1.32", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad",
        "--method", "perturbation", "--json",
    )
    assert status == 0
    data = json.loads(out)
    assert data["speed_ratio"] == 1.32
    expected = [c.as_dict() for c in limit_cycles(case_model("both"), 1.32 * V0)]
    assert data["limit_cycles"] == expected and len(expected) == 2
    assert [c["amplitude_rad"] for c in data["limit_cycles"]] == sorted(c["amplitude_rad"] for c in data["limit_cycles"])


def test_the_same_gear_in_si_units_gives_the_same_answer(capsys, si_gear_file):
    path = si_gear_file
    args = ["limit-cycles", "--speed-ratio", "0.92", "--coulomb", "11.298482902761672 N*m", "--freeplay", "0.0057295779513 deg", "--json"]
    _, si_out, _ = run(capsys, *args, "--params", str(path))
    _, lb_out, _ = run(capsys, "limit-cycles", "--speed-ratio", "0.92", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--json")
    a, b = json.loads(si_out)["limit_cycles"], json.loads(lb_out)["limit_cycles"]
    assert len(a) == len(b) == 1
    assert a[0]["amplitude_rad"] == pytest.approx(b[0]["amplitude_rad"], rel=1e-8)
    assert a[0]["frequency_hz"] == pytest.approx(b[0]["frequency_hz"], rel=1e-8)


def test_branch_perturbation_turning_point(capsys, case_model, V0):
    status, out, _ = run(
        capsys, "branch", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--from", "0.5", "--to", "2.0",
        "--method", "perturbation", "--json",
    )
    assert status == 0
    data = json.loads(out)
    (tp,) = data["turning_points"]
    (expected,) = perturbation_branch(case_model("both"), 0.5 * V0, 2.0 * V0).turning_points
    assert tp["speed_ratio"] == pytest.approx(expected.speed / V0, abs=1e-12)
    assert all(0.5 <= p["speed_ratio"] <= 2.0 for p in data["points"])
    assert {"speed_ratio", "amplitude_rad", "frequency_hz", "stable"} <= set(data["points"][0])


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["limit-cycles", "--speed-ratio", "1.2", "--coulomb", "100 lbf"], "coulomb_friction: got '100 lbf'"),
        (["limit-cycles", "--speed-ratio", "1.2", "--freeplay", "1 furlongz"], "unknown unit"),
        (["limit-cycles", "--speed-ratio", "-1"], "speed-ratio"),
        (["limit-cycles", "--speed-ratio", "abc"], "--speed-ratio"),
        (["limit-cycles", "--speed", "3 kg"], "speed: got '3 kg'"),
        (["limit-cycles", "--speed-ratio", "1", "--method", "magic"], "--method"),
        (["critical", "--params", "/no/such/gear.toml"], "params: no gear file"),
        (["branch", "--coulomb", "100 lbf*in", "--from", "2", "--to", "1"], "to: got 1.0"),
        (["branch", "--from", "0.5", "--to", "2"], "both are zero"),
        (["bogus"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, fragment):
    status, out, err = run(capsys, *argv)
    assert status == 2
    assert err.count("\n") == 1 and fragment in err and "Traceback" not in err
    assert out == ""


@pytest.mark.parametrize("method", ["perturbation", "shooting"])
def test_branch_with_no_cycle_in_range_is_an_answer(capsys, method):
    """Freeplay only has no cycle above V0 (Sec. IV.B): empty points, exit 0 (issue 9, item 8)."""
    status, out, err = run(capsys, "branch", "--freeplay", "1e-4 rad", "--from", "1.2", "--to", "1.5",
                           "--method", method, "--json")
    assert status == 0 and err == ""
    data = json.loads(out)
    assert data["points"] == [] and data["turning_points"] == []


def test_python_m_is_the_same_program():
    done = subprocess.run([sys.executable, "-m", "shimmylib", "critical", "--json"], capture_output=True, text=True, check=True)
    assert len(json.loads(done.stdout)["critical_speeds"]) == 2
    bad = subprocess.run([sys.executable, "-m", "shimmylib", "limit-cycles", "--speed-ratio", "1", "--coulomb", "5 N"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


def test_shooting_and_integration_agree_on_a_stable_cycle(capsys):
    args = ["limit-cycles", "--speed-ratio", "0.92", "--freeplay", "1e-4 rad", "--json", "--method"]
    _, shooting, _ = run(capsys, *args, "shooting")
    _, integration, _ = run(capsys, *args, "integration")
    (s,) = json.loads(shooting)["limit_cycles"]
    (i,) = json.loads(integration)["limit_cycles"]
    assert s["stable"] and i["stable"]
    assert i["amplitude_rad"] == pytest.approx(s["amplitude_rad"], rel=1e-6)
    assert i["frequency_hz"] == pytest.approx(s["frequency_hz"], rel=1e-6)


def test_branch_shooting_has_the_fig3_turning_point(capsys, case_model, V0):
    from shimmylib.orbits import continue_branch

    status, out, _ = run(capsys, "branch", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--from", "0.9", "--to", "2.0",
                         "--method", "shooting", "--json")
    assert status == 0
    (tp,) = json.loads(out)["turning_points"]
    (expected,) = continue_branch(case_model("both"), 0.9 * V0, 2.0 * V0).turning_points
    assert tp["speed_ratio"] == pytest.approx(expected.speed / V0, rel=1e-9)
    assert tp["amplitude_rad"] == pytest.approx(expected.amplitude, rel=1e-9)
