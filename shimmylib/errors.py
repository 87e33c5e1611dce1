"""The one error type a user sees for bad input."""

__all__ = ["ShimmyInputError"]


class ShimmyInputError(ValueError):
    """Bad input: names the parameter, what was given and what was expected.

    The command line prints ``str(error)`` as a single line and exits non-zero.
    """
