"""Bugs found by trying shimmylib from its README as a new user would (helper "qa").

Each test names the bug it holds, and failed before its fix (each said below).
"""

import collections
import contextlib
import csv
import io
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from shimmylib import api, claims, sweep
from shimmylib.cli import main

ROOT = Path(__file__).resolve().parents[1]
APPENDIX_B = ROOT / "data" / "appendix_b.toml"


def _run(argv):
    """``shimmy argv`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(argv, out=out)
    return code, out.getvalue(), err.getvalue()


def _one_error_line(err, starts):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"shimmy: error: {starts}"), lines[0]


# ---------------------------------------------------------------------------------------
# harmonic balance was refused by the exact flow's step budget (cli._budget_and_notes):
# `limit-cycles --speed-ratio 1e5 --method harmonic-balance` exited 2 with "the exact flow
# (harmonic-balance) needs 2.2e+05 sampling steps per shimmy period", though harmonic balance
# integrates nothing (it answers at any speed in about 0.3 s)
# ---------------------------------------------------------------------------------------
def test_harmonic_balance_is_not_refused_by_the_exact_flow_budget():
    argv = ["limit-cycles", "--speed-ratio", "1e5", "--freeplay", "1e-4 rad", "--method", "harmonic-balance", "--json"]
    code, out, err = _run(argv)
    assert code == 0, err
    data = json.loads(out)
    model, _ = api.system_from_file(None, freeplay="1e-4 rad")
    v0 = api.reference_speed(model).speed
    expected = api.limit_cycles(model, 1e5 * v0, method="harmonic-balance")  # the library's own answer
    assert [c["amplitude_rad"] for c in data["limit_cycles"]] == [c.amplitude for c in expected]
    assert data["speed_m_s"] == 1e5 * v0  # the speed asked for, exactly (V/V0 times V0)
    # the exact methods keep their budget at the same speed: one line naming the speed
    code, _, err = _run(argv[:-3] + ["--method", "shooting"])
    assert code == 2
    _one_error_line(err, "speed-ratio: at V/V0 = 100000 the exact flow (shooting)")


# ---------------------------------------------------------------------------------------
# a gear file that is not UTF-8 or cannot be read: exit 1 with "UnicodeDecodeError: ..." or
# "PermissionError: ...", not naming params (parameters._read_toml, checked by the command line)
# ---------------------------------------------------------------------------------------
def test_a_gear_file_not_utf8_is_one_line_naming_params(tmp_path):
    f = tmp_path / "gear.toml"
    f.write_bytes(b"\xff\xfe[gear]\n")
    for command in (["critical"], ["limit-cycles", "--speed-ratio", "1.2"]):
        code, _, err = _run(command + ["--params", str(f)])
        assert code == 2
        _one_error_line(err, f"params: '{f}' is not a UTF-8 text file")


def test_an_unreadable_gear_file_is_one_line_naming_params(tmp_path, monkeypatch):
    f = tmp_path / "gear.toml"
    f.write_text(APPENDIX_B.read_text())
    real_open = pathlib.Path.open

    def refusing(self, *a, **k):  # as for a file of mode 000 read by another user than root
        if self == f:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *a, **k)

    monkeypatch.setattr(pathlib.Path, "open", refusing)
    code, _, err = _run(["critical", "--params", str(f)])
    assert code == 2
    _one_error_line(err, f"params: cannot read '{f}' (Permission denied)")


def test_an_empty_params_name_is_refused_as_such():
    code, _, err = _run(["critical", "--params", ""])  # was "params: no gear file at '.'"
    assert code == 2
    _one_error_line(err, "params: got ''")


# ---------------------------------------------------------------------------------------
# shimmy sweep
# ---------------------------------------------------------------------------------------
UNREACHABLE = "tcp://127.0.0.1:9"  # no scheduler there: the command must answer before it needs one
VARY = "freeplay=uniform(0 rad, 1e-3 rad)"


def _sweep_argv(out, *extra, scheduler=UNREACHABLE):
    return ["sweep", "--samples", "2", "--seed", "1", "--vary", VARY, "--speed-ratio", "1.2", "--out", str(out),
            "--scheduler", scheduler, "--json", *extra]


def test_a_sweep_with_a_bad_gear_file_is_one_line_before_any_work(tmp_path):
    # before: every sample ran and failed with the file's error, exit 0 ("completed": 0)
    bad = tmp_path / "typo.toml"
    bad.write_text(APPENDIX_B.read_text().replace("torsional_damping   =", "torsional_dampng   =", 1))
    out = tmp_path / "s.csv"
    code, _, err = _run(_sweep_argv(out, "--params", str(bad)))
    assert code == 2
    _one_error_line(err, "params 'typo.toml': unknown parameter 'torsional_dampng'")
    assert not out.exists()


@pytest.mark.parametrize("make_out, starts", [
    (lambda d: d, "out: '{}' is a directory"),  # was IsADirectoryError, exit 1
    (lambda d: "", "out: got ''"),  # was ValueError: PosixPath('.') has an empty name
    (lambda d: d / "file" / "x.csv", "out: cannot write '{}' ("),  # a parent that is a file: NotADirectoryError
])
def test_a_sweep_out_that_cannot_be_written_is_one_line_naming_out(tmp_path, make_out, starts):
    (tmp_path / "file").write_text("")
    out = make_out(tmp_path)
    code, _, err = _run(_sweep_argv(out))
    assert code == 2
    _one_error_line(err, starts.format(out))


@pytest.fixture(scope="module")
def threads_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0",
                                  silence_logs=50) as c, distributed.Client(c):
        yield c


def test_a_gear_file_edited_between_runs_is_another_sweep(tmp_path, threads_cluster):
    # before: the re-run kept the rows of the old gear ("completed": 1, nothing computed), so a
    # study resumed after editing its gear file mixed two gears without a word
    gear = tmp_path / "gear.toml"
    text = APPENDIX_B.read_text().split("\n[paper_si]")[0]  # [gear] and [nonlinear] of Appendix B
    gear.write_text(text)
    out = tmp_path / "s.csv"
    argv = _sweep_argv(out, "--params", str(gear), scheduler=threads_cluster.scheduler_address)
    code, first, err = _run(argv)
    assert code == 0 and json.loads(first)["completed"] == 2, err
    code, again, err = _run(argv)  # the same file: nothing left to compute
    assert code == 0 and json.loads(again) == json.loads(first), err
    gear.write_text(text.replace('"2268 lbf*in*s/rad"', '"1500 lbf*in*s/rad"'))
    code, _, err = _run(argv)
    assert code == 2
    _one_error_line(err, f"out: {out} holds a sweep with other arguments (params_sha256)")


def test_the_shooting_turning_point_is_the_fold_of_the_stable_branch():
    # the Fig. 3 gear (100 lbf*in from Appendix B's file, 1e-4 rad): its exact branch folds at
    # V/V0 = 1.68669 (README). Before: "" -- the continuation started from the smallest cycle
    # at 0.5 V0, a stick-slip cycle whose branch grazes the freeplay band at 0.51 V0
    from shimmylib.orbits import continue_branch

    spec = sweep.SweepSpec(samples=1, seed=0, variations=(), speed_ratios=(1.2,), method="shooting",
                           freeplay="1e-4 rad")
    row = sweep.analyse_sample(spec, 0)
    assert row["error"] == ""
    model, _ = api.system_from_file(None, freeplay="1e-4 rad")
    v0 = api.reference_speed(model).speed
    # independently: the branch continued from the stable cycle at 0.8 V0 (above the stick-slip range)
    (fold,) = continue_branch(model, 0.8 * v0, 2.0 * v0).turning_points
    # both locate the same fold to |dV/ds| < 1e-9 (shimmylib.exact.continuation); 1e-6 relative
    # allows for the two continuations' different paths to it
    assert float(row["turning_point"]) == pytest.approx(fold.speed / v0, rel=1e-6)
    assert float(row["turning_point"]) == pytest.approx(1.68669, abs=5e-6)  # README, printed to 5 decimals


def test_a_ctrl_c_reaches_the_command_only(tmp_path):
    """A Ctrl-C on a terminal is SIGINT to the whole foreground process group: before, each
    Dask worker printed a ``KeyboardInterrupt`` traceback (about 30 lines each) above the
    command's "shimmy: interrupted". Here the group is signalled as a terminal does."""
    pytest.importorskip("distributed")
    out = tmp_path / "c.csv"
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)\n"  # as on a terminal
            "from shimmylib.cli import main\n"
            f"sys.exit(main(['sweep', '--samples', '3000', '--seed', '1', '--vary', {VARY!r}, '--speed-ratio', "
            f"'1.2', '--out', {str(out)!r}, '--workers', '1', '--json']))\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (not out.is_file() or len(out.read_text().splitlines()) < 3):
            time.sleep(0.1)  # rows are being written: the worker is busy with samples
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert stderr.decode() == "shimmy: interrupted\n"
    deadline = time.monotonic() + 30  # and no worker is left behind
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        pytest.fail("a process of the sweep outlived it")
    rows = list(csv.DictReader(out.open()))
    assert rows and all(r["error"] == "" for r in rows)  # what was written is whole


# ---------------------------------------------------------------------------------------
# map and design showed nothing on a terminal while they worked (design --method shooting:
# a minute, up to half an hour with --vary); limit-cycles and branch did
# ---------------------------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("argv, shown", [
    (["design", "--speed-ratio", "1.32", "--freeplay", "1e-4 rad"], "design by perturbation"),
    (["map", "--vary", "coulomb_friction", "--from", "50 lbf*in", "--to", "150 lbf*in", "--freeplay", "1e-4 rad"],
     "map of coulomb_friction by perturbation"),
])
def test_map_and_design_show_work_on_a_terminal(monkeypatch, argv, shown):
    from shimmylib import progress

    monkeypatch.delenv(progress.PROGRESS_ENV, raising=False)
    err = _Tty()
    monkeypatch.setattr(sys, "stderr", err)
    assert main(argv, out=io.StringIO()) == 0
    assert shown in err.getvalue()
    err.truncate(0)
    assert main(argv + ["--json"], out=io.StringIO()) == 0 and err.getvalue() == ""  # --json: nothing drawn


# ---------------------------------------------------------------------------------------
# README: the scorecard's counts (68 claims: 47/5/4/12) were those before the four map claims
# of Sec. V.C were added (commit afd98fc); the report says 72: 50/5/4/13
# ---------------------------------------------------------------------------------------
def test_the_readme_counts_are_the_claims_file_counts():
    text = (ROOT / "README.md").read_text()
    m = re.search(r"\*\*(\d+) claims: (\d+) reproduced, (\d+) explained, (\d+) within bound, (\d+) not reproduced\.\*\*",
                  text)
    assert m, "the README's count line"
    counts = collections.Counter(c.expected_verdict for c in claims.load_claims())
    assert [int(x) for x in m.groups()] == [sum(counts.values()), counts["reproduced"], counts["explained"],
                                            counts["within_bound"], counts["not_reproduced"]]
    listed = re.search(r"Not reproduced \((\d+)\)", text)
    assert listed and int(listed.group(1)) == counts["not_reproduced"]


# ---------------------------------------------------------------------------------------
# a blank quantity: "freeplay: got ' ', which pint cannot read ()" (pint's message is empty)
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("flag, value, starts", [
    ("--freeplay", " ", "freeplay: got ' '; expected an angle with units, such as '1e-4 rad'"),
    ("--coulomb", "", "coulomb_friction: got ''; expected a torque with units, such as '100 lbf*in'"),
])
def test_a_blank_quantity_says_what_is_expected(flag, value, starts):
    code, _, err = _run(["limit-cycles", "--speed-ratio", "1.2", flag, value])
    assert code == 2
    _one_error_line(err, starts)


@pytest.mark.parametrize("ratios", [("1.2", "1.2"), ("1.2000001", "1.2000002")])
def test_two_speed_ratios_with_one_column_label_are_refused(tmp_path, ratios):
    # before: the header held n_cycles_1.2 (and its cycle columns) twice, both filled with the
    # second ratio's values (the row is a dict keyed by the label)
    out = tmp_path / "d.csv"
    argv = _sweep_argv(out)
    i = argv.index("--speed-ratio")
    argv[i:i + 2] = ["--speed-ratio", ratios[0], "--speed-ratio", ratios[1]]
    code, _, err = _run(argv)
    assert code == 2
    _one_error_line(err, f"speed-ratio: {float(ratios[0])!r} and {float(ratios[1])!r} would share the columns n_cycles_1.2")
    assert not out.exists()


def test_a_gear_value_that_overflows_the_equations_is_one_line_naming_it(tmp_path):
    """contact_half_length = "1e300 cm" is a length pint reads, but the matrices of Eqs. (A19, A29)
    overflow with it (numpy's LinAlgError "Array must not contain infs or NaNs", not naming anything);
    the line names the field, found by putting each back at Appendix B's value."""
    text = APPENDIX_B.read_text()
    lines = [ln for ln in text.splitlines() if ln.startswith("contact_half_length")]
    assert lines  # the [gear] entry (and the [paper_si] one)
    gear = tmp_path / "huge.toml"
    for line in lines:  # both, or the [paper_si] check refuses the file first
        text = text.replace(line, 'contact_half_length = "1e300 cm"')
    gear.write_text(text)
    code, out, err = _run(["critical", "--params", str(gear)])
    assert code == 2 and out == ""
    _one_error_line(err, "contact_half_length = 1e+298 m: the equations of motion (Eqs. A19, A29) overflow")


@pytest.mark.parametrize("ratio, friction", [(1e300, "100 lbf*in"), (1.2, "1e300 N*m")])
def test_extreme_inputs_answer_without_numpy_warnings(ratio, friction):
    """G's sign changes were found by the sign of a product, which overflows at these sizes (numpy's
    RuntimeWarning on stderr beside the answer; and an underflow, 1e-200 * -1e-200 = -0.0, would miss
    a sign change): the signs are compared instead (checked on the API: the command line also keeps
    numpy's warnings off stderr, for the overflows that are arithmetic, e.g. harmonic balance's
    equivalent damping 4 C_cf / (pi X omega) = inf at 1e300 N*m)."""
    import warnings

    from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
    from shimmylib import multiple_scales as ms
    from shimmylib.multiple_scales import _opposite

    assert _opposite(1e-200, -1e-200) and _opposite(-1e200, 1e200) and not _opposite(1e200, 1e200)
    assert not _opposite(0.0, -1.0) and not _opposite(float("nan"), 1.0)
    model = ShimmyModel(appendix_b(), nonlinearities_from(friction, "0 rad"))
    v0 = 4.985013233598139
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert ms.limit_cycles(model, ratio * v0) == []
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    for method in ("perturbation", "harmonic-balance"):
        code, out, err = _run(["limit-cycles", "--speed-ratio", repr(ratio), "--coulomb", friction, "--method", method])
        assert code == 0 and err == "" and "no limit cycle" in out, (method, err)


def test_a_sweep_started_before_the_gear_hash_was_kept_says_how_to_resume(tmp_path, threads_cluster):
    """A sweep's .json from before params_sha256 (the review of 2026-12-24): the refusal says why and
    how to go on, rather than 'other arguments'."""
    out = tmp_path / "s.csv"
    argv = _sweep_argv(out, scheduler=threads_cluster.scheduler_address)
    code, first, err = _run(argv)
    assert code == 0, err
    meta = out.with_name(out.name + ".json")
    doc = json.loads(meta.read_text())
    assert "params_sha256" in doc
    del doc["params_sha256"]  # as an earlier shimmylib wrote it
    meta.write_text(json.dumps(doc))
    code, _, err = _run(argv)
    assert code == 2
    _one_error_line(err, f"out: {out} was started by an earlier shimmylib, which kept no hash of the gear file")
    assert f"delete {meta.name} to resume" in err
