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

import math
from functools import lru_cache
from pathlib import Path

from .errors import ShimmyInputError
from .units import Q_, to_si

__all__ = [
    "critical_speeds",
    "reference_speed",
    "limit_cycles",
    "branch",
    "full_branch",
    "exact_branches",
    "with_parameter",
    "register_method",
    "read_gear_file",
    "system_from_file",
    "perturbation_validity",
    "in_model_range",
    "integration_note",
    "stability_map",
    "design",
    "CYCLE_METHODS",
    "BRANCH_METHODS",
    "DEFAULT_METHOD",
    "VALIDITY_BOUNDS",
    "VALIDITY_REASON",
    "MODEL_ANGLE_LIMIT",
    "MODEL_RANGE_REASON",
    "GEAR_FILE_TABLES",
]

#: The method used when none is named: the paper's (multiple time scales).
DEFAULT_METHOD = "perturbation"

#: Bounds past which a perturbation result should be checked by shooting:
#: |V - V0|/V0 and |omega - omega0|/omega0.
VALIDITY_BOUNDS = {"speed_offset": 0.2, "frequency_shift": 0.05}

VALIDITY_REASON = (
    "the multiple-scales expansion is first order in V - V0 and in the nonlinear forces about the linear "
    "mode at V0 (Eqs. 17-18, 41), so it holds near V0 and near omega0; measured against shooting on "
    "Appendix B and on the issue-12 nose gear, the amplitudes agreed within 11 % inside both bounds and "
    "differed by up to 53 % outside them (stick-slip cycles far from omega0)"
)

#: Peak torsional angle (rad) past which a result is outside the model's range: 10 degrees.
MODEL_ANGLE_LIMIT = math.radians(10.0)

MODEL_RANGE_REASON = (
    "the Appendix A model is linearised 'For small angles' (before Eq. A5); past 10 degrees "
    "tan(theta)/theta - 1 exceeds 1 %"
)

#: The tables a gear file may hold, and what is done with each (none is ignored).
GEAR_FILE_TABLES = {
    "gear": "the linear gear (required)",
    "nonlinear": "coulomb_friction and freeplay: the defaults of --coulomb and --freeplay",
    "paper_si": "the SI values the paper prints: checked against [gear] and [nonlinear]",
}


def _speed(value, name):
    """A ground speed in m/s from a float (m/s) or a pint string / Quantity."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = float(value)
        if not (value == value and 0 < value < float("inf")):
            raise ShimmyInputError(f"{name}: got {value!r} m/s; expected a finite ground speed above 0 m/s")
        return value
    return to_si(value, "speed", name, strictly_positive=True)


# ---- gear files -------------------------------------------------------------------------
def read_gear_file(path=None):
    """Read a TOML gear file; every value in it is used or refused, none ignored.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        Default: Appendix B (``data/appendix_b.toml``).

    Returns
    -------
    gear : GearParameters
        The ``[gear]`` table.
    nonlinear : dict
        ``coulomb_friction`` and ``freeplay`` of the ``[nonlinear]`` table as SI floats
        (N*m, rad); only those the file gives.

    Raises
    ------
    ShimmyInputError
        For a table or key the file may not hold, or a bad value; the message names the
        file (and the table and key).
    """
    import tomllib

    from .parameters import _SI_UNITS, APPENDIX_B_FILE, load_gear

    path = Path(path) if path is not None else APPENDIX_B_FILE
    where = f"params '{path}'"
    try:
        gear = load_gear(path)
    except ShimmyInputError as exc:  # every error about a value in the file names the file
        text = str(exc)
        if path.name in text:
            raise
        raise ShimmyInputError(f"{where} [gear] {text}") from None
    with path.open("rb") as fh:
        doc = tomllib.load(fh)
    unknown = sorted(set(doc) - set(GEAR_FILE_TABLES))
    if unknown:
        raise ShimmyInputError(
            f"{where}: unknown table or key '{unknown[0]}'; a gear file holds only "
            + ", ".join(f"[{t}]" for t in GEAR_FILE_TABLES)
        )
    table = doc.get("nonlinear", {})
    if not isinstance(table, dict):
        raise ShimmyInputError(f"{where}: 'nonlinear' must be a table ([nonlinear])")
    kinds = {"coulomb_friction": "torque", "freeplay": "angle"}
    extra = sorted(set(table) - set(kinds))
    if extra:
        raise ShimmyInputError(f"{where}: unknown [nonlinear] parameter '{extra[0]}'; expected coulomb_friction or freeplay")
    nonlinear = {}
    for name, value in table.items():
        try:
            nonlinear[name] = to_si(value, kinds[name], name, minimum=0.0)
        except ShimmyInputError as exc:
            raise ShimmyInputError(f"{where} [nonlinear] {exc}") from None
    printed = doc.get("paper_si", {})
    if not isinstance(printed, dict):
        raise ShimmyInputError(f"{where}: 'paper_si' must be a table ([paper_si])")
    values = {**{n: getattr(gear, n) for n in gear.__dataclass_fields__}, **nonlinear}
    for name, text in printed.items():
        if name not in values:
            raise ShimmyInputError(f"{where}: [paper_si] {name} has no value in [gear] or [nonlinear] to check")
        try:
            paper = Q_(text).to(_SI_UNITS[name]).magnitude
        except Exception:
            raise ShimmyInputError(f"{where}: [paper_si] {name}: got {text!r}; expected a quantity in {_SI_UNITS[name]}") from None
        if not math.isclose(paper, values[name], rel_tol=1e-3, abs_tol=0.0):  # the paper prints 5 digits
            raise ShimmyInputError(
                f"{where}: [paper_si] {name} = {text!r} disagrees with the file's value "
                f"{values[name]:.6g} {_SI_UNITS[name]} by more than 0.1 %"
            )
    return gear, nonlinear


def system_from_file(path=None, *, coulomb_friction=None, freeplay=None, friction_gated_by_freeplay=True):
    """The system of a gear file, the file's ``[nonlinear]`` values as defaults, arguments overriding.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        Default: Appendix B.
    coulomb_friction, freeplay : str or pint.Quantity, optional
        Override the file; absent from both: zero.
    friction_gated_by_freeplay : bool

    Returns
    -------
    system : ShimmyModel
    sources : dict
        For ``coulomb_friction`` and ``freeplay``: where the value came from (``"given"``,
        ``"[nonlinear] of <file>"`` or ``"default 0"``).
    """
    from .model import ShimmyModel
    from .parameters import Nonlinearities

    # issue 8: a [state_space] gear file is read by shimmylib.system (its entries' levels, overridden)
    if path is not None and _has_state_space(path):
        from .system import load_system

        system = load_system(path, coulomb_friction=coulomb_friction, freeplay=freeplay,
                             friction_gated_by_freeplay=friction_gated_by_freeplay)
        label = Path(path).name
        sources = {name: ("given" if given is not None else f"[[nonlinearity]] of {label}")
                   for name, given in (("coulomb_friction", coulomb_friction), ("freeplay", freeplay))}
        return system, sources
    gear, from_file = read_gear_file(path)
    label = Path(path).name if path is not None else "appendix_b.toml"
    values, sources = {}, {}
    for name, given, kind in (("coulomb_friction", coulomb_friction, "torque"), ("freeplay", freeplay, "angle")):
        if given is not None:
            values[name], sources[name] = to_si(given, kind, name, minimum=0.0), "given"
        elif name in from_file:
            values[name], sources[name] = from_file[name], f"[nonlinear] of {label}"
        else:
            values[name], sources[name] = 0.0, "default 0"
    nonlinear = Nonlinearities(friction_gated_by_freeplay=friction_gated_by_freeplay, **values)
    return ShimmyModel(gear, nonlinear), sources


def _has_state_space(path):
    """Whether the gear file holds a [state_space] table (a file that cannot be read or parsed: the
    one line of :func:`shimmylib.parameters._read_toml` naming params)."""
    from .parameters import _read_toml

    return "state_space" in _read_toml(path)


def reference_speed(system, speed_range=None):
    """The paper's V0 (lowest destabilizing critical speed) as a CriticalSpeed, or None if the gear has none.

    Computed once per (hashable, frozen) system and speed range.
    """
    key = None if speed_range is None else tuple(speed_range)
    try:
        return _reference_speed(system, key)
    except TypeError:  # an unhashable system: no cache
        return _reference_speed.__wrapped__(system, key)


@lru_cache(maxsize=128)
def _reference_speed(system, speed_range):
    for c in critical_speeds(system, speed_range):
        if c.crossing == "destabilizing":
            return c
    return None


# ---- what a result means: validity of the expansion, range of the model ------------------
def perturbation_validity(cycle, critical):
    """How far a perturbation result is from where the expansion holds (issue 12).

    Parameters
    ----------
    cycle : LimitCycle or TurningPoint-like
        Needs ``speed`` (m/s) and, for the frequency shift, ``omega`` (rad/s).
    critical : CriticalSpeed
        V0 and omega0.

    Returns
    -------
    dict
        ``speed_offset`` = |V - V0|/V0, ``frequency_shift`` = |omega - omega0|/omega0 (None
        without omega), ``within_bounds`` (both at most :data:`VALIDITY_BOUNDS`), ``note``
        (empty within bounds, else what to do).
    """
    speed_offset = abs(cycle.speed - critical.speed) / critical.speed
    omega = getattr(cycle, "omega", None)
    shift = None if omega is None else abs(omega - critical.omega) / critical.omega
    past = []
    if speed_offset > VALIDITY_BOUNDS["speed_offset"]:
        past.append(f"|V - V0|/V0 = {speed_offset:.3g} > {VALIDITY_BOUNDS['speed_offset']:g}")
    if shift is not None and shift > VALIDITY_BOUNDS["frequency_shift"]:
        past.append(f"|omega - omega0|/omega0 = {shift:.3g} > {VALIDITY_BOUNDS['frequency_shift']:g}")
    note = ("outside the perturbation expansion's range (" + ", ".join(past) + "): check with --method shooting"
            if past else "")
    return {"speed_offset": speed_offset, "frequency_shift": shift, "within_bounds": not past, "note": note}


def in_model_range(amplitude):
    """True if a peak torsional angle (rad) is within :data:`MODEL_ANGLE_LIMIT` (small angles, Appendix A)."""
    return bool(abs(amplitude) <= MODEL_ANGLE_LIMIT)


def integration_note(info):
    """What an integration tried and what happened, in one sentence (from ``full_output`` info)."""
    start = f"released at theta = {info['initial_amplitude']:.4g} rad on the linear mode"
    what = {
        "cycle": "settled on a stable limit cycle",
        "rest": f"came to rest (stuck by friction) after {info['time']:.4g} s",
        "decayed": f"decayed to zero after {info['time']:.4g} s",
        "grew": f"grew past {info['bound']:.4g} rad after {info['time']:.4g} s",
        "unsettled": (f"did not settle within T = {info['max_time']:.4g} s (relative tolerance {info['rtol']:g}; "
                      f"last peak {info['last_peak']:.4g} rad)"),
    }[info["outcome"]]
    return (f"integration {start}: {what}; integration finds only stable cycles (an unstable cycle "
            "separates starts that decay from starts that grow): try --method shooting or another --initial-amplitude")


#: What :func:`shimmylib.linear.speed_range_stability` found, in words.
STABILITY_WORDS = {
    "stable": "stable at every speed scanned",
    "unstable": "unstable at every speed scanned",
    "mixed": "stable at some speeds and unstable at others, with no oscillatory pair crossing into instability",
}


# ---- the methods: name -> function ------------------------------------------------------
def _require_v0(system, method):
    """The perturbation method expands about V0: a one-line error naming the method if there is none."""
    from .linear import DEFAULT_SPEED_RANGE, speed_range_stability

    crit = reference_speed(system)
    if crit is None:
        lo, hi = DEFAULT_SPEED_RANGE
        raise ShimmyInputError(
            f"method {method}: the perturbation method expands about a destabilizing critical speed V0, and this "
            f"gear has none between {lo:g} and {hi:g} m/s (its linear gear is "
            f"{STABILITY_WORDS[speed_range_stability(system, DEFAULT_SPEED_RANGE)]}); "
            "use --method shooting or --method integration, which need no V0"
        )
    return crit


def _cycles_perturbation(system, speed, **options):
    from .multiple_scales import limit_cycles as perturbation_cycles

    _require_v0(system, "perturbation")
    return perturbation_cycles(system, speed, full_output=True, **options)


def _cycles_shooting(system, speed, **options):
    from .orbits import limit_cycles as shooting_cycles

    return shooting_cycles(system, speed, **options)


def _cycles_integration(system, speed, **options):
    from .integration import stable_limit_cycle

    found, info = stable_limit_cycle(system, speed, full_output=True, **options)
    return ([] if found is None else [found]), [integration_note(info)]


def _cycles_harmonic_balance(system, speed, **options):
    from .harmonic_balance import limit_cycles as harmonic_balance_cycles

    return harmonic_balance_cycles(system, speed, full_output=True, **options)


def _branch_perturbation(system, speed_from, speed_to, **options):
    from .multiple_scales import multiple_scales, perturbation_branch

    _require_v0(system, "perturbation")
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


def _branch_harmonic_balance(system, speed_from, speed_to, **options):
    from .harmonic_balance import harmonic_balance_branch

    return harmonic_balance_branch(system, speed_from, speed_to, **options)


#: Limit cycles at one speed: method name -> ``f(system, speed_m_s, **options) -> list of LimitCycle``.
CYCLE_METHODS = {
    "perturbation": _cycles_perturbation,
    "shooting": _cycles_shooting,
    "integration": _cycles_integration,
    "harmonic-balance": _cycles_harmonic_balance,
}

#: Branches: method name -> ``f(system, speed_from_m_s, speed_to_m_s, **options) -> Branch``.
BRANCH_METHODS = {
    "perturbation": _branch_perturbation,
    "shooting": _branch_shooting,
    "harmonic-balance": _branch_harmonic_balance,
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


def limit_cycles(system, speed, method=DEFAULT_METHOD, *, full_output=False, **options):
    """Every limit cycle at one ground speed by ``method``, sorted by amplitude.

    Parameters
    ----------
    system : ShimmyModel or a system with the same matrix protocol
    speed : float or str or pint.Quantity
        Ground speed V: a float in m/s, or a quantity (``"20 m/s"``).
    method : str
        A key of :data:`CYCLE_METHODS`: ``"perturbation"`` (multiple scales about V0,
        Eqs. 39-41; needs a destabilizing critical speed), ``"shooting"`` (exact periodic
        orbits, stable and unstable, with Floquet stability) or ``"integration"`` (the
        stable cycle reached by long integration from one start; it finds only stable
        cycles) or ``"harmonic-balance"`` (first-harmonic balance at the true speed, Loeb
        stability; :mod:`shimmylib.harmonic_balance`). Shooting, integration and harmonic
        balance need no V0.
    full_output : bool
        Also return a list of notes (what an integration tried and what happened).
    **options
        Passed to the method's function (e.g. ``initial_amplitude`` for integration).

    Returns
    -------
    list of LimitCycle
    notes : list of str
        Only with ``full_output``.
    """
    f = _method(CYCLE_METHODS, method, "limit cycles")
    result = f(system, _speed(speed, "speed"), **options)
    cycles, notes = result if isinstance(result, tuple) else (result, [])
    cycles = sorted(cycles, key=lambda c: c.amplitude)
    return (cycles, list(notes)) if full_output else cycles


def branch(system, speed_from, speed_to, method=DEFAULT_METHOD, **options):
    """A branch of limit cycles between two ground speeds by ``method``, with turning points.

    Parameters
    ----------
    system : ShimmyModel or a system with the same matrix protocol
    speed_from, speed_to : float or str or pint.Quantity
        Ground speeds (floats in m/s, or quantities).
    method : str
        A key of :data:`BRANCH_METHODS`: ``"perturbation"`` (V(A) of Eq. 39),
        ``"shooting"`` (pseudo-arclength continuation of exact orbits) or
        ``"harmonic-balance"`` (V(X) of the first-harmonic balance).
    **options
        Passed to the method's function.

    Returns
    -------
    Branch
    """
    f = _method(BRANCH_METHODS, method, "a branch")
    return f(system, _speed(speed_from, "from"), _speed(speed_to, "to"), **options)


def full_branch(system, speed_from, speed_toward, method="shooting", *, speed_limits=None, past_events=1, **options):
    """A branch continued from ``speed_from`` toward ``speed_toward`` and on through its folds until it ends.

    Unlike :func:`branch`, which stops at the speed asked for, the branch runs on until it
    folds back and ends (grazing, sticking, amplitude to zero or without bound) or leaves
    ``speed_limits``; ``speed_toward`` only gives the direction. This is what a figure of
    a gear's branch should draw: a fixed end hides a fold beyond it (issue 12: a fold at
    V/V0 = 4.2 behind a figure that stopped at 2.0).

    Parameters
    ----------
    system : ShimmyModel or a system with the same matrix protocol
    speed_from, speed_toward : float or str or pint.Quantity
        Start speed and a speed giving the direction (m/s or quantities).
    method : str
        ``"shooting"`` (continuation) or any key of :data:`BRANCH_METHODS`; the
        perturbation branch V(A) is taken whole within ``speed_limits``.
    speed_limits : (float, float), optional
        m/s; default from a tenth of the lower to ten times the higher of the two speeds,
        within the linear scan range 0.01-500 m/s.
    past_events : int
        Shooting: at a grazing or sticking end the event is located exactly and the branches
        beyond it (stick-slip cycles) are continued onward, up to this many events in all
        (:func:`shimmylib.exact.grazing.continue_past`); 0: stop at the first, as before.

    Returns
    -------
    Branch
        With ``events`` (the grazing or sticking event it ends at, located exactly) and
        ``continued`` (the branches continued past the events, each with its own ``events``).
    """
    from .linear import DEFAULT_SPEED_RANGE

    v1, v2 = _speed(speed_from, "from"), _speed(speed_toward, "to")
    if speed_limits is None:
        speed_limits = (max(DEFAULT_SPEED_RANGE[0], min(v1, v2) / 10), min(DEFAULT_SPEED_RANGE[1], 10 * max(v1, v2)))
    lo, hi = (_speed(v, "speed_limits") for v in speed_limits)
    if not lo <= v1 <= hi or not lo < hi:
        raise ShimmyInputError(f"speed_limits: got {speed_limits!r}; expected low < high around the start {v1:g} m/s")
    if method == "shooting":
        from .orbits import continue_branch

        br = continue_branch(system, v1, hi if v2 > v1 else lo, speed_range=(lo, hi), **options)
        if past_events:  # issue 9: report the grazing / sticking end and continue past it
            from .exact.grazing import continue_past

            rest = {k: v for k, v in options.items() if k not in ("start", "speed_range")}
            _, br.continued = continue_past(system, br, (lo, hi), max_events=past_events, **rest)
        return br
    return branch(system, lo, hi, method=method, **options)


def _on_branch(cycle, branch, rel=1e-2):
    """Whether ``cycle`` lies on ``branch``: some segment of the branch spans its speed at its amplitude."""
    pts = branch.points
    for a, b in zip(pts[:-1], pts[1:]):
        lo, hi = sorted((a.speed, b.speed))
        if not lo <= cycle.speed <= hi:
            continue
        t = 0.0 if hi == lo else (cycle.speed - a.speed) / (b.speed - a.speed)
        amp = math.exp((1 - t) * math.log(a.amplitude) + t * math.log(b.amplitude))
        if abs(amp / cycle.amplitude - 1) <= rel:
            return True
    return any(abs(p.speed / cycle.speed - 1) <= 1e-9 and abs(p.amplitude / cycle.amplitude - 1) <= rel for p in pts)


def exact_branches(system, speed_from, speed_to, *, seeds=3, speed_limits=None, **options):
    """Every exact branch met between two speeds, each continued both ways until it ends.

    At ``seeds`` speeds (geometric from ``speed_from`` to ``speed_to``) every cycle found by
    shooting that lies on no branch found so far is continued up and down with
    :func:`full_branch`, so the branches' starts and ends follow the gear (its folds,
    grazings, range) rather than a fixed V/V0 (issue 12, notebooks on another gear).

    Returns
    -------
    list of Branch
        Two per continued cycle (up, down), in the order found, each followed by the branches
        it was continued onto past its grazing or sticking end (:func:`full_branch`).
    """
    v1, v2 = _speed(speed_from, "from"), _speed(speed_to, "to")
    if not v1 < v2:
        raise ShimmyInputError(f"to: got {v2:g} m/s; expected a speed above from ({v1:g} m/s)")
    if not (isinstance(seeds, int) and seeds >= 1):
        raise ShimmyInputError(f"seeds: got {seeds!r}; expected a whole number of at least 1")
    if speed_limits is None:
        from .linear import DEFAULT_SPEED_RANGE

        speed_limits = (max(DEFAULT_SPEED_RANGE[0], v1 / 10), min(DEFAULT_SPEED_RANGE[1], 10 * v2))
    found = []
    for v in [v1 * (v2 / v1) ** (k / max(seeds - 1, 1)) for k in range(seeds)]:
        for cycle in limit_cycles(system, v, method="shooting"):
            if any(_on_branch(cycle, b) for b in found):
                continue
            for toward in (speed_limits[1], speed_limits[0]):
                try:
                    b = full_branch(system, v, toward, method="shooting", speed_limits=speed_limits, start=cycle,
                                    **options)
                except ShimmyInputError:
                    continue  # the cycle does not continue that way (e.g. it sits at the edge of the range)
                found.append(b)
                found.extend(c for c in b.continued if not any(c.points[0] in x.points for x in found))
    return found


def with_parameter(system, name, value):
    """The same system with one named parameter replaced (a gear parameter, ``coulomb_friction``,
    ``freeplay`` or ``<entry>.<field>`` of a term).

    Parameters
    ----------
    system : ShimmyModel or ShimmySystem
        A ShimmyModel comes back as a ShimmyModel; both are changed by
        :meth:`ShimmySystem.with_parameter` (the one path).
    name : str
        Any name of :meth:`ShimmySystem.with_parameter`: for the Appendix A gear a field of
        :class:`shimmylib.parameters.GearParameters` (e.g. ``"torsional_damping"``),
        ``"coulomb_friction"`` / ``"freeplay"``, or ``"strut_friction.level"``.
    value : str or pint.Quantity
        In any units pint reads (``"150 N*m*s/rad"``).
    """
    return system.with_parameter(name, value)


# ---- stability maps (issue 9) -----------------------------------------------------------
def stability_map(system, parameter, value_from, value_to, method=DEFAULT_METHOD, **options):
    """The (V, p) map of a named parameter: Hopf curves, fold curves and where they end.

    Parameters
    ----------
    system : ShimmyModel
    parameter : str
        Any named parameter (``coulomb_friction``, ``freeplay``, ``torsional_damping``, ...,
        ``<entry>.<field>`` of a term of the gear, e.g. ``damper.coefficient``).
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
        return parameter_to_si(parameter, v, system) if name else v

    return _stability_map(system, parameter, value(value_from, "from"), value(value_to, "to"), method, **options)


def design(system, speed=None, max_speed=None, method=DEFAULT_METHOD, **vary):
    """Design answers (:func:`shimmylib.design.design_answers`): the largest safe disturbance at
    ``speed`` and the damping / friction / freeplay limits up to ``max_speed`` (floats in m/s
    or quantities); ``vary``, ``value_from``, ``value_to``, ``unit``: one named parameter's limit."""
    from .design import design_answers

    return design_answers(system, None if speed is None else _speed(speed, "speed"),
                          None if max_speed is None else _speed(max_speed, "max-speed"), method, **vary)
