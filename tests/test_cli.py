import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, api, load_gear, nonlinearities_from
from shimmylib.cli import main
from shimmylib.linear import critical_speeds, linear_shimmy_speed
from shimmylib.multiple_scales import limit_cycles, perturbation_branch
from shimmylib.parameters import APPENDIX_B_FILE
from shimmylib.units import Q_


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
    contract = [{k: c[k] for k in ("amplitude_rad", "frequency_hz", "stable")} for c in data["limit_cycles"]]
    assert contract == expected and len(expected) == 2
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
        (["branch", "--coulomb", "0 lbf*in", "--from", "0.5", "--to", "2"], "both are zero"),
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
    status, out, err = run(capsys, "branch", "--coulomb", "0 lbf*in", "--freeplay", "1e-4 rad", "--from", "1.2",
                           "--to", "1.5", "--method", method, "--json")
    assert status == 0 and err == ""
    data = json.loads(out)
    assert data["points"] == [] and data["turning_points"] == []


def test_python_m_is_the_same_program():
    done = subprocess.run([sys.executable, "-m", "shimmylib", "critical", "--json"], capture_output=True, text=True, check=True)
    assert len(json.loads(done.stdout)["critical_speeds"]) == 2
    bad = subprocess.run([sys.executable, "-m", "shimmylib", "limit-cycles", "--speed-ratio", "1", "--coulomb", "5 N"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


def test_shooting_and_integration_agree_on_a_stable_cycle(capsys):
    args = ["limit-cycles", "--speed-ratio", "0.92", "--coulomb", "0 lbf*in", "--freeplay", "1e-4 rad", "--json", "--method"]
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


# ======================================================================================
# issue 12: any gear, honestly (the nose gear of tests/data/nose_gear.toml)
# ======================================================================================
NOSE_GEAR = Path(__file__).parent / "data" / "nose_gear.toml"


@pytest.fixture
def nose(tmp_path):
    """``nose(damping)``: the nose gear file with torsional_damping = damping N*m*s/rad (0, 100 or 200)."""

    def make(damping=100):
        text = NOSE_GEAR.read_text()
        assert '"100 N*m*s/rad"' in text
        path = tmp_path / f"nose_{damping}.toml"
        path.write_text(text.replace('"100 N*m*s/rad"', f'"{damping} N*m*s/rad"'))
        return str(path)

    return make


def nose_model(path, coulomb="0 N*m", freeplay="0 rad"):
    return ShimmyModel(load_gear(path), nonlinearities_from(coulomb, freeplay))


def one_line_error(capsys, *argv):
    status, out, err = run(capsys, *argv)
    assert status == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, (status, err)
    return err


def test_nose_gear_fixture_is_the_issue_gear(nose):
    g = load_gear(nose(100))
    assert g.moment_of_inertia == pytest.approx(5.0, rel=1e-4)  # 44.254 lbf*in*s^2 = 5 kg*m^2
    assert g.lateral_stiffness == pytest.approx(8e5, rel=1e-4) and g.mechanical_trail == pytest.approx(0.05, rel=1e-4)
    c = linear_shimmy_speed(nose_model(nose(100)))
    assert c.speed == pytest.approx(12.536, abs=5e-4) and c.frequency_hz == pytest.approx(26.90, abs=5e-3)  # the issue


# ---- 1. a value in a gear file is used or refused, never ignored ----------------------
def test_the_files_coulomb_friction_is_the_default(capsys, case_model, V0):
    status, out, _ = run(capsys, "limit-cycles", "--speed-ratio", "1.22", "--json")
    assert status == 0
    data = json.loads(out)
    expected = [c.as_dict() for c in limit_cycles(case_model("friction"), 1.22 * V0)]  # 100 lbf*in of appendix_b.toml
    assert len(expected) == 1
    assert [{k: c[k] for k in expected[0]} for c in data["limit_cycles"]] == expected
    assert data["coulomb_friction_n_m"] == pytest.approx(11.298482902761672, rel=1e-12)
    assert data["sources"] == {"coulomb_friction": "[nonlinear] of appendix_b.toml", "freeplay": "default 0"}
    # a flag overrides the file: the linear gear has no isolated cycle
    status, out, _ = run(capsys, "limit-cycles", "--speed-ratio", "1.22", "--coulomb", "0 lbf*in", "--json")
    assert json.loads(out)["limit_cycles"] == [] and json.loads(out)["sources"]["coulomb_friction"] == "given"


@pytest.mark.parametrize(
    "extra, fragment",
    [
        ('[nonlinear]\nfreeplay = "1 kg"\n', "[nonlinear] freeplay: got '1 kg'"),
        ('[nonlinear]\nbacklash = "1e-4 rad"\n', "unknown [nonlinear] parameter 'backlash'"),
        ('[damper]\norifice = "1 N*s/m"\n', "unknown table or key 'damper'"),
        ('[paper_si]\nmoment_of_inertia = "6 kg*m**2"\n', "[paper_si] moment_of_inertia"),
        ('[paper_si]\nfreeplay = "1e-4 rad"\n', "[paper_si] freeplay has no value"),
    ],
)
def test_a_value_the_cli_would_not_use_is_refused_naming_the_file(capsys, nose, extra, fragment):
    path = nose(100)
    with open(path, "a") as fh:
        fh.write(extra)
    err = one_line_error(capsys, "limit-cycles", "--params", path, "--speed", "15 m/s")
    assert fragment in err and path in err


def test_a_nonlinear_value_in_the_file_is_used(capsys, nose):
    path = nose(100)
    with open(path, "a") as fh:
        fh.write('[nonlinear]\ncoulomb_friction = "10 N*m"\nfreeplay = "2e-4 rad"\n')
    _, from_file, _ = run(capsys, "limit-cycles", "--params", path, "--speed-ratio", "1.1", "--json")
    _, from_flags, _ = run(capsys, "limit-cycles", "--params", nose(100), "--speed-ratio", "1.1", "--coulomb", "10 N*m",
                           "--freeplay", "2e-4 rad", "--json")
    a, b = json.loads(from_file), json.loads(from_flags)
    assert len(a["limit_cycles"]) == 2 and a["limit_cycles"] == b["limit_cycles"]


def test_an_error_about_a_gear_value_names_the_file(capsys, nose, tmp_path):
    bad = tmp_path / "bad_damping.toml"
    bad.write_text(Path(nose(100)).read_text().replace('"100 N*m*s/rad"', '"-5 N*m*s/rad"'))
    err = one_line_error(capsys, "critical", "--params", str(bad))
    assert "bad_damping.toml" in err and "torsional_damping: got '-5 N*m*s/rad'" in err


@pytest.mark.parametrize("command", ["limit-cycles", "branch"])
def test_help_states_every_default_and_its_source(capsys, command):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "default: perturbation" in text  # --method
    assert "[nonlinear] coulomb_friction of the gear file, else 0" in text and "Appendix B's file gives 100 lbf*in" in text
    assert "[nonlinear] freeplay of the gear file, else 0" in text
    assert "default: data/appendix_b.toml" in text


# ---- 2. the linear message says what the eigenvalues say -------------------------------
def _routh_hurwitz_stable(model, speed):
    """Independent of the eigenvalues: det(s M + K) = a3 s^3 + a2 s^2 + a1 s + a0 from four values of s."""
    M, K = model.mass_matrix(), model.stiffness_matrix(speed)
    s = np.array([0.0, 1.0, -1.0, 2.0])
    a3, a2, a1, a0 = np.polyfit(s, [np.linalg.det(x * M + K) for x in s], 3)
    a3, a2, a1, a0 = np.sign(a3) * np.array([a3, a2, a1, a0])
    return bool(a2 > 0 and a1 > 0 and a0 > 0 and a2 * a1 > a3 * a0)


@pytest.mark.parametrize("damping, words", [(0, "unstable at every speed scanned"), (200, "stable at every speed scanned")])
def test_no_critical_speed_message_is_what_the_eigenvalues_say(capsys, nose, damping, words):
    path = nose(damping)
    status, out, _ = run(capsys, "critical", "--params", path)
    assert status == 0 and f"the linear gear is {words}" in out
    assert ("unstable" in out) == (damping == 0)
    expected_stable = damping != 0
    assert all(_routh_hurwitz_stable(nose_model(path), v) == expected_stable for v in np.geomspace(0.01, 500, 25))
    status, out, _ = run(capsys, "critical", "--params", path, "--json")
    assert json.loads(out) == {"critical_speeds": [], "linear_gear": words}


# ---- 3. a gear that never goes linearly unstable can be analysed -------------------------
STABLE_GEAR_CASE = ["--coulomb", "5 N*m", "--freeplay", "2e-4 rad"]


def test_stable_gear_shooting_at_an_absolute_speed(capsys, nose):
    path = nose(200)
    status, out, _ = run(capsys, "limit-cycles", "--params", path, "--speed", "20 m/s", *STABLE_GEAR_CASE,
                         "--method", "shooting", "--json")
    assert status == 0
    data = json.loads(out)
    assert data["V0_m_s"] is None and data["speed_ratio"] is None and data["speed_m_s"] == 20.0
    stable = [c for c in data["limit_cycles"] if c["stable"]]
    assert stable, data
    # independent: long integration from the file's start settles on the same stable cycle
    _, out, _ = run(capsys, "limit-cycles", "--params", path, "--speed", "20 m/s", *STABLE_GEAR_CASE,
                    "--method", "integration", "--json")
    (i,) = json.loads(out)["limit_cycles"]
    assert any(i["amplitude_rad"] == pytest.approx(c["amplitude_rad"], rel=1e-6)
               and i["frequency_hz"] == pytest.approx(c["frequency_hz"], rel=1e-6) for c in stable)


def test_stable_gear_perturbation_says_it_needs_a_critical_speed(capsys, nose):
    err = one_line_error(capsys, "limit-cycles", "--params", nose(200), "--speed", "20 m/s", *STABLE_GEAR_CASE)
    assert "perturbation method expands about a destabilizing critical speed" in err and "--method shooting" in err
    assert "stable at every speed scanned" in err
    err = one_line_error(capsys, "branch", "--params", nose(200), *STABLE_GEAR_CASE, "--from", "5 m/s", "--to", "40 m/s")
    assert "method perturbation" in err and "--method shooting" in err
    err = one_line_error(capsys, "limit-cycles", "--params", nose(200), "--speed-ratio", "1.2", *STABLE_GEAR_CASE)
    assert "speed-ratio" in err and "'20 m/s'" in err


def test_stable_gear_branch_at_absolute_speeds(capsys, nose):
    status, out, err = run(capsys, "branch", "--params", nose(200), *STABLE_GEAR_CASE, "--from", "5 m/s", "--to", "40 m/s",
                           "--method", "shooting", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["V0_m_s"] is None and len(data["points"]) > 5
    assert data["points"][0]["speed_m_s"] == pytest.approx(5.0, rel=1e-12)
    assert all(p["speed_ratio"] is None and 5.0 - 1e-9 <= p["speed_m_s"] <= 40.0 + 1e-9 for p in data["points"])
    assert "V/V0" not in data["end_reason"] and "40 m/s" in data["end_reason"]
    err = one_line_error(capsys, "branch", "--params", nose(200), *STABLE_GEAR_CASE, "--from", "0.5", "--to", "40 m/s",
                         "--method", "shooting")
    assert "from: got the ratio 0.5" in err and "speed with units" in err


def test_branch_speeds_with_units_equal_ratios(capsys, nose):
    path = nose(100)
    V0 = linear_shimmy_speed(nose_model(path)).speed
    args = ["branch", "--params", path, "--coulomb", "10 N*m", "--freeplay", "2e-4 rad", "--method", "perturbation", "--json"]
    _, by_ratio, _ = run(capsys, *args, "--from", "0.5", "--to", "2.0")
    _, by_speed, _ = run(capsys, *args, "--from", f"{0.5 * V0!r} m/s", "--to", f"{Q_(2.0 * V0, 'm/s').to('in/s').m!r} in/s")
    a, b = json.loads(by_ratio), json.loads(by_speed)
    assert len(a["turning_points"]) == len(b["turning_points"]) == 1
    assert a["turning_points"][0]["speed_m_s"] == pytest.approx(b["turning_points"][0]["speed_m_s"], rel=1e-12)


# ---- 4. every perturbation result says how far it is from where the expansion holds ------
def test_perturbation_results_carry_their_validity(capsys, nose):
    path = nose(100)
    model = nose_model(path, "10 N*m", "2e-4 rad")
    crit = linear_shimmy_speed(model)
    status, out, _ = run(capsys, "limit-cycles", "--params", path, "--speed-ratio", "1.1", "--coulomb", "10 N*m",
                         "--freeplay", "2e-4 rad", "--json")
    cycles = json.loads(out)["limit_cycles"]
    assert len(cycles) == 2
    for c in cycles:
        v = c["validity"]
        assert v["speed_offset"] == pytest.approx(0.1, rel=1e-12)
        assert v["frequency_shift"] == pytest.approx(abs(2 * np.pi * c["frequency_hz"] - crit.omega) / crit.omega, rel=1e-12)
        assert v["within_bounds"] == (v["frequency_shift"] <= api.VALIDITY_BOUNDS["frequency_shift"])
        assert ("--method shooting" in v["note"]) != v["within_bounds"]
    stick_slip, unstable = cycles
    assert not stick_slip["validity"]["within_bounds"] and unstable["validity"]["within_bounds"]
    # the table says it too, with the bound and its reason
    _, table, _ = run(capsys, "limit-cycles", "--params", path, "--speed-ratio", "1.1", "--coulomb", "10 N*m",
                      "--freeplay", "2e-4 rad")
    assert "check with --method shooting" in table and "first order in V - V0" in table


def test_the_validity_bound_is_what_shooting_shows(nose):
    """The evidence of VALIDITY_REASON: within the bounds within 11 %, outside up to 53 % (measured)."""
    for model, ratio in ((nose_model(nose(100), "10 N*m", "2e-4 rad"), 1.1),
                         (ShimmyModel(load_gear(APPENDIX_B_FILE), nonlinearities_from("100 lbf*in", "1e-4 rad")), 0.9)):
        crit = linear_shimmy_speed(model)
        V = ratio * crit.speed
        exact = api.limit_cycles(model, V, method="shooting")
        for p in api.limit_cycles(model, V, method="perturbation"):
            e = min(exact, key=lambda c: abs(np.log(c.amplitude / p.amplitude)))
            error = abs(p.amplitude / e.amplitude - 1)
            if api.perturbation_validity(p, crit)["within_bounds"]:
                assert error <= 0.11, (ratio, p, e)
            else:
                assert error > 0.11, (ratio, p, e)  # the stick-slip cycle: 19 % (nose), 33 % (Appendix B)


def test_branch_turning_points_carry_their_validity(capsys, nose):
    status, out, _ = run(capsys, "branch", "--params", nose(100), "--coulomb", "10 N*m", "--freeplay", "2e-4 rad",
                         "--from", "0.5", "--to", "2.0", "--method", "perturbation", "--json")
    (tp,) = json.loads(out)["turning_points"]
    assert tp["speed_ratio"] == pytest.approx(1.6774, abs=1e-4)  # the issue's 1.67
    assert tp["validity"]["speed_offset"] == pytest.approx(tp["speed_ratio"] - 1, rel=1e-12)
    assert not tp["validity"]["within_bounds"]


def test_full_branch_runs_to_the_fold_a_fixed_range_hides(nose):
    model = nose_model(nose(100), "10 N*m", "2e-4 rad")
    V0 = linear_shimmy_speed(model).speed
    short = api.branch(model, 1.05 * V0, 2.0 * V0, method="shooting")
    assert short.turning_points == []  # stops at 2.0 with no word of a fold
    full = api.full_branch(model, 1.05 * V0, 2.0 * V0, method="shooting")
    (fold,) = full.turning_points
    assert fold.speed / V0 == pytest.approx(4.204, abs=1e-3)  # the issue's 4.204
    assert fold.amplitude == pytest.approx(2.26e-4, rel=1e-2)
    # independent of the continuation: long integration from 2.3e-4 rad settles on a stable cycle
    # of that amplitude just below the fold and comes to rest just above it (the cycle is gone)
    (below,), _ = api.limit_cycles(model, 0.99 * fold.speed, method="integration", full_output=True, initial_amplitude=2.3e-4)
    assert below.amplitude == pytest.approx(fold.amplitude, rel=1e-2)
    above, notes = api.limit_cycles(model, 1.01 * fold.speed, method="integration", full_output=True, initial_amplitude=2.3e-4)
    assert above == [] and "came to rest" in notes[0]


# ---- 5. "no limit cycle" from integration says what was tried ----------------------------
def test_integration_says_what_it_tried_and_what_happened(capsys, case_model, V0):
    args = ["limit-cycles", "--speed-ratio", "1.1", "--freeplay", "0 rad", "--method", "integration"]
    status, out, _ = run(capsys, *args)
    assert status == 0 and "no limit cycle" in out
    assert "released at theta = 0.0004042 rad" in out and "came to rest" in out and "finds only stable cycles" in out
    status, out, _ = run(capsys, *args, "--initial-amplitude", "0.01 rad", "--json")
    (note,) = json.loads(out)["notes"]
    assert "released at theta = 0.01 rad" in note and "grew past 10 rad" in note
    # both are true: shooting finds the unstable cycle between the two starts
    (unstable,) = api.limit_cycles(case_model("friction"), 1.1 * V0, method="shooting")
    assert not unstable.stable and 4.042e-4 < unstable.amplitude < 0.01
    _, notes = api.limit_cycles(case_model("friction"), 1.1 * V0, method="integration", full_output=True,
                                initial_amplitude=5e-3, max_periods=2)
    assert "did not settle within T = " in notes[0]
    err = one_line_error(capsys, "limit-cycles", "--speed-ratio", "1.1", "--initial-amplitude", "1e-3 rad")
    assert "initial-amplitude: only --method integration" in err


# ---- 6. no negative speed ratio in a message -------------------------------------------
def test_perturbation_branch_end_has_no_negative_speed(capsys, nose):
    from shimmylib.multiple_scales import multiple_scales

    path = nose(100)
    status, out, _ = run(capsys, "branch", "--params", path, "--coulomb", "5 N*m", "--freeplay", "2e-4 rad",
                         "--from", "0.5", "--to", "2.0", "--method", "perturbation", "--json")
    reason = json.loads(out)["end_reason"]
    assert not re.search(r"V/V0 = -", reason), reason
    (amp,) = re.findall(r"falls through zero speed at 2A = ([0-9.e-]+) rad", reason)
    ms = multiple_scales(nose_model(path, "5 N*m", "2e-4 rad"))  # what the message says is true:
    a = float(amp) / 2
    assert ms.branch_speed(a * (1 - 1e-3)) < 0 < ms.branch_speed(a * (1 + 1e-3))


# ---- 7. results past a stated angle are outside the model's range ------------------------
def test_results_past_ten_degrees_are_marked_outside_the_model(capsys):
    args = ["limit-cycles", "--speed-ratio", "1.002", "--freeplay", "0 rad"]
    _, out, _ = run(capsys, *args, "--json")
    (c,) = json.loads(out)["limit_cycles"]
    assert c["amplitude_rad"] > api.MODEL_ANGLE_LIMIT == pytest.approx(np.radians(10)) and not c["in_model_range"]
    _, table, _ = run(capsys, *args)
    assert "outside the model's range (> 10 deg)" in table and "'For small angles'" in table
    _, out, _ = run(capsys, "limit-cycles", "--speed-ratio", "1.1", "--freeplay", "0 rad", "--json")
    assert json.loads(out)["limit_cycles"][0]["in_model_range"]


# ---- 9. the JSON gives the speed in m/s and V0 -----------------------------------------
def test_limit_cycles_json_gives_speed_and_v0(capsys, V0):
    _, out, _ = run(capsys, "limit-cycles", "--speed-ratio", "1.32", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--json")
    data = json.loads(out)
    assert data["V0_m_s"] == V0 and data["speed_m_s"] == pytest.approx(1.32 * V0, rel=1e-15)
    assert data["limit_cycles"][0]["speed_m_s"] == pytest.approx(1.32 * V0, rel=1e-15)


def test_branch_to_end_runs_past_to_through_the_fold(capsys, nose):
    args = ["branch", "--params", nose(100), "--coulomb", "10 N*m", "--freeplay", "2e-4 rad", "--from", "1.05", "--to", "2.0",
            "--method", "shooting", "--json"]
    _, stops, _ = run(capsys, *args)
    assert json.loads(stops)["turning_points"] == [] and max(p["speed_ratio"] for p in json.loads(stops)["points"]) == 2.0
    status, out, _ = run(capsys, *args, "--to-end")
    data = json.loads(out)
    assert status == 0 and data["end_reason"].startswith("grazing the freeplay band")
    (tp,) = data["turning_points"]
    assert tp["speed_ratio"] == pytest.approx(4.204, abs=1e-3)


def test_no_perturbation_cycle_far_from_v0_says_to_check_by_shooting(capsys, nose):
    args = ["limit-cycles", "--params", nose(100), "--speed-ratio", "2.0", "--coulomb", "10 N*m", "--freeplay", "2e-4 rad", "--json"]
    _, out, _ = run(capsys, *args)
    data = json.loads(out)
    assert data["limit_cycles"] == [] and any("|V - V0|/V0 = 1 > 0.2" in n and "--method shooting" in n for n in data["notes"])
    _, out, _ = run(capsys, *args, "--method", "shooting")
    assert [c["stable"] for c in json.loads(out)["limit_cycles"]] == [True, False]  # the issue: both exist at 2.0


@settings(max_examples=15, deadline=None)
@given(ratio=st.floats(0.3, 3.0), unit=st.sampled_from(["m/s", "in/s", "km/h", "ft/s"]))
def test_a_speed_with_units_is_the_same_speed_as_its_ratio(ratio, unit):
    """For all ratios and units: --speed '<ratio * V0 in unit>' gives what --speed-ratio gives."""
    import io

    from shimmylib.linear import linear_shimmy_speed as v0_of
    from shimmylib.parameters import appendix_b

    V0 = v0_of(ShimmyModel(appendix_b())).speed
    common = ["limit-cycles", "--coulomb", "0 lbf*in", "--freeplay", "1e-4 rad", "--json"]
    a, b = io.StringIO(), io.StringIO()
    assert main(common + ["--speed-ratio", repr(ratio)], out=a) == 0
    assert main(common + ["--speed", f"{Q_(ratio * V0, 'm/s').to(unit).m!r} {unit}"], out=b) == 0
    a, b = json.loads(a.getvalue()), json.loads(b.getvalue())
    assert b["speed_ratio"] == pytest.approx(ratio, rel=1e-12) and b["speed_m_s"] == pytest.approx(a["speed_m_s"], rel=1e-12)
    assert len(a["limit_cycles"]) == len(b["limit_cycles"])
    for x, y in zip(a["limit_cycles"], b["limit_cycles"]):
        assert y["amplitude_rad"] == pytest.approx(x["amplitude_rad"], rel=1e-8)
