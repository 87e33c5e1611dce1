"""A user's own linear gear: the ``[state_space]`` form of a gear file.

The contract (fixed; tests and users write it)::

    [state_space]
    states     = ["theta", "y", "theta_dot"]      # any names, any order
    units      = ["rad", "mm", "rad/s"]           # unit of each state
    row_units  = ["N*m", "m**2/s", "rad/s"]       # unit of every term of each equation (row)
    speed_unit = "m/s"                            # unit of V in stiffness_per_speed
    output     = "theta"                          # the angle whose peak is reported
    # M q' + (K0 + V K1) q = sum of the [[nonlinearity]] terms; plain numbers in the units
    # implied by row_units and units (M: row unit * s / state unit, K0: row unit / state
    # unit, K1: row unit / (state unit * speed unit))
    mass                = [[...], [...], [...]]
    stiffness           = [[...], [...], [...]]
    stiffness_per_speed = [[...], [...], [...]]

    [[nonlinearity]]
    name = "torque_link"; kind = "freeplay_spring"   # adds -k * deadzone(state, half_width) to row
    state = "theta"; row = 0; stiffness = "2.4741e6 lbf*in/rad"; half_width = "1e-4 rad"

    [[nonlinearity]]
    name = "strut"; kind = "coulomb"                 # adds -level * sgn(state) to row, with sticking
    state = "theta_dot"; row = 0; level = "100 lbf*in"; gated_by = "torque_link"   # Eq. (99)

    [[nonlinearity]]
    name = "damper"; kind = "quadratic_damper"       # adds -c * state * |state| to row
    state = "theta_dot"; row = 0; coefficient = "50 lbf*in*s**2/rad**2"

As in the paper (Eq. A26) the linear analysis takes each freeplay spring as engaged, and
``stiffness`` holds the rest of the stiffness (k2, not k1, in the torque row). Inside the
library the system is in SI: each state in the SI unit of its dimension, each row too.
An entry whose level, half width or coefficient is zero is dormant: a freeplay spring with
no band is a linear spring (its stiffness is added to K0), a zero friction or damper
acts not at all; :meth:`ShimmySystem.with_parameter` can wake it.
"""

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ShimmyInputError
from ..units import quantity, ureg
from .nonlinearities import KINDS, CoulombFriction, FreeplaySpring, QuadraticDamper
from .system import ALIASES, ShimmySystem

__all__ = ["state_space_system"]

_MATRICES = ("mass", "stiffness", "stiffness_per_speed")
_KEYS = {"states", "units", "row_units", "speed_unit", "output"} | set(_MATRICES)
_VALUE_FIELD = {FreeplaySpring: "half_width", CoulombFriction: "level", QuadraticDamper: "coefficient"}


def _si(unit, where):
    """(factor to SI, SI unit string) of a unit string."""
    try:
        q = ureg.Quantity(1.0, unit)
    except Exception:
        raise ShimmyInputError(f"{where}: got '{unit}', which is not a unit pint reads") from None
    b = q.to_base_units()
    return float(b.magnitude), f"{b.units:~}" if str(b.units) != "dimensionless" else ""


def _unit_expr(parts):
    """A product of (unit, power) as a pint expression."""
    return "*".join(f"({u or '1'})**{p}" for u, p in parts if p) or "1"


@dataclass(frozen=True)
class _StateSpaceSource:
    """The file's data, for rebuilding with a parameter changed."""

    file: str
    states: tuple
    state_units: tuple
    row_units: tuple
    mass: tuple
    stiffness: tuple
    stiffness_per_speed: tuple
    output: int
    entries: tuple

    def _names(self):
        out = {}
        for t in self.entries:
            for f, (pr, ps) in t.fields.items():
                out[f"{t.name}.{f}"] = (t, f, _unit_expr([(self.row_units[t.row], pr), (self.state_units[t.state], ps)]))
        for alias, (cls, f) in ALIASES.items():
            found = [t for t in self.entries if isinstance(t, cls)]
            if len(found) == 1:
                out[alias] = out[f"{found[0].name}.{f}"]
        return out

    def units(self):
        return {k: v[2] for k, v in self._names().items()}

    def reference_stiffness(self):
        """The stiffness of the file's first freeplay spring (dormant or not), or None."""
        return next((t.stiffness for t in self.entries if isinstance(t, FreeplaySpring)), None)

    def parameters(self):
        return {k: float(getattr(t, f)) for k, (t, f, _) in self._names().items()}

    def rebuild(self, system, name, value, validate=True):
        """The system with entry field ``name`` set to the SI float ``value``; ``validate=False`` clips
        it at 0 (finite differences just past a bound, inside the numerics only), as
        :meth:`ShimmySystem.with_parameter` does for a term's field."""
        t, f, _ = self._names()[name]
        if not validate:
            value = max(value, 0.0)
        if value < 0:
            raise ShimmyInputError(f"{name}: got {value!r}; expected a value of at least 0")
        entries = tuple(replace(e, **{f: value}) if e.name == t.name else e for e in self.entries)
        return _build(replace(self, entries=entries))


def _build(src):
    """The ShimmySystem of a file's data: dormant entries folded or dropped."""
    K0 = np.array(src.stiffness, dtype=float)
    n = len(src.states)
    active = []
    for t in src.entries:
        value = float(getattr(t, _VALUE_FIELD[type(t)]))
        if value > 0:
            active.append(t)
        elif isinstance(t, FreeplaySpring):
            K0[t.row, t.state] += t.stiffness  # no band: a linear spring, always engaged
    names = {t.name for t in active}
    active = [replace(t, gated_by=None) if isinstance(t, CoulombFriction) and t.gated_by not in names else t
              for t in active]
    return ShimmySystem(states=src.states, state_units=src.state_units, mass=np.array(src.mass),
                        stiffness=K0, stiffness_per_speed=np.array(src.stiffness_per_speed),
                        nonlinearities=tuple(active), output=src.output, row_units=src.row_units,
                        source=src, name=src.file)


def _matrix(table, key, n, where):
    m = table.get(key)
    if m is None:
        raise ShimmyInputError(f"{where} {key}: missing; expected an {n}x{n} matrix of numbers")
    ok = isinstance(m, list) and len(m) == n and all(isinstance(r, list) and len(r) == n for r in m)
    if not ok:
        shape = f"{len(m)} rows" if isinstance(m, list) else type(m).__name__
        raise ShimmyInputError(f"{where} {key}: got {shape}; expected an {n}x{n} matrix (one row per state)")
    try:
        a = np.array(m, dtype=float)
    except (TypeError, ValueError):
        raise ShimmyInputError(f"{where} {key}: expected plain numbers in every entry") from None
    if not np.all(np.isfinite(a)):
        raise ShimmyInputError(f"{where} {key}: expected finite numbers")
    return a


def _strings(table, key, n, where):
    v = table.get(key)
    if not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
        raise ShimmyInputError(f"{where} {key}: expected a list of strings")
    if n is not None and len(v) != n:
        raise ShimmyInputError(f"{where} {key}: got {len(v)} entries; expected {n}, one per state")
    return v


def state_space_system(doc, source="gear file"):
    """The :class:`ShimmySystem` of a parsed gear file with a ``[state_space]`` table.

    Raises
    ------
    ShimmyInputError
        One line naming the file, the entry and the field: a wrong matrix shape, an
        unknown state, a unit of the wrong dimension, a singular mass matrix, a Coulomb
        term on a state whose derivative no row determines, ...
    """
    table = doc["state_space"]
    where = f"params '{source}': [state_space]"
    stray = sorted(set(doc) - {"state_space", "nonlinearity"})
    if stray:  # nothing in a gear file is ignored (a [nonlinear] table or a misspelt [[nonlinearity]] would be)
        raise ShimmyInputError(f"params '{source}': [{stray[0]}]: not read beside [state_space]; a state-space gear "
                               f"file holds [state_space] and its [[nonlinearity]] entries only")
    if not isinstance(table, dict):
        raise ShimmyInputError(f"{where}: expected a table")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise ShimmyInputError(f"{where} {unknown[0]}: unknown field; expected {', '.join(sorted(_KEYS))}")
    states = _strings(table, "states", None, where)
    n = len(states)
    if n == 0 or len(set(states)) != n:
        raise ShimmyInputError(f"{where} states: expected distinct names, at least one")
    units = _strings(table, "units", n, where)
    row_units = _strings(table, "row_units", n, where)
    sf, su = zip(*[_si(u, f"{where} units[{k}]") for k, u in enumerate(units)])
    rf, ru = zip(*[_si(u, f"{where} row_units[{k}]") for k, u in enumerate(row_units)])
    speed_unit = table.get("speed_unit", "m/s")
    try:
        vf = float(ureg.Quantity(1.0, speed_unit).to("m/s").magnitude)
    except Exception:
        raise ShimmyInputError(f"{where} speed_unit: got {speed_unit!r}; expected a unit of speed such as 'm/s'") from None
    output = table.get("output")
    if output not in states:
        raise ShimmyInputError(f"{where} output: got {output!r}; expected one of the states ({', '.join(states)})")
    if su[states.index(output)] != "rad":  # the angle whose peak every answer reports, in rad
        raise ShimmyInputError(f"{where} output: '{output}' is in {units[states.index(output)] or 'no unit'}; "
                               f"expected an angle (a state in rad, deg, ...)")
    scale = np.array(rf)[:, None] / np.array(sf)[None, :]
    M = _matrix(table, "mass", n, where) * scale
    K0 = _matrix(table, "stiffness", n, where) * scale
    K1 = _matrix(table, "stiffness_per_speed", n, where) * scale / vf
    if not np.all(np.isfinite(M)) or np.linalg.cond(M) > 1e13:
        raise ShimmyInputError(f"{where} mass: the mass matrix is singular; every state needs a derivative")
    entries = _entries(doc.get("nonlinearity", []), states, su, ru, M, f"params '{source}':")
    src = _StateSpaceSource(source, tuple(states), tuple(su), tuple(ru), tuple(map(tuple, M)), tuple(map(tuple, K0)),
                            tuple(map(tuple, K1)), states.index(output), tuple(entries))
    return _build(src)


def _entries(items, states, su, ru, M, where):
    if not isinstance(items, list):
        raise ShimmyInputError(f"{where} nonlinearity: expected [[nonlinearity]] entries")
    n = len(states)
    out = []
    for k, e in enumerate(items):
        label = f"{where} nonlinearity '{e.get('name', k)}'" if isinstance(e, dict) else f"{where} nonlinearity {k}"
        if not isinstance(e, dict):
            raise ShimmyInputError(f"{label}: expected a table")
        name = e.get("name")
        if not isinstance(name, str) or not name:
            raise ShimmyInputError(f"{label} name: expected a name")
        if any(o.name == name for o in out):
            raise ShimmyInputError(f"{label} name: two entries are named '{name}'")
        kind = e.get("kind")
        cls = KINDS.get(kind)
        if cls is None:
            raise ShimmyInputError(f"{label} kind: got {kind!r}; expected one of {', '.join(KINDS)}")
        allowed = {"name", "kind", "state", "row"} | set(cls.fields) | ({"gated_by"} if cls is CoulombFriction else set())
        extra = sorted(set(e) - allowed)
        if extra:
            raise ShimmyInputError(f"{label} {extra[0]}: unknown field for a {kind}; expected {', '.join(sorted(allowed))}")
        state = e.get("state")
        if state not in states:
            raise ShimmyInputError(f"{label} state: unknown state {state!r}; expected one of {', '.join(states)}")
        j = states.index(state)
        row = e.get("row")
        if isinstance(row, bool) or not isinstance(row, int) or not 0 <= row < n:
            raise ShimmyInputError(f"{label} row: got {row!r}; expected a row index from 0 to {n - 1}")
        values = {}
        for f, (pr, ps) in cls.fields.items():
            if f not in e:
                raise ShimmyInputError(f"{label} {f}: missing")
            target = _unit_expr([(ru[row], pr), (su[j], ps)])
            q = quantity(e[f], f"{label} {f}")
            try:
                x = float(q.to(target).magnitude)
            except Exception:
                raise ShimmyInputError(
                    f"{label} {f}: got '{e[f]}' with dimension {q.dimensionality}; expected units of "
                    f"{ureg.Unit(target).dimensionality} (row '{ru[row] or 1}', state '{su[j] or 1}')"
                ) from None
            if not (np.isfinite(x) and x >= 0):
                raise ShimmyInputError(f"{label} {f}: got '{e[f]}'; expected a finite value of at least 0")
            values[f] = x
        if cls is CoulombFriction:
            free = [i for i in range(n) if i != j]
            aug = np.column_stack([M[:, free], -np.eye(n)[row]])
            if not np.any(M[:, j]) or np.linalg.cond(aug) > 1e13:
                raise ShimmyInputError(
                    f"{label} state: no row determines the rates of the other states once row {row} takes the "
                    f"friction on '{state}'; put the term in the row that sets the rate of '{state}'"
                )
            gate = e.get("gated_by")
            if gate is not None:
                g = next((o for o in out if o.name == gate), None)
                if g is None:
                    g = next((x for x in items if isinstance(x, dict) and x.get("name") == gate), None)
                    if g is None or g.get("kind") != FreeplaySpring.kind:
                        raise ShimmyInputError(f"{label} gated_by: got {gate!r}; expected the name of a freeplay_spring entry")
                elif not isinstance(g, FreeplaySpring):
                    raise ShimmyInputError(f"{label} gated_by: '{gate}' is a {g.kind}; expected a freeplay_spring entry")
            values["gated_by"] = gate
        out.append(cls(name, j, row, **values))
    # gates given before their spring was read: check the kind now
    for t in out:
        if isinstance(t, CoulombFriction) and t.gated_by is not None:
            g = next(o for o in out if o.name == t.gated_by)
            if not isinstance(g, FreeplaySpring):
                raise ShimmyInputError(f"{where} nonlinearity '{t.name}' gated_by: '{g.name}' is not a freeplay_spring")
    return out
