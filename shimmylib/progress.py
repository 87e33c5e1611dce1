"""Progress bars (tqdm) for long work, shown only on a terminal.

A bar is drawn on standard error when it is a terminal; when standard error is piped or
redirected, in ``--json`` mode (the command line passes ``enabled=False``), or with
``SHIMMY_PROGRESS=0`` in the environment, nothing is drawn.
"""

import os
import sys

__all__ = ["PROGRESS_ENV", "enabled", "bar", "iterate"]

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

    return tqdm(total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True, **kwargs)


def iterate(iterable, desc, *, total=None, enabled=True, **kwargs):
    """``iterable``, wrapped in a bar on a terminal (itself otherwise)."""
    if not _enabled(enabled):
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, leave=False, dynamic_ncols=True, **kwargs)


_enabled = enabled
