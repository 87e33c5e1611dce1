"""The one system object every method reads: ``M q' + (K0 + V K1) q = sum of nonlinear terms``.

All values are SI floats (each state in the SI unit of its dimension, each row likewise);
pint lives at the edges (:meth:`ShimmySystem.with_parameter` accepts Quantities and
strings, gear files are converted on reading).
"""

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ShimmyInputError
from .nonlinearities import CoulombFriction, FreeplaySpring

__all__ = ["ShimmySystem", "as_system"]

#: Aliases of :meth:`ShimmySystem.with_parameter` for the single entry of a kind.
ALIASES = {"coulomb_friction": (CoulombFriction, "level"), "freeplay": (FreeplaySpring, "half_width")}


def _matrix(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ShimmySystem:
    """A linear gear with named states and a tuple of nonlinear terms.

    Parameters
    ----------
    states : tuple of str
        Names of the states q.
    state_units : tuple of str
        SI unit of each state (``"rad"``, ``"m"``, ``"rad/s"``).
    mass, stiffness, stiffness_per_speed : array_like, (n, n)
        M, K0, K1 (SI): ``M q' + (K0 + V K1) q = sum of the terms``. A freeplay spring's
        stiffness is not in K0 (it is a term; the linear analysis adds it, engaged).
    nonlinearities : tuple of Nonlinearity
    output : int
        Index of the angle whose peak is reported (the amplitude).
    row_units : tuple of str
        SI unit of each row (for the units of term fields).
    source : object, optional
        Where named gear parameters come from: an object with ``parameters()`` (name ->
        SI float), ``units()`` (name -> SI unit) and ``rebuild(system, name, value)``
        (the Appendix A gear, :mod:`shimmylib.system.appendix_a`).
    name : str
    """

    states: tuple
    state_units: tuple
    mass: np.ndarray
    stiffness: np.ndarray
    stiffness_per_speed: np.ndarray
    nonlinearities: tuple = ()
    output: int = 0
    row_units: tuple = ()
    source: object = None
    name: str = ""
    _key: tuple = field(default=(), repr=False)

    def __post_init__(self):
        n = len(self.states)
        set_ = object.__setattr__
        for f in ("mass", "stiffness", "stiffness_per_speed"):
            set_(self, f, _matrix(getattr(self, f)))
        terms = tuple(self.nonlinearities)
        names = [t.name for t in terms]
        if len(set(names)) != len(names):
            raise ShimmyInputError(f"nonlinearity: two entries are named the same ({', '.join(names)})")
        set_(self, "nonlinearities", tuple(t.bind(n, terms) for t in terms))
        set_(self, "states", tuple(self.states))
        set_(self, "state_units", tuple(self.state_units))
        set_(self, "row_units", tuple(self.row_units))
        set_(self, "_key", (self.states, self.state_units, self.mass.tobytes(), self.stiffness.tobytes(),
                            self.stiffness_per_speed.tobytes(), self.nonlinearities, self.output, self.source))
        set_(self, "_hash", hash(self._key))

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return isinstance(other, ShimmySystem) and self._key == other._key

    # ---- the linear part ---------------------------------------------------------------
    @property
    def n_states(self):
        return len(self.states)

    def mass_matrix(self):
        """M."""
        return np.array(self.mass)

    def stiffness_matrix(self, speed):
        """K(V) = K0 + V K1, the linear part of the equations (freeplay springs not in it)."""
        return self.stiffness + float(speed) * self.stiffness_per_speed

    def stiffness_derivative(self, speed=None):
        """dK/dV = K1; K^(1) of Eq. (59) is this times V_1 (``speed`` unused: K is affine in V)."""
        return np.array(self.stiffness_per_speed)

    def engaged_stiffness(self):
        """Sum of the stiffness the terms add when taken as engaged (freeplay springs, Eq. A26)."""
        J = np.zeros((self.n_states, self.n_states))
        for t in self.nonlinearities:
            J = J + t.engaged_stiffness()
        return J

    def linear_stiffness_matrix(self, speed):
        """The stiffness of the linear analysis: K(V) with every freeplay spring engaged (Eq. A29)."""
        K = self.stiffness_matrix(speed)
        for t in self.nonlinearities:
            if isinstance(t, FreeplaySpring):
                K = K + t.engaged_stiffness()
        return K

    def state_matrix(self, speed):
        """A(V) = -M^-1 K_lin(V): the linear system q' = A q of the linear analysis (Eq. 15)."""
        return -np.linalg.solve(self.mass, self.linear_stiffness_matrix(speed))

    # ---- the nonlinear terms -----------------------------------------------------------
    def _sum(self, method, Q):
        Q = np.asarray(Q, dtype=float)
        out = np.zeros(Q.shape)
        for t in self.nonlinearities:
            out = out + getattr(t, method)(Q)
        return out

    def nonlinear_force(self, Q):
        """Sum of the terms' forces at states Q, (..., n) -> (..., n) (right-hand side)."""
        return self._sum("force", Q)

    def linear_residual_force(self, Q):
        """The terms about the linear analysis' stiffness: pairs with :meth:`linear_stiffness_matrix`."""
        return self._sum("linear_residual_force", Q)

    def switching_surfaces(self):
        """Every term's surfaces c . q = d, each once, in the order of the terms."""
        out = []
        for t in self.nonlinearities:
            for c, d in t.surfaces:
                if not any(np.array_equal(c, c2) and d == d2 for c2, d2 in out):
                    out.append((c, d))
        return out

    def terms_of(self, cls):
        return tuple(t for t in self.nonlinearities if isinstance(t, cls))

    @property
    def has_freeplay(self):
        return bool(self.terms_of(FreeplaySpring))

    @property
    def has_friction(self):
        return bool(self.terms_of(CoulombFriction))

    @property
    def nonlinear(self):
        """A summary as :class:`~shimmylib.parameters.Nonlinearities`: the level of the one Coulomb term
        and the half width of the one freeplay spring (0 without; the largest if several)."""
        from ..parameters import Nonlinearities

        cf = self.terms_of(CoulombFriction)
        fp = self.terms_of(FreeplaySpring)
        return Nonlinearities(max((t.level for t in cf), default=0.0), max((t.half_width for t in fp), default=0.0),
                              friction_gated_by_freeplay=any(t.gated_by is not None for t in cf) or not cf)

    @property
    def piecewise_affine(self):
        return all(t.piecewise_affine for t in self.nonlinearities)

    def term(self, name):
        for t in self.nonlinearities:
            if t.name == name:
                return t
        raise ShimmyInputError(
            f"parameter: no nonlinearity named '{name}'; the entries are "
            f"{', '.join(t.name for t in self.nonlinearities) or 'none'}"
        )

    # ---- named parameters --------------------------------------------------------------
    def _single(self, alias):
        cls, f = ALIASES[alias]
        found = self.terms_of(cls)
        if len(found) != 1:
            kind = cls.kind
            names = ", ".join(t.name for t in found) or "none"
            raise ShimmyInputError(
                f"{alias}: the system has {len(found)} {kind} entries ({names}); name one as '<entry>.{f}'"
            )
        return found[0], f

    @property
    def parameters(self):
        """{name: SI float} of every named parameter (gear fields, aliases, ``entry.field``)."""
        out = dict(self.source.parameters()) if self.source is not None else {}
        for t in self.nonlinearities:
            for f, v in t.field_values().items():
                out[f"{t.name}.{f}"] = v
        for alias, (cls, f) in ALIASES.items():
            if alias not in out and len(self.terms_of(cls)) == 1:
                out[alias] = float(getattr(self.terms_of(cls)[0], f))
        return out

    def _term_field(self, name):
        """(term, field) of an alias or of ``<entry>.<field>``."""
        if name in ALIASES:
            return self._single(name)
        if "." not in name:
            raise ShimmyInputError(f"name: got {name!r}; expected one of {', '.join(self.parameters)}")
        entry, _, f = name.partition(".")
        t = self.term(entry)
        if f not in t.fields:
            raise ShimmyInputError(f"{name}: '{entry}' has no field '{f}'; expected one of {', '.join(t.fields)}")
        return t, f

    def parameter_si(self, name, value):
        """The SI float of a value (a number, taken as SI, or a pint string or Quantity) of a named
        parameter; a unit of another dimension is one line naming it."""
        if isinstance(value, (int, float, np.floating)) and not isinstance(value, bool):
            return float(value)
        from ..units import Q_, quantity

        q = quantity(value, name)
        unit = self.parameter_unit(name)
        try:
            return float(q.to(unit).magnitude)
        except Exception:
            raise ShimmyInputError(f"{name}: got '{value}'; expected a quantity in units of "
                                   f"{format(Q_(1.0, unit).units, '~C')}") from None

    def parameter_unit(self, name):
        """The SI unit of a named parameter (for pint input)."""
        if self.source is not None and name in self.source.units():
            return self.source.units()[name]
        t, f = self._term_field(name)
        p_row, p_state = t.fields[f]
        ru = self.row_units[t.row] if self.row_units else "1"
        su = self.state_units[t.state]
        return f"({ru})**{p_row}*({su})**{p_state}"

    def with_parameter(self, name, value, *, validate=True):
        """A copy with the named parameter set to ``value`` (SI float, pint Quantity or string).

        The one place a named parameter is changed: :func:`shimmylib.api.with_parameter`,
        :meth:`shimmylib.model.ShimmyModel.with_parameter` and the maps'
        :func:`shimmylib.maps.curves.with_parameter` call this.

        Names: the gear's own (e.g. ``torsional_damping`` for the Appendix A gear),
        ``coulomb_friction`` and ``freeplay`` (the single Coulomb / freeplay entry), and
        ``<entry>.<field>`` for any nonlinearity.

        ``validate=False`` (SI floats only) skips the range checks of the gear's fields and
        clips a term's field at 0: finite differences just past a bound such as zero damping,
        inside the numerics only.
        """
        value = self.parameter_si(name, value)
        if not np.isfinite(value):
            raise ShimmyInputError(f"{name}: got {value!r}; expected a finite value")
        if self.source is not None and name in self.source.units():
            return self.source.rebuild(self, name, value) if validate else self.source.rebuild(
                self, name, value, validate=False)
        t, f = self._term_field(name)
        if not validate:
            value = max(value, 0.0)
        if value < 0:
            raise ShimmyInputError(f"{name}: got {value!r}; expected a value of at least 0")
        terms = tuple(replace(x, **{f: value}) if x.name == t.name else x for x in self.nonlinearities)
        return self.with_nonlinearities(terms)

    def with_nonlinearities(self, terms):
        """The same linear gear with other terms."""
        return replace(self, nonlinearities=tuple(terms), _key=())

    def index(self, state):
        """Index of a state given by name or index."""
        if isinstance(state, str):
            if state not in self.states:
                raise ShimmyInputError(f"state: unknown state '{state}'; expected one of {', '.join(self.states)}")
            return self.states.index(state)
        return int(state)


def as_system(obj):
    """The :class:`ShimmySystem` of ``obj`` (a system, or an object with a ``system`` attribute)."""
    if isinstance(obj, ShimmySystem):
        return obj
    sys_ = getattr(obj, "system", None)
    if isinstance(sys_, ShimmySystem):
        return sys_
    return obj  # a duck-typed linear system (mass_matrix, stiffness_matrix, stiffness_derivative)
