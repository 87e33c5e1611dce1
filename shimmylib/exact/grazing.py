"""Grazing and sticking events of exact limit cycles: located exactly, continued in a second
parameter, and the branch switching past them (issue 9, item 4).

Two events end a branch of the nonsmooth gear's cycles:

* **grazing**: an extremum of the output angle touches a freeplay band edge, ``theta = +-theta_fp``
  with ``theta_dot = 0`` (the orbit is tangent to the band's surface). The friction of
  Eq. (99) switches on and off at the edge, so the vector field jumps there, the saltation
  matrix ``I + (f+ - f-) n^T / (n^T f-)`` grows like ``1 / theta_dot`` at the crossing and
  the shooting map of :mod:`shimmylib.exact.section` is singular at the grazing itself;
* **sticking**: a zero of ``theta_dot`` outside the band reaches a state where the friction
  can hold, ``|T| = C_cf`` for the static force ``T`` of :mod:`shimmylib.exact.flow`.

Both are located on an :class:`EventChain`: the cycle written as its fixed sequence of affine
pieces (the modes of :class:`~shimmylib.exact.flow.PiecewiseAffineFlow`) from the section
``output = 0`` (upwards), each piece's duration an unknown, each piece ending on its event's
surface (a band edge ``q_s = +-theta_fp``, a friction state ``q_s = 0``, the exit surface
``T = +-level`` of a stuck term, an extremum of the output), the period closed (``phi(q0) = -+ q0``
for the half / full period), and one more condition: the rate across the grazed edge is zero
(``f(q_e)_s = 0``, the tangency), or the static force at the sticking reversal is at the level
(``|T(q_e)| = level``). Every piece is the closed form of its mode, so the chain is regular
where the shooting map is not (the grazed edge is an end of a piece, not a crossing inside
one): Newton on it, with the speed as the extra unknown, gives the event speed to rounding;
with a second parameter free it is a curve, continued by pseudo-arclength
(:func:`event_curve`; the curves of kind ``"grazing"`` / ``"sticking"`` of the maps).

A chain solution is admitted only if it is an orbit of the flow: every duration positive and no
surface crossed inside a piece (:meth:`EventChain.admissible`, the flow's own event search).
A piece may vanish at the event (a stick landing on the band edge: the sliding piece from it to
the band entry, of duration ~ sqrt(V_event - V)); its end condition is then quadratic in its
duration and the chain singular there, so Newton stalls. :func:`locate_event` removes such
pieces (:meth:`EventChain.without`) and solves the regular chain that is left.

Past an event the cycle of the branch is gone. :func:`continue_past` looks for the cycles that
exist just beyond it (shooting from the event cycle, and the full scan of
:func:`~shimmylib.exact.shooting.limit_cycles`), continues each onward and repeats at their
events: the stick-slip branches beyond a grazing (Fig. 3: the symmetric branch grazes at
V/V0 = 0.7711, below it a stable asymmetric stick-slip cycle continues).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..cycles import LimitCycle
from ..errors import ShimmyInputError
from ..system.nonlinearities import FreeplaySpring
from ..system.system import as_system
from .flow import BAND_ENTRY, BAND_EXIT, EXTREMUM, REVERSAL, STICK, UNSTICK, PiecewiseAffineFlow
from .section import make_flow
from .simulation import ConvergenceError
from .tolerances import SYMMETRIC_RTOL

__all__ = ["GRAZING", "STICKING", "EVENT_KINDS", "BranchEvent", "EventChain", "locate_event", "branch_end_event",
           "event_margins", "interior_events",
           "cycles_past", "continue_past", "event_curve", "EventCurvePoint"]

GRAZING, STICKING = "grazing", "sticking"
#: The event kinds (the curve kinds of the maps).
EVENT_KINDS = (GRAZING, STICKING)
#: Residual (scaled, max norm) of a solved chain.
CHAIN_TOL = 1e-12
#: A piece whose duration falls below this fraction of the period (and 5 % of its value on the
#: start cycle) while Newton stalls is one that vanishes at the event (:meth:`EventChain.without`);
#: such a duration goes like sqrt(V - V_event), so the best iterate of a stalled Newton has it
#: at ~1e-4 (the Fig. 3 stick-slip grazing: 1.3e-4 of the period, from 1.2e-2).
VANISH_REL = 1e-3


@dataclass(frozen=True)
class BranchEvent:
    """A grazing or sticking event of a branch of cycles, located on its event chain.

    Attributes
    ----------
    kind : str
        :data:`GRAZING` or :data:`STICKING`.
    speed : float
        Ground speed at the event, m/s.
    amplitude, omega : float
        Peak output (rad) and angular frequency (rad/s) of the cycle at the event.
    value : float
        The second parameter's value (SI) where the event belongs to a two-parameter curve, else NaN.
    term : str
        The freeplay (grazing) or friction (sticking) entry involved.
    exact : bool
        Located on the event chain to :data:`CHAIN_TOL`; False: the branch's last point (``how`` says why).
    how : str
    cycle : LimitCycle
        The cycle at the event (its section state).
    """

    kind: str
    speed: float
    amplitude: float
    omega: float
    value: float = float("nan")
    term: str = ""
    exact: bool = True
    how: str = ""
    cycle: LimitCycle = None

    def as_dict(self, reference_speed):
        return {"kind": self.kind, "speed_ratio": self.speed / reference_speed, "speed_m_s": self.speed,
                "amplitude_rad": self.amplitude, "frequency_hz": self.omega / (2 * math.pi), "term": self.term,
                "exact": self.exact, "how": self.how}


@dataclass(frozen=True)
class EventCurvePoint:
    """One solved chain: speed (m/s), parameter value (SI), the cycle's amplitude and frequency, unknowns."""

    speed: float
    value: float
    amplitude: float
    omega: float
    z: tuple


def _sign(x):
    return 1.0 if x > 0 else -1.0


class EventChain:
    """A cycle as its sequence of affine pieces between events, with one event held at grazing or sticking.

    Parameters
    ----------
    system : ShimmySystem or ShimmyModel
        A piecewise-affine gear.
    speed : float
        m/s, the speed of ``cycle``.
    cycle : LimitCycle
        A cycle near the event (its ``state`` on the section output = 0 upwards, its period).
    kind : {"grazing", "sticking"}
    parameter : str, optional
        A second named parameter (:meth:`ShimmySystem.with_parameter`) left free along with the
        speed (:func:`event_curve`); None: the speed alone is the extra unknown.
    rank : int
        Which candidate event is held at the condition (0: the one nearest to it).

    Notes
    -----
    Unknowns (scaled) ``z = (q0 others / ys, durations / tau, V / V_ref[, p / p_ref])``;
    conditions: each piece but the last ends on its surface, the period closes, the event
    condition (module docstring). ``z`` has one more entry than conditions when ``parameter`` is set.
    """

    def __init__(self, system, speed, cycle, kind, *, parameter=None, half=None, rank=0):
        if kind not in EVENT_KINDS:
            raise ShimmyInputError(f"kind: got {kind!r}; expected one of {', '.join(EVENT_KINDS)}")
        self.system = as_system(system)
        self.kind = kind
        self.rank = rank
        self.parameter = parameter
        self.p_ref = 1.0
        if parameter is not None:
            if parameter not in self.system.parameters:
                self.system.with_parameter(parameter, 1.0)  # names the parameter in its error
            self.p_ref = abs(float(self.system.parameters[parameter])) or 1.0
        self.v_ref = float(speed)
        self._flows = {}
        flow = self.flow(1.0, 1.0)
        if not isinstance(flow, PiecewiseAffineFlow):
            raise ShimmyInputError("method: grazing and sticking events are located for piecewise-affine gears only")
        self.n = n = self.system.n_states
        self.out = self.system.output
        self.others = [k for k in range(n) if k != self.out]
        q0 = np.array(cycle.state, dtype=float)
        T = 2 * math.pi / cycle.omega
        if half is None:
            r = flow.propagate(q0, T / 2, record=False)
            size = np.max(np.abs(q0)) or 1.0
            half = bool(np.max(np.abs(r.q + q0)) / size < SYMMETRIC_RTOL)
        self.half = half
        tau = T / 2 if half else T
        res = flow.propagate(q0, tau, record=True)
        segs, events = res.segments, list(res.events)
        if len(events) == len(segs):
            events = events[:-1]  # an event at the section time itself
        if len(events) != len(segs) - 1:
            raise ConvergenceError("event chain: the recorded pieces and events do not match")
        self.modes = [s[1] for s in segs]
        starts = [s[0] for s in segs] + [tau]
        self.K = len(self.modes)
        durations = np.diff(starts)
        states = np.array([s[2] for s in segs])
        self.ys = np.max(np.abs(states), axis=0)
        self.ys[self.ys == 0] = 1.0
        self.tau_ref = tau
        self.omega = 2 * math.pi / T
        self.surfaces = [self._surface(flow, self.modes[k], e) for k, e in enumerate(events)]
        self.event_index, self.term = self._special(flow, events)
        self.z0 = np.concatenate([q0[self.others] / self.ys[self.others], durations / tau, [1.0]]
                                 + ([[1.0]] if parameter is not None else []))

    # ---- the flow at (V, p) ------------------------------------------------------------
    def system_at(self, pz):
        if self.parameter is None:
            return self.system
        return self.system.with_parameter(self.parameter, pz * self.p_ref)

    def flow(self, vz, pz):
        key = (float(vz), float(pz))
        f = self._flows.get(key)
        if f is None:
            if len(self._flows) > 64:
                self._flows.clear()
            f = self._flows[key] = make_flow(self.system_at(pz), vz * self.v_ref)
            f._names = {t.name: j for j, t in enumerate(f.terms)}
        return f

    # ---- surfaces -----------------------------------------------------------------------
    def _surface(self, flow, mode, e):
        names = {t.name: j for j, t in enumerate(flow.terms)}
        if e.kind in (BAND_EXIT, BAND_ENTRY):
            t = flow.terms[names[e.term]]
            return ("edge", t.state, e.term, _sign(e.state[t.state]))
        if e.kind in (REVERSAL, STICK):
            t = flow.terms[names[e.term]]
            return ("zero", t.state, e.term, 0.0)
        if e.kind == UNSTICK:
            i = names[e.term]
            m = list(mode)
            return ("unstick", i, e.term, _sign(flow.static_force(tuple(m), i, e.state)))
        if e.kind == EXTREMUM:
            return ("peak", self.out, None, 0.0)
        raise ConvergenceError(f"event chain: a {e.kind} event inside the cycle (a tangency of its own)")

    def _g(self, flow, surf, mode, q):
        """The surface function of ``surf`` at q (zero on it), scaled."""
        tag, k, name, sign = surf
        if tag == "edge":
            hw = flow.terms[flow._names[name]].half_width
            return (q[k] - sign * hw) / self.ys[k]
        if tag == "zero":
            return q[k] / self.ys[k]
        if tag == "peak":
            return flow.field(mode, q)[k] / (self.ys[k] * self.omega)
        level = flow.terms[flow._names[name]].level
        return (flow.static_force(mode, flow._names[name], q) - sign * level) / max(level, 1e-300)

    def _special(self, flow, events):
        """The event held at the condition: of the candidates (an edge crossing: its rate; an
        extremum of the output: its distance from the edge; a reversal: its stick margin), the
        ``rank``-th nearest to the condition (0: the nearest)."""
        cands = []
        edges = {t.state: t for t in flow.terms if isinstance(t, FreeplaySpring)}
        for k, e in enumerate(events):
            if self.kind == GRAZING and e.kind in (BAND_EXIT, BAND_ENTRY):
                s = self.surfaces[k][1]
                m = abs(flow.field(self.modes[k], e.state)[s]) / (self.ys[s] * self.omega)
            elif self.kind == GRAZING and e.peak and self.out in edges and self.surfaces[k][0] in ("zero", "peak"):
                t = edges[self.out]  # an extremum of the output (a reversal, a stick) on the band edge
                m = abs(abs(e.state[self.out]) - t.half_width) / t.half_width
                e = type(e)(e.time, e.state, e.kind, t.name, e.peak)
            elif self.kind == STICKING and e.kind == REVERSAL:
                i = flow._names[e.term]
                lvl = flow.terms[i].level
                m = (abs(flow.static_force(self.modes[k], i, e.state)) - lvl) / lvl
            else:
                continue
            cands.append((m, k, e.term))
        cands.sort(key=lambda c: c[0])
        if len(cands) <= self.rank:
            raise ConvergenceError(f"event chain: the cycle has no event {self.rank + 1} that can turn into {self.kind}")
        return cands[self.rank][1], cands[self.rank][2]

    def _condition(self, flow, mode, q):
        k = self.event_index
        if self.kind == GRAZING and self.surfaces[k][0] in ("zero", "peak"):  # the extremum at the edge
            hw = flow.terms[flow._names[self.term]].half_width
            return (abs(q[self.out]) - hw) / self.ys[self.out]
        if self.kind == GRAZING:
            s = self.surfaces[k][1]
            return flow.field(mode, q)[s] / (self.ys[s] * self.omega)  # the rate across the edge
        i = flow._names[self.term]
        lvl = flow.terms[i].level
        T = flow.static_force(mode, i, q)
        return (abs(T) - lvl) / lvl

    # ---- residual ---------------------------------------------------------------------
    def unpack(self, z):
        nq = self.n - 1
        q0 = np.zeros(self.n)
        q0[self.others] = z[:nq] * self.ys[self.others]
        d = z[nq:nq + self.K] * self.tau_ref
        vz = z[nq + self.K]
        pz = z[nq + self.K + 1] if self.parameter is not None else 1.0
        return q0, d, vz, pz

    def pieces(self, z):
        """(flow, [start state of each piece], end state) of z."""
        q0, d, vz, pz = self.unpack(z)
        flow = self.flow(vz, pz)
        q = q0
        starts = []
        for k, mode in enumerate(self.modes):
            starts.append(q)
            q = flow.state_in_mode(mode, q, d[k])
        return flow, starts, q

    def residual(self, z):
        q0, d, vz, pz = self.unpack(z)
        flow, starts, q_end = self.pieces(z)
        F = []
        for k, surf in enumerate(self.surfaces):
            qk = starts[k + 1]
            F.append(self._g(flow, surf, self.modes[k], qk))
            if k == self.event_index:
                cond = self._condition(flow, self.modes[k], qk)
        F.extend((q_end + (q0 if self.half else -q0)) / self.ys)
        F.append(cond)
        return np.array(F)

    def jacobian(self, z, F0=None, h=1e-7):
        if F0 is None:
            F0 = self.residual(z)
        J = np.empty((len(F0), len(z)))
        for j in range(len(z)):
            step = h * max(abs(z[j]), 1e-3)
            zj = z.copy()
            zj[j] += step
            J[:, j] = (self.residual(zj) - F0) / step
        return J

    def solve(self, z=None, fixed=None, row=None, z_pred=None, tol=CHAIN_TOL, max_iter=30):
        """Newton on the chain (with the parameter held, or on the hyperplane ``row . (z - z_pred) = 0``).

        Returns the solved z; raises ConvergenceError.
        """
        z = np.array(self.z0 if z is None else z, dtype=float)
        nq = self.n - 1
        extra = None
        if self.parameter is not None:
            if row is None:
                row = np.eye(len(z))[len(z) - 1 if fixed is None else fixed]
                z_pred = z.copy()
            extra = row
        last = math.inf
        self.z_best = z.copy()
        for _ in range(max_iter):
            F = self.residual(z)
            E = F if extra is None else np.append(F, extra @ (z - z_pred))
            norm = float(np.max(np.abs(E)))
            if norm <= tol:
                self.z_best = z
                return z
            if norm > 1e3 * last and last < 1e-3:
                break
            if norm < last:
                self.z_best = z.copy()
            last = min(last, norm)
            J = self.jacobian(z, F)
            A = J if extra is None else np.vstack([J, extra])
            try:
                dz = np.linalg.solve(A, -E)
            except np.linalg.LinAlgError:
                break
            big = np.max(np.abs(dz))
            if big > 0.2:
                dz *= 0.2 / big
            z = z + dz
            if np.any(z[nq:nq + self.K] < 0) or z[nq + self.K] <= 0:
                break
        raise ConvergenceError(f"event chain: Newton did not converge to the {self.kind} (residual {last:.3g})")

    def vanishing(self, z, rel=VANISH_REL):
        """The pieces of z whose duration has shrunk to below ``rel`` of the period and 5 % of its
        duration on the start cycle (the pieces that vanish at the event), last first."""
        nq = self.n - 1
        d, d0 = z[nq:nq + self.K], self.z0[nq:nq + self.K]
        return [k for k in range(self.K - 2, -1, -1) if k != self.event_index and 0 < d0[k]
                and abs(d[k]) < rel and abs(d[k]) < 0.05 * d0[k]]

    def without(self, k, z):
        """The chain with piece k (of vanishing duration at the event) removed, and z without it.

        At the event the piece shrinks to a point: its start (the end of piece k - 1, on surface
        k - 1) is on its end surface too, so surface k is met there as well and its condition
        goes with the piece. The piece's end condition is quadratic in its duration near zero
        (the orbit leaves a surface with zero rate across the next one: a stick at the band edge
        and the band entry after it), so the full chain is singular at the event (Newton converges
        only linearly, cond(J) doubling each step, until the Jacobian is noise); the chain
        without the piece is regular there.
        """
        if not 0 <= k < self.K - 1 or k == self.event_index:
            raise ValueError(f"event chain: piece {k} cannot be removed")
        new = copy.copy(self)
        new.modes = self.modes[:k] + self.modes[k + 1:]
        new.surfaces = self.surfaces[:k] + self.surfaces[k + 1:]
        new.K = self.K - 1
        new.event_index = self.event_index - (1 if k < self.event_index else 0)
        nq = self.n - 1
        new.z0 = np.delete(self.z0, nq + k)
        new.dropped = getattr(self, "dropped", ()) + (k,)
        return new, np.delete(np.asarray(z, dtype=float), nq + k)

    def admissible(self, z):
        """Whether z is an orbit of the flow: durations positive, no surface crossed inside a piece."""
        _, d, _, _ = self.unpack(z)
        if np.any(d <= 0):
            self.why = f"piece {int(np.argmin(d))} of {self.K} shrinks to nothing"
            return False
        flow, starts, _ = self.pieces(z)
        for k, mode in enumerate(self.modes):
            md = flow.mode_data(mode)
            eps = 1e-4 * d[k]
            q = flow.state_in_mode(mode, starts[k], eps)
            ev = flow.next_event(md, q, d[k] - 2 * eps, False)
            if ev is not None:
                self.why = f"piece {k} of {self.K} meets {ev[1].tags[0][0]} surface inside"
                return False
        return True

    def cycle(self, z):
        """The LimitCycle of z (stability is not defined at the event: reported from the chain's pieces)."""
        q0, d, vz, pz = self.unpack(z)
        flow, starts, _ = self.pieces(z)
        peaks = [abs(q[self.out]) for q in starts[1:]]
        # the output's extrema: the ends of the pieces ending on a zero of its rate, or the grazed edge
        amp = 0.0
        for k, surf in enumerate(self.surfaces):
            if surf[0] in ("zero", "peak") or (k == self.event_index and self.kind == GRAZING):
                amp = max(amp, peaks[k])
        T = d.sum() * (2 if self.half else 1)
        return LimitCycle(speed=vz * self.v_ref, amplitude=float(amp or max(peaks)), omega=2 * math.pi / T,
                          stable=False, method="shooting", multipliers=(),
                          state=tuple(float(v) for v in q0))


def locate_event(system, cycle, kind, *, half=None):
    """The grazing or sticking speed of the branch through ``cycle`` (a cycle near the event).

    Parameters
    ----------
    system : ShimmySystem or ShimmyModel
    cycle : LimitCycle
        A shooting cycle near the event (e.g. a branch's last point).
    kind : {"grazing", "sticking"}

    Returns
    -------
    BranchEvent
        ``exact=True``; raises ConvergenceError if the chain does not converge or its solution
        is no orbit of the flow.
    """
    why, found = [], None
    for rank in range(3):  # the candidate events, nearest to the condition first
        try:
            chain = EventChain(system, cycle.speed, cycle, kind, half=half, rank=rank)
        except ConvergenceError as exc:
            why.append(str(exc))
            break
        try:
            z = chain.solve()
        except ConvergenceError as exc:
            why.append(str(exc))
            z = None
        if z is not None and chain.admissible(z):
            found = (chain, z)
            break
        if z is not None:
            why.append(f"event chain: the {kind} solution is not an orbit of the flow ({chain.why})")
        found = _solve_without_vanishing(chain, z if z is not None else chain.z_best, why)
        if found is not None:
            break
    if found is None:
        raise ConvergenceError("; ".join(why))
    chain, z = found
    lc = chain.cycle(z)
    gone = getattr(chain, "dropped", ())
    return BranchEvent(kind=kind, speed=lc.speed, amplitude=lc.amplitude, omega=lc.omega, term=chain.term,
                       exact=True, how=(f"event chain of {chain.K} pieces ({'half' if chain.half else 'full'} period)"
                                        + (f"; {len(gone)} piece(s) vanishing at the event removed" if gone else "")),
                       cycle=lc)


def _solve_without_vanishing(chain, z, why):
    """Newton stalled (or landed on no orbit) with pieces shrinking to nothing: solve the chain
    without them (:meth:`EventChain.without`), from the best iterate. Returns (chain, z) or None."""
    gone = chain.vanishing(z)
    if not gone:
        return None
    for k in gone:  # last first: the indices of the earlier pieces stay
        chain, z = chain.without(k, z)
    try:
        z = chain.solve(z)
    except ConvergenceError as exc:
        why.append(f"{exc} (without the vanishing piece(s) {', '.join(map(str, gone))})")
        return None
    if chain.admissible(z):
        return chain, z
    why.append(f"event chain: without the vanishing piece(s) {', '.join(map(str, gone))} the {chain.kind} "
               f"solution is not an orbit of the flow ({chain.why})")
    return None


def branch_end_event(system, branch):
    """The event a branch ends at (its ``end_reason`` grazing or sticking), located; None otherwise."""
    from .continuation import END_FAILED, END_GRAZING, END_STICKING

    reason = branch.end_reason or ""
    last = branch.points[-1]
    if reason.startswith(END_GRAZING):
        kind = GRAZING
    elif reason.startswith(END_STICKING):
        kind = STICKING
    elif reason.startswith(END_FAILED):  # a grazing from inside the band is not in the margins of continuation
        try:
            m = event_margins(system, last)
        except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError):
            return None
        if min(m["band"], m["interior"]) < 1e-2:
            kind = GRAZING
        elif m["stick"] < 1e-2:
            kind = STICKING
        else:
            return None
    else:
        return None
    try:
        return locate_event(system, last, kind)
    except (ConvergenceError, np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
        return BranchEvent(kind=kind, speed=last.speed, amplitude=last.amplitude, omega=last.omega, exact=False,
                           how=f"the branch's last point ({exc})", cycle=last)


def interior_events(system, branch):
    """The events a branch passes through without ending: where the sequence of event kinds of
    its cycles changes between two points (a reversal turning into a stick: the onset of
    sticking; an edge crossing appearing or going: a grazing), each located on the event chain
    from the point before it. The stick-slip branches go through such events continuously.

    Returns
    -------
    list of BranchEvent
        In branch order; only the events located exactly (and lying between the two points).
    """
    system = as_system(system)
    out, prev = [], None
    for p in branch.points:
        # each point is a converged cycle: its events are those of one period of the flow from
        # its section state (no new solve; a full period for every point, so the sequences compare)
        try:
            res = make_flow(system, p.speed).propagate(np.array(p.state, dtype=float), 2 * math.pi / p.omega,
                                                       record=False)
        except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError, FloatingPointError, ValueError):
            prev = None
            continue
        kinds = [e.kind for e in res.events]
        if prev is not None and kinds != prev[1]:
            a, b = prev[1], kinds
            n_stick = (a.count(STICK) != b.count(STICK)) or (a.count(REVERSAL) != b.count(REVERSAL))
            n_edge = (a.count(BAND_EXIT) + a.count(BAND_ENTRY)) != (b.count(BAND_EXIT) + b.count(BAND_ENTRY))
            for kind in ([STICKING] if n_stick else []) + ([GRAZING] if n_edge else []):
                for start in (prev[0], p):
                    try:
                        ev = locate_event(system, start, kind)
                    except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError, FloatingPointError):
                        continue
                    lo, hi = sorted((prev[0].speed, p.speed))
                    if lo * (1 - 1e-9) <= ev.speed <= hi * (1 + 1e-9):
                        out.append(ev)
                        break
        prev = (p, kinds)
    return out


def event_margins(system, cycle):
    """How near a cycle is to each event: :func:`~shimmylib.exact.shooting.grazing_margins` and
    ``interior``, the least ``(theta_fp - |theta|) / theta_fp`` at an extremum of the output inside a band."""
    from .shooting import grazing_margins, periodic_orbit

    system = as_system(system)
    _, info = periodic_orbit(system, cycle.speed, cycle, full_output=True)
    m = dict(grazing_margins(system, info.events))
    hw = [t.half_width for t in system.terms_of(FreeplaySpring) if t.state == system.output]
    inner = [(hw[0] - abs(e.state[system.output])) / hw[0] for e in info.events
             if hw and e.kind == EXTREMUM and abs(e.state[system.output]) <= hw[0] * (1 + 1e-9)]
    m["interior"] = min(inner, default=math.inf)
    return m


def _same(a, b, rel=1e-6):
    return abs(a.amplitude - b.amplitude) <= rel * b.amplitude and abs(a.omega - b.omega) <= rel * b.omega


def cycles_past(system, event, direction, *, offset=1e-3, amplitude_ratio=3.0, scan=False):
    """The cycles just beyond an event: at ``speed * (1 + direction * offset)``.

    Shooting from the event cycle (half- and full-period maps), and the full scan of
    :func:`~shimmylib.exact.shooting.limit_cycles` when that finds none (or ``scan``); kept
    are the cycles within a factor ``amplitude_ratio`` of the event cycle's amplitude, nearest first.
    """
    from .shooting import limit_cycles, periodic_orbit

    v = event.speed * (1 + direction * offset)
    found = []
    for half in (True, False):
        try:
            found.append(periodic_orbit(system, v, event.cycle, half_period=half))
        except (ConvergenceError, ShimmyInputError, np.linalg.LinAlgError, FloatingPointError):
            pass
    def keep(cycles, out):
        for c in cycles:
            if not (math.isfinite(c.amplitude) and event.amplitude / amplitude_ratio <= c.amplitude
                    <= event.amplitude * amplitude_ratio):
                continue
            if not any(_same(c, o) for o in out):
                out.append(c)
        return out

    out = keep(found, [])
    if not out or scan:
        out = keep(limit_cycles(system, v), out)
    return sorted(out, key=lambda c: abs(math.log(c.amplitude / event.amplitude)))


def _on_branch(cycle, branch, rel=1e-3):
    pts = branch.points
    for a, b in zip(pts[:-1], pts[1:]):
        lo, hi = sorted((a.speed, b.speed))
        if not lo <= cycle.speed <= hi or hi == lo:
            continue
        t = (cycle.speed - a.speed) / (b.speed - a.speed)
        amp = math.exp((1 - t) * math.log(a.amplitude) + t * math.log(b.amplitude))
        om = (1 - t) * a.omega + t * b.omega
        if abs(amp / cycle.amplitude - 1) <= rel and abs(om / cycle.omega - 1) <= 10 * rel:
            return True
    return False


def continue_past(system, branch, speed_range, *, max_events=3, interior=True, **options):
    """Continue a branch past the grazing and sticking events it ends at, onto the branches beyond.

    At each event (located by :func:`branch_end_event`) the cycles just beyond it
    (:func:`cycles_past`) that lie on no branch met so far are continued onward (in the
    branch's direction of speed) with :func:`~shimmylib.exact.continuation.continue_branch`;
    their own end events are treated the same way, up to ``max_events`` end events in all.
    With ``interior``, the events each branch passes through (:func:`interior_events`) are
    located and reported too.

    Parameters
    ----------
    system : ShimmySystem or ShimmyModel
    branch : Branch
        A speed branch (``parameter == "speed"``).
    speed_range : (float, float)
        m/s, the range the continued branches stay within.
    max_events : int
    **options
        Passed to ``continue_branch``.

    Returns
    -------
    events : list of BranchEvent
        In the order met (the branch's own first); each branch's own are in its ``events``.
    continued : list of Branch
        The branches continued past them.
    """
    from .continuation import continue_branch

    lo, hi = speed_range
    events, continued = [], []
    queue = [branch]
    n_end = 0
    while queue and n_end < max_events:
        b = queue.pop(0)
        if getattr(b, "parameter", "speed") != "speed" or len(b.points) < 2:
            continue
        inner = interior_events(system, b) if interior else []
        events.extend(inner)
        ev = branch_end_event(system, b)
        b.events = inner + ([ev] if ev is not None else [])
        if ev is None:
            continue
        events.append(ev)
        n_end += 1
        direction = _sign(b.points[-1].speed - b.points[-2].speed)
        if not lo < ev.speed * (1 + direction * 1e-3) < hi:
            continue
        for c in cycles_past(system, ev, direction):
            if any(_on_branch(c, x) for x in [branch, *continued]):
                continue
            try:
                nb = continue_branch(system, c.speed, hi if direction > 0 else lo, start=c, speed_range=(lo, hi),
                                     **options)
            except ShimmyInputError:
                continue
            nb.start_event = ev
            continued.append(nb)
            queue.append(nb)
    return events, continued


def event_curve(system, parameter, value_from, value_to, cycle, kind, *, ds=0.05, max_points=200,
                stations=(), speed_max=None):
    """A grazing or sticking curve in (V, p): the event chain continued with ``parameter`` free.

    Parameters
    ----------
    system : ShimmySystem or ShimmyModel
    parameter : str
        The second parameter (any name of :meth:`ShimmySystem.with_parameter`).
    value_from, value_to : float
        Its range, SI.
    cycle : LimitCycle
        A cycle near the event at the system's own value of ``parameter``.
    kind : {"grazing", "sticking"}
    stations : sequence of float
        Values (SI) the curve lands on exactly.

    Returns
    -------
    points : list of EventCurvePoint
        In the order of the parameter (from the lower end).
    end_reason : str
        Why it ends at each end.
    """
    system = as_system(system)
    chain = EventChain(system, cycle.speed, cycle, kind, parameter=parameter)
    pr = chain.p_ref
    lo, hi = sorted((float(value_from) / pr, float(value_to) / pr))
    kp = len(chain.z0) - 1
    z = chain.solve(fixed=kp)
    if not chain.admissible(z):
        raise ConvergenceError(f"event chain: the {kind} solution is not an orbit of the flow")
    st = sorted({s / pr for s in stations if lo <= s / pr <= hi})
    pieces, reasons = [], []
    for direction in (-1.0, 1.0):
        pts, reason = _continue_chain(chain, z, direction, lo, hi, ds, max_points, st, speed_max)
        pieces.append(pts)
        reasons.append(reason)
    zs = pieces[0][::-1] + pieces[1][1:]
    out = []
    for zz in zs:
        lc = chain.cycle(zz)
        out.append(EventCurvePoint(speed=lc.speed, value=float(zz[kp] * pr), amplitude=lc.amplitude, omega=lc.omega,
                                   z=tuple(float(v) for v in zz)))
    return out, "; ".join(reasons)


def _tangent(chain, z, t_prev=None):
    J = chain.jacobian(z)
    t = np.linalg.svd(J)[2][-1]
    if t_prev is not None and t @ t_prev < 0:
        t = -t
    return t / np.linalg.norm(t)


def _continue_chain(chain, z, direction, lo, hi, ds, max_points, stations, speed_max):
    kp = len(z) - 1
    kv = kp - 1
    t = _tangent(chain, z)
    if t[kp] * direction < 0:
        t = -t
    pts = [z.copy()]
    h = ds
    for _ in range(max_points):
        zp = z + h * t
        try:
            zn = chain.solve(zp, row=t, z_pred=zp)
            ok = chain.admissible(zn)
        except (ConvergenceError, np.linalg.LinAlgError, FloatingPointError, ValueError, ShimmyInputError):
            zn, ok = None, False
        if zn is None or not ok:
            h *= 0.5
            if h < 1e-5:
                what = (f"the cycle's event sequence changes ({getattr(chain, 'why', '')})" if zn is not None
                        else "the chain does not converge")
                return pts, (f"{what} at p = {z[kp] * chain.p_ref:.6g}, V = {z[kv] * chain.v_ref:.6g} m/s")
            continue
        for s in sorted((q for q in stations if min(z[kp], zn[kp]) < q < max(z[kp], zn[kp])),
                        key=lambda q: abs(q - z[kp])):
            try:
                zs = chain.solve(z + (s - z[kp]) / (zn[kp] - z[kp]) * (zn - z), fixed=kp)
                zs[kp] = s
                pts.append(zs)
            except ConvergenceError:
                pass
        if not lo <= zn[kp] <= hi:
            edge = hi if zn[kp] > hi else lo
            try:
                ze = z + (edge - z[kp]) / (zn[kp] - z[kp]) * (zn - z)
                ze[kp] = edge
                ze = chain.solve(ze, fixed=kp)
                if abs(ze[kp] - z[kp]) > 1e-14:
                    pts.append(ze)
            except ConvergenceError:
                pass
            return pts, f"parameter range edge ({edge * chain.p_ref:.6g} SI)"
        t = _tangent(chain, zn, t)
        z = zn
        pts.append(z.copy())
        if speed_max is not None and z[kv] * chain.v_ref > speed_max:
            return pts, f"speed beyond {speed_max:.6g} m/s"
        h = min(4 * ds, 1.4 * h)
    return pts, f"max_points reached ({max_points})"
