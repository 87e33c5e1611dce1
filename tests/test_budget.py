"""Bounded work for every input: an answer or a one-line error, never a traceback or a hang."""

import contextlib
import io
import json
import math
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, appendix_b, budget, nonlinearities_from
from shimmylib.cli import main
from shimmylib.linear import linear_shimmy_speed

BOTH = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
V0 = linear_shimmy_speed(BOTH).speed


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        code = main(argv, out=out)
    return code, out.getvalue(), err.getvalue(), time.perf_counter() - t0


def test_the_1e9_case_ends_in_one_line_naming_the_budget():
    code, out, err, seconds = _run(["limit-cycles", "--speed-ratio", "1e9", "--coulomb", "100 lbf*in", "--method", "shooting"])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("shimmy: error: speed-ratio: at V/V0 = 1e+09")
    assert "2.22e+09 sampling steps per shimmy period" in err and "budget is 2.5e+04" in err
    assert seconds < 30  # it was > 10 min: the refusal costs two eigenvalue problems


def test_steps_per_period_follow_the_tyre_relaxation_rate():
    # |lambda|_max ~ V / relaxation length at high speed: 10x the speed, 10x the steps (to 1 %)
    s4, s5 = (budget.exact_steps_per_period(BOTH, r * V0) for r in (1e4, 1e5))
    assert s5 / s4 == pytest.approx(10.0, rel=1e-2)
    beta = 1e5 * V0 / BOTH.gear.relaxation_length
    assert budget._rates(BOTH, 1e5 * V0)[0] == pytest.approx(beta, rel=1e-2)
    # the budget is met where the paper works (V/V0 up to 2) with a margin of over 100x
    assert max(budget.exact_steps_per_period(BOTH, r * V0) for r in (0.2, 0.5, 1.0, 2.0)) * 100 < budget.MAX_STEPS_PER_PERIOD


def test_beyond_the_stabilizing_speed_is_analysed_with_a_note():
    code, out, err, _ = _run(["limit-cycles", "--speed-ratio", "31", "--coulomb", "100 lbf*in", "--method", "perturbation", "--json"])
    data = json.loads(out)
    assert code == 0 and data["speed_ratio"] == 31.0 and err == ""
    assert any("stabilizing critical speed 151.086 m/s (V/V0 = 30.31)" in n for n in data["notes"])
    code, out, err, _ = _run(["branch", "--coulomb", "100 lbf*in", "--from", "1.1", "--to", "31", "--method", "perturbation"])
    assert code == 0 and err.startswith("shimmy: note: V = 154.535 m/s is above the gear's stabilizing critical speed")


def test_the_time_limit_stops_a_command_with_one_line():
    code, out, err, seconds = _run(["branch", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--from", "0.9",
                                    "--to", "2", "--method", "shooting", "--time-limit", "0.05"])
    # stopped, or (the ring swallowed in a gc callback, as in the CI run of 2026-12-15) ended late: one line either way
    assert code == 1 and err.strip() in (
        "shimmy: error: time-limit: stopped after 0.05 s without an answer (raise it with --time-limit S)",
        "shimmy: error: time-limit: the answer above came after the 0.05 s limit, which rang while Python ignored it "
        "(raise it with --time-limit S)"), err
    assert seconds < 5


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_time_limit_that_rings_in_a_destructor_still_stops_the_command():
    """Python ignores an exception raised in a __del__ or a gc callback (make test once met the alarm
    in hypothesis's gc callback, and the command ran on to its answer): the alarm rings again, 1 s later."""
    from shimmylib.cli import _time_budget, _TimeBudget

    class SlowToDelete:
        def __del__(self):
            t = time.monotonic()
            while time.monotonic() - t < 0.3:  # the 0.1 s alarm rings in here: it ends __del__, and is ignored
                pass

    t0 = time.monotonic()
    with pytest.raises(_TimeBudget, match="stopped after 0.1 s"), _time_budget(0.1):
        SlowToDelete()  # deleted at once: its __del__ runs now
        while time.monotonic() - t0 < 5.0:  # the command's work, 5 s of it
            pass
    elapsed = time.monotonic() - t0
    assert 1.0 <= elapsed < 2.5, elapsed  # stopped by the alarm rung again 1 s later, not after the 5 s of work


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_command_that_ends_after_a_swallowed_ring_still_ends_with_the_time_limit():
    """The CI run of 2026-12-15 met this: the 0.05 s alarm rang in hypothesis's gc callback, was
    ignored there, and the branch ended (exit 0) before the ring 1 s later."""
    from shimmylib.cli import _time_budget, _TimeBudget

    class SlowToDelete:
        def __del__(self):
            t = time.monotonic()
            while time.monotonic() - t < 0.3:  # the 0.1 s alarm rings in here, and is ignored
                pass

    t0 = time.monotonic()
    with pytest.raises(_TimeBudget, match="the answer above came after the 0.1 s limit"), _time_budget(0.1):
        SlowToDelete()
        while time.monotonic() - t0 < 0.5:  # the rest of the work ends before the ring 1 s later
            pass
    assert 0.5 <= time.monotonic() - t0 < 1.1  # before the ring 1 s after the first (0.1 s): the remembered ring ended it


_ratio = st.one_of(
    st.floats(min_value=1e-9, max_value=1e12),
    st.sampled_from([0.0, -1.0, math.nan, math.inf, 1.0, 30.31, 1.32]),
)
_torque = st.one_of(
    st.builds(lambda x: f"{x:g} lbf*in", st.floats(min_value=0, max_value=1e5)),
    st.sampled_from(["-5 lbf*in", "100 lb*in", "3 furlongz", "100", "nan N*m", "1e400 N*m", "11.3 N*m"]),
)
_angle = st.one_of(
    st.builds(lambda x: f"{x:g} rad", st.floats(min_value=0, max_value=0.5)),
    st.sampled_from(["-1e-4 rad", "1 mm", "0.01 deg", "", "inf rad"]),
)


@st.composite
def _argv(draw):
    command = draw(st.sampled_from(["critical", "limit-cycles", "branch", "nonsense"]))
    argv = [command]
    if command == "limit-cycles":
        if draw(st.booleans()):
            argv += ["--speed-ratio", repr(draw(_ratio))]
        else:
            argv += ["--speed", draw(st.sampled_from(["200 in/s", "5 m/s", "-1 m/s", "3 kg", "1e12 m/s", "0 m/s"]))]
        argv += ["--method", draw(st.sampled_from(["perturbation", "shooting", "integration", "magic"]))]
    elif command == "branch":
        argv += ["--from", repr(draw(_ratio)), "--to", repr(draw(_ratio))]
        argv += ["--method", draw(st.sampled_from(["perturbation", "shooting"]))]
    if command in ("limit-cycles", "branch"):
        argv += ["--coulomb", draw(_torque), "--freeplay", draw(_angle)]
    if draw(st.booleans()):
        argv.append("--json")
    return argv + ["--time-limit", "8"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_argv())
def test_any_input_gets_an_answer_or_one_line_error(argv):
    code, out, err, seconds = _run(argv)
    assert seconds < 8 + 4, (argv, seconds)  # the stated budget, with slack for the alarm
    lines = err.splitlines()
    assert "Traceback" not in err, (argv, err)
    assert all(line.startswith(("shimmy: error: ", "shimmy: note: ")) for line in lines), (argv, err)
    if code == 0:
        assert out and not any(line.startswith("shimmy: error: ") for line in lines), (argv, err)
        if "--json" in argv:
            json.loads(out)
    else:
        assert code in (1, 2), (argv, code)
        assert sum(line.startswith("shimmy: error: ") for line in lines) == 1, (argv, err)
