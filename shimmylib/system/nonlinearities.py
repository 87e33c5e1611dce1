"""The nonlinear terms of a shimmy system: each one small class that supplies its own physics.

A term adds a force to one row of ``M q' + K(V) q = sum of the terms`` and depends on one
state. Like python-control's ``DescribingFunctionNonlinearity``, each class supplies what
the generic methods need and nothing else:

* :meth:`Nonlinearity.force` -- its contribution to the right-hand side, vectorised over
  states ``Q`` of shape (N, n), returning (N, n);
* :attr:`Nonlinearity.surfaces` -- the affine surfaces ``c . q = d`` across which it
  switches or kinks (the multiple-scales quadrature splits its integral there);
* :meth:`Nonlinearity.engaged_stiffness` -- the stiffness the linear analysis counts for it
  (a freeplay spring taken as engaged, Eq. A26; zero for the others);
* for piecewise-affine terms, :attr:`modes` and :meth:`affine` (mode -> force ``-J q + b``),
  :meth:`mode_at` (the mode of a state) and, for Coulomb friction, the stick rule.

States and rows are zero-based indices; a :class:`~shimmylib.system.ShimmySystem` binds
each term to its number of states (and a gated friction term to its freeplay gate).
"""

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

__all__ = [
    "Nonlinearity",
    "FreeplaySpring",
    "CoulombFriction",
    "QuadraticDamper",
    "STUCK",
    "deadzone",
]

#: Mode of a Coulomb term whose state is held at zero by the friction (Filippov sticking).
STUCK = "stuck"


def deadzone(x, half_width):
    """x - clip(x, -h, h): zero inside the band |x| <= h, x -+ h outside (Eq. A12)."""
    return x - np.clip(x, -half_width, half_width)


def _unit(n, k):
    e = np.zeros(n)
    e[k] = 1.0
    return e


@dataclass(frozen=True)
class Nonlinearity:
    """Base class: a force on row ``row`` that depends on the state ``state``.

    Attributes
    ----------
    name : str
        The entry's name (unique within a system).
    state, row : int
        Zero-based indices of the state it depends on and of the equation it enters.
    n_states : int
        Number of states of the system (set when a system binds the term).
    """

    name: str
    state: int
    row: int

    #: File ``kind`` of the term.
    kind: ClassVar[str] = ""
    #: Which multiple-scales coefficient of Eq. (30) the term enters: "gamma" (Eq. 33,
    #: the Coulomb friction term F_j sgn(q_j)) or "delta" (Eq. 34, every other term).
    enters: ClassVar[str] = "delta"
    #: Piecewise affine (exact closed-form flow) or smooth (event-located integrator).
    piecewise_affine: ClassVar[bool] = True
    #: The physical fields, with the unit of each relative to the row and state units:
    #: name -> (row power, state power), e.g. a stiffness is row / state: (1, -1).
    fields: ClassVar[dict] = {}

    def bind(self, n_states, terms):
        """This term bound to a system of ``n_states`` states with the given terms."""
        return replace(self, n_states=n_states)

    def _out(self, Q):
        Q = np.asarray(Q, dtype=float)
        return Q, np.zeros(Q.shape[:-1] + (self.n_states,))

    def force(self, Q):
        """Contribution to the right-hand side at states ``Q`` (..., n) -> (..., n)."""
        raise NotImplementedError

    @property
    def surfaces(self):
        """Tuple of (c, d): the affine surfaces c . q = d where the term switches or kinks."""
        return ((_unit(self.n_states, self.state), 0.0),)

    def engaged_stiffness(self):
        """(n, n) stiffness counted by the linear analysis (zero unless overridden)."""
        return np.zeros((self.n_states, self.n_states))

    def linear_residual_force(self, Q):
        """force(Q) + engaged_stiffness() q: the term about the linear analysis' stiffness."""
        return self.force(Q)

    def field_values(self):
        """{field: SI value} of the term's physical fields."""
        return {f: float(getattr(self, f)) for f in self.fields}


@dataclass(frozen=True)
class FreeplaySpring(Nonlinearity):
    """A spring with freeplay: adds ``-k * deadzone(q_state, half_width)`` to its row (Eqs. 3, A12).

    Inside the band ``|q| < half_width`` it carries nothing; outside, it acts with its full
    stiffness ``k``. The linear analysis takes it as engaged (Eq. A26, k1 = k2 + k_theta).

    Attributes
    ----------
    stiffness : float
        k (row unit / state unit).
    half_width : float
        The half band (state unit).
    """

    stiffness: float = 0.0
    half_width: float = 0.0
    n_states: int = 0

    kind: ClassVar[str] = "freeplay_spring"
    enters: ClassVar[str] = "delta"
    fields: ClassVar[dict] = {"stiffness": (1, -1), "half_width": (0, 1)}
    #: Regions: -1 below the band, 0 inside, +1 above.
    modes: ClassVar[tuple] = (-1, 0, 1)

    def force(self, Q):
        Q, out = self._out(Q)
        out[..., self.row] = -self.stiffness * deadzone(Q[..., self.state], self.half_width)
        return out

    def linear_residual_force(self, Q):
        """+k clip(q, -h, h): the term about the engaged spring (Eqs. 77, A22, A27)."""
        Q, out = self._out(Q)
        out[..., self.row] = self.stiffness * np.clip(Q[..., self.state], -self.half_width, self.half_width)
        return out

    @property
    def surfaces(self):
        e = _unit(self.n_states, self.state)
        return ((e, self.half_width), (e, -self.half_width))

    def engaged_stiffness(self):
        J = np.zeros((self.n_states, self.n_states))
        J[self.row, self.state] = self.stiffness
        return J

    def affine(self, mode):
        """(J, b) with the force ``-J q + b`` in region ``mode`` (Eqs. 100-102)."""
        n = self.n_states
        J = np.zeros((n, n))
        b = np.zeros(n)
        if mode:
            J[self.row, self.state] = self.stiffness
            b[self.row] = self.stiffness * self.half_width * mode
        return J, b

    def region(self, x, direction, tol):
        """Region of the value ``x`` of the state; on an edge (within ``tol``) the side it moves to."""
        h = self.half_width
        if x > h + tol:
            return 1
        if x < -h - tol:
            return -1
        if abs(x - h) <= tol:
            return 1 if direction > 0 else 0
        if abs(x + h) <= tol:
            return -1 if direction < 0 else 0
        return 0


@dataclass(frozen=True)
class CoulombFriction(Nonlinearity):
    """Coulomb friction: adds ``-level * sgn(q_state)`` to its row, with sticking (Eqs. 2, 56, A17).

    ``sgn(0) = 0`` as printed; the exact flow resolves q_state = 0 by Filippov's convention
    (:meth:`sticks`). ``gated_by`` names a :class:`FreeplaySpring`: the friction is off inside
    that spring's band (Eq. 99, the torque links unloaded).

    Attributes
    ----------
    level : float
        The friction force or moment (row unit).
    gated_by : str or None
    gate : tuple
        (state, half_width) of the gate, set when a system binds the term.
    """

    level: float = 0.0
    gated_by: str = None
    n_states: int = 0
    gate: tuple = ()

    kind: ClassVar[str] = "coulomb"
    enters: ClassVar[str] = "gamma"
    fields: ClassVar[dict] = {"level": (1, 0)}
    #: Sliding with sgn = +1 or -1, off (gated), or stuck.
    modes: ClassVar[tuple] = (1, -1, 0, STUCK)

    def bind(self, n_states, terms):
        gate = ()
        if self.gated_by is not None:
            g = next(t for t in terms if t.name == self.gated_by)
            gate = (g.state, g.half_width)
        return replace(self, n_states=n_states, gate=gate)

    def active(self, Q):
        """False inside the gate's band (Eq. 99), else True; vectorised."""
        Q = np.asarray(Q, dtype=float)
        if not self.gate:
            return np.ones(Q.shape[:-1], dtype=bool)
        return np.abs(Q[..., self.gate[0]]) >= self.gate[1]

    def force(self, Q):
        Q, out = self._out(Q)
        out[..., self.row] = -self.level * (np.sign(Q[..., self.state]) * self.active(Q))
        return out

    @property
    def surfaces(self):
        s = [(_unit(self.n_states, self.state), 0.0)]
        if self.gate:
            e = _unit(self.n_states, self.gate[0])
            s += [(e, self.gate[1]), (e, -self.gate[1])]
        return tuple(s)

    def affine(self, mode):
        """(0, b) with the force ``b = -level sgn`` while sliding (Eq. 57); zero when off or stuck."""
        n = self.n_states
        b = np.zeros(n)
        if mode in (1, -1):
            b[self.row] = -self.level * mode
        return np.zeros((n, n)), b

    def sticks(self, static_force):
        """Filippov: the friction holds the state at 0 while |static force| <= level."""
        return abs(static_force) <= self.level

    def slip_mode(self, static_force):
        """Sliding mode the state leaves 0 in: the sign of the static force (|T| > level)."""
        return 1 if static_force > 0 else -1


@dataclass(frozen=True)
class QuadraticDamper(Nonlinearity):
    """An orifice (quadratic) damper: adds ``-c * q_state * |q_state|`` to its row.

    Smooth (C1): the exact numerics integrate it with the event-located DOP853 integrator.

    Attributes
    ----------
    coefficient : float
        c (row unit / state unit**2).
    """

    coefficient: float = 0.0
    n_states: int = 0

    kind: ClassVar[str] = "quadratic_damper"
    enters: ClassVar[str] = "delta"
    piecewise_affine: ClassVar[bool] = False
    fields: ClassVar[dict] = {"coefficient": (1, -2)}

    def force(self, Q):
        Q, out = self._out(Q)
        x = Q[..., self.state]
        out[..., self.row] = -self.coefficient * x * np.abs(x)
        return out

    #: No switching: one mode, with no affine part (the force is smooth, the flow adds it).
    modes: ClassVar[tuple] = (0,)

    def affine(self, mode):
        """(0, 0): the damper has no affine part (its smooth force is added by the smooth flow)."""
        return np.zeros((self.n_states, self.n_states)), np.zeros(self.n_states)

    def jacobian_row(self, q):
        """d force[row] / d q: -2 c |q_state| e_state."""
        g = np.zeros(self.n_states)
        g[self.state] = -2.0 * self.coefficient * abs(q[self.state])
        return g


#: File kinds -> classes.
KINDS = {cls.kind: cls for cls in (FreeplaySpring, CoulombFriction, QuadraticDamper)}
