"""The ``shimmy`` command line (contract: ../shared/design.md). Filled in by the CLI work."""

import sys

__all__ = ["main"]


def main(argv=None):
    print("shimmy: not yet implemented", file=sys.stderr)
    return 2
