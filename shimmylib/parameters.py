"""Gear parameters: Appendix B, validation, and loading a gear from any TOML file.

A gear file is TOML with a ``[gear]`` table of pint strings (any units pint reads)
and an optional ``[nonlinear]`` table (``coulomb_friction``, ``freeplay``)::

    [gear]
    moment_of_inertia   = "21.354 kg*m**2"
    torsional_damping   = "256.25 N*m*s/rad"
    ...

Inside the library every value is an SI float (kg*m**2, N*m*s/rad, N*m/rad, N/m, m,
N*m, rad).
"""

import tomllib
from dataclasses import dataclass, fields
from importlib.resources import files
from pathlib import Path

from .errors import ShimmyInputError
from .units import Q_, to_si

__all__ = [
    "DATA_DIR",
    "APPENDIX_B_FILE",
    "GearParameters",
    "Nonlinearities",
    "appendix_b",
    "load_gear",
    "load_nonlinearities",
    "gear_from_mapping",
    "nonlinearities_from",
    "paper_si_values",
]

#: The package's data files: data/ of the checkout, shipped in the wheel as ``shimmylib.data``.
DATA_DIR = Path(str(files("shimmylib.data")))
APPENDIX_B_FILE = DATA_DIR / "appendix_b.toml"

# name: (kind of quantity, strictly positive?, minimum, paper symbol)
_GEAR_FIELDS = {
    "moment_of_inertia": ("moment_of_inertia", True, None, "I_theta"),
    "torsional_damping": ("torsional_damping", False, 0.0, "C_theta"),
    "torsional_stiffness": ("torsional_stiffness", True, None, "k_theta"),
    "lateral_stiffness": ("lateral_stiffness", True, None, "k_y"),
    "mechanical_trail": ("length", False, None, "L_m"),
    "pneumatic_trail": ("length", False, None, "L_p"),
    "contact_half_length": ("length", True, None, "h"),
    "relaxation_length": ("length", True, None, "lambda"),
}

_SI_UNITS = {
    "moment_of_inertia": "kg*m**2",
    "torsional_damping": "N*m*s/rad",
    "torsional_stiffness": "N*m/rad",
    "lateral_stiffness": "N/m",
    "mechanical_trail": "m",
    "pneumatic_trail": "m",
    "contact_half_length": "m",
    "relaxation_length": "m",
    "coulomb_friction": "N*m",
    "freeplay": "rad",
}


@dataclass(frozen=True)
class GearParameters:
    """The linear parameters of the Appendix A gear (Table B2), as SI floats.

    Attributes
    ----------
    moment_of_inertia : float
        I_theta, kg*m**2.
    torsional_damping : float
        C_theta, N*m*s/rad (zero allowed).
    torsional_stiffness : float
        k_theta, N*m/rad.
    lateral_stiffness : float
        k_y, N/m.
    mechanical_trail : float
        L_m, m (any sign: a negative trail is a leading arm).
    pneumatic_trail : float
        L_p, m (any sign).
    contact_half_length : float
        h, m.
    relaxation_length : float
        lambda, m.
    """

    moment_of_inertia: float
    torsional_damping: float
    torsional_stiffness: float
    lateral_stiffness: float
    mechanical_trail: float
    pneumatic_trail: float
    contact_half_length: float
    relaxation_length: float

    def quantity(self, name):
        """The parameter ``name`` as a pint Quantity in SI units."""
        return Q_(getattr(self, name), _SI_UNITS[name])

    def with_values(self, **values):
        """A copy with some parameters replaced; values are pint strings or Quantities."""
        mapping = {f.name: self.quantity(f.name) for f in fields(self)}
        mapping.update(values)
        return gear_from_mapping(mapping)


@dataclass(frozen=True)
class Nonlinearities:
    """The nonlinear terms of Eq. (95): Coulomb friction and torsional freeplay, SI floats.

    Attributes
    ----------
    coulomb_friction : float
        C_cf, N*m, the strut Coulomb friction moment (Eqs. 57, A16). Zero: no friction.
    freeplay : float
        theta_fp, rad, the torque-link freeplay half-band (Eqs. 3, A12). Zero: no freeplay.
    friction_gated_by_freeplay : bool
        Eq. (99): when both act, the friction moment is off inside the freeplay band
        (|theta| < theta_fp), the torque links being unloaded. True is the paper's choice
        (Sec. V.C); False keeps friction acting everywhere (Eq. A17).
    """

    coulomb_friction: float = 0.0
    freeplay: float = 0.0
    friction_gated_by_freeplay: bool = True

    def __post_init__(self):
        for name in ("coulomb_friction", "freeplay"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and x >= 0 and x == x and x != float("inf")):
                raise ShimmyInputError(f"{name}: got {x!r}; expected a finite value of at least 0")

    @property
    def has_friction(self):
        return self.coulomb_friction > 0

    @property
    def has_freeplay(self):
        return self.freeplay > 0


def gear_from_mapping(mapping, *, source="gear"):
    """Build :class:`GearParameters` from a mapping of name to pint string or Quantity.

    Raises
    ------
    ShimmyInputError
        For a missing or unknown parameter, a wrong dimension, an unknown unit,
        or a non-physical value; the message names the parameter.
    """
    unknown = sorted(set(mapping) - set(_GEAR_FIELDS))
    if unknown:
        raise ShimmyInputError(
            f"{source}: unknown parameter '{unknown[0]}'; expected one of {', '.join(_GEAR_FIELDS)}"
        )
    missing = [n for n in _GEAR_FIELDS if n not in mapping]
    if missing:
        raise ShimmyInputError(f"{source}: missing parameter '{missing[0]}' ({_GEAR_FIELDS[missing[0]][3]})")
    values = {}
    for name, (kind, positive, minimum, _symbol) in _GEAR_FIELDS.items():
        values[name] = to_si(mapping[name], kind, name, minimum=minimum, strictly_positive=positive)
    return GearParameters(**values)


def nonlinearities_from(coulomb_friction="0 N*m", freeplay="0 rad", *, friction_gated_by_freeplay=True):
    """Build :class:`Nonlinearities` from pint strings or Quantities (``"100 lbf*in"``, ``"1e-4 rad"``)."""
    return Nonlinearities(
        coulomb_friction=to_si(coulomb_friction, "torque", "coulomb_friction", minimum=0.0),
        freeplay=to_si(freeplay, "angle", "freeplay", minimum=0.0),
        friction_gated_by_freeplay=friction_gated_by_freeplay,
    )


def _read_toml(path):
    """The parsed TOML of a gear file; a missing, unreadable, not UTF-8 or not TOML file is one line naming params."""
    path = Path(path)
    if not path.is_file():
        raise ShimmyInputError(f"params: no gear file at '{path}'")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ShimmyInputError(f"params: '{path}' is not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8
        raise ShimmyInputError(f"params: '{path}' is not a UTF-8 text file, so not TOML ({exc.reason} at byte "
                               f"{exc.start})") from None
    except OSError as exc:  # a file that cannot be read (permissions, I/O)
        raise ShimmyInputError(f"params: cannot read '{path}' ({exc.strerror or exc})") from None


def load_gear(path=APPENDIX_B_FILE):
    """Load the gear of a TOML file (default: Appendix B), in any units pint reads.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML file with a ``[gear]`` table.

    Returns
    -------
    GearParameters
    """
    doc = _read_toml(path)
    if "gear" not in doc or not isinstance(doc["gear"], dict):
        raise ShimmyInputError(f"params: '{path}' has no [gear] table")
    return gear_from_mapping(doc["gear"], source=f"params '{Path(path).name}'")


def load_nonlinearities(path=APPENDIX_B_FILE):
    """The ``[nonlinear]`` table of a gear file as :class:`Nonlinearities` (absent values are zero)."""
    doc = _read_toml(path)
    table = doc.get("nonlinear", {})
    unknown = sorted(set(table) - {"coulomb_friction", "freeplay"})
    if unknown:
        raise ShimmyInputError(
            f"params: unknown nonlinear parameter '{unknown[0]}'; expected coulomb_friction or freeplay"
        )
    return nonlinearities_from(table.get("coulomb_friction", "0 N*m"), table.get("freeplay", "0 rad"))


def appendix_b():
    """The Appendix B gear (Table B2) of the paper."""
    return load_gear(APPENDIX_B_FILE)


def paper_si_values(path=APPENDIX_B_FILE):
    """The SI values the paper prints beside each Appendix B parameter, as strings."""
    return dict(_read_toml(path).get("paper_si", {}))


