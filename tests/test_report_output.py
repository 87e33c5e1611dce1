"""What the report prints: no kernel noise (the shutdown's interrupt, the TCP warning), progress only
on a terminal, the result at the end."""

import os
import subprocess
import sys

import nbformat

from shimmylib import progress, report

#: What a notebook's kernel must not add to the report's output (issue 10, part 2).
NOISE = ("KeyboardInterrupt", "IPKernelApp", "Kernel is running over TCP", "Traceback", "ERROR", "WARNING")


def _tiny(path):
    """A notebook like the report's: a parameters cell, a cell with a process pool, a figure."""
    nb = nbformat.v4.new_notebook()
    p = nbformat.v4.new_code_cell('output_dir = ""')
    p.metadata["tags"] = ["parameters"]
    pool = ("from concurrent.futures import ProcessPoolExecutor\n"
            "with ProcessPoolExecutor(2) as pool:\n"
            "    assert list(pool.map(abs, [-1, -2, -3])) == [1, 2, 3]")
    fig = ("import matplotlib\nmatplotlib.use('Agg')\nimport matplotlib.pyplot as plt\n"
           "plt.plot([0, 1]); plt.show()")
    nb.cells = [p, nbformat.v4.new_code_cell(pool), nbformat.v4.new_code_cell(fig)]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, str(path))
    return path


def _argv(tmp_path):
    nb = _tiny(tmp_path / "01_tiny.ipynb")
    return [sys.executable, "-m", "shimmylib.report", "--output-dir", str(tmp_path / "reports"), "--notebook", str(nb)]


def _env(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != progress.PROGRESS_ENV}
    env["SHIMMY_CACHE_DIR"] = str(tmp_path / "cache")
    return env


def test_the_report_prints_its_result_no_kernel_noise_and_progress_only_on_a_terminal(tmp_path, monkeypatch):
    from test_progress import _on_a_terminal

    argv, env = _argv(tmp_path), _env(tmp_path)
    # piped, cold: the result only (the screenshot note, the verdict counts, the notebooks' times)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    assert not [w for w in NOISE if w in done.stdout + done.stderr], done.stdout + done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 3 and lines[1].startswith("report written to") and lines[2].startswith("notebooks: 01 "), lines
    assert "(cached)" not in lines[2] and "\r" not in done.stderr  # computed; no bar drawn
    # on a terminal (the notebook now from the cache): a bar, and still no noise
    monkeypatch.setenv("SHIMMY_CACHE_DIR", env["SHIMMY_CACHE_DIR"])
    _, shown = _on_a_terminal(argv)
    assert "report:" in shown and "notebook" in shown, shown  # the tqdm bar: "report: 100%|...| 1/1 [..., notebook/s]"
    assert "report written to" in shown and "(cached)" in shown and not [w for w in NOISE if w in shown], shown


def test_the_kernels_are_shut_down_without_an_interrupt(tmp_path, monkeypatch):
    """The cause of ``KeyboardInterrupt caught in kernel.``: jupyter_client interrupts (SIGINT) a kernel
    before asking it to shut down; the report's kernel manager sends no signal at all."""
    from jupyter_client import AsyncKernelManager

    sent = []
    signal_kernel = AsyncKernelManager._async_signal_kernel

    async def recorded(self, signum):
        sent.append(signum)
        return await signal_kernel(self, signum)

    monkeypatch.setattr(AsyncKernelManager, "_async_signal_kernel", recorded)
    nb = _tiny(tmp_path / "01_tiny.ipynb")
    report._run_notebook(nb, tmp_path / "out.ipynb", {"output_dir": ""}, None, 120)
    assert nbformat.read(str(tmp_path / "out.ipynb"), as_version=4).cells[1].outputs == []  # it ran, no error
    assert sent == []  # the stock AsyncKernelManager sends [SIGINT] here


def test_a_ctrl_c_stops_the_report_at_once_with_one_line(tmp_path):
    """A Ctrl-C on a terminal is SIGINT to the foreground process group. Before, each notebook
    worker printed nbclient's tracebacks ("Kernel died", "Task exception was never retrieved"; 31
    lines) and the command took 44 s to exit. Now the workers leave the Ctrl-C to the command, which
    stops them and their kernels (with the processes the notebooks started): one line, exit 130, in
    seconds, and no build directory left."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "reports"
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)\n"  # as on a terminal
            "from shimmylib.cli import main\n"
            f"sys.exit(main(['report', '--output', {str(out)!r}]))\n")
    env = dict(os.environ, SHIMMY_CACHE_DIR=str(tmp_path / "cache"))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, cwd=tmp_path, env=env)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any(tmp_path.glob(".reports-build-*/*/")):
            time.sleep(0.1)  # the notebooks' directories: the workers are starting them
        time.sleep(3.0)  # and running them
        assert proc.poll() is None, proc.communicate()
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
        seconds = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and stderr.decode() == "shimmy: interrupted\n", stderr.decode()
    assert seconds < 15, seconds  # it was 44 s
    assert not out.exists() and not list(tmp_path.glob(".reports-build-*"))
