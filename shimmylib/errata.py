"""The errata of the paper's printed formulas, recorded in ``data/errata.toml``."""

import tomllib
from dataclasses import dataclass

from .parameters import DATA_DIR

__all__ = ["Erratum", "ERRATA_FILE", "load_errata"]

ERRATA_FILE = DATA_DIR / "errata.toml"


@dataclass(frozen=True)
class Erratum:
    """One erratum: the equations, the printed and corrected forms, the evidence."""

    id: str
    equations: str
    kind: str
    printed: str
    corrected: str
    evidence: str
    check: str = ""


def load_errata(path=ERRATA_FILE):
    """All errata, in file order.

    Returns
    -------
    list of Erratum
    """
    with open(path, "rb") as fh:
        return [Erratum(**entry) for entry in tomllib.load(fh)["erratum"]]
