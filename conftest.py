"""How ``make test`` schedules its work (the fixtures are in ``tests/conftest.py``).

One pytest-xdist pool runs the unit and property tests and the notebooks under nbval
together (``pytest -n 2 --dist loadgroup --no-loadscope-reorder notebooks tests``), so that
no worker idles at the tail:

* the cells of a notebook form one xdist group (they run in one worker, in order, on one
  kernel); notebooks 04, 05 and 06 form one group, in that order, because 05 and 06 reuse
  results of 04 and 05 (the Fig. 3 gear is also Fig. 4's 100 lbf*in level): run side by side
  they would compute them twice, or one would wait for the other;
* the longest work is queued first (the notebooks, then the slow test modules), the short
  unit tests fill the tail;
* the notebooks share one content-addressed cache (:mod:`shimmylib.cache`) made fresh for
  this run (a temporary directory, removed at the end): every number they check is
  computed in this run, each once. The unit tests run without the cache (a test that
  mutates a function must see the effect);
* a notebook's parallel steps (``claims.prefetch``, ``cache.parallel_map``) run in its own
  process (``SHIMMY_PROCESSES=1``, unless set): the pool's workers already keep both cores
  busy, and more processes would only contend with them (the notebooks alone: 41-45 -> 36 s);
  ``tests/test_cache_parallel.py`` runs those steps in processes;
* the compiled code (the exact flow's kernel, the paper integrator's loop; ``make install``
  compiles it once into numba's cache) is compiled or loaded once by the controller, in a
  thread beside the workers' start and collection; each worker waits for that thread to
  finish before its first test, so that it loads the compiled code instead of compiling it
  again itself (two or three compilations at once, on 2 cores).

At the end a summary gives the time of each part (unit tests, each notebook).
"""

import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest

#: The environment variable through which the controller hands the run's cache to its workers.
RUN_CACHE_ENV = "SHIMMY_TEST_RUN_CACHE"
#: ... and the file that its warming thread creates when the compiled code is in numba's cache.
WARM_FLAG_ENV = "SHIMMY_TEST_WARM_FLAG"
#: A worker waits at most this long (s) for the controller's warming thread.
WARM_WAIT = 600.0

#: Notebook groups, in the order queued (longest first); a notebook not named runs alone, after these.
NOTEBOOK_GROUPS = (
    ("figures", ("04_friction_and_freeplay", "05_parameter_variation", "06_stability_maps")),
    ("fig2", ("03_freeplay_only",)),
    ("fig1", ("02_coulomb_friction_only",)),
)

#: Unit test modules queued first (the slowest; measured on the 2-core machine), in this order.
SLOW_MODULES = (
    "test_design_damper", "test_state_space", "test_design", "test_maps", "test_budget", "test_sweep",
    "test_report_output", "test_harmonic_balance", "test_cli", "test_orbits", "test_report", "test_multiple_scales",
    "test_api", "test_mutations", "test_packaging",
)


def _is_notebook(item):
    return Path(str(item.fspath)).suffix == ".ipynb"


def _group_of(stem):
    for rank, (name, stems) in enumerate(NOTEBOOK_GROUPS):
        if stem in stems:
            return rank, name, stems.index(stem)
    return len(NOTEBOOK_GROUPS), stem, 0


def _rank(item):
    path = Path(str(item.fspath))
    if _is_notebook(item):
        rank, _, within = _group_of(path.stem)
        return (0, rank, within)
    if path.stem in SLOW_MODULES:
        return (1, SLOW_MODULES.index(path.stem), 0)
    return (2, 0, 0)


def _controller(config):
    return not hasattr(config, "workerinput")


def pytest_configure(config):
    if not _controller(config):
        return
    config._shimmy_t0 = time.time()
    from shimmylib.cache import PROCESSES_ENV

    os.environ.setdefault(PROCESSES_ENV, "1")  # inherited by the workers and their notebook kernels
    if not os.environ.get(RUN_CACHE_ENV):
        path = tempfile.mkdtemp(prefix="shimmy-test-cache-")
        os.environ[RUN_CACHE_ENV] = path  # inherited by the xdist workers, started after this hook
        config._shimmy_run_cache = path
    import threading

    from shimmylib.cache import warm_compiled

    flag = Path(tempfile.mkdtemp(prefix="shimmy-warm-")) / "done"
    os.environ[WARM_FLAG_ENV] = str(flag)  # inherited by the workers
    config._shimmy_warm_flag = flag

    def warm():
        try:
            warm_compiled()
        finally:  # a failure to compile is not the workers' to wait for (they compile, or fail, themselves)
            flag.touch()

    # beside the workers' start and collection (several seconds), which call no kernel
    config._shimmy_warm = threading.Thread(target=warm, name="shimmy-warm-compiled")
    config._shimmy_warm.start()


def _wait_for_warm(config):
    """Before the first test of this process: the controller's warming thread has finished."""
    if getattr(config, "_shimmy_warm_waited", False):
        return
    config._shimmy_warm_waited = True
    warm = getattr(config, "_shimmy_warm", None)
    if warm is not None:  # the controller runs tests itself (no xdist)
        warm.join()
        return
    flag = os.environ.get(WARM_FLAG_ENV)
    if not flag:
        return
    t0 = time.monotonic()
    while not os.path.exists(flag) and time.monotonic() - t0 < WARM_WAIT:
        time.sleep(0.05)


def pytest_unconfigure(config):
    warm = getattr(config, "_shimmy_warm", None)
    if warm is not None:
        warm.join()
    flag = getattr(config, "_shimmy_warm_flag", None)
    if flag is not None:
        shutil.rmtree(flag.parent, ignore_errors=True)
        os.environ.pop(WARM_FLAG_ENV, None)
    path = getattr(config, "_shimmy_run_cache", None)
    if path:
        shutil.rmtree(path, ignore_errors=True)
        os.environ.pop(RUN_CACHE_ENV, None)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Notebook cells grouped for xdist (one worker, in order); the longest work first."""
    for item in items:
        if _is_notebook(item):
            _, name, _ = _group_of(Path(str(item.fspath)).stem)
            item.add_marker(pytest.mark.xdist_group(name))
    items.sort(key=_rank)  # stable: the order within a notebook and within a module is kept


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    """A notebook's kernel (started in the setup of its first cell) gets the run's cache; the
    first test of a process waits for the compiled code (:func:`_wait_for_warm`)."""
    _wait_for_warm(item.config)
    path = os.environ.get(RUN_CACHE_ENV)
    if not (_is_notebook(item) and path):
        yield
        return
    from shimmylib.cache import CACHE_DIR_ENV

    old = os.environ.get(CACHE_DIR_ENV)
    os.environ[CACHE_DIR_ENV] = path
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(CACHE_DIR_ENV, None)
        else:
            os.environ[CACHE_DIR_ENV] = old


def pytest_terminal_summary(terminalreporter, config):
    """The time of each part: the unit tests, and each notebook (first start to last end)."""
    spans = {}
    for kind in ("passed", "failed", "error", "skipped", "xfailed", "xpassed"):
        for rep in terminalreporter.stats.get(kind, []):
            start, stop = getattr(rep, "start", None), getattr(rep, "stop", None)
            if start is None or stop is None or not hasattr(rep, "nodeid"):
                continue
            path = rep.nodeid.split("::")[0]
            part = f"notebook {Path(path).stem}" if path.endswith(".ipynb") else "unit and property tests"
            s = spans.setdefault(part, [start, stop, 0.0, set()])
            s[0], s[1] = min(s[0], start), max(s[1], stop)
            s[2] += rep.duration
            s[3].add(rep.nodeid)
    if not spans:
        return
    t0 = getattr(config, "_shimmy_t0", min(s[0] for s in spans.values()))
    terminalreporter.section("time of each part")
    for part, (start, stop, busy, ids) in sorted(spans.items(), key=lambda kv: kv[1][0]):
        terminalreporter.write_line(
            f"{part}: {len(ids)} items, {busy:.1f} s of test time, from +{start - t0:.0f} s to +{stop - t0:.0f} s")
