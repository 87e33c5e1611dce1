"""Progress bars (tqdm) for long work, shown only on a terminal.

A bar is drawn on standard error when it is a terminal; when standard error is piped or
redirected, in ``--json`` mode (the command line passes ``enabled=False``), or with
``SHIMMY_PROGRESS=0`` in the environment, nothing is drawn.
"""

import os
import sys

__all__ = ["PROGRESS_ENV", "enabled", "bar", "iterate", "working"]

PROGRESS_ENV = "SHIMMY_PROGRESS"


def enabled(requested=True, stream=None):
    """Whether to draw a bar: requested, not switched off by the environment, and a terminal."""
    if not requested or os.environ.get(PROGRESS_ENV, "1") == "0":
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or unusual stream
        return False


def bar(total, desc, *, enabled=True, **kwargs):
    """A ``tqdm`` bar of ``total`` steps on stderr, or None when no bar is to be drawn."""
    if not _enabled(enabled):
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, leave=False, **_size(), **kwargs)


def iterate(iterable, desc, *, total=None, enabled=True, **kwargs):
    """``iterable``, wrapped in a bar on a terminal (itself otherwise)."""
    if not _enabled(enabled):
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, leave=False, **_size(), **kwargs)


_enabled = enabled


def _size():
    """Size of the terminal on stderr (80 x 24 when it reports none, as a fresh pseudo-terminal does:
    tqdm would otherwise draw nothing)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
        return {"ncols": size.columns or 80, "nrows": size.lines or 24}
    except (OSError, ValueError, AttributeError):
        return {"ncols": 80, "nrows": 24}


class _Spinner:
    """A bar without a known total, redrawn every ``interval`` s by a thread (elapsed time)."""

    def __init__(self, desc, interval):
        import threading

        from tqdm import tqdm

        self._bar = tqdm(total=None, desc=desc, file=sys.stderr, leave=False, **_size(),
                         bar_format="{desc}: {elapsed}")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(interval,), daemon=True)

    def _run(self, interval):
        while not self._stop.wait(interval):
            self._bar.refresh()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self._bar.close()
        return False


def working(desc, *, enabled=True, interval=0.25):
    """A context manager that shows ``desc: <elapsed>`` on a terminal while the work runs.

    For work whose steps the caller cannot count (a branch continued inside the exact
    numerics); quiet when not a terminal or not ``enabled``.
    """
    import contextlib

    if not _enabled(enabled):
        return contextlib.nullcontext()
    return _Spinner(desc, interval)
