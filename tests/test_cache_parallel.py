"""The parallel steps in worker processes (``make test`` runs the notebooks' own with
``SHIMMY_PROCESSES=1``, conftest.py): the same results as in the calling process, and the
default number of processes and its one-line error."""

import pytest

from shimmylib import cache, claims
from shimmylib.errors import ShimmyInputError


def _fig2_cycle_claims():
    """Two claims of Fig. 2 (freeplay only) at single speeds, and their study."""
    all_claims = claims.load_claims()
    picked = [c for c in all_claims.for_figure("Fig. 2") if c.speed_ratio is not None and not c.speed_range][:2]
    assert len(picked) == 2, "claims.toml: Fig. 2 has claims at single speed ratios"
    (name, setting), = all_claims.settings_of(picked).items()
    return picked, name, setting


def test_prefetch_in_two_processes_gives_the_cycles_of_one():
    picked, name, setting = _fig2_cycle_claims()
    studies = {}
    for processes in (1, 2):
        study = claims.Study(setting.model())
        n = claims.prefetch(picked, {name: study}, processes=processes)
        assert n > 0, "prefetch computed nothing: the picked claims ask for no cycle"
        studies[processes] = study
    one, two = studies[1]._cycles, studies[2]._cycles
    assert set(one) == set(two)
    for key in one:
        assert two[key] == one[key], key  # LimitCycle dataclasses: every float and tuple equal


def test_parallel_map_in_two_processes_is_the_serial_map():
    from shimmylib.model import ShimmyModel
    from shimmylib.parameters import appendix_b, nonlinearities_from

    model = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    v0 = cache.critical(model).speed
    tasks = [(model, r * v0, "perturbation") for r in (0.92, 1.2)]
    assert cache.parallel_map(cache.limit_cycles, tasks, processes=2) == cache.parallel_map(
        cache.limit_cycles, tasks, processes=1)


@pytest.mark.parametrize("text, tasks, at_most, expected", [
    ("3", 5, None, 3), ("3", 2, None, 2), ("8", 10, 4, 8), (" 1 ", 7, None, 1)])
def test_default_processes_from_the_environment(monkeypatch, text, tasks, at_most, expected):
    monkeypatch.setenv(cache.PROCESSES_ENV, text)
    assert cache.default_processes(tasks, at_most=at_most) == expected


def test_default_processes_without_the_environment_is_the_cpus(monkeypatch):
    import os

    monkeypatch.delenv(cache.PROCESSES_ENV, raising=False)
    cpus = os.cpu_count() or 1
    assert cache.default_processes(100) == cpus
    assert cache.default_processes(100, at_most=1) == 1
    assert cache.default_processes(1) == 1
    assert cache.default_processes(0) == 1


@pytest.mark.parametrize("text", ["0", "-2", "two", "1.5"])
def test_default_processes_refuses_a_bad_value_in_one_line(monkeypatch, text):
    monkeypatch.setenv(cache.PROCESSES_ENV, text)
    with pytest.raises(ShimmyInputError, match=r"^SHIMMY_PROCESSES: must be a whole number >= 1, got ") as exc:
        cache.default_processes(4)
    assert "\n" not in str(exc.value)
