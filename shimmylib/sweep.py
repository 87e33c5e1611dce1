"""Tolerance studies: Monte Carlo sweeps over gear parameters, run on Dask (``shimmy sweep``).

Each sample is one gear: the base gear (``--params``, default Appendix B) with the base
nonlinear terms (``--coulomb``, ``--freeplay``), and each varied parameter drawn from its
distribution. Each sample is analysed independently (its own V0): the limit cycles at every
speed ratio asked for, by the method asked for, and the turning point of its branch.

Contract (``docs/sweep.md`` repeats it)::

    shimmy sweep --samples N --seed S --vary "freeplay=uniform(0 rad, 1.5e-3 rad)"
        [--vary "coulomb_friction=normal(100 lbf*in, 10 lbf*in)" ...] --speed-ratio R [...]
        [--coulomb Q] [--freeplay Q] [--params FILE] --method perturbation|shooting
        --out FILE.csv [--workers K] [--scheduler ADDRESS] [--json]

CSV columns, one row per sample: ``sample`` (0..N-1); one column per varied parameter,
named as in ``--vary``, holding the drawn value in the unit written there; then for each
speed ratio R ``n_cycles_R`` and, for the cycles k = 1..:data:`CYCLE_SLOTS` in order of
amplitude, ``peak_theta_R_k`` (rad), ``frequency_hz_R_k`` and ``stable_R_k`` (empty when
there are fewer cycles); then ``turning_point`` (V/V0 of the fold that ends the stable
branch, empty if none in ``--turning-range``); then ``error`` (the sample's one-line error,
empty when none). The command prints ``{"samples": N, "completed": n, "failed": f, "out":
"FILE.csv"}``: ``completed`` counts the rows without an error, ``failed`` those with one.

Nothing is lost
---------------
* Rows are written (and flushed) as samples finish, in the order they finish.
* A sweep run again with the same arguments and ``--out`` reads the rows already there and
  computes only the missing samples (the arguments are kept beside the CSV in
  ``FILE.csv.json``; other arguments are refused with one line). A torn last line (a sweep
  killed while writing) is dropped and its sample computed again.
* Each sample is drawn from its own random stream ``default_rng([seed, sample])``, so a
  sample's values do not depend on which others ran, or in what order.
* A worker that dies mid-sample has its sample retried on another worker (Dask
  ``retries``); a sample that fails records its one-line error in its row.

Distributions: ``uniform(a, b)``, ``normal(mean, std)``, ``lognormal(median, factor)``
(ln X normal with mean ln median and std ln factor); the arguments are pint quantities
with units (the same dimension), the column is in the unit of the first.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import re
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .errors import ShimmyInputError

__all__ = [
    "CYCLE_SLOTS",
    "DISTRIBUTIONS",
    "Variation",
    "SweepSpec",
    "parse_variation",
    "draw",
    "analyse_sample",
    "columns",
    "run_sweep",
    "add_arguments",
    "command",
]

#: Cycles per speed ratio with their own columns (``n_cycles_R`` counts them all).
CYCLE_SLOTS = 3
DISTRIBUTIONS = ("uniform", "normal", "lognormal")
#: Times a sample is retried on another worker when its worker dies.
RETRIES = 3

_NONLINEAR = {"coulomb_friction": "torque", "freeplay": "angle"}


def _gear_kinds():
    from .parameters import _GEAR_FIELDS

    return {name: kind for name, (kind, *_rest) in _GEAR_FIELDS.items()}


@dataclass(frozen=True)
class Variation:
    """One ``--vary NAME=DIST(a, b)``: the parameter, the distribution, its two arguments in ``unit``."""

    name: str
    distribution: str
    a: float
    b: float
    unit: str
    text: str = ""

    def si(self, value):
        """``value`` (in :attr:`unit`) as an SI float of the parameter."""
        from .units import Q_, to_si

        kinds = {**_gear_kinds(), **_NONLINEAR}
        return to_si(Q_(value, self.unit), kinds[self.name], self.name)


_VARY = re.compile(r"^\s*([A-Za-z_][A-Za-z_0-9]*)\s*=\s*([a-z]+)\s*\((.*)\)\s*$")


def parse_variation(text):
    """``"freeplay=uniform(0 rad, 1.5e-3 rad)"`` -> :class:`Variation` (one-line errors name ``vary``)."""
    from .units import quantity, to_si

    m = _VARY.match(text or "")
    if not m:
        raise ShimmyInputError(f"vary: got {text!r}; expected NAME=DIST(a, b), e.g. 'freeplay=uniform(0 rad, 1.5e-3 rad)'")
    name, dist, inner = m.groups()
    kinds = {**_gear_kinds(), **_NONLINEAR}
    if name not in kinds:
        raise ShimmyInputError(f"vary: unknown parameter '{name}'; expected one of {', '.join(sorted(kinds))}")
    if dist not in DISTRIBUTIONS:
        raise ShimmyInputError(f"vary: unknown distribution '{dist}' for {name}; expected one of {', '.join(DISTRIBUTIONS)}")
    args = [s.strip() for s in inner.split(",")]
    if len(args) != 2 or not all(args):
        raise ShimmyInputError(f"vary: {name}={dist}(...) takes two quantities, e.g. {dist}(0 rad, 1e-3 rad); got ({inner})")
    for s in args:
        to_si(s, kinds[name], f"vary {name}")  # dimension check (sign is checked per sample)
    qa = quantity(args[0], f"vary {name}")
    unit = str(qa.units)
    a = float(qa.magnitude)
    b = float(quantity(args[1], f"vary {name}").to(qa.units).magnitude)
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ShimmyInputError(f"vary: {name}: got ({inner}); expected finite values")
    if dist == "uniform" and not a < b:
        raise ShimmyInputError(f"vary: {name}=uniform(a, b) needs a < b; got ({inner})")
    if dist == "normal" and not b >= 0:
        raise ShimmyInputError(f"vary: {name}=normal(mean, std) needs std >= 0; got ({inner})")
    if dist == "lognormal":
        if not (a > 0 and b >= 1):
            raise ShimmyInputError(f"vary: {name}=lognormal(median, factor) needs median > 0 and factor >= 1 (in {unit}); got ({inner})")
    return Variation(name, dist, a, b, unit, text.strip())


def draw(variations, seed, sample):
    """The values (in each variation's unit) of one sample, from its own stream ``[seed, sample]``."""
    rng = np.random.default_rng([int(seed), int(sample)])
    out = {}
    for v in variations:
        if v.distribution == "uniform":
            x = rng.uniform(v.a, v.b)
        elif v.distribution == "normal":
            x = rng.normal(v.a, v.b)
        else:
            x = v.a * math.exp(math.log(v.b) * rng.standard_normal()) if v.b > 1 else v.a
        out[v.name] = float(x)
    return out


@dataclass(frozen=True)
class SweepSpec:
    """Everything that defines a sweep's rows (kept beside the CSV to resume it)."""

    samples: int
    seed: int
    variations: tuple
    speed_ratios: tuple
    method: str = "perturbation"
    params: str = ""
    coulomb: str = None  # None: the gear file's [nonlinear] value, or zero
    freeplay: str = None
    turning_range: tuple = (0.5, 2.0)
    ungated_friction: bool = False
    params_sha256: str = ""  # the gear file's content: a file edited between runs is another sweep

    def as_json(self):
        d = asdict(self)
        d["variations"] = [v.text or f"{v.name}={v.distribution}({v.a} {v.unit}, {v.b} {v.unit})" for v in self.variations]
        d["speed_ratios"] = list(self.speed_ratios)
        d["turning_range"] = list(self.turning_range)
        return d


def _ratio_label(r):
    return f"{r:g}"


def columns(spec):
    """The CSV header of a sweep (module docstring)."""
    cols = ["sample"] + [v.name for v in spec.variations]
    for r in spec.speed_ratios:
        R = _ratio_label(r)
        cols.append(f"n_cycles_{R}")
        for k in range(1, CYCLE_SLOTS + 1):
            cols += [f"peak_theta_{R}_{k}", f"frequency_hz_{R}_{k}", f"stable_{R}_{k}"]
    return cols + ["turning_point", "error"]


def _one_line(exc):
    from .errors import ShimmyInputError as _E

    text = str(exc) if isinstance(exc, _E) else f"{type(exc).__name__}: {exc}"
    return (" ".join(text.split()) or type(exc).__name__)[:500]


def analyse_sample(spec, sample, delay=0.0):
    """One row of the sweep: draw, build the gear, find V0, the cycles and the turning point.

    Never raises for a bad draw or a failed computation: the row's ``error`` says what went
    wrong (one line), and the values computed before it are kept.
    """
    from . import budget

    values = draw(spec.variations, spec.seed, sample)
    row = {c: "" for c in columns(spec)}
    row["sample"] = sample
    row.update({k: repr(v) for k, v in values.items()})
    if delay:
        time.sleep(delay)
    try:
        from . import api

        model, _ = api.system_from_file(spec.params or None, coulomb_friction=spec.coulomb, freeplay=spec.freeplay,
                                        friction_gated_by_freeplay=not spec.ungated_friction)
        for v in spec.variations:
            model = api.with_parameter(model, v.name, f"{values[v.name]!r} {v.unit}")
        critical = api.reference_speed(model)
        if critical is None:
            raise ShimmyInputError("this gear has no destabilizing critical speed V0: no speed ratio to analyse")
        v0 = critical.speed
        for r in spec.speed_ratios:
            R = _ratio_label(r)
            if spec.method == "perturbation":
                from .multiple_scales import limit_cycles
            else:
                budget.check_exact(model, r * v0, "speed-ratio", v0, spec.method)
                from .orbits import limit_cycles
            cycles = sorted(limit_cycles(model, r * v0), key=lambda c: c.amplitude)
            row[f"n_cycles_{R}"] = len(cycles)
            for k, c in enumerate(cycles[:CYCLE_SLOTS], 1):
                row[f"peak_theta_{R}_{k}"] = repr(float(c.amplitude))
                row[f"frequency_hz_{R}_{k}"] = repr(float(c.frequency_hz))
                row[f"stable_{R}_{k}"] = str(bool(c.stable))
        row["turning_point"] = _turning_point(model, v0, spec)
    except Exception as exc:  # a bad draw or a failed solve is the sample's result
        row["error"] = _one_line(exc)
    return row


def _turning_point(model, v0, spec):
    """V/V0 of the fold that ends the stable branch, if it lies in ``spec.turning_range``; else "".

    Perturbation: the highest turning point of the branch V(A) of Eq. (39) over the range.
    Shooting: the first fold met by the stable cycle of V0 followed up in speed to the top of
    the range by continuation (the divergence speed of :mod:`shimmylib.design`). A
    continuation started at the bottom of the range instead follows whatever cycle is the
    smallest there: on the Fig. 3 gear (100 lbf*in, 1e-4 rad) at 0.5 V0 that is a stick-slip
    cycle whose branch grazes the freeplay band at 0.51 V0, and the fold at 1.6867 V0 was missed.
    """
    from .budget import check_exact

    lo, hi = spec.turning_range
    if spec.method == "perturbation":
        from .multiple_scales import perturbation_branch

        try:
            tps = perturbation_branch(model, lo * v0, hi * v0).turning_points
        except ShimmyInputError:  # no branch in the range: no turning point there
            return ""
        return repr(max(t.speed for t in tps) / v0) if tps else ""
    if hi <= 1.0:  # the stable branch of V0 is followed up from V0: no fold of it below V0
        return ""
    check_exact(model, hi * v0, "turning-range", v0, spec.method)
    from .design import _first_fold_shooting

    fold = _first_fold_shooting(model, v0, hi * v0)  # inf: none up to hi V0; v0 itself: no stable cycle at V0
    if fold == v0 or not math.isfinite(fold) or not lo <= fold / v0 <= hi:
        return ""
    return repr(fold / v0)


# ------------------------------------------------------------------------------------------
# The run: Dask, rows written as they finish, resumable
# ------------------------------------------------------------------------------------------
def _read_done(out, cols):
    """Rows already in ``out`` (by sample), dropping a torn or foreign line; rewrites the file clean."""
    if not out.is_file():
        return {}
    with out.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return {}
        if header != cols:
            raise ShimmyInputError(f"out: {out} has other columns than this sweep's; choose another --out or remove it")
        rows = {}
        for line in reader:
            if len(line) != len(cols):
                continue  # a torn last line
            try:
                i = int(line[0])
            except ValueError:
                continue
            rows.setdefault(i, dict(zip(cols, line)))
    tmp = out.with_name(out.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for i in sorted(rows):
            w.writerow(rows[i])
    os.replace(tmp, out)
    return rows


def _check_spec_file(out, spec):
    meta = out.with_name(out.name + ".json")
    doc = spec.as_json()
    if out.is_file() and meta.is_file():
        old = json.loads(meta.read_text(encoding="utf-8"))
        if old != doc:
            diff = sorted(k for k in set(old) | set(doc) if old.get(k) != doc.get(k))
            if diff == ["params_sha256"] and "params_sha256" not in old:  # started before the hash was kept
                raise ShimmyInputError(
                    f"out: {out} was started by an earlier shimmylib, which kept no hash of the gear file "
                    f"(params_sha256), so a changed gear file cannot be told; if it is unchanged, delete "
                    f"{meta.name} to resume, or choose another --out"
                )
            raise ShimmyInputError(
                f"out: {out} holds a sweep with other arguments ({', '.join(diff)}); run it with the same "
                "arguments to resume it, or choose another --out"
            )
    meta.write_text(json.dumps(doc, indent=1), encoding="utf-8")


def run_sweep(spec, out, *, client=None, scheduler=None, workers=None, progress=False, delay=0.0):
    """Run (or resume) the sweep into ``out`` (CSV); returns the JSON summary.

    Parameters
    ----------
    spec : SweepSpec
    out : str or pathlib.Path
    client : distributed.Client, optional
        Use this client. Otherwise ``scheduler`` (an address) or a new LocalCluster of
        ``workers`` processes (default: the number of CPUs), closed at the end.
    progress : bool
        A tqdm bar on a terminal.
    delay : float
        Seconds each sample sleeps first (tests: to kill a worker during a sample).

    Raises
    ------
    ShimmyInputError
        Before any sample is computed: ``out`` is a directory or cannot be written, holds
        another sweep, or ``scheduler`` cannot be reached.
    """
    out = Path(out)
    if not out.name:
        raise ShimmyInputError(f"out: got '{out}'; expected the name of a CSV file")
    if out.is_dir():
        raise ShimmyInputError(f"out: '{out}' is a directory; expected the name of a CSV file")
    cols = columns(spec)
    try:  # the CSV and its arguments' file can be written: said in one line before any work
        out.parent.mkdir(parents=True, exist_ok=True)
        _check_spec_file(out, spec)
        done = _read_done(out, cols)
    except OSError as exc:
        raise ShimmyInputError(f"out: cannot write '{out}' ({exc.strerror or exc})") from None
    todo = [i for i in range(spec.samples) if i not in done]
    failed = sum(1 for r in done.values() if r.get("error"))
    summary = {"samples": spec.samples, "completed": len(done) - failed, "failed": failed, "out": str(out)}
    if not todo:
        return summary
    try:
        out.open("a", encoding="utf-8").close()
    except OSError as exc:
        raise ShimmyInputError(f"out: cannot write '{out}' ({exc.strerror or exc})") from None
    own = None
    with _Interrupt() as interrupt:
        try:
            if client is None:
                if scheduler:
                    from distributed import Client

                    try:
                        client = own = Client(scheduler, timeout="5s")
                    except Exception as exc:
                        raise ShimmyInputError(f"scheduler: cannot reach '{scheduler}' ({_one_line(exc)})") from None
                else:
                    client = own = _local_client(workers or max(1, os.cpu_count() or 1))
            _run(spec, out, cols, todo, client, summary, progress, delay, interrupt)
        finally:
            if own is not None:
                cluster = getattr(own, "cluster", None)
                own.close()
                if cluster is not None:
                    cluster.close()
    return summary


class _Interrupt:
    """Ctrl-C during a sweep, acted on by the loops of :func:`_run`.

    Python's own handler raises ``KeyboardInterrupt`` wherever the main thread is; inside a gc
    callback or a ``__del__`` (distributed hooks a callback into every garbage collection of
    this process) Python prints it as "Exception ignored in ..." with a traceback and drops it,
    and the sweep ran on as if the key had not been pressed. This handler only records the
    signal; :meth:`check`, called by the loop that submits the samples and by the one over
    their results (every 0.05 s at least), raises ``KeyboardInterrupt`` there. Installed only
    on the main thread and over Python's own handler (else a no-op).
    """

    def __init__(self):
        self.pressed = False
        self._old = None

    def _on_sigint(self, signum, frame):
        self.pressed = True  # raised by check(): raised here it could land in a gc callback

    def check(self):
        if self.pressed:
            raise KeyboardInterrupt

    def __enter__(self):
        import signal
        import threading

        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._old = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc):
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


#: Log level of the local cluster's loggers: above CRITICAL, so none is printed. Its scheduler logs a
#: CRITICAL "Closed comm ... while trying to write" with a traceback when the command is
#: interrupted while results are in flight; what a sample does is in its row, not in the log.
_QUIET = logging.CRITICAL + 1


def _local_client(n):
    """A client of a new LocalCluster of ``n`` worker processes that a Ctrl-C does not reach.

    A Ctrl-C on a terminal sends SIGINT to the whole foreground process group, the workers
    too, and each printed a traceback (``KeyboardInterrupt`` in its event loop) before the
    command's one line. The cluster is started with SIGINT blocked in this thread: the
    cluster's threads and, through them, every worker process they start (also one started
    later to replace a dead worker) inherit the blocked signal, and the nanny stops them
    when the command ends. A Ctrl-C pressed while the cluster starts is delivered here when
    the signal is unblocked, so none is lost (:class:`_Interrupt` acts on it). Off the main thread (no Ctrl-C there) nothing
    is blocked.
    """
    import signal
    import threading

    from distributed import Client, LocalCluster

    block = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if block:
        # multiprocessing starts its resource tracker with the first worker, and unblocks SIGINT in the
        # thread that starts it (resource_tracker.ensure_running), so that worker would get the Ctrl-C:
        # started here first, with the signal not yet blocked, it is running and left alone after
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if block else None
    client = None
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=_QUIET)
        try:
            client = Client(cluster)
        finally:
            if client is None:
                cluster.close()
    finally:
        if block:
            try:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)  # a pending Ctrl-C is delivered here
            except BaseException:
                if client is not None:
                    client.close()
                    cluster.close()
                raise
    return client


def _run(spec, out, cols, todo, client, summary, progress, delay, interrupt):
    """Submit the missing samples to ``client`` and append their rows to ``out`` as they finish
    (polled, so that a Ctrl-C is acted on within 0.05 s: :class:`_Interrupt`)."""
    from distributed import as_completed

    from .progress import bar as _bar

    pbar = _bar(len(todo), "sweep", enabled=progress, unit="sample")
    write_header = not out.is_file() or out.stat().st_size == 0
    try:
        futures = []
        for i in todo:
            if not len(futures) % 1000:
                interrupt.check()
            futures.append(client.submit(analyse_sample, spec, i, delay, retries=RETRIES, pure=False,
                                         key=f"shimmy-sweep-{i}-{os.getpid()}-{time.time_ns()}"))
        index = {f.key: i for f, i in zip(futures, todo)}
        with out.open("a", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            if write_header:
                w.writeheader()
                fh.flush()
            finished = as_completed(futures)
            while not finished.is_empty():
                interrupt.check()
                batch = finished.next_batch(block=False)
                if not batch:
                    time.sleep(0.05)
                for fut in batch:
                    _write_row(fut, w, fh, cols, index, spec, summary, pbar)
    finally:
        if pbar is not None:
            pbar.close()


def _write_row(fut, w, fh, cols, index, spec, summary, pbar):
    """Append the row of the finished future ``fut`` to the CSV (flushed) and count it."""
    try:
        row = fut.result()
    except Exception as exc:  # the sample's worker died RETRIES + 1 times: recorded as failed
        row = {c: "" for c in cols}
        row.update(sample=index[fut.key], error=f"worker lost: {_one_line(exc)}")
        row.update({k: repr(v) for k, v in draw(spec.variations, spec.seed, index[fut.key]).items()})
    w.writerow(row)
    fh.flush()
    if row.get("error"):
        summary["failed"] += 1
    else:
        summary["completed"] += 1
    if pbar is not None:
        pbar.update(1)


# ------------------------------------------------------------------------------------------
# The command line
# ------------------------------------------------------------------------------------------
def add_arguments(p):
    """The arguments of ``shimmy sweep`` (``p`` is its sub-parser)."""
    p.add_argument("--samples", type=int, required=True, metavar="N", help="number of samples")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--vary", action="append", required=True, metavar="NAME=DIST(a, b)",
                   help="a varied parameter, e.g. 'freeplay=uniform(0 rad, 1.5e-3 rad)' (repeatable)")
    p.add_argument("--speed-ratio", type=float, action="append", required=True, metavar="R", dest="speed_ratios",
                   help="speed ratio V/V0 (of each sample's own V0) at which to find the cycles (repeatable)")
    p.add_argument("--method", choices=("perturbation", "shooting"), default="perturbation")
    p.add_argument("--turning-range", type=float, nargs=2, default=(0.5, 2.0), metavar=("R1", "R2"),
                   help="V/V0 range of the branch whose turning point is reported (default 0.5 2.0)")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="the CSV (resumed if it exists)")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="local worker processes (default: CPUs)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing dask.distributed scheduler")


def command(args, out):
    """``shimmy sweep``: validate, run, print the summary."""
    from .units import to_si

    if args.samples is None or args.samples < 0:
        raise ShimmyInputError(f"samples: got {args.samples!r}; expected a number of samples >= 0")
    if args.workers is not None and args.workers < 1:
        raise ShimmyInputError(f"workers: got {args.workers!r}; expected at least 1")
    variations = tuple(parse_variation(t) for t in args.vary)
    names = [v.name for v in variations]
    if len(set(names)) != len(names):
        raise ShimmyInputError(f"vary: a parameter is varied twice ({', '.join(names)})")
    for r in args.speed_ratios:
        if not (r == r and 0 < r < math.inf):
            raise ShimmyInputError(f"speed-ratio: got {r!r}; expected a speed ratio V/V0 greater than zero")
    labels = {}
    for k, r in enumerate(args.speed_ratios):  # one set of columns per ratio, named by its %g label
        first = labels.setdefault(_ratio_label(r), k)
        if first != k:
            raise ShimmyInputError(f"speed-ratio: {args.speed_ratios[first]!r} and {r!r} would share the columns "
                                   f"n_cycles_{_ratio_label(r)}, ...; give each speed ratio once, distinct to 6 "
                                   "significant digits")
    lo, hi = args.turning_range
    if not (0 < lo < hi < math.inf):
        raise ShimmyInputError(f"turning-range: got {lo!r} {hi!r}; expected 0 < R1 < R2")
    if args.coulomb is not None:
        to_si(args.coulomb, "torque", "coulomb", minimum=0.0)
    if args.freeplay is not None:
        to_si(args.freeplay, "angle", "freeplay", minimum=0.0)
    if not args.out.strip():
        raise ShimmyInputError("out: got ''; expected the name of a CSV file")
    if args.params is not None and not args.params.strip():
        raise ShimmyInputError("params: got ''; expected a gear file (omit --params for Appendix B)")
    import hashlib

    from . import api
    from .parameters import APPENDIX_B_FILE, _read_toml

    gear_file = Path(args.params) if args.params else APPENDIX_B_FILE
    _read_toml(gear_file)  # a missing, unreadable or not-TOML file: one line naming params
    # the base gear of every sample, once: a bad value in the file is one line now, not a failed row per sample
    api.system_from_file(args.params or None, coulomb_friction=args.coulomb, freeplay=args.freeplay,
                         friction_gated_by_freeplay=not getattr(args, "ungated_friction", False))
    spec = SweepSpec(
        samples=args.samples, seed=args.seed, variations=variations, speed_ratios=tuple(args.speed_ratios),
        method=args.method, params=str(Path(args.params).resolve()) if args.params else "", coulomb=args.coulomb,
        freeplay=args.freeplay, turning_range=(lo, hi), ungated_friction=bool(getattr(args, "ungated_friction", False)),
        params_sha256=hashlib.sha256(gear_file.read_bytes()).hexdigest(),
    )
    t0 = time.perf_counter()
    from .progress import enabled

    summary = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                        progress=enabled(not args.json))
    if args.json:
        json.dump(summary, out)
        out.write("\n")
    else:
        out.write(f"{summary['samples']} samples: {summary['completed']} completed, {summary['failed']} failed; "
                  f"rows in {summary['out']} ({time.perf_counter() - t0:.1f} s)\n")
    return summary


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: shimmy sweep ...")
