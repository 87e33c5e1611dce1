"""shimmy sweep on Dask: the CSV contract, resumable, a dead worker retried, failures recorded."""

import contextlib
import csv
import io
import json
import os
import signal
import threading
import time

import pytest

from shimmylib import ShimmyInputError, ShimmyModel, appendix_b, nonlinearities_from, sweep
from shimmylib.cli import main
from shimmylib.linear import linear_shimmy_speed
from shimmylib.multiple_scales import limit_cycles

distributed = pytest.importorskip("distributed")

VARY = ("coulomb_friction=normal(100 lbf*in, 10 lbf*in)", "freeplay=uniform(0.5e-4 rad, 1.5e-4 rad)")


def _spec(samples=6, vary=VARY, ratios=(1.32,), **kw):
    return sweep.SweepSpec(samples=samples, seed=7, variations=tuple(sweep.parse_variation(v) for v in vary),
                           speed_ratios=tuple(ratios), **kw)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=50) as c, distributed.Client(c) as client:
        yield c, client


def test_variations_parse_and_draw_reproducibly():
    v = sweep.parse_variation("freeplay=uniform(0 rad, 1.5e-3 rad)")
    assert (v.name, v.distribution, v.a, v.b, v.unit) == ("freeplay", "uniform", 0.0, 1.5e-3, "radian")
    w = sweep.parse_variation("coulomb_friction=normal(100 lbf*in, 1.1298 N*m)")
    assert w.unit == "force_pound * inch" and w.b == pytest.approx(10.0, rel=1e-4)  # in the first one's unit
    a = sweep.draw((v, w), 3, 5)
    assert a == sweep.draw((v, w), 3, 5) and a != sweep.draw((v, w), 3, 6)  # one stream per sample
    assert 0 <= a["freeplay"] < 1.5e-3


@pytest.mark.parametrize("text, fragment", [
    ("freeplay=uniform(1 rad)", "takes two quantities"),
    ("freeplay=uniform(1 rad, 0 rad)", "needs a < b"),
    ("freeplay=gamma(1 rad, 2 rad)", "unknown distribution"),
    ("wheel_size=uniform(1 in, 2 in)", "unknown parameter"),
    ("coulomb_friction=normal(100 lbf, 10 lbf)", "expected a torque"),
    ("freeplay", "expected NAME=DIST"),
])
def test_bad_variations_are_one_line_errors(text, fragment):
    with pytest.raises(ShimmyInputError) as err:
        sweep.parse_variation(text)
    assert fragment in str(err.value) and "\n" not in str(err.value) and str(err.value).startswith("vary")


def test_a_row_holds_the_sample_and_its_cycles(cluster, tmp_path):
    _, client = cluster
    spec = _spec(samples=4)
    out = tmp_path / "s.csv"
    summary = sweep.run_sweep(spec, out, client=client)
    assert summary == {"samples": 4, "completed": 4, "failed": 0, "out": str(out)}
    rows = _rows(out)
    assert list(rows[0]) == sweep.columns(spec)
    assert sorted(int(r["sample"]) for r in rows) == [0, 1, 2, 3]
    r = next(r for r in rows if r["sample"] == "2")
    drawn = sweep.draw(spec.variations, spec.seed, 2)
    assert float(r["coulomb_friction"]) == drawn["coulomb_friction"] and float(r["freeplay"]) == drawn["freeplay"]
    # the row is the library's answer for that gear, computed here independently
    model = ShimmyModel(appendix_b(), nonlinearities_from(f"{drawn['coulomb_friction']!r} lbf*in",
                                                         f"{drawn['freeplay']!r} rad"))
    v0 = linear_shimmy_speed(model).speed
    cycles = sorted(limit_cycles(model, 1.32 * v0), key=lambda c: c.amplitude)
    assert int(r["n_cycles_1.32"]) == len(cycles) == 2
    assert [float(r[f"peak_theta_1.32_{k}"]) for k in (1, 2)] == [c.amplitude for c in cycles]
    assert [r[f"stable_1.32_{k}"] for k in (1, 2)] == ["True", "False"]
    assert r["peak_theta_1.32_3"] == "" and r["error"] == ""
    assert 1.3 < float(r["turning_point"]) < 2.0


def test_a_failing_sample_records_its_error(cluster, tmp_path):
    _, client = cluster
    spec = _spec(samples=6, vary=("coulomb_friction=normal(0 lbf*in, 100 lbf*in)",), freeplay="1e-4 rad")
    out = tmp_path / "f.csv"
    summary = sweep.run_sweep(spec, out, client=client)
    rows = _rows(out)
    negative = [r for r in rows if float(r["coulomb_friction"]) < 0]
    assert negative, "the seed draws some negative friction"
    assert all(r["error"].startswith("coulomb_friction: got") and "at least 0" in r["error"] for r in negative)
    assert all(r["error"] == "" for r in rows if float(r["coulomb_friction"]) >= 0)
    assert summary["failed"] == len(negative) and summary["completed"] == 6 - len(negative)


def test_a_rerun_computes_only_the_missing_samples(tmp_path, monkeypatch):
    spec = _spec(samples=5)
    out = tmp_path / "r.csv"
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=":0") as client:
        sweep.run_sweep(spec, out, client=client)
        full = {r["sample"]: r for r in _rows(out)}
        lines = out.read_text().splitlines(keepends=True)
        kept = [ln for ln in lines if not ln.startswith(("1,", "3,"))]
        out.write_text("".join(kept) + "4,12")  # two rows lost, and a torn line of a sweep killed mid-write
        log = tmp_path / "calls"
        original = sweep.analyse_sample

        def counted(s, i, d=0.0):  # (the task is serialised: the count goes through a file)
            with open(log, "a") as fh:
                fh.write(f"{i}\n")
            return original(s, i, d)

        monkeypatch.setattr(sweep, "analyse_sample", counted)
        summary = sweep.run_sweep(spec, out, client=client)
    calls = sorted(int(x) for x in log.read_text().split())
    assert calls == [1, 3]  # the torn line's sample 4 was already complete above it
    assert summary == {"samples": 5, "completed": 5, "failed": 0, "out": str(out)}
    again = {r["sample"]: r for r in _rows(out)}
    assert again == full and len(_rows(out)) == 5  # each sample once, recomputed rows identical
    with pytest.raises(ShimmyInputError, match="other arguments"):
        sweep.run_sweep(_spec(samples=5, ratios=(1.2,)), out, client=None)


def test_a_worker_killed_mid_run_loses_no_sample(cluster, tmp_path):
    # on the module's two-worker cluster (its nanny replaces the killed worker for the tests after)
    spec = _spec(samples=6)
    out = tmp_path / "k.csv"
    _, client = cluster
    pids = list(client.run(os.getpid).values())
    assert len(pids) == 2
    result = {}
    t = threading.Thread(target=lambda: result.update(s=sweep.run_sweep(spec, out, client=client, delay=0.3)))
    t.start()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not out.is_file() or len(out.read_text().splitlines()) < 2):
        time.sleep(0.05)
    time.sleep(0.2)  # the next samples are running on both workers
    os.kill(pids[0], signal.SIGKILL)
    t.join(120)
    assert not t.is_alive()
    assert pids[0] not in client.run(os.getpid).values()  # the worker really died (and was replaced)
    rows = _rows(out)
    assert sorted(int(r["sample"]) for r in rows) == list(range(6))  # each sample once
    assert all(r["error"] == "" for r in rows) and result["s"]["completed"] == 6


def test_the_command_prints_the_summary(cluster, tmp_path):
    c, _ = cluster
    out = tmp_path / "cli.csv"
    argv = ["sweep", "--samples", "3", "--seed", "1", "--vary", VARY[1], "--speed-ratio", "1.2", "--speed-ratio", "1.32",
            "--coulomb", "100 lbf*in", "--method", "perturbation", "--out", str(out), "--scheduler", c.scheduler_address,
            "--json"]
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(argv, out=buf) == 0, err.getvalue()
    assert json.loads(buf.getvalue()) == {"samples": 3, "completed": 3, "failed": 0, "out": str(out)}
    assert {"n_cycles_1.2", "n_cycles_1.32", "turning_point", "error"} <= set(_rows(out)[0])
    with contextlib.redirect_stderr(err):
        assert main(argv[:-3] + ["--scheduler", "tcp://127.0.0.1:9", "--json"], out=io.StringIO()) == 0  # nothing left
        code = main(["sweep", "--samples", "2", "--vary", "freeplay=uniform(1 rad)", "--speed-ratio", "1.2",
                     "--out", str(tmp_path / "x.csv")], out=io.StringIO())
    assert code == 2 and err.getvalue().strip().splitlines()[-1].startswith("shimmy: error: vary:")
