"""One dispatch for every analysis: what the command line, the notebooks and the scorecard call.

Three functions read a gear and return the shared result types of :mod:`shimmylib.cycles`:

* :func:`critical_speeds` -- the linear analysis (Sec. III.A);
* :func:`limit_cycles` -- every limit cycle at one ground speed, by a named method;
* :func:`branch` -- a branch of limit cycles between two ground speeds, by a named method.

``system`` is anything with the matrix protocol of :class:`shimmylib.model.ShimmyModel`
(``mass_matrix()``, ``stiffness_matrix(V)``, ``stiffness_derivative(V)``, ``nonlinear``,
the nonlinear forces and switching surfaces). This module holds no algorithm: each method
is one entry of :data:`CYCLE_METHODS` or :data:`BRANCH_METHODS` (name -> function), so a new
method (e.g. harmonic balance) is one :func:`register_method` call or one dict entry.

Speeds are SI floats (m/s) or pint strings / Quantities (``"20 m/s"``), converted here at the
edge.
"""

from .errors import ShimmyInputError
from .units import to_si

__all__ = [
    "critical_speeds",
    "limit_cycles",
    "branch",
    "register_method",
    "stability_map",
    "design",
    "CYCLE_METHODS",
    "BRANCH_METHODS",
    "DEFAULT_METHOD",
]

#: The method used when none is named: the paper's (multiple time scales).
DEFAULT_METHOD = "perturbation"


def _speed(value, name):
    """A ground speed in m/s from a float (m/s) or a pint string / Quantity."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = float(value)
        if not (value == value and 0 < value < float("inf")):
            raise ShimmyInputError(f"{name}: got {value!r} m/s; expected a finite ground speed above 0 m/s")
        return value
    return to_si(value, "speed", name, strictly_positive=True)


# ---- the methods: name -> function ------------------------------------------------------
def _cycles_perturbation(system, speed, **options):
    from .multiple_scales import limit_cycles as perturbation_cycles

    return perturbation_cycles(system, speed, **options)


def _cycles_shooting(system, speed, **options):
    from .orbits import limit_cycles as shooting_cycles

    return shooting_cycles(system, speed, **options)


def _cycles_integration(system, speed, **options):
    from .integration import stable_limit_cycle

    found = stable_limit_cycle(system, speed, **options)
    return [] if found is None else [found]


def _branch_perturbation(system, speed_from, speed_to, **options):
    from .multiple_scales import multiple_scales, perturbation_branch

    nl = system.nonlinear
    if nl.has_friction or nl.has_freeplay:  # "no cycle in this range" is an answer: an empty branch
        return multiple_scales(system).branch(speed_from, speed_to, **options)
    return perturbation_branch(system, speed_from, speed_to, **options)  # the linear gear: bad input


def _branch_shooting(system, speed_from, speed_to, **options):
    from .cycles import Branch
    from .linear import linear_shimmy_speed
    from .orbits import continue_branch, limit_cycles

    nl = system.nonlinear
    if options.get("start") is None and (nl.has_friction or nl.has_freeplay) and speed_from != speed_to:
        cycles = limit_cycles(system, speed_from)
        if not cycles:  # "no cycle in this range" is an answer: an empty branch
            v0 = linear_shimmy_speed(system).speed
            return Branch(points=[], end_reason=f"no limit cycle at V/V0 = {speed_from / v0:.6g} to continue",
                          reference_speed=v0)
        options["start"] = cycles[0]
    return continue_branch(system, speed_from, speed_to, **options)


#: Limit cycles at one speed: method name -> ``f(system, speed_m_s, **options) -> list of LimitCycle``.
CYCLE_METHODS = {
    "perturbation": _cycles_perturbation,
    "shooting": _cycles_shooting,
    "integration": _cycles_integration,
}

#: Branches: method name -> ``f(system, speed_from_m_s, speed_to_m_s, **options) -> Branch``.
BRANCH_METHODS = {
    "perturbation": _branch_perturbation,
    "shooting": _branch_shooting,
}


def register_method(name, *, cycles=None, branch=None):
    """Add (or replace) a method: ``cycles(system, speed, **options)``, ``branch(system, v1, v2, **options)``."""
    if cycles is not None:
        CYCLE_METHODS[name] = cycles
    if branch is not None:
        BRANCH_METHODS[name] = branch


def _method(table, method, what):
    try:
        return table[method]
    except (KeyError, TypeError):
        raise ShimmyInputError(
            f"method: got {method!r}; expected one of {', '.join(table)} for {what}"
        ) from None


# ---- the three entry points -------------------------------------------------------------
def critical_speeds(system, speed_range=None, **options):
    """Every critical speed of the linear gear (Sec. III.A), sorted by speed.

    Parameters
    ----------
    system : ShimmyModel or a system with the same matrix protocol
    speed_range : (float, float), optional
        Lowest and highest ground speed scanned, m/s; default
        :data:`shimmylib.linear.DEFAULT_SPEED_RANGE`.
    **options
        Passed to :func:`shimmylib.linear.critical_speeds`.

    Returns
    -------
    list of shimmylib.linear.CriticalSpeed
    """
    from . import linear

    if speed_range is None:
        speed_range = linear.DEFAULT_SPEED_RANGE
    return linear.critical_speeds(system, speed_range, **options)


def limit_cycles(system, speed, method=DEFAULT_METHOD, **options):
    """Every limit cycle at one ground speed by ``method``, sorted by amplitude.

    Parameters
    ----------
    system : ShimmyModel or a system with the same matrix protocol
    speed : float or str or pint.Quantity
        Ground speed V: a float in m/s, or a quantity (``"20 m/s"``).
    method : str
        A key of :data:`CYCLE_METHODS`: ``"perturbation"`` (multiple scales about V0,
        Eqs. 39-41), ``"shooting"`` (exact periodic orbits, stable and unstable, with
        Floquet stability) or ``"integration"`` (the stable cycle reached by long
        integration from one start; it finds only stable cycles).
    **options
        Passed to the method's function.

    Returns
    -------
    list of LimitCycle
    """
    f = _method(CYCLE_METHODS, method, "limit cycles")
    cycles = f(system, _speed(speed, "speed"), **options)
    return sorted(cycles, key=lambda c: c.amplitude)


def branch(system, speed_from, speed_to, method=DEFAULT_METHOD, **options):
    """A branch of limit cycles between two ground speeds by ``method``, with turning points.

    Parameters
    ----------
    system : ShimmyModel or a system with the same matrix protocol
    speed_from, speed_to : float or str or pint.Quantity
        Ground speeds (floats in m/s, or quantities).
    method : str
        A key of :data:`BRANCH_METHODS`: ``"perturbation"`` (V(A) of Eq. 39) or
        ``"shooting"`` (pseudo-arclength continuation of exact orbits).
    **options
        Passed to the method's function.

    Returns
    -------
    Branch
    """
    f = _method(BRANCH_METHODS, method, "a branch")
    return f(system, _speed(speed_from, "from"), _speed(speed_to, "to"), **options)


# ---- stability maps (issue 9) -----------------------------------------------------------
def stability_map(system, parameter, value_from, value_to, method=DEFAULT_METHOD, **options):
    """The (V, p) map of a named parameter: Hopf curves, fold curves and where they end.

    Parameters
    ----------
    system : ShimmyModel
    parameter : str
        Any named parameter (``coulomb_friction``, ``freeplay``, ``torsional_damping``, ...).
    value_from, value_to : float or str or pint.Quantity
        The range: SI floats, or quantities (``"20 lbf*in"``).
    method : {"perturbation", "shooting"}
        How the fold curves are found.
    **options
        Passed to :func:`shimmylib.maps.stability_map`.

    Returns
    -------
    shimmylib.maps.StabilityMap
    """
    from .maps import parameter_to_si
    from .maps import stability_map as _stability_map

    def value(v, name):
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return float(v)
        return parameter_to_si(parameter, v) if name else v

    return _stability_map(system, parameter, value(value_from, "from"), value(value_to, "to"), method, **options)


def design(system, speed=None, max_speed=None, method=DEFAULT_METHOD):
    """Design answers (:func:`shimmylib.design.design_answers`): the largest safe disturbance at
    ``speed`` and the damping / friction / freeplay limits up to ``max_speed`` (floats in m/s
    or quantities)."""
    from .design import design_answers

    return design_answers(system, None if speed is None else _speed(speed, "speed"),
                          None if max_speed is None else _speed(max_speed, "max-speed"), method)
