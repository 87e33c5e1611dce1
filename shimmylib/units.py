"""One pint registry for the whole package, and the checked conversion to SI.

Every number inside a numerical routine of shimmylib is an SI float; pint
Quantities live only at the edges (input files, the command line, plots).
Torque is ``lbf*in`` (pint's ``lb`` is a *mass*, so ``lb*in`` is not a torque).

The registry :data:`ureg` is private to shimmylib: importing the package does not
replace the host program's pint application registry. A Quantity of any other
registry (the host's) is accepted and converted through its magnitude and unit name.
"""

import math

import pint

from .errors import ShimmyInputError

__all__ = ["ureg", "Q_", "to_si", "quantity", "DIMENSIONS"]

ureg = pint.UnitRegistry()  # private: the host's application registry is left alone
Q_ = ureg.Quantity

#: The physical kinds of quantity shimmylib reads, with an SI unit and an example.
DIMENSIONS = {
    "moment_of_inertia": ("kg*m**2", "'189 lbf*in*s**2' or '21.354 kg*m**2'"),
    "torsional_damping": ("N*m*s/rad", "'2268 lbf*in*s/rad' or '256.25 N*m*s/rad'"),
    "torsional_stiffness": ("N*m/rad", "'2.4741e6 lbf*in/rad' or '2.7954e5 N*m/rad'"),
    "lateral_stiffness": ("N/m", "'6861.4 lbf/in' or '1.2016e6 N/m'"),
    "length": ("m", "'6.72 in' or '0.170688 m'"),
    "torque": ("N*m", "'100 lbf*in' or '11.298 N*m'"),
    "angle": ("rad", "'1e-4 rad' or '0.0057 deg'"),
    "speed": ("m/s", "'196 in/s' or '5 m/s'"),
    "frequency": ("rad/s", "'100 rad/s' or '16 Hz'"),
}


def quantity(value, name):
    """Parse ``value`` (a pint string, or a Quantity) into a Quantity of :data:`ureg`.

    Parameters
    ----------
    value : str or pint.Quantity
        For example ``"100 lbf*in"``.
    name : str
        The parameter's name, used in the error message.

    Raises
    ------
    ShimmyInputError
        If the string is not a quantity pint can read.
    """
    if isinstance(value, pint.Quantity):
        if value._REGISTRY is ureg:
            return value
        try:  # a Quantity of another registry (the host's): through its magnitude and unit name
            return Q_(value.magnitude, str(value.units))
        except Exception as exc:  # a unit the other registry defines and ours does not
            raise ShimmyInputError(f"{name}: got {value!r}, whose unit shimmylib's registry cannot read ({exc})") from None
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise ShimmyInputError(
            f"{name}: got {value!r}; expected a quantity with units as a string, such as '100 lbf*in'"
        )
    if not isinstance(value, str):
        raise ShimmyInputError(
            f"{name}: got the bare number {value!r}; expected a quantity with units, such as '{value} N*m'"
        )
    try:
        q = ureg.Quantity(value)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as exc:
        raise ShimmyInputError(f"{name}: got '{value}', which has an unknown unit ({exc})") from None
    except Exception as exc:  # pint raises several parser errors; all mean unreadable input
        raise ShimmyInputError(f"{name}: got '{value}', which pint cannot read ({exc})") from None
    if not isinstance(q, pint.Quantity):
        q = Q_(q, "dimensionless")
    return q


def to_si(value, kind, name, *, minimum=None, strictly_positive=False):
    """Convert ``value`` to an SI float of the physical ``kind``, checking dimension and sign.

    Parameters
    ----------
    value : str or pint.Quantity
        The quantity, in any unit pint reads (``"2268 lbf*in*s/rad"``).
    kind : str
        A key of :data:`DIMENSIONS` (``"torque"``, ``"length"``, ...).
    name : str
        The parameter's name, used in every error message.
    minimum : float, optional
        Smallest allowed SI value (inclusive), e.g. ``0.0`` for a friction moment.
    strictly_positive : bool
        Require a value greater than zero (an inertia, a stiffness, a length).

    Returns
    -------
    float
        The value in the SI unit of ``kind``.

    Raises
    ------
    ShimmyInputError
        One line naming ``name``, what was given and what was expected.
    """
    si_unit, example = DIMENSIONS[kind]
    if isinstance(value, str) and not value.strip():  # pint's own message for it is empty: "()"
        what = kind.replace("_", " ")
        raise ShimmyInputError(f"{name}: got '{value}'; expected {'an' if what[0] in 'aeiou' else 'a'} {what} with "
                               f"units, such as {example}")
    q = quantity(value, name)
    target = ureg.Unit(si_unit)
    if q.dimensionality != target.dimensionality:
        hint = ""
        if "pound" in str(q.units) and "force" not in str(q.units):
            hint = " (pint's 'lb' is a mass; a force is 'lbf')"
        raise ShimmyInputError(
            f"{name}: got '{value}' with dimension {q.dimensionality}; expected a {kind.replace('_', ' ')} "
            f"such as {example}{hint}"
        )
    x = float(q.to(target).magnitude)
    if not math.isfinite(x):
        raise ShimmyInputError(f"{name}: got '{value}'; expected a finite value")
    if strictly_positive and not x > 0:
        raise ShimmyInputError(f"{name}: got '{value}'; expected a value greater than zero")
    if minimum is not None and x < minimum:
        raise ShimmyInputError(f"{name}: got '{value}'; expected a value of at least {minimum:g} {si_unit}")
    return x
