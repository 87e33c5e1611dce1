"""The paper's printed Table B2, and the test "is this the paper's gear?".

The values Table B2 prints (lb*in units, as printed) are kept once, in the ``[table_b2]``
table of ``data/claims.toml``, with the paper's claims. Whether a gear is the paper's is
decided by comparing its parameters with these values, never by which file was loaded.
"""

import functools
import re
import tomllib
from pathlib import Path

from ..parameters import DATA_DIR, gear_from_mapping
from ..units import Q_

__all__ = ["CLAIMS_FILE", "PAPER_GEAR_RTOL", "table_b2", "table_b2_gear", "deviations", "is_paper_gear", "half_units"]

CLAIMS_FILE = DATA_DIR / "claims.toml"

#: Relative agreement with Table B2 required of every parameter for a gear to be the paper's
#: (the printed values are exact decimal numbers; 1e-6 admits their conversion to other units).
PAPER_GEAR_RTOL = 1e-6


@functools.lru_cache(maxsize=8)
def _table(content):
    """The ``[table_b2]`` table of the claims file's bytes ``content`` as (name, text) pairs,
    parsed once per content (the file is 50 kB; :func:`is_paper_gear` is asked often)."""
    return tuple(tomllib.loads(content.decode("utf-8"))["table_b2"].items())


@functools.lru_cache(maxsize=8)
def _gear(content):
    """Table B2's gear of the claims file's bytes ``content``, made once per content."""
    return gear_from_mapping(dict(_table(content)), source="claims.toml [table_b2]")


def table_b2(path=CLAIMS_FILE):
    """The ``[table_b2]`` table: parameter name -> the pint string Table B2 prints."""
    return dict(_table(Path(path).read_bytes()))


def table_b2_gear(path=CLAIMS_FILE):
    """Table B2 as :class:`~shimmylib.parameters.GearParameters` (SI floats)."""
    return _gear(Path(path).read_bytes())


def deviations(gear, path=CLAIMS_FILE):
    """Relative deviation of each parameter of ``gear`` from Table B2, by name."""
    ref = table_b2_gear(path)
    return {name: getattr(gear, name) / getattr(ref, name) - 1.0 for name in table_b2(path)}


def is_paper_gear(gear, path=CLAIMS_FILE, rtol=PAPER_GEAR_RTOL):
    """True if every parameter of ``gear`` equals Table B2's to ``rtol`` (relative)."""
    return all(abs(d) <= rtol for d in deviations(gear, path).values())


def half_units(path=CLAIMS_FILE):
    """Half a unit of the last printed digit of each Table B2 value, SI, by name.

    ``"189 lbf*in*s**2"`` -> 0.5 lbf*in*s**2 in kg*m**2; ``"2.4741e6 lbf*in/rad"`` -> 50 lbf*in/rad.
    """
    out = {}
    for name, text in table_b2(path).items():
        m = re.match(r"\s*([0-9.]+(?:[eE][-+]?\d+)?)\s*(.*)$", text)
        number, unit = m.group(1), m.group(2)
        mant, _, exp = number.lower().partition("e")
        decimals = len(mant.split(".")[1]) if "." in mant else 0  # as printed: "3.0" has one decimal
        h = 0.5 * 10.0 ** (-decimals) * (10.0 ** int(exp) if exp else 1.0)
        out[name] = Q_(h, unit).to_base_units().m
    return out
