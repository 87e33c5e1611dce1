"""Result types of the stability maps, and the one place a named parameter is changed.

A map lives in the plane (V, p) of ground speed and one named parameter ``p`` of the gear
(a field of :class:`~shimmylib.parameters.GearParameters` such as ``torsional_damping``)
or of its nonlinear terms (``coulomb_friction``, ``freeplay``, or ``<entry>.<field>`` of any
term of a user's gear, e.g. ``damper.coefficient``, in the units its gear file implies). Inside, every value is an
SI float; the JSON form of :meth:`StabilityMap.as_dict` gives ``value`` in any unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import ShimmyInputError
from ..units import DIMENSIONS, Q_, to_si

__all__ = [
    "PARAMETER_KINDS",
    "CURVE_KINDS",
    "MapPoint",
    "MapCurve",
    "FoldEnd",
    "StabilityMap",
    "parameter_kind",
    "parameter_unit",
    "parameter_value",
    "parameter_to_si",
    "with_parameter",
    "critical_speed_end",
    "linear_shimmy_speed",
]

#: Every parameter a map can vary: name -> kind of quantity (a key of ``units.DIMENSIONS``).
PARAMETER_KINDS = {
    "moment_of_inertia": "moment_of_inertia",
    "torsional_damping": "torsional_damping",
    "torsional_stiffness": "torsional_stiffness",
    "lateral_stiffness": "lateral_stiffness",
    "mechanical_trail": "length",
    "pneumatic_trail": "length",
    "contact_half_length": "length",
    "relaxation_length": "length",
    "coulomb_friction": "torque",
    "freeplay": "angle",
}
# name -> (strictly positive, minimum): the physical range of each parameter
_RANGE = {
    "moment_of_inertia": (True, None),
    "torsional_damping": (False, 0.0),
    "torsional_stiffness": (True, None),
    "lateral_stiffness": (True, None),
    "mechanical_trail": (False, None),
    "pneumatic_trail": (False, None),
    "contact_half_length": (True, None),
    "relaxation_length": (True, None),
    "coulomb_friction": (False, 0.0),
    "freeplay": (False, 0.0),
}
_NONLINEAR = ("coulomb_friction", "freeplay")

#: The kinds of curve a map holds.
CURVE_KINDS = ("hopf", "fold", "grazing", "sticking")


def parameter_kind(name, model=None):
    """The kind of quantity of a named parameter (``"torque"`` for ``coulomb_friction``); None for
    another named parameter of ``model`` (``<entry>.<field>``: its unit is :func:`parameter_unit`).

    Raises
    ------
    ShimmyInputError
        For a name that is not a parameter of the gear or of its nonlinear terms.
    """
    if name in PARAMETER_KINDS:
        return PARAMETER_KINDS[name]
    if model is not None and "." in name:
        from ..system.system import as_system

        as_system(model).parameter_unit(name)  # the system names what is wrong with an unknown entry or field
        return None
    raise ShimmyInputError(f"vary: unknown parameter '{name}'; expected one of {', '.join(PARAMETER_KINDS)}"
                           + ("" if model is None else " or <entry>.<field> of a term of the gear"))


def parameter_unit(name, model=None):
    """The SI unit (a pint string) of a named parameter: of its kind, or as the system gives it."""
    kind = parameter_kind(name, model)
    if kind is not None:
        return DIMENSIONS[kind][0]
    from ..system.system import as_system

    return as_system(model).parameter_unit(name)


def parameter_to_si(name, value, model=None):
    """A pint string or Quantity of parameter ``name`` as an SI float, checked for dimension and range
    (a term's field of ``model``: at least 0)."""
    kind = parameter_kind(name, model)
    if kind is not None:
        positive, minimum = _RANGE[name] if name in _RANGE else (False, None)
        return to_si(value, kind, name, minimum=minimum, strictly_positive=positive)
    from ..system.system import as_system

    v = as_system(model).parameter_si(name, value)
    if not (math.isfinite(v) and v >= 0):
        raise ShimmyInputError(f"{name}: got '{value}'; expected a finite value of at least 0")
    return v


def parameter_value(model, name):
    """The SI value of parameter ``name`` in ``model``."""
    if parameter_kind(name, model) is None:
        from ..system.system import as_system

        return float(as_system(model).parameters[name])
    if name in _NONLINEAR:
        return float(getattr(model.nonlinear, name))
    return float(getattr(model.gear, name))


def with_parameter(model, name, value, *, validate=True):
    """``model`` with parameter ``name`` set to the SI float ``value``.

    The maps' physical range of each parameter is checked here; the change itself is
    :meth:`ShimmySystem.with_parameter <shimmylib.system.ShimmySystem.with_parameter>` (the one
    path; a :class:`~shimmylib.model.ShimmyModel` comes back as one, through its
    ``with_parameter``).

    ``validate=False`` skips the range check (finite differences just past a bound such as
    zero damping, inside the numerics only; friction and freeplay are clipped at 0).

    Raises
    ------
    ShimmyInputError
        For an unknown name, or a value outside the parameter's physical range.
    """
    v = float(value)
    if parameter_kind(name, model) is None:  # a term's field: at least 0 (the system clips it with validate=False)
        if validate and not (math.isfinite(v) and v >= 0):
            raise ShimmyInputError(f"{name}: got {v!r}; expected a finite value of at least 0")
        return model.with_parameter(name, v, validate=validate)
    positive, minimum = _RANGE[name]
    if validate and (not math.isfinite(v) or (positive and not v > 0) or (minimum is not None and v < minimum)):
        need = "greater than zero" if positive else f"at least {minimum:g}" if minimum is not None else "finite"
        raise ShimmyInputError(f"{name}: got {v!r} {DIMENSIONS[PARAMETER_KINDS[name]][0]}; expected a value {need}")
    return model.with_parameter(name, v, validate=validate)


@dataclass(frozen=True)
class MapPoint:
    """One point of a map curve.

    Attributes
    ----------
    speed : float
        Ground speed V, m/s.
    value : float
        The parameter, SI.
    amplitude : float
        Peak theta of the cycle there, rad (0 on a Hopf curve).
    omega : float
        Angular frequency there, rad/s (of the crossing pair on a Hopf curve).
    state : tuple
        Shooting points: the unknowns (theta_dot at theta = 0, y there, half period) of the
        cycle, SI, from which the point can be refined (:func:`shimmylib.maps.exact.fold_at`).
    """

    speed: float
    value: float
    amplitude: float = 0.0
    omega: float = float("nan")
    state: tuple = ()


@dataclass
class MapCurve:
    """A curve of the (V, p) plane: Hopf (a critical speed), fold of cycles, grazing, sticking.

    Attributes
    ----------
    kind : str
        One of :data:`CURVE_KINDS`.
    parameter : str
    method : str
        ``"linear"`` (Hopf), ``"perturbation"`` or ``"shooting"``.
    points : list of MapPoint
        In the order of continuation.
    end_reason : str
        Why the curve ends at each end.
    """

    kind: str
    parameter: str
    method: str
    points: list = field(default_factory=list)
    end_reason: str = ""

    def at(self, value, rtol=1e-12):
        """The points of the curve at parameter ``value`` exactly (see the ``stations`` options)."""
        return [p for p in self.points if abs(p.value - value) <= rtol * max(abs(value), 1e-300)]

    def as_dict(self, reference_speed, unit=None, si_unit=None):
        """``{"kind", "points": [{"speed_ratio", "value", "amplitude_rad"}]}``, ``value`` in ``unit``
        (from ``si_unit``, default the SI unit of the parameter's kind)."""
        conv = _converter(self.parameter, unit, si_unit)
        return {
            "kind": self.kind,
            "method": self.method,
            "points": [
                {"speed_ratio": p.speed / reference_speed, "value": conv(p.value), "amplitude_rad": p.amplitude}
                for p in self.points
            ],
            "end_reason": self.end_reason,
        }


@dataclass(frozen=True)
class FoldEnd:
    """Where a fold curve ends: at speed V (m/s) and parameter value (SI), and how it was found."""

    speed: float
    value: float
    how: str = ""


@dataclass
class StabilityMap:
    """The curves of one map in (V, p).

    Attributes
    ----------
    parameter : str
    reference_speed : float
        V0 of the gear as given (m/s); speed ratios in the JSON form are V / this.
    curves : list of MapCurve
    fold_ends : list of FoldEnd
    si_unit : str
        The SI unit of the values (:func:`parameter_unit`; empty: that of the parameter's kind).
    """

    parameter: str
    reference_speed: float
    curves: list = field(default_factory=list)
    fold_ends: list = field(default_factory=list)
    si_unit: str = ""

    def as_dict(self, unit=None):
        """The JSON contract of ``shimmy map`` (issue 9), ``value`` in ``unit`` (default SI)."""
        si = self.si_unit or DIMENSIONS[parameter_kind(self.parameter)][0]
        unit = unit or si
        conv = _converter(self.parameter, unit, si)
        return {
            "parameter": self.parameter,
            "unit": unit,
            "curves": [c.as_dict(self.reference_speed, unit, si) for c in self.curves],
            "fold_ends": [{"speed_ratio": e.speed / self.reference_speed, "value": conv(e.value)} for e in self.fold_ends],
        }


def _converter(name, unit, si=None):
    if unit is None:
        return float
    si = si or DIMENSIONS[parameter_kind(name)][0]
    factor = float(Q_(1.0, si).to(unit).magnitude)
    return lambda v: float(v) * factor


def critical_speed_end(model, name, last, step):
    """Where a continued curve runs out of a destabilizing critical speed, or None.

    Parameters
    ----------
    model : ShimmyModel
    name : str
    last : float
        The parameter value (SI) of the curve's last point (the gear has a V0 there).
    step : float
        The signed step in the parameter the continuation was trying (SI).

    Returns
    -------
    str or None
        ``"no destabilizing critical speed at <name> = <p*> SI"`` with p* bisected to 1e-9
        relative between ``last`` and the first of ``last + step * (1e-3, 1e-2, 1e-1, 1)``
        without one; None when all of them have one (the failure has another cause).
    """
    def has_v0(p):
        try:
            linear_shimmy_speed(with_parameter(model, name, p, validate=False))
            return True
        except ShimmyInputError:
            return False

    if not has_v0(last):
        return f"no destabilizing critical speed at {name} = {last:.6g} SI"
    for k in (1e-3, 1e-2, 1e-1, 1.0):
        b = last + k * step
        if not has_v0(b):
            a = last
            while abs(b - a) > 1e-9 * max(abs(a), 1e-300):
                c = 0.5 * (a + b)
                a, b = (c, b) if has_v0(c) else (a, c)
            return f"no destabilizing critical speed at {name} = {b:.9g} SI (the curve ends where the linear gear's shimmy does)"
    return None


#: V0 by the linear part of the system (see :func:`linear_shimmy_speed`), in this process.
_V0_MEMO = {}


def _linear_key(model):
    """The exact inputs of :func:`shimmylib.linear.linear_shimmy_speed` (M, K0, K1 and each freeplay
    spring's engaged stiffness, as bytes; Eq. A29), or None for a duck-typed system."""
    import numpy as np

    from ..system.nonlinearities import FreeplaySpring
    from ..system.system import ShimmySystem, as_system

    system = as_system(model)
    if type(system) is not ShimmySystem:
        return None
    springs = tuple(np.asarray(t.engaged_stiffness(), dtype=float).tobytes()
                    for t in system.nonlinearities if isinstance(t, FreeplaySpring))
    return (system.mass.shape, system.mass.tobytes(), system.stiffness.tobytes(), system.stiffness_per_speed.tobytes(),
            springs)


def linear_shimmy_speed(model):
    """:func:`shimmylib.linear.linear_shimmy_speed` of ``model`` (default speed range), memoised per
    process on exactly what it reads: the mass and stiffness matrices of the linear analysis (K(V)
    with every freeplay spring engaged, Eq. A29). A map or a design search asks for V0 of many
    gears that differ only in friction or freeplay width (the same linear gear, the same V0): it
    is computed once for them, the same value. A gear without a destabilizing critical speed
    raises each time (not stored)."""
    from .. import linear

    key = _linear_key(model)
    if key is None:
        return linear.linear_shimmy_speed(model)
    hit = _V0_MEMO.get(key)
    if hit is None:
        hit = linear.linear_shimmy_speed(model)
        if len(_V0_MEMO) >= 4096:
            _V0_MEMO.clear()
        _V0_MEMO[key] = hit
    return hit
