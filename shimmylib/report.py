"""The replication report: papermill runs every notebook into ``reports/``, atomically.

:func:`build_report` (called by ``shimmy report`` and ``make report``) executes each
notebook of ``notebooks/`` (``01_linear_shimmy_speed`` through ``06_stability_maps``)
with its parameters, and writes into the output directory:

* ``<notebook>.ipynb``: the executed notebook, and ``<notebook>.html`` (nbconvert);
* ``<notebook>/``: what the notebook wrote (it receives this directory as its papermill
  parameter ``output_dir``): each figure as PNG and SVG, each table as CSV, and its
  ``scorecard.csv`` rows;
* ``scorecard.csv``: the rows of every notebook, in the order of ``data/claims.toml``,
  with the columns :data:`shimmylib.claims.SCORECARD_COLUMNS`;
* ``index.html``: the page a reader opens first: the verdict counts, then each figure
  beside its claims (each linked to the notebook cell that asserts it, long reasons
  folded), the hypotheses table, the notebooks and the errata;
* ``index.png``: that page rendered headless by ``/usr/bin/chromium`` where it is
  installed (skipped, saying so, where it is not).

Parallel and cached
-------------------
The notebooks run in parallel processes (``jobs``, longest first by the previous run's
times), each with its own kernel over IPC sockets (no TCP, so no kernel warning about
unencrypted TCP). They share the content-addressed cache of :mod:`shimmylib.cache` (a
directory that ``make clean`` removes): a notebook whose results are all in the cache
only reads them. The index says, for each notebook, how long it took and how many of its
results came from the cache.

Atomic write
------------
The report is built in a temporary sibling directory and swapped in only when every
notebook has run: a failed run leaves the last good report in place, raises
:class:`ReportError` naming the failing notebook and cell (``main`` prints it as one line
and exits non-zero), and removes the partial build.
"""

import argparse
import datetime as _dt
import html
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from . import claims as _claims
from .errata import load_errata

__all__ = ["NOTEBOOKS_DIR", "ReportError", "default_notebooks", "build_report", "render_png", "main"]

NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"


class ReportError(RuntimeError):
    """A notebook failed: the message names the notebook, the cell and the error.

    Attributes
    ----------
    notebook : str
        File name of the failing notebook.
    cell : int or None
        Index of the failing cell in the source notebook (0-based), when known.
    """

    def __init__(self, message, notebook="", cell=None):
        super().__init__(message)
        self.notebook = notebook
        self.cell = cell

    def __reduce__(self):  # keeps notebook and cell across the worker processes
        return (type(self), (str(self), self.notebook, self.cell))


def default_notebooks(directory=NOTEBOOKS_DIR):
    """The report's notebooks: ``NN_*.ipynb`` of ``directory``, in order."""
    return sorted(Path(directory).glob("[0-9][0-9]_*.ipynb"))


def _progress(message, enabled):
    if enabled:
        print(message, file=sys.stderr, flush=True)


def _failed_cell(executed_path, exc):
    """(source cell index, first line of the cell) of a papermill failure."""
    import nbformat

    index, first = getattr(exc, "cell_index", None), ""
    try:
        nb = nbformat.read(str(executed_path), as_version=4)
        cell = nb.cells[index]
        first = cell.source.strip().splitlines()[0] if cell.source.strip() else ""
        injected = sum(
            1 for c in nb.cells[:index] if "injected-parameters" in c.get("metadata", {}).get("tags", [])
        )
        index -= injected
    except Exception:  # the executed notebook may be unreadable; the index alone still helps
        pass
    return index, first


def _ipc_kernel_manager(directory):
    """A kernel manager class whose kernels talk over IPC sockets in ``directory`` (not TCP, so no
    "Kernel is running over TCP" warning) and that sends no interrupt when it shuts a kernel down.

    jupyter_client's ``shutdown_kernel`` first interrupts the kernel (SIGINT to its process
    group), then asks it to shut down over the control channel. The report's kernels are idle
    by then (every cell has replied); a SIGINT that lands while the kernel still handles a
    message is printed by ipykernel as ``[IPKernelApp] ERROR | KeyboardInterrupt caught in
    kernel.`` on the report's output. So the interrupt is skipped while shutting down (the
    report kills its kernels at once, :func:`_run_notebook`); interrupts at any other time
    (none in the report) are sent as before.
    """
    from jupyter_client import AsyncKernelManager

    class IPCKernelManager(AsyncKernelManager):
        def __init__(self, **kwargs):
            kwargs.setdefault("transport", "ipc")
            kwargs.setdefault("ip", str(Path(directory) / "kernel"))
            super().__init__(**kwargs)

        async def _async_interrupt_kernel(self):
            if self.shutting_down:
                return
            await super()._async_interrupt_kernel()

    return IPCKernelManager


def _run_notebook(source, executed, params, kernel_name, timeout):
    import papermill
    from papermill.exceptions import PapermillExecutionError

    sockets = tempfile.mkdtemp(prefix="shk-")  # short: a socket path has at most 107 characters
    try:
        papermill.execute_notebook(
            str(source),
            str(executed),
            parameters=params,
            kernel_name=kernel_name,
            progress_bar=False,
            request_save_on_cell_execute=False,
            cwd=str(source.parent),
            execution_timeout=timeout,
            kernel_manager_class=_ipc_kernel_manager(sockets),
            # every cell has replied (and its outputs are in) when the kernel is shut down: it is
            # killed at once (SIGKILL to its process group) rather than asked to exit, which took
            # 0.6-1.4 s per kernel, and more than jupyter_client's 2.5 s (then a SIGTERM) under load
            shutdown_kernel="immediate",
        )
    except PapermillExecutionError as exc:
        index, first = _failed_cell(executed, exc)
        evalue = " ".join(str(exc.evalue).split())
        if len(evalue) > 600:
            evalue = evalue[:600] + " ..."
        raise ReportError(
            f"notebook {source.name} failed in cell {index} ({first!r}): {exc.ename}: {evalue}",
            notebook=source.name,
            cell=index,
        ) from None
    except Exception as exc:  # kernel death, timeout, unreadable notebook
        raise ReportError(
            f"notebook {source.name} failed: {type(exc).__name__}: {' '.join(str(exc).split())[:600]}",
            notebook=source.name,
        ) from None
    finally:
        shutil.rmtree(sockets, ignore_errors=True)


def _export_html(executed, target):
    import nbformat
    from nbconvert import HTMLExporter

    nb = nbformat.read(str(executed), as_version=4)
    body, _ = HTMLExporter().from_notebook_node(nb)
    target.write_text(body, encoding="utf-8")


def _collect_scorecard(build, notebooks, claims):
    """(scorecard rows in claims-file order, rows not compared, claim ids not evaluated).

    Each row gets a ``notebook`` key: the stem of the notebook that evaluated (and asserts) it.
    """
    rows, not_compared = {}, []
    for nb in notebooks:
        path = build / nb.stem / "scorecard.csv"
        if not path.is_file():
            continue
        for r in _claims.read_scorecard(path):
            if r["verdict"] not in _claims.VERDICTS:
                not_compared.append(r)
                continue
            if r["claim_id"] in rows:
                raise ReportError(f"claim {r['claim_id']} is evaluated by two notebooks", notebook=nb.name)
            r["notebook"] = nb.stem
            rows[r["claim_id"]] = r
    ordered = [rows[c.id] for c in claims if c.id in rows]
    unknown = sorted(set(rows) - {c.id for c in claims})
    if unknown:
        raise ReportError(f"scorecard row for unknown claim '{unknown[0]}'")
    missing = [c.id for c in claims if c.id not in rows]
    return ordered, not_compared, missing


def _git(*args):
    here = Path(__file__).resolve().parent
    return subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10).stdout.strip()


def _git_commit():
    try:
        dirty = _git("status", "--porcelain", "--untracked-files=no")
        return _git("rev-parse", "--short", "HEAD") + (" (with uncommitted changes)" if dirty else "")
    except Exception:  # no git, or not a checkout: the report says "unknown"
        return "unknown"


_CSS = """
body { font-family: sans-serif; margin: 1.5em; max-width: 120em; }
table { border-collapse: collapse; font-size: 0.85em; margin-bottom: 1em; }
th, td { border: 1px solid #bbb; padding: 3px 6px; text-align: left; vertical-align: top; }
th { background: #eee; }
.counts td, .counts th { font-size: 1.15em; text-align: center; }
.group { display: flex; gap: 1.5em; align-items: flex-start; border-top: 2px solid #ccc; padding-top: 0.8em; }
.group .fig img { width: 34em; border: 1px solid #ddd; }
.group .claims { flex: 1; }
details { font-size: 0.85em; }
.v-reproduced { background: #d4f4d4; } .v-explained { background: #d8e8ff; }
.v-within_bound { background: #fff2c2; } .v-not_reproduced { background: #f8d0d0; }
"""

#: Counts of the scorecard before the verdict rules of issue 7 (61 claims, recorded in git history).
COUNTS_BEFORE_RULE_CHANGE = {"reproduced": 45, "explained": 0, "within_bound": 8, "not_reproduced": 8}
FIGURES = ("Fig. 1", "Fig. 2", "Fig. 3", "Fig. 4", "Fig. 5")


def _figure_images(build, notebooks):
    """{"Fig. N": relative path of figN.png} among the notebooks' outputs."""
    found = {}
    for nb in notebooks:
        out_dir = build / nb.stem
        for png in sorted(out_dir.glob("fig[0-9].png")) if out_dir.is_dir() else []:
            found[f"Fig. {png.stem[3:]}"] = png.relative_to(build).as_posix()
    return found


def _cell(x):
    if isinstance(x, float):
        return f"{x:.5g}"
    try:
        return f"{float(x):.5g}" if str(x).strip() and str(x).strip()[0] in "+-.0123456789" else str(x)
    except ValueError:
        return str(x)


def _harmonic_balance_cell(row):
    """The harmonic-balance value of a row and its relative gap to the exact value, e.g. '1.6925e-04 (-11.0 %)'."""
    h, g = row.get("harmonic_balance_value", ""), row.get("harmonic_balance_gap", "")
    if h in ("", None):
        return ""
    text = _cell(h)
    if g not in ("", None):
        text += f" ({100 * float(g):+.1f} %)"
    return text


def _claims_table(rows):
    esc = html.escape
    out = ["<table><tr><th>claim</th><th>verdict</th><th>paper</th><th>ours</th><th>allowed</th>"
           "<th>harmonic balance (gap to exact)</th><th>why</th></tr>"]
    for r in rows:
        link = f"{r.get('notebook', '')}.html#claim-{r['claim_id']}"
        paper = r["paper_value"] if r["kind"] != "qualitative" else "in words"
        unit = "%" if r["kind"] in ("difference", "bound") else r.get("unit", "")
        why = " ".join(x for x in (r.get("reason", ""), r.get("explanation", "")) if x)
        out.append(
            f"<tr><td><a href='{esc(link)}'>{esc(r['claim_id'])}</a></td>"
            f"<td class='v-{esc(r['verdict'])}'>{esc(r['verdict'])}</td>"
            f"<td>{esc(_cell(paper))} {esc(unit if r['kind'] != 'qualitative' else '')}</td>"
            f"<td>{esc(_cell(r.get('our_value', '')))}</td><td>{esc(r.get('allowed', ''))}</td>"
            f"<td>{esc(_harmonic_balance_cell(r))}</td>"
            f"<td><details><summary>{esc(why[:70])}{'...' if len(why) > 70 else ''}</summary>{esc(why)}</details></td></tr>"
        )
    out.append("</table>")
    return "\n".join(out)


def _notebook_rows(build, notebooks, filename):
    """The rows of the CSV table ``filename`` that each notebook wrote (in notebook order)."""
    rows = []
    for nb in notebooks:
        path = build / nb.stem / filename
        if path.is_file():
            rows += _claims.read_scorecard(path)
    return rows


def _hypotheses_html(build, notebooks):
    from .replication.hypotheses import VARIANT_COUNT

    esc = html.escape
    rows = _notebook_rows(build, notebooks, "hypotheses.csv")
    if not rows:
        return "<p>No hypotheses table was written (the notebooks ran with parameters other than the paper's).</p>"
    yes = [r for r in rows if r["reproduces"] == "yes"]
    parts = [f"<p>{VARIANT_COUNT} variants defined, {len(rows)} evaluations; {len(yes)} reproduce the paper's value "
             "within the claim's allowed error. A search over many variants can fit by chance.</p>",
             "<table><tr><th>claim</th><th>hypothesis</th><th>paper</th><th>value</th><th>difference</th><th>allowed</th>"
             "<th>reproduces</th><th>note</th></tr>"]
    for r in rows:
        parts.append("<tr>" + "".join(
            f"<td>{esc(_cell(r[k]))}</td>" for k in ("claim_id", "hypothesis", "paper_value", "value", "difference",
                                                     "allowed", "reproduces", "note")) + "</tr>")
    parts.append("</table><details><summary>What each hypothesis is</summary><ul>")
    seen = []
    for r in rows:
        if r["hypothesis"] not in seen:
            seen.append(r["hypothesis"])
            parts.append(f"<li><b>{esc(r['hypothesis'])}</b>: {esc(r['description'])}</li>")
    parts.append("</ul></details>")
    return "\n".join(parts)


def _round_speeds_html(build, notebooks):
    esc = html.escape
    rows = _notebook_rows(build, notebooks, "round_speeds.csv")
    if not rows:
        return "<p>Not evaluated (parameters other than the paper's).</p>"
    changed = [r for r in rows if r["verdict at printed"] != r["verdict at round"]]
    cols = list(rows[0])
    body = "".join("<tr>" + "".join(f"<td>{esc(_cell(r[k]))}</td>" for k in cols) + "</tr>" for r in rows)
    return (f"<p>{len(rows)} claims; the verdict changes at the round speed for {len(changed)}.</p><details><summary>"
            "the table</summary><table><tr>" + "".join(f"<th>{esc(k)}</th>" for k in cols) + "</tr>" + body
            + "</table></details>")


def _timing_text(t):
    """'12.3 s, all 14 results from the cache' (t: seconds, or a dict of seconds, hits, misses)."""
    if t is None:
        return ""
    if not isinstance(t, dict):
        return f"{t:.1f} s"
    hits, misses = t.get("hits", 0), t.get("misses", 0)
    span = f" (+{t['started']:.0f} s to +{t['finished']:.0f} s)" if "started" in t else ""
    if t.get("notebook_cached"):
        return (f"{t.get('copy_seconds', 0.0):.1f} s, the whole notebook from the cache (its run took "
                f"{t['seconds']:.1f} s){span}")
    if hits + misses == 0:
        cache = "nothing to cache"
    elif misses == 0:
        cache = f"from the cache (all {hits} results)"
    elif hits == 0:
        cache = f"computed ({misses} results; none in the cache)"
    else:
        cache = f"{hits} of {hits + misses} results from the cache, {misses} computed"
    return f"{t['seconds']:.1f} s, {cache}{span}"


def _index_html(build, notebooks, rows, not_compared, missing, errata, timings):
    counts = _claims.summary(rows)
    esc = html.escape
    images = _figure_images(build, notebooks)
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>shimmylib: replication of Gordon (2002)</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>Replication of J. T. Gordon, \u201cPerturbation Analysis of Nonlinear Wheel Shimmy\u201d, J. Aircraft 39(2), 2002</h1>",
        "<table class='counts'><tr>" + "".join(f"<th>{esc(k)}</th>" for k in _claims.VERDICTS)
        + "<th>claims</th></tr><tr>"
        + "".join(f"<td class='v-{k}'>{counts[k]}</td>" for k in _claims.VERDICTS)
        + f"<td>{len(rows)}</td></tr></table>",
        "<p>Before the verdict rules of issue 7 (61 claims): "
        + ", ".join(f"{k} {v}" for k, v in COUNTS_BEFORE_RULE_CHANGE.items() if k != "explained")
        + ". The rules and their reasons are stated once, in <code>data/claims.toml</code> ([rules]); each claim links "
        "to the notebook cell that asserts its value. As data: <a href='scorecard.csv'>scorecard.csv</a>.</p>",
        f"<p class='stamp'>Built {esc(_dt.datetime.now().isoformat(timespec='seconds'))} from commit {esc(_git_commit())}.</p>",
    ]
    if missing:
        parts.append(f"<p><b>{len(missing)} claim(s) not evaluated</b> (their notebook ran with parameters other than the "
                     f"paper's, or did not evaluate them): {esc(', '.join(missing))}</p>")
    for fig in FIGURES:
        fig_rows = [r for r in rows if r["figure"] == fig]
        if not fig_rows and fig not in images:
            continue
        img = images.get(fig)
        c = _claims.summary(fig_rows)
        parts.append(f"<div class='group'><div class='fig'><h2>{esc(fig)}</h2>"
                     + (f"<a href='{esc(img)}'><img src='{esc(img)}' alt='{esc(fig)}'></a>" if img else "<p>(no figure)</p>")
                     + "</div><div class='claims'><p>" + ", ".join(f"{k} {v}" for k, v in c.items() if v) + "</p>"
                     + _claims_table(fig_rows) + "</div></div>")
    parts.append("<h2>Hypotheses for the discrepancies</h2>")
    parts.append(_hypotheses_html(build, notebooks))
    parts.append("<h2>Lead (a): each claim at the round speed its V/V0 rounds from</h2>")
    parts.append(_round_speeds_html(build, notebooks))
    parts.append("<h2>Notebooks</h2><table><tr><th>notebook</th><th>executed</th><th>run time</th><th>outputs</th></tr>")
    for nb in notebooks:
        out_dir = build / nb.stem
        files = sorted(p.relative_to(build).as_posix() for p in out_dir.rglob("*") if p.is_file()) if out_dir.is_dir() else []
        links = ", ".join(f"<a href='{esc(f)}'>{esc(Path(f).name)}</a>" for f in files)
        parts.append(
            f"<tr><td>{esc(nb.stem)}</td><td><a href='{esc(nb.stem)}.html'>HTML</a> · "
            f"<a href='{esc(nb.name)}'>ipynb</a></td><td>{esc(_timing_text(timings.get(nb.name)))}</td>"
            f"<td><details><summary>{len(files)} files</summary>{links}</details></td></tr>"
        )
    parts.append("</table><h2>Errata of the printed formulas</h2>")
    if errata:
        parts.append("<table><tr><th>id</th><th>equations</th><th>kind</th><th>printed</th><th>corrected</th><th>evidence</th></tr>")
        for e in errata:
            parts.append("<tr>" + "".join(
                f"<td>{esc(str(getattr(e, k, '')))}</td>" if k != "evidence" else
                f"<td><details><summary>evidence</summary>{esc(str(getattr(e, k, '')))}</details></td>"
                for k in ("id", "equations", "kind", "printed", "corrected", "evidence")) + "</tr>")
        parts.append("</table>")
    else:
        parts.append("<p>No errata file (data/errata.toml) was found.</p>")
    if not_compared:
        parts.append("<h2>Computed with other parameters (not compared with the paper)</h2>")
        parts.append(_claims.table_html(not_compared, ("claim_id", "figure", "quantity", "speed_ratio", "perturbation_value", "exact_value")))
    parts.append("</body></html>")
    return "\n".join(parts)


CHROMIUM = Path("/usr/bin/chromium")


def render_png(index, target, chromium=CHROMIUM, timeout=120):
    """Render ``index`` (an HTML file) headless to ``target`` (PNG) with Debian's chromium.

    Returns
    -------
    str
        What was done: the PNG written, or why it was skipped (chromium not installed).
    """
    chromium = Path(chromium)
    if not chromium.is_file():
        return f"index.png skipped: {chromium} is not installed"
    with tempfile.TemporaryDirectory(prefix="shimmy-chromium-") as profile:
        cmd = [str(chromium), "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--no-first-run", "--disable-sync", f"--user-data-dir={profile}",
               "--window-size=1600,2400", f"--screenshot={target}", Path(index).resolve().as_uri()]
        subprocess.run(cmd, capture_output=True, timeout=timeout, check=False)
    return f"index.png written ({target})" if Path(target).is_file() else "index.png: chromium ran but wrote nothing"


def _ignore_ctrl_c():
    """A notebook worker's initializer: a Ctrl-C on the terminal (SIGINT to the whole foreground
    process group) is the command's, not the workers' (each printed a traceback of nbclient's, and
    the command waited some 45 s for them); the command stops them (:func:`_stop_workers`). Their
    kernels run in sessions of their own (jupyter_client) and never saw it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_workers(pool):
    """Stop a pool's notebook workers and their kernels at once (SIGTERM) and drop the notebooks not
    started. A kernel would exit by itself a second after its worker (ipykernel's parent poller),
    saying so on stderr; where Linux lists a process's children, it is stopped with its worker."""
    import glob
    import multiprocessing
    import signal

    workers = multiprocessing.active_children()
    kernels = []
    for p in workers:
        for listing in glob.glob(f"/proc/{p.pid}/task/*/children"):
            try:
                with open(listing) as f:
                    kernels += [int(k) for k in f.read().split()]
            except (OSError, ValueError):
                pass
    for p in workers:
        p.terminate()
    for pid in kernels:  # a kernel leads a process group of its own (jupyter_client starts it in a new
        try:             # session): with it go the processes its notebook started (shimmylib.cache pools)
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGTERM)
            else:
                os.kill(pid, signal.SIGTERM)
        except OSError:
            pass
    pool.shutdown(wait=False, cancel_futures=True)


def _umask():
    """The process's umask: Linux's /proc/self/status, else read by setting it and setting it back
    (a moment in which another thread's new file would get 022)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _swap_in(build, output_dir):
    """Replace ``output_dir`` by ``build`` with two renames; restore the old one on failure."""
    if (output_dir / ".gitkeep").exists():
        (build / ".gitkeep").touch()
    if not output_dir.exists():
        os.replace(build, output_dir)
        return
    old = output_dir.parent / f".{output_dir.name}-old-{os.getpid()}"
    os.replace(output_dir, old)
    try:
        os.replace(build, output_dir)
    except BaseException:
        os.replace(old, output_dir)
        raise
    shutil.rmtree(old, ignore_errors=True)


def _notebook_key(source, params, kernel_name, html_export):
    """Content address of one executed notebook: its source, parameters, the package's code and
    data (:func:`shimmylib.cache.code_version`) and the versions of the libraries it runs on."""
    import hashlib
    import platform
    from importlib.metadata import PackageNotFoundError, version

    from .cache import code_version

    libs = {}
    for name in ("numpy", "scipy", "matplotlib", "pint", "papermill", "nbconvert", "ipykernel"):
        try:
            libs[name] = version(name)
        except PackageNotFoundError:
            libs[name] = ""
    doc = {
        "notebook": hashlib.sha256(Path(source).read_bytes()).hexdigest(),
        "parameters": {k: v for k, v in params.items() if k != "output_dir"},
        "kernel": kernel_name or "",
        "html": bool(html_export),
        "code": code_version(),
        "python": platform.python_version(),
        "libraries": libs,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:24]


def _outputs_of(source, build, html_export):
    names = [source.name] + ([f"{source.stem}.html"] if html_export else [])
    return [build / n for n in names] + [build / source.stem]


def _execute(source, build, params, kernel_name, timeout, html_export, cache_dir):
    """One notebook in this (worker) process: from the cache if it holds this very run, else run
    and export (and store it there); returns its timing and cache counts."""
    t0 = time.perf_counter()
    stored = None
    if cache_dir:
        key = _notebook_key(source, params, kernel_name, html_export)
        stored = Path(cache_dir) / "notebooks" / f"{source.stem}-{key}"
        meta = stored / "timing.json"
        if meta.is_file():
            for path in _outputs_of(source, stored, html_export):
                target = build / path.name
                if path.is_dir():
                    shutil.rmtree(target, ignore_errors=True)
                    shutil.copytree(path, target)
                else:
                    shutil.copy2(path, target)
            t = json.loads(meta.read_text(encoding="utf-8"))
            return dict(t, notebook_cached=True, copy_seconds=time.perf_counter() - t0)
    t = _run_and_export(source, build, params, kernel_name, timeout, html_export, cache_dir)
    if stored is not None:
        stored.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".store-", dir=stored.parent))
        try:
            for path in _outputs_of(source, build, html_export):
                if path.is_dir():
                    shutil.copytree(path, tmp / path.name)
                else:
                    shutil.copy2(path, tmp / path.name)
            (tmp / "timing.json").write_text(json.dumps(t), encoding="utf-8")
            os.replace(tmp, stored)
        except OSError:  # another process stored it first, or no space: the run stands anyway
            shutil.rmtree(tmp, ignore_errors=True)
    return t


def _execute_timed(*args):
    """:func:`_execute`, with the wall-clock times (epoch s) at which it started and finished."""
    start = time.time()
    t = _execute(*args)
    return dict(t, wall=(start, time.time()))


def _run_and_export(source, build, params, kernel_name, timeout, html_export, cache_dir):
    from . import cache

    log = build / f".cache-log-{source.stem}"
    if cache_dir:
        os.environ[cache.CACHE_DIR_ENV] = str(cache_dir)
        os.environ[cache.CACHE_LOG_ENV] = str(log)  # the kernel and its workers append one line per call
    else:
        os.environ.pop(cache.CACHE_DIR_ENV, None)
        os.environ.pop(cache.CACHE_LOG_ENV, None)
    t0 = time.perf_counter()
    executed = build / source.name
    _run_notebook(source, executed, params, kernel_name, timeout)
    if html_export:
        _export_html(executed, build / f"{source.stem}.html")
    hits = misses = 0
    if log.is_file():
        kinds = [line.split()[0] for line in log.read_text(encoding="utf-8").splitlines() if line.strip()]
        hits, misses = kinds.count("hit"), kinds.count("miss")
        log.unlink()
    return {"seconds": time.perf_counter() - t0, "hits": hits, "misses": misses}


def _previous_seconds(output_dir):
    try:
        return {k: float(v["seconds"]) for k, v in json.loads((output_dir / "timings.json").read_text()).items()}
    except Exception:  # no previous report, or an older one: file order
        return {}


#: The order of a run without previous times: the longest first, and 04 and 05 apart (05
#: reuses results of 04; started together, one would wait for the other to compute them);
#: 06 (one process: its maps and design search are serial) before 02, so that the notebook
#: that ends the run is 02, whose RK4 runs and claims' cycles use a pool of processes (both
#: cores once the other notebooks are done), not 06 alone on one core.
COLD_ORDER = ("04_friction_and_freeplay", "03_freeplay_only", "05_parameter_variation", "06_stability_maps",
              "02_coulomb_friction_only", "01_linear_shimmy_speed")


def _cold_rank(nb):
    return COLD_ORDER.index(nb.stem) if nb.stem in COLD_ORDER else len(COLD_ORDER)


def _default_jobs(n):
    return max(1, min(n, max(2, os.cpu_count() or 1)))


def build_report(output_dir="reports", notebooks=None, parameters=None, *, kernel_name=None, progress=True,
                 timeout=900, html_export=True, jobs=None, cache_dir=None):
    """Run every notebook with papermill into ``output_dir``, atomically (module docstring).

    Parameters
    ----------
    output_dir : str or pathlib.Path
        The report directory (default ``reports``, relative to the working directory).
    notebooks : sequence of path, optional
        Default: :func:`default_notebooks` (``notebooks/NN_*.ipynb``).
    parameters : dict, optional
        Papermill parameters by notebook (its stem or file name), e.g.
        ``{"04_friction_and_freeplay": {"freeplay": "2e-4 rad"}}``. ``output_dir`` is set
        by the report for each notebook.
    kernel_name : str, optional
        Jupyter kernel (default: the notebook's own, ``python3``).
    progress : bool
        Show progress on stderr when it is a terminal (a tqdm bar; nothing when piped), and
        the result (the verdict counts, each notebook's time) as two lines at the end.
    timeout : float
        Seconds allowed for one cell.
    html_export : bool
        Write each executed notebook as HTML by nbconvert too.
    jobs : int, optional
        Notebooks run at once, in separate processes (default: the number of CPUs, at
        least 2, at most the number of notebooks). 1: one after the other, in this process.
    cache_dir : str, pathlib.Path or False, optional
        The cache of :mod:`shimmylib.cache` shared by the notebooks. Default:
        ``SHIMMY_CACHE_DIR`` if set, else ``.cache`` beside ``output_dir``. False: no cache.

    Returns
    -------
    dict
        ``{"output_dir": Path, "scorecard": rows, "counts": {verdict: n}, "not_evaluated":
        [claim ids], "seconds": float, "timings": {notebook: {"seconds", "hits", "misses"}}}``.

    Raises
    ------
    ReportError
        A notebook failed (the message names it and the cell); ``output_dir`` is untouched.
    """
    from .cache import CACHE_DIR_ENV

    t_start = time.perf_counter()
    output_dir = Path(output_dir).resolve()
    notebooks = [Path(n).resolve() for n in (notebooks if notebooks is not None else default_notebooks())]
    if not notebooks:
        raise ReportError("no notebooks to run")
    for nb in notebooks:
        if not nb.is_file():
            raise ReportError(f"notebook {nb} does not exist", notebook=nb.name)
    parameters = dict(parameters or {})
    known = {nb.stem for nb in notebooks} | {nb.name for nb in notebooks}
    unknown = sorted(set(parameters) - known)
    if unknown:
        raise ReportError(f"parameters given for unknown notebook '{unknown[0]}'")
    if cache_dir is None:
        cache_dir = os.environ.get(CACHE_DIR_ENV) or (output_dir.parent / ".cache")
    cache_dir = Path(cache_dir).resolve() if cache_dir else None
    claims = _claims.load_claims()
    output_dir.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=f".{output_dir.name}-build-", dir=output_dir.parent))
    os.chmod(build, 0o777 & ~_umask())  # mkdtemp's 0700 would become the report's: a directory as mkdir makes it
    timings = {}
    jobs = _default_jobs(len(notebooks)) if jobs is None else max(1, int(jobs))
    previous = _previous_seconds(output_dir)
    # longest first by the previous run's times; without them (a cold run), COLD_ORDER
    order = sorted(notebooks, key=lambda nb: (-previous.get(nb.name, 0.0), _cold_rank(nb)))
    bar = _progress_bar(len(notebooks), progress)
    ticking = _tick(bar)
    try:
        tasks = {}
        for nb in notebooks:
            params = dict(parameters.get(nb.stem, {}))
            params.update(parameters.get(nb.name, {}))
            params["output_dir"] = str(build / nb.stem)
            (build / nb.stem).mkdir()
            tasks[nb] = (nb, build, params, kernel_name, timeout, html_export, cache_dir)

        wall0 = time.time()

        def done(nb, t):
            start, end = t.pop("wall", (wall0, wall0))
            t["started"], t["finished"] = start - wall0, end - wall0  # s after the report started
            timings[nb.name] = t
            if bar is not None:
                bar.set_postfix_str(nb.stem, refresh=False)
                bar.update(1)

        from .cache import warm_compiled

        warm_compiled()  # the compiled kernel once, before the notebook processes start
        if jobs == 1:
            env = {k: os.environ.get(k) for k in ("SHIMMY_CACHE_DIR", "SHIMMY_CACHE_LOG")}
            try:
                for nb in order:
                    done(nb, _execute_timed(*tasks[nb]))
            finally:
                for k, v in env.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
        else:
            with ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_ctrl_c) as pool:
                try:
                    futures = {pool.submit(_execute_timed, *tasks[nb]): nb for nb in order}
                    pending = set(futures)
                    while pending:
                        # each notebook as it finishes (FIRST_EXCEPTION alone would wait for all of them
                        # unless one failed, and report progress only at the end)
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for f in finished:
                            if f.exception() is not None:
                                for p_ in pending:
                                    p_.cancel()
                                raise f.exception()
                            done(futures[f], f.result())
                except KeyboardInterrupt:
                    _stop_workers(pool)
                    raise
        rows, not_compared, missing = _collect_scorecard(build, notebooks, claims)
        _claims.write_scorecard(rows, build / "scorecard.csv")
        (build / "index.html").write_text(
            _index_html(build, notebooks, rows, not_compared, missing, load_errata(), timings), encoding="utf-8"
        )
        (build / "timings.json").write_text(json.dumps(timings, indent=1), encoding="utf-8")
        screenshot = render_png(build / "index.html", build / "index.png")
        _progress(screenshot, progress)
        _swap_in(build, output_dir)
    except BaseException:
        shutil.rmtree(build, ignore_errors=True)
        raise
    finally:
        if bar is not None:
            ticking.set()
            bar.close()
    seconds = time.perf_counter() - t_start
    counts = _claims.summary(rows)
    _progress(
        f"report written to {output_dir} in {seconds:.0f} s: "
        + ", ".join(f"{k} {counts[k]}" for k in _claims.VERDICTS)
        + (f"; {len(missing)} claim(s) not evaluated" if missing else ""),
        progress,
    )
    _progress("notebooks: " + ", ".join(
        f"{nb.stem.split('_')[0]} {timings[nb.name]['seconds']:.1f} s"
        + (" (cached)" if timings[nb.name].get("notebook_cached") else "") for nb in notebooks), progress)
    return {"output_dir": output_dir, "scorecard": rows, "counts": counts, "not_evaluated": missing, "seconds": seconds,
            "screenshot": screenshot, "timings": timings}


def _progress_bar(total, enabled):
    """A tqdm bar on stderr when it is a terminal (None otherwise: no progress is shown)."""
    from .progress import bar

    return bar(total, "report", enabled=enabled, unit="notebook")


def _tick(bar, interval=1.0):
    """Redraw ``bar`` every ``interval`` s (its elapsed time moves between notebooks) until the
    returned event is set; nothing without a bar."""
    import threading

    stop = threading.Event()
    if bar is not None:
        def run():
            while not stop.wait(interval):
                bar.refresh()

        threading.Thread(target=run, name="report-progress", daemon=True).start()
    return stop


def main(argv=None):
    """``python -m shimmylib.report [--output-dir DIR] [--notebook NB ...]``; 0 on success, 1 on failure."""
    parser = argparse.ArgumentParser(prog="shimmy report", description="Run every notebook into the report.")
    parser.add_argument("--output-dir", default="reports", help="report directory (default: reports)")
    parser.add_argument("--notebook", action="append", dest="notebooks", help="run only this notebook (repeatable)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    try:
        build_report(args.output_dir, args.notebooks, progress=not args.quiet)
    except ReportError as exc:
        print(f"shimmy report: failed: {exc} (the previous report, if any, is left in place)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
