"""A content-addressed cache of computed cycles, branches and runs, shared by every process.

The expensive results (limit cycles, branches, V0, the paper procedure's runs) are stored
on disk by :mod:`joblib` (``joblib.Memory``) under :func:`cache_dir`, keyed on

* every argument of the computation: the gear and its nonlinear terms (the model object,
  hashed by value), the speeds, the method and its settings;
* the function's name;
* a hash of the package's code and data files (:func:`code_version`): every ``.py`` file
  of :mod:`shimmylib` and every file of ``shimmylib.data``, with the versions of Python and of
  the numerical libraries. Any change to the code, the data or those libraries starts a new
  cache, so a stale value is never shown.

The cache is off unless a directory is set: ``SHIMMY_CACHE_DIR`` in the environment (``make
report`` and the notebooks under ``make test`` set ``.cache/`` of the checkout, which
``make clean`` removes), or :func:`set_cache_dir`. Without it every function here just
computes. The unit tests run without it, so a test that mutates a function sees the effect.

Every call is counted (:data:`STATS`) and, when ``SHIMMY_CACHE_LOG`` names a file, logged
there as one line ``hit|miss <function> <seconds>`` (the report uses this to say whether a
notebook came from the cache).
"""

from __future__ import annotations

import functools
import hashlib
import os
import time
from importlib.resources import files
from pathlib import Path

__all__ = [
    "CACHE_DIR_ENV",
    "CACHE_LOG_ENV",
    "STATS",
    "cache_dir",
    "set_cache_dir",
    "code_version",
    "critical",
    "limit_cycles",
    "branch",
    "continued_cycle",
    "release_grows",
    "trial_amplitude",
    "paper_procedure_frequency",
    "cached",
    "parallel_map",
    "PROCESSES_ENV",
    "default_processes",
    "warm_compiled",
]

CACHE_DIR_ENV = "SHIMMY_CACHE_DIR"
CACHE_LOG_ENV = "SHIMMY_CACHE_LOG"

#: Calls of this process: ``{"hits": n, "misses": m}``.
STATS = {"hits": 0, "misses": 0}

_override = {"dir": None}


def set_cache_dir(path):
    """Use ``path`` as the cache directory in this process (None: back to ``SHIMMY_CACHE_DIR``)."""
    _override["dir"] = None if path is None else str(path)
    _memory.cache_clear()


def cache_dir():
    """The cache directory (a Path), or None when the cache is off."""
    d = _override["dir"] or os.environ.get(CACHE_DIR_ENV, "")
    return Path(d) if d else None


#: The libraries whose arithmetic the results depend on (scipy's DOP853 tableau and LAPACK, numpy's
#: BLAS summation order, numba's code generation): a new version starts a new cache.
NUMERICAL_LIBRARIES = ("numpy", "scipy", "numba", "llvmlite")


@functools.lru_cache(maxsize=1)
def code_version():
    """A hash (16 hex digits) of every ``.py`` file of the package, every data file, and the Python
    and :data:`NUMERICAL_LIBRARIES` versions."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    for name in NUMERICAL_LIBRARIES:
        try:
            h.update(f"{name}={version(name)}\0".encode())
        except PackageNotFoundError:
            h.update(f"{name}=\0".encode())
    h.update(f"python={platform.python_version()}\0".encode())
    pkg = Path(__file__).resolve().parent
    paths = sorted(pkg.rglob("*.py"))
    data = files("shimmylib.data")
    paths += sorted(Path(str(p)) for p in data.iterdir() if p.is_file() and not p.name.endswith(".pyc"))
    for p in paths:
        h.update(p.name.encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=4)
def _memory_for(directory):
    import joblib

    root = Path(directory)
    location = root / f"v-{code_version()}"
    location.mkdir(parents=True, exist_ok=True)
    return joblib.Memory(location=str(location), verbose=0)


@functools.lru_cache(maxsize=1)
def _memory():
    d = cache_dir()
    return None if d is None else _memory_for(str(d.resolve()))


def _log(kind, name, seconds):
    STATS["hits" if kind == "hit" else "misses"] += 1
    path = os.environ.get(CACHE_LOG_ENV)
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(f"{kind} {name} {seconds:.3f}\n")


#: A process waits at most this long (s) for another one computing the same result.
LOCK_WAIT = 600.0


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _acquire(lock):
    """Take the lock file of one result (O_EXCL); while another live process holds it, wait.

    Returns True if this process holds it (and must compute), False if the other process
    finished meanwhile (the result is then in the cache, or it failed: compute it anyway).
    """
    t0 = time.monotonic()
    while True:
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(Path(lock).read_text() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and not _pid_alive(pid):  # a stale lock of a process that died
                Path(lock).unlink(missing_ok=True)
                continue
            if time.monotonic() - t0 > LOCK_WAIT:
                return True
            time.sleep(0.05)
            if not os.path.exists(lock):
                return False
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return True


_FUNCS = {}


def _canonical(obj):
    """A process-independent form of an argument for the key: dataclasses by their compared
    fields (not derived attributes, whose pickle may depend on string hash order), containers
    element by element; numbers, strings and arrays as they are (joblib hashes those exactly)."""
    import dataclasses

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return (type(obj).__module__, type(obj).__qualname__,
                tuple((f.name, _canonical(getattr(obj, f.name))) for f in dataclasses.fields(obj) if f.compare))
    if isinstance(obj, (tuple, list)):
        return (type(obj).__name__, tuple(_canonical(x) for x in obj))
    if isinstance(obj, dict):
        return ("dict", tuple(sorted((str(k), _canonical(v)) for k, v in obj.items())))
    if isinstance(obj, (set, frozenset)):
        return ("set", tuple(sorted(repr(_canonical(x)) for x in obj)))
    return obj


def _call_keyed(name, key, args, kwargs):
    """The stored function: joblib keys it on (name, key) only (args and kwargs are ignored)."""
    return _FUNCS[name](*args, **kwargs)


def cached(func):
    """Decorator: ``func`` stored in the disk cache when it is on (a plain call otherwise).

    Two processes asking for the same result at once (two notebooks of the report) compute
    it once: the second waits for the first (a lock file per result beside the cache).
    """
    stores = {}
    name = f"{func.__module__}.{func.__qualname__}"
    _FUNCS[name] = func

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        mem = _memory()
        if mem is None:
            return func(*args, **kwargs)
        store = stores.get(id(mem))
        if store is None:
            store = stores[id(mem)] = mem.cache(_call_keyed, ignore=["args", "kwargs"])
        import joblib

        key = joblib.hash((_canonical(args), _canonical(kwargs)))
        call = (name, key, args, kwargs)
        t0 = time.perf_counter()
        if store.check_call_in_cache(*call):
            result = store(*call)
            _log("hit", func.__name__, time.perf_counter() - t0)
            return result
        locks = Path(mem.location) / "locks"
        locks.mkdir(exist_ok=True)
        lock = str(locks / f"{func.__name__}-{key}")
        owner = _acquire(lock)
        try:
            hit = not owner and store.check_call_in_cache(*call)
            result = store(*call)
        finally:
            if owner:
                Path(lock).unlink(missing_ok=True)
        _log("hit" if hit else "miss", func.__name__, time.perf_counter() - t0)
        return result

    return wrapper


# ------------------------------------------------------------------------------------------
# The cached computations (each one calls the library's own function)
# ------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=256)
def critical(model):
    """The lowest destabilizing critical speed of ``model`` (:func:`shimmylib.linear.linear_shimmy_speed`).

    Memoised per process (the model is frozen and hashable) and on disk.
    """
    return _critical(model)


@cached
def _critical(model):
    from .linear import linear_shimmy_speed

    return linear_shimmy_speed(model)


@cached
def limit_cycles(model, speed, method):
    """Every limit cycle of ``model`` at ``speed`` (m/s) by ``method``.

    ``"perturbation"``: :func:`shimmylib.multiple_scales.limit_cycles`; ``"harmonic-balance"``:
    :func:`shimmylib.harmonic_balance.limit_cycles`; ``"exact"``
    (or ``"shooting"``): :func:`shimmylib.orbits.limit_cycles`, given the perturbation
    cycles as its guesses (the ones it would compute itself), so that they are computed
    once and shared with the perturbation results.
    """
    if method == "perturbation":
        from .multiple_scales import limit_cycles as perturbation_cycles

        return perturbation_cycles(model, speed)
    if method == "harmonic-balance":
        from .harmonic_balance import limit_cycles as harmonic_balance_cycles

        return harmonic_balance_cycles(model, speed)
    if method not in ("exact", "shooting"):
        raise ValueError(f"method: got {method!r}; expected 'perturbation', 'harmonic-balance', 'exact' or 'shooting'")
    from .errors import ShimmyInputError
    from .orbits import limit_cycles as shooting_cycles

    try:  # the guesses are optional where the perturbation method does not apply (no V0);
        guesses = limit_cycles(model, speed, "perturbation")
    except ShimmyInputError:  # any other exception is a failure and propagates
        guesses = []
    return shooting_cycles(model, speed, guesses=guesses)


@cached
def continued_cycle(model, speed, seed):
    """The exact cycle of ``model`` at ``speed`` (m/s) continued from ``seed`` (a LimitCycle of a
    nearby gear or speed): :func:`shimmylib.orbits.periodic_orbit` from its state, by Newton
    shooting (no section-map scan), or None where Newton does not converge."""
    import numpy as np

    from .errors import ShimmyInputError
    from .exact.simulation import ConvergenceError
    from .orbits import periodic_orbit

    try:
        return periodic_orbit(model, speed, seed)
    except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError, FloatingPointError):
        return None


@cached
def branch(model, speed_from, speed_to, method):
    """The branch of limit cycles between two speeds (m/s) by ``method``.

    ``"perturbation"``: :func:`shimmylib.multiple_scales.perturbation_branch`; ``"harmonic-balance"``:
    :func:`shimmylib.harmonic_balance.harmonic_balance_branch`; ``"exact"``
    (or ``"shooting"``): :func:`shimmylib.orbits.continue_branch`.
    """
    if method == "perturbation":
        from .multiple_scales import perturbation_branch

        return perturbation_branch(model, speed_from, speed_to)
    if method == "harmonic-balance":
        from .harmonic_balance import harmonic_balance_branch

        return harmonic_balance_branch(model, speed_from, speed_to)
    if method not in ("exact", "shooting"):
        raise ValueError(f"method: got {method!r}; expected 'perturbation', 'harmonic-balance', 'exact' or 'shooting'")
    from .orbits import continue_branch

    return continue_branch(model, speed_from, speed_to)


@cached
def release_grows(model, speed, amplitude, horizon, method="exact"):
    """:func:`shimmylib.paper_procedure.release_grows`, cached."""
    from . import paper_procedure

    return paper_procedure.release_grows(model, speed, amplitude, horizon, method=method)


@cached
def trial_amplitude(model, speed, bracket, **kwargs):
    """:func:`shimmylib.paper_procedure.trial_amplitude`, cached."""
    from . import paper_procedure

    return paper_procedure.trial_amplitude(model, speed, bracket, **kwargs)


@cached
def paper_procedure_frequency(model, speed, state, duration=2.0, dt=None):
    """:func:`shimmylib.claims.paper_procedure_frequency`, cached."""
    from . import claims

    return claims.paper_procedure_frequency(model, speed, state, duration=duration, dt=dt)


def _call(task):
    func, args = task
    return func(*args)


#: The environment variable that sets how many worker processes a parallel step starts by
#: default (:func:`parallel_map`, :func:`shimmylib.claims.prefetch`); 1 runs its calls in the
#: calling process. The test suite (conftest.py) sets it to 1 unless it is set: the pool of
#: ``make test`` already keeps every core busy, and a notebook's own processes would only contend
#: with it for the cores.
PROCESSES_ENV = "SHIMMY_PROCESSES"


def default_processes(tasks, at_most=None):
    """The worker processes a parallel step of ``tasks`` calls starts when it is not told.

    ``$SHIMMY_PROCESSES`` (:data:`PROCESSES_ENV`) if set, else the number of CPUs, at most
    ``at_most``; never more than ``tasks``, at least 1.
    """
    text = os.environ.get(PROCESSES_ENV, "").strip()
    if text:
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            from .errors import ShimmyInputError

            raise ShimmyInputError(f"{PROCESSES_ENV}: must be a whole number >= 1, got {text!r}")
    else:
        n = os.cpu_count() or 1
        if at_most is not None:
            n = min(n, at_most)
    return max(1, min(n, tasks))


def parallel_map(func, argument_tuples, processes=None):
    """``[func(*args) for args in argument_tuples]``, in parallel processes (each through the cache).

    Parameters
    ----------
    func : callable
        A module-level function (picklable), e.g. :func:`release_grows`.
    argument_tuples : sequence of tuple
    processes : int, optional
        Default: :func:`default_processes` (the number of CPUs, or ``$SHIMMY_PROCESSES``), at
        most the number of calls. 1: in this process.
    """
    tasks = [(func, tuple(a)) for a in argument_tuples]
    processes = processes or default_processes(len(tasks))
    if processes <= 1 or len(tasks) <= 1:
        return [_call(t) for t in tasks]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=processes) as pool:
        return list(pool.map(_call, tasks))


#: The compiled modules of :mod:`shimmylib.exact` that :func:`warm_compiled` compiles, each on its own
#: (none calls another's functions): ``kernel`` (the exact flow's kernel and driver, about 21 s of
#: a cold compile on the 2-core machine), ``smooth_kernel`` (the damper's DOP853, about 10 s) and
#: ``paper`` (the paper integrator's step loop, about 1.5 s).
COMPILED_MODULES = ("kernel", "smooth_kernel", "paper")


def warm_compiled(*modules):
    """Compile (or load from numba's on-disk cache) the compiled code now: the exact flow's
    kernel and driver, the damper's DOP853 (:mod:`shimmylib.exact.smooth_kernel`) and the paper
    integrator's step loop (:mod:`shimmylib.exact.paper`).

    Called once before parallel work starts (``make install``, the test pool, the report's
    notebook processes) so that the workers load the compiled code instead of each
    compiling it. A no-op where the kernel runs as plain Python (no numba, or
    NUMBA_DISABLE_JIT). Returns the seconds it took.

    Parameters
    ----------
    *modules : str
        Some of :data:`COMPILED_MODULES` (default: all), so that processes can compile them
        side by side (``make install`` compiles ``kernel`` in one, the others in another).
    """
    import importlib

    unknown = [m for m in modules if m not in COMPILED_MODULES]
    if unknown:
        raise ValueError(f"warm_compiled: unknown module {unknown[0]!r} (one of {', '.join(COMPILED_MODULES)})")
    from .exact import kernel

    t0 = time.perf_counter()
    if kernel.COMPILED:
        for name in modules or COMPILED_MODULES:
            importlib.import_module(f"shimmylib.exact.{name}").warm()
    return time.perf_counter() - t0
