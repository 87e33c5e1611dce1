"""Progress on a terminal (tqdm), nothing when piped or in --json mode."""

import io
import os
import pty
import subprocess
import sys

from shimmylib import progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_a_bar_only_on_a_terminal(monkeypatch):
    monkeypatch.delenv(progress.PROGRESS_ENV, raising=False)
    assert progress.enabled(True, _Tty()) and not progress.enabled(True, io.StringIO())
    assert not progress.enabled(False, _Tty())  # --json
    monkeypatch.setenv(progress.PROGRESS_ENV, "0")
    assert not progress.enabled(True, _Tty())
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # piped: no bar object, the iterable itself
    assert progress.bar(3, "x") is None
    items = [1, 2]
    assert progress.iterate(items, "x") is items


ARGV = [sys.executable, "-m", "shimmylib", "limit-cycles", "--speed-ratio", "1.32", "--coulomb", "100 lbf*in",
        "--freeplay", "1e-4 rad", "--method", "perturbation"]


def _on_a_terminal(argv):
    """Run with stderr on a pseudo-terminal; returns (stdout, what the terminal showed)."""
    master, slave = pty.openpty()
    env = {k: v for k, v in os.environ.items() if k != progress.PROGRESS_ENV}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=slave, env=env)
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    out = proc.communicate(timeout=120)[0]
    os.close(master)
    return out.decode(), shown.decode(errors="replace")


def test_the_command_line_shows_work_on_a_terminal_and_nothing_when_piped():
    out, shown = _on_a_terminal(ARGV)
    assert "limit cycles by perturbation" in shown and "theta peak" in out
    piped = subprocess.run(ARGV + ["--json"], capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0 and piped.stderr == "" and piped.stdout.lstrip().startswith("{")


def test_json_mode_draws_nothing_even_on_a_terminal(monkeypatch):
    from shimmylib.cli import main

    monkeypatch.delenv(progress.PROGRESS_ENV, raising=False)
    err = _Tty()
    monkeypatch.setattr(sys, "stderr", err)
    out = io.StringIO()
    assert main(ARGV[3:] + ["--json"], out=out) == 0
    assert err.getvalue() == "" and out.getvalue().lstrip().startswith("{")
    assert main(ARGV[3:], out=io.StringIO()) == 0
    assert "limit cycles by perturbation" in err.getvalue()  # the same call, not --json, on a terminal
