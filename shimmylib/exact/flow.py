"""The exact flow of a piecewise-affine system, built from the system object alone.

Between switchings every term is affine, so ``M q' + K(V) q = sum of terms`` reads
``q' = A_m q + b_m`` in the mode ``m`` = (each term's region or sign), and the motion is
the closed form ``q(t) = q*_m + P exp(Lambda t) P^-1 (q(0) - q*_m)`` of the
eigendecomposition ``A_m = P Lambda P^-1`` (a singular ``A_m`` through the augmented
system ``[[A, b], [0, 0]]``; a defective one through ``expm``).

Modes
-----
A :class:`~shimmylib.system.FreeplaySpring` is in region -1, 0 (inside its band) or +1; a
:class:`~shimmylib.system.CoulombFriction` slides with sgn = +1 or -1, is off (gated by
its freeplay entry, Eq. 99), or is *stuck* (:data:`~shimmylib.system.STUCK`).

Sticking (Filippov's convention for ``sgn(0) = 0``, Eqs. 2, 56, A17)
--------------------------------------------------------------------
When a Coulomb term's state reaches 0, the friction force needed to hold it there is
found from the equations with that state pinned at 0: the unknowns are the other
derivatives and the friction force ``lambda``; the *static force* is ``T = -lambda`` (for the
Appendix A gear, ``T = -k1 theta - k3 y + k_theta clip(theta, -theta_fp, theta_fp)``). If
``|T| <= level`` the state sticks (its row gives ``T``, the other rows the reduced motion,
e.g. the tyre relaxing, ``lambda y' = -V (k4 theta + y)``) until ``|T|`` reaches the level,
when it slips in the direction of ``T``; otherwise it reverses. A stuck system whose
static forces stay inside their levels for ever is *at rest* (:attr:`FlowResult.at_rest`).

Events
------
Every surface ``c . q = d`` of the mode (each term's, the exit surfaces ``T = +-level`` of a
stuck term, the extremum of the output angle and, if asked, its zero) is a root of a
sum of exponentials: bracketed on a sampling grid a fraction of the fastest period apart
(with the extrema of each switching function whose derivative is not itself watched, so
that a double crossing or a grazing within a sample interval is not missed) and polished
by a safeguarded Newton iteration that stops at the rounding noise of the function. The
state transition matrix is ``P exp(Lambda t) P^-1`` on each piece, and the saltation matrix
``S = I + (f+ - f-) n^T / (n^T f-)`` is applied at each switching, so the monodromy matrix
of a periodic orbit comes out exact.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass
from itertools import product

import numpy as np
import scipy.linalg

from ..errors import ShimmyInputError
from ..system.nonlinearities import STUCK, CoulombFriction, FreeplaySpring
from ..system.system import as_system
from . import common as _la
from . import kernel as _kernel
from .kernel import drive, fill_row, saltate, segment, segment_row, speed_step, speed_step_row
from .tolerances import (
    CONSTANT_TOL,
    DEFECTIVE_COND,
    EPS,
    PARALLEL_TOL,
    REGION_TOL,
    ROOT_NOISE,
    SAMPLE_FRACTION,
    SAMPLES_PER_CHUNK,
    SIDE_TOL,
    SINGULAR_COND,
)

__all__ = [
    "PiecewiseAffineFlow",
    "FlowResult",
    "SwitchEvent",
    "REVERSAL",
    "STICK",
    "UNSTICK",
    "EXTREMUM",
    "GRAZE",
    "BAND_EXIT",
    "BAND_ENTRY",
    "ZERO_UP",
    "ZERO_DOWN",
    "PEAK_KINDS",
    "STOP_REST",
    "STOP_MAX_EVENTS",
]

#: Event kinds: a Coulomb term's state through 0 (reversal), stuck there (stick), leaving it
#: (unstick), touching 0 and turning back (graze); an extremum of the output angle; a
#: freeplay band edge crossed outwards (band_exit) or inwards (band_entry); the output
#: angle through 0 upwards or downwards (observed only).
REVERSAL, STICK, UNSTICK, EXTREMUM, GRAZE = "reversal", "stick", "unstick", "extremum", "graze"
BAND_EXIT, BAND_ENTRY, ZERO_UP, ZERO_DOWN = "band_exit", "band_entry", "zero_up", "zero_down"
#: Event kinds at which the output's rate vanishes in the Appendix A gear (extrema of theta).
PEAK_KINDS = (REVERSAL, STICK, EXTREMUM, GRAZE)
#: Stop reasons besides an event kind.
STOP_REST, STOP_MAX_EVENTS = "rest", "max_events"

#: the driver's statuses (:data:`shimmylib.exact.kernel.DONE` ...)
_DONE, _DONE_STUCK, _STOPPED, _MISS, _PYSEG, _FULL, _NEED_DSPEED = (
    _kernel.DONE, _kernel.DONE_STUCK, _kernel.STOPPED, _kernel.MISS, _kernel.PYSEG, _kernel.FULL, _kernel.NEED_DSPEED)
assert (_DONE, _DONE_STUCK, _STOPPED) == (0, 1, 2)

#: placeholders for the kernel's Phi and q_out when not asked for
_NO_PHI = np.zeros((0, 0))
_NO_Q = np.zeros(0)

# surface tags
_COULOMB, _EDGE, _PEAK, _ZERO, _EXIT = "coulomb", "edge", "peak", "zero", "exit"


@dataclass(frozen=True)
class SwitchEvent:
    """One located event of the exact integration.

    Attributes
    ----------
    time : float
        s.
    state : numpy.ndarray
        The state at the event (the system's states, SI).
    kind : str
        One of the event kinds of this module (:data:`REVERSAL`, ...).
    term : str or None
        The nonlinearity involved, if any.
    peak : bool
        The output angle has an extremum here (its rate vanishes).
    """

    time: float
    state: np.ndarray
    kind: str
    term: str = None
    peak: bool = False


@dataclass
class FlowResult:
    """The result of :meth:`PiecewiseAffineFlow.propagate`.

    Attributes
    ----------
    q : numpy.ndarray
        Final state.
    t : float
        Final time, s.
    Phi : numpy.ndarray or None
        State transition matrix with saltations (if asked for).
    f : numpy.ndarray
        Vector field at the end.
    events : list of SwitchEvent
    segments : list of (t0, mode, q0)
        The affine pieces (if recorded).
    mode : tuple
        Final mode.
    stopped : str or None
        The event kind the propagation stopped on, :data:`STOP_REST` or :data:`STOP_MAX_EVENTS`.
    at_rest : bool
        Stuck for ever.
    """

    q: np.ndarray
    t: float
    Phi: np.ndarray
    f: np.ndarray
    events: list
    segments: list
    mode: tuple
    stopped: str
    at_rest: bool
    #: d q / d V at fixed q0 and t (``propagate(..., speed_derivative=True)``), else None
    dq_dspeed: np.ndarray = None

    def __getitem__(self, key):  # the dict-style access of earlier versions
        return getattr(self, key)


class _Surface:
    """A surface c . q = d of one mode, with what crossing it means (tags)."""

    __slots__ = ("c", "d", "tags", "unit", "track", "key", "snap")

    def __init__(self, c, d, tag):
        self.c = np.array(c, dtype=float)  # a writable copy: one kernel signature
        self.d = float(d)
        self.tags = [tag]
        nz = np.flatnonzero(self.c)
        self.unit = int(nz[0]) if len(nz) == 1 and self.c[nz[0]] == 1.0 else None
        self.track = True
        self.key = None

    def same(self, c, d):
        return self.d == d and np.array_equal(self.c, c)


class _Watch:
    """The surfaces of a mode as arrays: rows C, offsets D, extremum tracking, fixed sides."""

    __slots__ = ("surfaces", "C", "D", "track_list", "fixed_list", "keys", "CP", "S0", "absS0D", "fixedside",
                 "track", "_index", "unknown")

    def __init__(self, surfaces, n):
        self.surfaces = surfaces
        m = len(surfaces)
        self.C = np.array([s.c for s in surfaces]).reshape(m, n)
        self.D = np.array([s.d for s in surfaces])
        self.track_list = [bool(s.track) for s in surfaces]
        self.fixed_list = [-float(s.tags[0][2]) if s.tags[0][0] == _EXIT else 0.0 for s in surfaces]
        self.keys = [s.key for s in surfaces]
        # what does not depend on the mode's eigendecomposition (shared by the clones)
        self.fixedside = np.array(self.fixed_list, dtype=float)
        self.track = np.array(self.track_list, dtype=bool)
        self._index = {key: k for k, key in enumerate(self.keys)}
        self.unknown = np.full(m, np.nan)  # the kernel only reads it
        self.CP = None
        for s in surfaces:  # a unit surface q_k = 0 of a Coulomb state or the output's rate: set exactly to 0 on it
            s.snap = s.unit is not None and s.d == 0.0 and any(tg[0] in (_COULOMB, _PEAK) for tg in s.tags)

    def prepare(self, md):
        """The per-mode arrays of the kernel: C P, C q* - D, |C q* - D| + |D| (C P last: it tells they are made)."""
        S0 = self.C @ md.qs - self.D
        self.S0 = np.ascontiguousarray(S0, dtype=float)
        self.absS0D = np.abs(S0) + np.abs(self.D)
        self.CP = np.ascontiguousarray(self.C @ md.P, dtype=complex)

    def side_in(self, sides):
        """The kernel's side_in: the side after the last event of each surface in ``sides`` (NaN: unknown)."""
        out = None
        if sides:
            index = self._index
            for key, sd in sides.items():
                k = index.get(key)
                if k is not None:
                    if out is None:
                        out = self.unknown.copy()
                    out[k] = sd
        return self.unknown if out is None else out  # the kernel only reads it

    def clone(self):
        """The same surfaces, without the per-mode products."""
        w = object.__new__(_Watch)
        for f in ("surfaces", "C", "D", "track_list", "fixed_list", "keys", "fixedside", "track", "_index", "unknown"):
            setattr(w, f, getattr(self, f))
        w.CP = None
        return w


#: The terms' affine parts (J, b) by (system, mode): they do not depend on the speed.
_AFFINE_CACHE = {}

#: Watch sets by (system, mode, observe_zero, the numbers they are made of): flows of one
#: system at other speeds (continuation) reuse them when those numbers are the same.
_WATCH_CACHE = {}


class _LazyWatch(dict):
    """Builds a mode's watch sets on first use (with and without the zero of the output)."""

    def __init__(self, flow, md):
        super().__init__()
        self.flow = flow
        self.md = md

    def _fingerprint(self, observe_zero):
        """Every number the surfaces and their extremum tracking are computed from."""
        flow, md = self.flow, self.md
        rows = flow._watch_rows
        parts = [md.A[rows].tobytes(), md.b[rows].tobytes(), float(np.abs(md.b).max())]
        for i in sorted(md.static):
            tau, tau0 = md.static[i]
            parts += [tau.tobytes(), tau0, (tau @ md.A).tobytes(), float(tau @ md.b)]
        return (flow.system, md.key, bool(observe_zero), tuple(parts))

    def __missing__(self, observe_zero):
        key = self._fingerprint(observe_zero)
        template = _WATCH_CACHE.get(key)
        if template is None:
            template = _Watch(self.flow._surfaces(self.md, observe_zero), self.md.n)
            if len(_WATCH_CACHE) > 4096:
                _WATCH_CACHE.clear()
            _WATCH_CACHE[key] = template
        w = template.clone()
        self[observe_zero] = w
        return w


class _Mode:
    """The affine field q' = A q + b of one mode and its closed-form solution."""

    def __init__(self, key, A, b, stuck=(), static=None, eig=None):
        self.key = key
        self.A = A
        self.b = b
        self.stuck = stuck
        self.static = static or {}
        n = len(b)
        self.n = n
        self.defective = False
        # eig: [lam, P, P^-1 or None] of A shared by the modes of one A (filled in here on first use,
        # with the mode-independent arrays below as its 6th item)
        shared = eig[5] if eig is not None and len(eig) > 5 else None
        if shared is not None:
            self.augmented = False
        elif eig is None:  # a stuck mode: singular (its pinned rows are 0), so augmented; the eigenvalues decide
            la = np.abs(_la.eigvals(A))
            self.augmented = bool(la.min() <= la.max() / SINGULAR_COND)
            if not self.augmented:
                lam, P = _la.eig(A)
        else:
            lam, P = eig[:2]
            la = np.abs(lam)
            self.augmented = bool(la.min() <= la.max() / SINGULAR_COND)
        #: the eigendecomposition is its spring pattern's (shared by the modes of one A)
        self.shared_eig = shared is not None
        if shared is not None:
            self.qs = -_la.solve1(A, b)
            self.lam, self.P, self.Pinv, self.abslam, self.lam_max, self.abs_max = shared
            self.Pin = self.Pinv
            self.defective = False
            self.fixed = ()
            self.fixed_mask = np.zeros(n, dtype=bool)
            self._watch = {}
            self.h = None
            return
        if not self.augmented:
            self.qs = -_la.solve1(A, b)
            self.lam = lam.astype(complex)
            self.P = P.astype(complex)
            if eig is not None and eig[2] is not None:
                self.Pinv = eig[2]
            else:
                self.Pinv = _la.inv(self.P)
                if eig is not None:
                    eig[2] = self.Pinv
            self.Pin = self.Pinv
        else:
            Aa = np.zeros((n + 1, n + 1))
            Aa[:n, :n] = A
            Aa[:n, n] = b
            self.Aaug = Aa
            lam, P = np.linalg.eig(Aa)
            self.qs = np.zeros(n)
            if np.linalg.cond(P) > DEFECTIVE_COND:
                self.defective = True
                lam = np.linalg.eigvals(A)
                self.lam = lam.astype(complex)
            else:
                self.lam = lam.astype(complex)
                Pc = P.astype(complex)
                Pinv = np.linalg.inv(Pc)
                self.P = Pc[:n]
                self.Pinv = Pinv
                self.Pin = Pinv[:, :n]
        self.lam = np.ascontiguousarray(self.lam)
        self.abslam = np.abs(self.lam)
        self.abs_max = float(self.abslam.max()) if len(self.lam) else 0.0
        self.lam_max = self.abs_max + 1e-300 if len(self.lam) else 1e-300
        #: states held fixed in this mode (zero row of A and b): copied exactly
        self.fixed = np.flatnonzero(np.all(A == 0.0, axis=1) & (b == 0.0)) if self.augmented else ()
        self.fixed_mask = np.zeros(n, dtype=bool)
        self.fixed_mask[list(self.fixed)] = True
        if not self.defective:
            self.P = np.ascontiguousarray(self.P)
            self.Pinv = np.ascontiguousarray(self.Pinv)
            if eig is not None and not self.augmented:
                eig += [None] * (5 - len(eig))
                eig.append((self.lam, self.P, self.Pinv, self.abslam, self.lam_max, self.abs_max))
        self._watch = {}
        self.h = None

    @property
    def surfaces(self):
        """The surfaces watched in this mode (without the zero of the output)."""
        return self.watch(False).surfaces

    def watch(self, observe_zero):
        return self._watch[bool(observe_zero)]

    def coeffs(self, q0):
        if not self.augmented:
            return self.Pinv @ (q0 - self.qs)
        return self.Pinv @ np.append(q0, 1.0)

    def state(self, q0, t):
        if self.defective:
            q = (scipy.linalg.expm(self.Aaug * t) @ np.append(q0, 1.0))[: self.n]
        else:
            c = self.coeffs(q0)
            q = self.qs + (self.P @ (c * np.exp(self.lam * t))).real
        if len(self.fixed):
            q[self.fixed] = q0[self.fixed]
        return q

    def transition(self, t):
        if self.defective:
            Phi = scipy.linalg.expm(self.Aaug * t)[: self.n, : self.n]
        else:
            Phi = ((self.P * np.exp(self.lam * t)) @ self.Pin).real
        if len(self.fixed):
            Phi[self.fixed] = np.eye(self.n)[self.fixed]
        return Phi

    def field(self, q):
        return self.A @ q + self.b


def _root(F, a, b, sa, ga=None, gb=None, noise=0.0):
    """Root of F on [a, b] where F has the sign ``sa`` at a and the other sign at b (defective modes:
    F from expm states; the sums of exponentials of the other modes are the kernel's, ``kernel._root``).

    Safeguarded Newton iteration (F returns value and derivative), bisection when a step
    leaves the bracket. Stops when |F| is at the rounding ``noise`` of the function (no point
    bisecting further), when the bracket is a few ulps wide, or when the Newton step is.
    ``ga``, ``gb`` (sampled values at the ends, if known) give a secant starting point.
    """
    x = 0.5 * (a + b)
    if ga is not None and gb is not None and ga * sa > 0 and gb * sa < 0:
        xs = a - ga * (b - a) / (gb - ga)
        if a < xs < b:
            x = xs
    for _ in range(200):
        g, dg = F(x)
        if g == 0.0 or abs(g) <= noise:
            return x
        if (g > 0) == (sa > 0):
            a = x
        else:
            b = x
        if b - a <= 4 * EPS * max(abs(b), 1e-300):
            return x
        xn = x - g / dg if dg != 0.0 else a - 1.0
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 2 * EPS * abs(x):
            return xn
        x = xn
    return x


#: Event kinds by the integer code of the compiled driver's switching table.
_KIND_CODES = (REVERSAL, STICK, UNSTICK, EXTREMUM, GRAZE, BAND_EXIT, BAND_ENTRY, ZERO_UP, ZERO_DOWN, "crossing")
_KIND_INDEX = {k: i for i, k in enumerate(_KIND_CODES)}


#: The row arrays of a :class:`_Table` the compiled driver (:func:`shimmylib.exact.kernel.drive`) takes, in
#: its order: each group (of one shape and dtype) is one array whose rows are the group's ``m_*`` arrays
#: (views of it), so that the driver unboxes 18 arrays per call instead of 35 (the numba dispatcher
#: takes about 50 ns an array); the other functions of the kernel take the ``m_*`` views themselves.
_DRIVE_PACKS = (("py", "aug", "stuck", "hassv"), ("ne", "ms"), ("lammax", "h"), ("lam",), ("abslam",), ("P",),
                ("Pinv",), ("qs", "b", "bp"), ("fixed",), ("grid",), ("gexp",), ("A", "Ap"), ("CP",),
                ("S0", "absS0D", "fixside", "rtau0", "rlevel", "rs"), ("track", "hasdc"), ("rule", "runit"),
                ("C", "rtau", "dcq"), ("rgate",))


class _Table:
    """The modes and switchings of one system's flows (with or without the zero of the output) as
    the arrays of the compiled driver :func:`shimmylib.exact.kernel.drive`, filled on first sight.

    A row holds one mode at one speed: its closed form (eigenvalues, P, P^-1, q*, sampling
    grid), its field (A, b), its surfaces (the kernel's per-surface arrays, the normals c) and,
    per surface, the rule of the outcome of an event there (:func:`shimmylib.exact.kernel._outcome`);
    a switching (row, surface, side, outcome) -> (new row, kind, snapped state, sides after) is
    filled by :meth:`PiecewiseAffineFlow._switch` the first time the driver meets it. Defective
    modes and modes without surfaces are rows marked ``py``: the Python segment of
    :meth:`PiecewiseAffineFlow.propagate`. The arrays are allocated once per system (and grown);
    the rows of each speed are its :class:`_TableView`'s. Threads take turns
    (:func:`_one_thread_at_a_time`).
    """

    #: rows after which a new speed starts a new table (the old one lives on with its speeds' flows)
    MAX_ROWS = 1024

    def __init__(self, flow, observe_zero):
        self.observe_zero = bool(observe_zero)
        n = self.n = flow.n
        self.E = n + 1
        self.S = 2 * (len(flow.coulomb) + len(flow.freeplay)) + 2
        gated = [sum(1 for i in flow.coulomb if flow.gate.get(i) == j) for j in flow.freeplay]
        self.G = max(gated + [1])
        self.O = max(3, 3 ** self.G)
        self.modes = []
        self.cap = 0
        self._grow_modes(128)
        self.n_tr = 0
        self.tr_cap = 0
        self.tr_py = []
        self._grow_tr(256)
        self.masks = {}
        self.switches = {}
        self.rules = {}
        #: the mode key of each row (its _Mode: ``modes``, None until a flow of its speed asks for it)
        self.keys = []
        #: what the row of a mode is made of at any speed, by mode key (modes off the sticking whose
        #: eigendecomposition is their spring pattern's and whose surfaces do not depend on the speed):
        #: a new speed's rows of these modes are made at once (:meth:`_TableView._rows_of_known_modes`)
        self.recipes = {}
        #: the switchings between such modes: (mode key, surface, side index, outcome) -> (target key,
        #: kind code, snap, sides in the target, the switching's Python data)
        self.recipe_switches = {}
        self._recipe_stack = None
        cap, S = 64, self.S
        #: the driver's work arrays (events, segments, start state, sides), shared by the views of this table
        self.work = (np.empty(cap), np.empty((cap, n)), np.empty(cap, dtype=np.int64),
                     (np.empty(cap), np.empty(cap, dtype=np.int64), np.empty((cap, n))),
                     (np.empty(0), np.empty(0, dtype=np.int64), np.empty((0, n))), np.empty(n), np.empty(S),
                     np.empty(S))

    def _grow_modes(self, cap):
        n, E, S, G = self.n, self.E, self.S, SAMPLES_PER_CHUNK + 1
        spec = [("py", (), bool, True), ("ne", (), np.int64, 0), ("lam", (E,), complex, 0), ("abslam", (E,), float, 0),
                ("lammax", (), float, 0), ("P", (n, E), complex, 0), ("Pinv", (E, E), complex, 0),
                ("qs", (n,), float, 0), ("aug", (), bool, False), ("fixed", (n,), bool, False), ("h", (), float, 0),
                ("grid", (G,), float, 0), ("gexp", (G, E), complex, 0), ("A", (n, n), float, 0), ("b", (n,), float, 0),
                ("ms", (), np.int64, 0), ("CP", (S, E), complex, 0), ("S0", (S,), float, 0),
                ("absS0D", (S,), float, 0), ("fixside", (S,), float, 0), ("track", (S,), bool, False),
                ("C", (S, n), float, 0), ("stuck", (), bool, False), ("rule", (S,), np.int64, 0),
                ("rtau", (S, n), float, 0), ("rtau0", (S,), float, 0), ("rlevel", (S,), float, 0),
                ("rs", (S,), float, 0), ("rgate", (S, self.G), np.int64, -1), ("runit", (S,), np.int64, -1),
                ("hassv", (), bool, False), ("Ap", (n, n), float, 0), ("bp", (n,), float, 0),
                ("hasdc", (S,), bool, False), ("dcq", (S, n), float, 0),
                ("tr_id", (S, 2, self.O), np.int64, -1)]
        specs = {name: (shape, np.dtype(dtype), fill) for name, shape, dtype, fill in spec}
        packs = []
        for group in _DRIVE_PACKS + (("tr_id",),):
            shape, dtype, _ = specs[group[0]]
            new = np.zeros((len(group), cap) + shape, dtype=dtype)
            for k, name in enumerate(group):
                if specs[name][:2] != (shape, dtype):  # (a group is of one shape and dtype)
                    raise TypeError(f"_DRIVE_PACKS: {name} is not of {group[0]}'s shape and dtype")
                view = new[k]  # C-contiguous: the type the kernel's functions are compiled for
                fill = specs[name][2]
                if fill:
                    view.fill(fill)
                if self.cap:
                    view[: self.cap] = getattr(self, "m_" + name)
                setattr(self, "m_" + name, view)
            packs.append(new if len(group) > 1 else new[0])
        self.cap = cap
        self.mode_args = tuple(getattr(self, "m_" + name) for name, *_ in spec[:-1])
        #: the driver's table arguments of the rows (kernel.drive): each group of _DRIVE_PACKS one array
        self.drive_rows = tuple(packs[:-1])
        self._args = None

    def _grow_tr(self, cap):
        for name, shape, dtype, fill in (("target", (), np.int64, 0), ("kind", (), np.int64, 0),
                                         ("snap", (), np.int64, -1), ("side", (self.S,), float, np.nan)):
            new = np.zeros((cap,) + shape, dtype=dtype)
            if fill:
                new.fill(fill)
            if self.tr_cap:
                new[: self.tr_cap] = getattr(self, "tr_" + name)
            setattr(self, "tr_" + name, new)
        self.tr_cap = cap
        self._args = None

    def args(self):
        """The table's arguments of the driver (mode rows, then switchings)."""
        if self._args is None:
            self._args = self.drive_rows + (self.m_tr_id, self.tr_target, self.tr_kind, self.tr_snap, self.tr_side)
        return self._args

    def stop_mask(self, stop_on):
        m = self.masks.get(stop_on)
        if m is None:
            m = np.zeros(len(_KIND_CODES), dtype=bool)
            for kind in stop_on:
                if kind in _KIND_INDEX:
                    m[_KIND_INDEX[kind]] = True
            self.masks[stop_on] = m
        return m

    def add(self, md, flow):
        """A new row for the mode ``md`` of ``flow``."""
        i = self._new_row(md.key)
        self.modes[i] = md
        wt = md.watch(self.observe_zero)
        if md.defective or not wt.surfaces or len(wt.surfaces) > self.S:
            # a Python segment; its field still tabulated: the driver's saltation (and speed jump)
            # into this mode at an event of a compiled row reads it (f+, the field after the switching)
            self.m_A[i] = md.A
            self.m_b[i] = md.b
            return i
        if wt.CP is None:
            wt.prepare(md)
        fill_row(*self.mode_args[:23], i, md.lam, md.abslam, md.lam_max, md.P, md.Pinv, md.qs, md.augmented,
                 md.fixed_mask, md.h, md.grid, md.grid_exp, md.A, md.b, wt.CP, wt.S0, wt.absS0D, wt.fixedside,
                 wt.track, wt.C, bool(md.stuck))
        rules = self._rules(md, wt, flow)
        self.fill_rule_rows(i, md.key, rules, flow)
        if md.key not in self.recipes and flow.speed_independent_watch and not md.stuck and md.shared_eig:
            engaged = tuple(md.key[j] != 0 for j in flow.freeplay)
            self.recipes[md.key] = (engaged, md.b, wt, rules, i)
        return i

    def recipe_stack(self, flow):
        """The recipes as arrays for :func:`shimmylib.exact.kernel.fill_rows`: (keys, template rows,
        pattern indices, b, surfaces C and D padded to S surfaces, the recipes of one surface (their rows,
        C and D), the rule-1 entries {(mode, term): [(recipe, surface)]}, the switchings between recipes (from, surface, side, outcome, to, kind, snap, sides) and
        their Python data); rebuilt when a recipe or a switching between recipes is added."""
        st = self._recipe_stack
        if st is None or len(st[0]) != len(self.recipes) or len(st[-1]) != len(self.recipe_switches):
            patterns = _structure(flow.system)["patterns"]
            keys = list(self.recipes)
            index = {key: r for r, key in enumerate(keys)}
            R, S, n = len(keys), self.S, self.n
            template = np.empty(R, dtype=np.int64)
            pattern = np.empty(R, dtype=np.int64)
            b = np.empty((R, n))
            C = np.zeros((R, S, n))
            D = np.zeros((R, S))
            rule1 = {}
            for r, key in enumerate(keys):
                engaged, br, wt, rules, row = self.recipes[key]
                m = len(wt.D)
                template[r] = row
                pattern[r] = patterns.index(engaged)
                b[r] = br
                C[r, :m] = wt.C
                D[r, :m] = wt.D
                for k, rule, arg in rules:
                    if rule == 1:
                        rule1.setdefault((key, arg), []).append((r, k))
            # the recipes of one surface: numpy multiplies a (1, n) row as a vector (another BLAS call than
            # the padded rows', other bits), so their products are computed on their own row as first sight does
            single = np.array([r for r, key in enumerate(keys) if len(self.recipes[key][2].D) == 1], dtype=np.int64)
            single = (single, np.ascontiguousarray(C[single, :1]), np.ascontiguousarray(D[single, :1]))
            sw = list(self.recipe_switches.items())
            ints = np.array([[index[key], k, side, code, index[target], kind, snap]
                             for (key, k, side, code), (target, kind, snap, _, _) in sw], dtype=np.int64).reshape(-1, 7)
            sides = np.array([v[3] for _, v in sw]).reshape(-1, S)
            switches = (np.ascontiguousarray(ints.T), sides)  # (kernel.fill_rows: a row per column)
            st = self._recipe_stack = (keys, template, pattern, b, C, D, single, rule1, switches,
                                       [v[4] for _, v in sw])
        return st

    def _new_row(self, key):
        """A new row (index) for the mode ``key``, its _Mode not set."""
        i = len(self.modes)
        if i >= self.cap:
            self._grow_modes(2 * self.cap)
        self.modes.append(None)
        self.keys.append(key)
        return i

    def fill_rule_rows(self, i, mode, rules, flow):
        """The outcome rules of row i of ``mode`` (rule 1: by the static force of ``flow``'s speed)."""
        for k, rule, arg in rules:
            if rule == 1:
                tau, tau0 = flow._static_data(mode, arg)  # the static force: of this speed
                self.m_rule[i, k] = 1
                self.m_rtau[i, k] = tau
                self.m_rtau0[i, k] = tau0
                self.m_rlevel[i, k] = flow.terms[arg].level
                self.m_rs[i, k] = -mode[arg]
            elif rule == 2:
                self.m_rule[i, k] = 2
                self.m_rgate[i, k, : len(arg)] = arg
            else:
                self.m_rule[i, k] = 3
                self.m_runit[i, k] = arg

    def _rules(self, md, wt, flow):
        """The outcome rules of a mode's surfaces, [(surface, rule, argument)], rule 0 left out: decided
        once per system by the mode and its surfaces' tags (the rule of _switch_side's first matching tag)."""
        key = (md.key, tuple(tuple(surf.tags) for surf in wt.surfaces), tuple(surf.unit for surf in wt.surfaces))
        rules = self.rules.get(key)
        if rules is None:
            mode = md.key
            rules = []
            for k, surf in enumerate(wt.surfaces):
                rule = None
                for tg in surf.tags:
                    if tg[0] == _COULOMB and mode[tg[1]] in (1, -1):
                        rules.append((k, 1, tg[1]))  # a reversal or a stick: by the static force of term tg[1]
                        rule = 1
                        break
                    if tg[0] == _EXIT:
                        rule = 0
                        break
                if rule is None and any(tg[0] == _EDGE for tg in surf.tags):
                    j = next(tg[1] for tg in surf.tags if tg[0] == _EDGE)
                    rules.append((k, 2, [flow.terms[ci].state for ci in flow.coulomb if flow.gate.get(ci) == j]))
                elif rule is None and any(tg[0] == _PEAK for tg in surf.tags):
                    rules.append((k, 3, -1 if surf.unit is None else surf.unit))
            self.rules[key] = rules
        return rules


#: The driver's table of each (system, observe_zero).
_SYSTEM_TABLES = {}


class _TableView:
    """The rows of one speed in its system's :class:`_Table` (shared by the flows of that speed), and
    the driver's work arrays."""

    def __init__(self, flow, observe_zero):
        key = (type(flow), flow.system, bool(observe_zero))  # a subclass's rows are its own
        tab = _SYSTEM_TABLES.get(key)
        if tab is None or len(tab.modes) > _Table.MAX_ROWS:
            if len(_SYSTEM_TABLES) > 16:
                _SYSTEM_TABLES.clear()
            tab = _SYSTEM_TABLES[key] = _Table(flow, observe_zero)
        self.tab = tab
        self.flow = flow
        self.observe_zero = tab.observe_zero
        self.ids = {}
        # the driver's work arrays: the table's (one propagation at a time uses them)
        self.ev_t, self.ev_q, self.ev_tr, self.seg, self.no_seg, self.q_start, self.side_cur, self.side_in_buf = tab.work
        self.want_sv = False  # the propagation under way wants the speed derivative (rows get its data when added)
        if tab.recipes and type(flow)._step is PiecewiseAffineFlow._step:
            self._rows_of_known_modes()

    def _rows_of_known_modes(self):
        """The rows of this speed of every mode in the table's recipes, and the switchings between them.

        What the first sight of each mode would compute (the same numpy operations on the same numbers,
        batched: the rows are equal bit for bit; tests/test_kernel_driver.py), at once: a flow at a new
        speed of a known system starts with its modes and switchings tabulated (no round trip of the
        driver). Where a spring pattern is singular at this speed, nothing: first sight builds each row.
        """
        tab, flow = self.tab, self.flow
        stacks = flow._pattern_stacks
        if stacks is None:  # a pattern's A is singular at this speed (rare): first sight builds each row
            return
        # every pattern has its eigendecomposition: every row in batched calls (equal to one at a time)
        keys, template, pattern, b, C, D, single, rule1, switches, py = tab.recipe_stack(flow)
        A, lam, P, Pinv, abslam, lam_max, h, grid, gexp = stacks
        qs = np.ascontiguousarray(-_la.solve(A[pattern], b[:, :, None])[:, :, 0])
        CP = C @ P[pattern]
        S0 = (C @ qs[:, :, None])[:, :, 0] - D
        g, C1, D1 = single
        if len(g):
            CP[g, :1] = C1 @ P[pattern[g]]
            S0[g, :1] = (C1 @ qs[g][:, :, None])[:, :, 0] - D1
        absS0D = np.abs(S0) + np.abs(D)
        R = len(keys)
        rtau = np.zeros((R, tab.S, tab.n))
        rtau0 = np.zeros((R, tab.S))
        for (mode, arg), entries in rule1.items():
            tau, tau0 = flow._static_data(mode, arg)  # the static force: of this speed
            for r, k in entries:
                rtau[r, k] = tau
                rtau0[r, k] = tau0
        rows = np.array([tab._new_row(key) for key in keys], dtype=np.int64)
        n_tr = tab.n_tr
        while n_tr + len(py) > tab.tr_cap:
            tab._grow_tr(2 * tab.tr_cap)
        _kernel.fill_rows(*tab.args(), rows, template, pattern, lam, abslam, lam_max, P,
                          Pinv, h, grid, gexp, A, qs, CP, S0, absS0D, rtau, rtau0, *switches, n_tr)
        tab.n_tr += len(py)
        tab.tr_py += py
        self.ids.update(zip(keys, rows.tolist()))

    def mode_of(self, i):
        """The _Mode of row i (a row of this speed)."""
        md = self.tab.modes[i]
        if md is None:
            md = self.tab.modes[i] = self.flow.mode_data(self.tab.keys[i])
        return md

    def python_segment(self, md):
        """The mode's segments are the Python loop's (defective, or without surfaces)."""
        i = self.id_of(md)
        return self.tab.m_py[i]

    def id_of(self, md):
        """The row of a mode of this speed (added on first sight)."""
        i = self.ids.get(md.key)
        if i is None:
            i = self.ids[md.key] = self.tab.add(md, self.flow)
            if self.want_sv and not self.tab.m_py[i]:
                self.add_speed_data(i)
        return i

    def add_speed_data(self, i):
        """Fill a row's speed-derivative data (dA/dV, db/dV, dtau/dV of its exit surfaces)."""
        tab = self.tab
        md = self.mode_of(i)
        Ap, bp, dtau = self.flow.speed_derivative_data(md)
        tab.m_Ap[i] = Ap
        tab.m_bp[i] = bp
        for k, surf in enumerate(md.watch(self.observe_zero).surfaces):
            tag = surf.tags[0]
            if tag[0] == _EXIT:
                tab.m_hasdc[i, k] = True
                tab.m_dcq[i, k] = dtau[tag[1]]
        tab.m_hassv[i] = True

    def add_switch(self, i, k, side, code, q):
        """Tabulate the switching of an event on surface k of row i (from side ``side``, with outcome
        ``code``) from :meth:`PiecewiseAffineFlow._switch` at the state q of the event."""
        tab = self.tab
        md = self.mode_of(i)
        surf = md.watch(self.observe_zero).surfaces[k]
        # the switching depends on the mode, the surface's tags, the side and the outcome only (not on
        # the speed): decided once per system by _switch_side (which reads the outcome off q)
        key = (md.key, tuple(surf.tags), side > 0, code)
        sw = tab.switches.get(key)
        if sw is None:
            sw = tab.switches[key] = self.flow._switch_side(md, q, surf, side)
        kind, new_mode, term, peak, after = sw
        sides = self.flow._sides_after(surf, kind, after)
        j = self.id_of(self.flow.mode_data(new_mode))
        t = tab.n_tr
        if t >= tab.tr_cap:
            tab._grow_tr(2 * tab.tr_cap)
        tab.n_tr += 1
        tab.tr_target[t] = j
        tab.tr_kind[t] = _KIND_INDEX[kind]
        tab.tr_snap[t] = surf.unit if surf.snap and kind in (REVERSAL, STICK, GRAZE, EXTREMUM) else -1
        if not tab.m_py[j]:
            sd = self.mode_of(j).watch(self.observe_zero).side_in(sides)
            tab.tr_side[t, : len(sd)] = sd
        tab.tr_py.append((kind, term, peak, sides))
        tab.m_tr_id[i, k, 1 if side > 0 else 0, code] = t
        if md.key in tab.recipes and new_mode in tab.recipes:
            tab.recipe_switches[(md.key, k, 1 if side > 0 else 0, code)] = (
                new_mode, tab.tr_kind[t], tab.tr_snap[t], tab.tr_side[t].copy(), tab.tr_py[t])


def stuck_field(M, K, b, stuck):
    """The field of a mode with the states of the Coulomb terms ``stuck`` held at 0 (Filippov).

    ``M q' + K q = b + sum_i lambda_i e_(row_i)`` with ``q_i = q_i' = 0``: the unknowns are the
    other derivatives and the friction forces lambda_i. Returns (A, b, [(tau_i, tau0_i)]) with
    ``q' = A q + b`` and the static force ``T_i = -lambda_i = tau_i . q + tau0_i``.
    """
    n = len(b)
    key = (M.tobytes(), tuple((t.state, t.row) for t in stuck))
    parts = _STUCK_PARTS.get(key)
    if parts is None:  # what does not depend on K and b
        pinned = [t.state for t in stuck]
        free = [k for k in range(n) if k not in pinned]
        aug = np.zeros((n, n))
        aug[:, : len(free)] = M[:, free]
        for k, t in enumerate(stuck):
            aug[t.row, len(free) + k] = -1.0
        if len(_STUCK_PARTS) > 4096:
            _STUCK_PARTS.clear()
        parts = _STUCK_PARTS[key] = (pinned, np.array(free, dtype=np.int64), aug)
    pinned, free, aug = parts
    rhs = np.empty((n, n + 1))
    rhs[:, :n] = K
    rhs[:, n] = b
    for k in pinned:  # (a column at a time: faster than an index list on these sizes)
        rhs[:, k] = 0.0
    A, bs, tau, tau0 = _kernel.stuck_split(_la.solve(aug, rhs), free, PARALLEL_TOL)
    return A, bs, list(zip(tau, tau0.tolist()))


#: the pinned states, free states and the matrix of the unknowns of stuck_field, by (M, stuck terms)
_STUCK_PARTS = {}


def _switch_events(tr_py, ev_t, ev_q, ev_tr, n_ev):
    """The SwitchEvents of the driver's first ``n_ev`` events (times, states, switchings of the table)."""
    events = []
    new = object.__new__
    for tt, qq, tr in zip(ev_t[:n_ev].tolist(), ev_q[:n_ev].copy(), ev_tr[:n_ev].tolist()):
        kind, term, peak, _ = tr_py[tr]
        ev = new(SwitchEvent)  # a frozen dataclass: its fields set directly (what __init__ does, faster)
        ev.__dict__.update(time=tt, state=qq, kind=kind, term=term, peak=peak)
        events.append(ev)
    return events


def _sgn(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


#: What a flow needs of a system that does not depend on the speed, by system.
_STRUCTURE_CACHE = {}
_STRUCTURE_LOCK = threading.Lock()


def _one_thread_at_a_time(method):
    """A method of a flow that uses what the flows of its system share and write: the modes built at
    each speed, the compiled driver's tables and work arrays (rows added on first sight, events
    written during a propagation). It runs holding the system's lock (reentrant): in threads of one
    process (a Dask worker with several threads, a thread pool), the flows of one system take turns,
    those of different systems run side by side (tests/test_flow_threads.py)."""

    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)

    return locked


#: The mode tables of a flow, by (flow class, system, speed): every flow at one speed (the
#: half- and full-period problems, a scan, each Newton step and guess) builds each mode once.
_SPEED_CACHE = {}


def warm_driver():
    """Run the compiled driver once on every path (tabulation, events, saltation, speed derivative,
    sticking, the segment record) so that numba compiles (or loads) it with the flow's types."""
    from ..parameters import appendix_b
    from ..system import appendix_a_system

    system = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    flow = PiecewiseAffineFlow(system, 3.0)
    q0 = np.zeros(system.n_states)
    q0[system.output] = 3e-4
    res = flow.propagate(q0, 0.5, jacobian=True, speed_derivative=True, record=True, observe_zero=True)
    # a flow at another speed starts with the rows of the modes met (kernel.fill_rows)
    PiecewiseAffineFlow(system, 3.1).propagate(q0, 0.5, jacobian=True, observe_zero=True)
    md = flow.mode_data(res.mode)
    flow.next_event(md, res.q, 0.1, False)
    flow._speed_step(md, res.q, np.zeros(system.n_states), 0.01)


def clear_caches(systems=True):
    """Forget the mode tables of every speed (the next flow at any speed builds its modes anew)
    and, with ``systems``, what was computed once per system (M^-1, affine parts, surfaces)."""
    for c in (_SPEED_CACHE,) + ((_STRUCTURE_CACHE, _AFFINE_CACHE, _WATCH_CACHE, _SYSTEM_TABLES, _STUCK_PARTS)
                                if systems else ()):
        c.clear()


def _structure(system):
    """The speed-independent parts of the flows of ``system`` (computed once per system).

    M, M^-1, the freeplay and Coulomb terms and the gating (Eq. 99), and for each pattern
    of engaged freeplay springs ``A0 = -M^-1 (K0 + springs)``, with ``dA/dV = -M^-1 K1``,
    so that a flow at speed V has ``A = A0 + V dA/dV`` without another solve.
    """
    st = _STRUCTURE_CACHE.get(system)
    if st is None:
        with _STRUCTURE_LOCK:  # one structure (and one lock) per system, whichever thread asks first
            st = _STRUCTURE_CACHE.get(system)
            if st is None:
                st = _build_structure(system)
    return st


def _build_structure(system):
    """:func:`_structure`'s parts of ``system``, computed."""
    terms = system.nonlinearities
    freeplay = [i for i, t in enumerate(terms) if isinstance(t, FreeplaySpring)]
    coulomb = [i for i, t in enumerate(terms) if isinstance(t, CoulombFriction)]
    names = {t.name: i for i, t in enumerate(terms)}
    M = system.mass_matrix()
    Minv = np.linalg.inv(M)
    A0 = {}
    for engaged in product((True, False), repeat=len(freeplay)):
        Kt = system.stiffness_matrix(0.0)
        for j, e in zip(freeplay, engaged):
            if e:
                Kt = Kt + terms[j].engaged_stiffness()
        A0[engaged] = -(Minv @ Kt)
    eye = np.eye(system.n_states)
    eye.setflags(write=False)
    st = {"M": M, "Minv": Minv, "freeplay": freeplay, "coulomb": coulomb, "A0": A0, "eye": eye,
          "gate": {i: names[terms[i].gated_by] for i in coulomb if terms[i].gated_by is not None},
          "dA_dV": np.ascontiguousarray(-(Minv @ system.stiffness_derivative())),
          # the rows of A and b the watch sets are made of (the output, the terms' states)
          "watch_rows": sorted({system.output} | {terms[i].state for i in coulomb + freeplay})}
    st["patterns"] = list(A0)
    st["all_engaged"] = tuple(True for _ in freeplay)
    st["A0_stack"] = np.array([A0[e] for e in st["patterns"]])
    # the surfaces of a mode off the sticking are made of those rows of A and b: with no speed in
    # them, they are the same at every speed
    st["speed_independent_watch"] = not np.any(st["dA_dV"][st["watch_rows"]])
    #: the lock a thread holds while it uses the mutable parts of the flows of this system
    #: (:func:`_one_thread_at_a_time`)
    st["lock"] = threading.RLock()
    if len(_STRUCTURE_CACHE) > 256:
        _STRUCTURE_CACHE.clear()
    _STRUCTURE_CACHE[system] = st
    return st


def _pattern_eigs(patterns, lams, Ps):
    """Each pattern's eigen data ``[lam, P, P^-1, grid, exp(grid lam), shared]`` (see :class:`_Mode`), in
    batched calls over the stack of patterns (the same values as one pattern at a time); a pattern whose
    A is singular (augmented) or whose P^-1 fails gets ``[lam, P, None]``, its mode's own path.

    Returns ({pattern: eigen data} (made on first use of a pattern), the stacks (lam, P, P^-1, |lam|,
    max |lam| + 1e-300, h, grid, exp(grid lam)) when every pattern has its data, else None, and the
    flow's sampling step h = SAMPLE_FRACTION / max |lam|)."""
    L = lams.astype(complex)
    AL = np.abs(L)
    rows = AL.tolist()  # the largest and smallest |lam| of each pattern, as AL.max(axis=1), AL.min(axis=1) give
    if math.isfinite(sum(map(sum, rows))):  # (exact on finite numbers; numpy's reductions propagate a NaN)
        amax = [max(r) for r in rows]
        amin = [min(r) for r in rows]
    else:
        amax = AL.max(axis=1).tolist()
        amin = AL.min(axis=1).tolist()
    h = SAMPLE_FRACTION / max(amax)
    ok = [k for k in range(len(patterns)) if not amin[k] <= amax[k] / SINGULAR_COND]
    every = len(ok) == len(patterns)
    data = None
    if ok:
        Pc = (Ps if every else Ps[ok]).astype(complex)
        try:
            Pinv = _la.inv(Pc)
        except np.linalg.LinAlgError:
            ok, every = [], False
    if ok:
        hs = np.array([min(h, SAMPLE_FRACTION / amax[k]) if amax[k] > 0 else h for k in ok])
        grids = hs[:, None] * _SAMPLE_STEPS
        gexp = np.exp(grids[:, :, None] * (L if every else L[ok])[:, None, :])
        data = (L, Pc, Pinv, AL, amax, grids, gexp)
    out = _PatternEigs(patterns, lams, Ps, ok, data)
    if not every:
        return out, None, h
    return out, (L, Pc, Pinv, AL, np.array(amax) + 1e-300, hs, grids, gexp), h


class _PatternEigs(dict):
    """{spring pattern: its eigen data (see :func:`_pattern_eigs`)}, each made on first use (a flow whose
    rows come from the stacks never needs them)."""

    def __init__(self, patterns, lams, Ps, ok, data):
        super().__init__()
        self._index = {e: k for k, e in enumerate(patterns)}
        self._pos = {k: j for j, k in enumerate(ok)}
        self._parts = (lams, Ps, data)

    def eig_of(self, pattern):
        """(lam, P) of a pattern: ``self[pattern][:2]``, without making its other data."""
        e = self.get(pattern)
        if e is not None:
            return e[0], e[1]
        k = self._index[pattern]
        return self._parts[0][k], self._parts[1][k]

    def __missing__(self, pattern):
        k = self._index[pattern]
        j = self._pos.get(k)
        lams, Ps, data = self._parts
        if j is None:
            eig = [lams[k], Ps[k], None]
        else:
            L, Pc, Pinv, AL, amax, grids, gexp = data
            shared = (L[k], Pc[j], Pinv[j], AL[k], amax[k] + 1e-300, amax[k])
            eig = [lams[k], Ps[k], Pinv[j], grids[j], gexp[j], shared]
        self[pattern] = eig
        return eig


#: the sampling grid of an event search in steps of h (SAMPLES_PER_CHUNK of them)
_SAMPLE_STEPS = np.arange(SAMPLES_PER_CHUNK + 1)


class PiecewiseAffineFlow:
    """The exact flow of a piecewise-affine :class:`~shimmylib.system.ShimmySystem` at one speed.

    Parameters
    ----------
    system : ShimmySystem (or an object with a ``system`` attribute)
    speed : float
        Ground speed V, m/s.
    """

    def __init__(self, system, speed, _smooth_ok=False):
        system = as_system(system)
        if not system.piecewise_affine and not _smooth_ok:
            raise ShimmyInputError("method: the exact piecewise-affine flow needs piecewise-affine terms; "
                                   "use the smooth flow (shimmylib.exact.smooth) for this system")
        self.system = system
        self.speed = float(speed)
        self.n = n = system.n_states
        self.out = system.output
        st = _structure(system)
        self._lock = st["lock"]
        self.M = st["M"]
        self.terms = system.nonlinearities
        self.freeplay, self.coulomb, self.gate = st["freeplay"], st["coulomb"], st["gate"]
        self._all_engaged = st["all_engaged"]  # the spring pattern of the linear analysis
        self._Minv = st["Minv"]
        #: dA/dV of every mode without a stuck term: -M^-1 K1
        self._dA_dV = st["dA_dV"]
        self._eye = st["eye"]
        self._watch_rows = st["watch_rows"]
        self.speed_independent_watch = st["speed_independent_watch"]
        #: what initial_mode reads of the terms (:meth:`_mode_plan`; None: made on first use, or the general path)
        self._plan = st.get(("mode_plan", type(self))) or None
        key = (type(self), system, self.speed)
        tables = _SPEED_CACHE.get(key)
        if tables is None:
            patterns = st["patterns"]
            stack = st["A0_stack"] + self.speed * self._dA_dV
            lams, Ps = _la.eig(stack)  # every pattern's eigendecomposition in one call
            A_engaged = {e: stack[k] for k, e in enumerate(patterns)}
            eig_engaged, stacks, h = _pattern_eigs(patterns, lams, Ps)
            if stacks is not None:
                stacks = (stack,) + stacks
            tables = (A_engaged, h, {}, {}, eig_engaged, {}, stacks)
            if len(_SPEED_CACHE) > 64:
                _SPEED_CACHE.clear()
            _SPEED_CACHE[key] = tables
        #: -M^-1 (K(V) + engaged freeplay springs) = A0 + V dA/dV for each pattern of engaged springs;
        #: the sampling step for event bracketing (see module docstring); the modes built so far
        #: and the static-force data: shared by every flow of this system at this speed
        self._A_engaged, self.h, self._modes, self._static, self._eig_engaged, self._tables = tables[:6]
        #: every pattern's (A, lam, P, P^-1, |lam|, max |lam| + 1e-300, h, grid, exp(grid lam)) stacked in the
        #: order of the system's patterns (None if one of them is singular)
        self._pattern_stacks = tables[6]

    @property
    def K(self):
        """K(V), the linear stiffness matrix at this speed (computed on first use: stuck modes only)."""
        K = self.__dict__.get("_K")
        if K is None:
            K = self._K = self.system.stiffness_matrix(self.speed)
        return K

    def linear_state_matrix(self):
        """A(V) of the linear analysis (every freeplay spring engaged), as the system's state_matrix."""
        return self._A_engaged[self._all_engaged]

    def linear_eig(self):
        """``numpy.linalg.eig`` (eigenvalues, eigenvectors) of :meth:`linear_state_matrix` (computed once per speed)."""
        return self._eig_engaged.eig_of(self._all_engaged)

    # ---- modes ------------------------------------------------------------------------
    def active(self, mode, i):
        """Coulomb term i acts in ``mode`` (Eq. 99: not inside its gate's band)."""
        g = self.gate.get(i)
        return g is None or mode[g] != 0

    def _affine_sum(self, mode, stiffness=True):
        """K(V) + sum of the terms' J and the sum of their b in ``mode`` (force -J q + b); only the
        sum of b (as the second item, the first None) without ``stiffness``."""
        key = (self.system, mode)
        Jb = _AFFINE_CACHE.get(key)
        if Jb is None:
            J = np.zeros((self.n, self.n))
            b = np.zeros(self.n)
            for t, m in zip(self.terms, mode):
                if m == STUCK:
                    continue
                Ji, bi = t.affine(m)
                J = J + Ji
                b = b + bi
            if len(_AFFINE_CACHE) > 4096:
                _AFFINE_CACHE.clear()
            Jb = _AFFINE_CACHE[key] = (J, b)
        if not stiffness:
            return None, Jb[1].copy()
        return self.K + Jb[0], Jb[1].copy()

    @_one_thread_at_a_time
    def mode_data(self, mode):
        md = self._modes.get(mode)
        if md is None:
            md = self._build(mode)
            self._modes[mode] = md
        return md

    def _build(self, mode):
        n = self.n
        stuck = tuple(i for i in self.coulomb if mode[i] == STUCK)
        Kt, bt = self._affine_sum(mode, stiffness=bool(stuck))
        eig = None
        if not stuck:
            engaged = tuple(mode[j] != 0 for j in self.freeplay)
            A = self._A_engaged[engaged]
            eig = self._eig_engaged[engaged]
            md = _Mode(mode, A, self._Minv @ bt, eig=eig)
        else:
            A, b, static = stuck_field(self.M, Kt, bt, [self.terms[i] for i in stuck])
            static = dict(zip(stuck, static))
            md = _Mode(mode, A, b, stuck, static)
        md.h = self.h
        lam_abs = md.abs_max
        if lam_abs > 0:
            md.h = min(self.h, SAMPLE_FRACTION / lam_abs)
        shared = eig is not None and not md.augmented  # its lam is the pattern's: so are h, the grid, exp(grid lam)
        if shared and len(eig) > 3 and eig[3] is not None:
            md.grid, md.grid_exp = eig[3], eig[4]
        else:
            md.grid = md.h * np.arange(SAMPLES_PER_CHUNK + 1)
            if not md.defective:
                md.grid_exp = np.exp(md.grid[:, None] * md.lam[None, :])
            if shared:
                eig[3:5] = [md.grid, md.grid_exp]
        md._watch = _LazyWatch(self, md)
        return md

    def _surfaces(self, md, observe_zero):
        """The surfaces watched in a mode, merged where they coincide, with extremum tracking."""
        mode = md.key
        out = {}

        def add(c, d, tag):
            key = (tuple(c.tolist()), float(d))
            s = out.get(key)
            if s is None:
                s = out[key] = _Surface(c, d, tag)
                s.key = key
            else:
                s.tags.append(tag)

        eye = self._eye
        for i in self.coulomb:
            t = self.terms[i]
            if mode[i] == STUCK:
                tau, tau0 = md.static[i]
                add(tau, t.level - tau0, (_EXIT, i, 1))
                add(tau, -t.level - tau0, (_EXIT, i, -1))
            else:
                add(eye[t.state], 0.0, (_COULOMB, i))
        for j in self.freeplay:
            t = self.terms[j]
            if mode[j] >= 0:
                add(eye[t.state], t.half_width, (_EDGE, j, 1))
            if mode[j] <= 0:
                add(eye[t.state], -t.half_width, (_EDGE, j, -1))
        # the extremum of the output angle: its rate (row `out` of the field) vanishes
        row = md.A[self.out].tolist()
        d = -float(md.b[self.out])
        big = max(abs(x) for x in row)
        if big > 0.0:
            k = max(range(len(row)), key=lambda j: abs(row[j]))
            bmax = float(np.abs(md.b).max())
            if all(abs(x) <= PARALLEL_TOL * big for j, x in enumerate(row) if j != k) and abs(d) <= PARALLEL_TOL * bmax:
                add(eye[k], 0.0, (_PEAK,))  # q_out' = a q_k: the extremum is q_k = 0
            else:
                add(np.array(row), d, (_PEAK,))
        if observe_zero and not any(self.terms[j].state == self.out and mode[j] != 0 for j in self.freeplay):
            add(eye[self.out], 0.0, (_ZERO,))
        surfaces = list(out.values())
        # extremum tracking unless the surface's derivative is watched: g' = a g_o with d_o = 0
        bmax = float(np.abs(md.b).max())
        R = np.array([s.c for s in surfaces]) @ md.A
        R0 = (np.array([s.c for s in surfaces]) @ md.b).tolist()
        for s, r, r0 in zip(surfaces, R.tolist(), R0):
            rn = max(abs(x) for x in r)
            if rn == 0.0:
                s.track = False
                continue
            for o in surfaces:
                if o is s or o.d != 0.0:
                    continue
                if abs(r0) > PARALLEL_TOL * float(np.abs(s.c).sum()) * bmax:
                    break
                if o.unit is not None:
                    u = o.unit
                    par = all(abs(x) <= PARALLEL_TOL * rn for j, x in enumerate(r) if j != u)
                else:
                    ra = np.array(r)
                    a = (ra @ o.c) / (o.c @ o.c)
                    par = np.abs(ra - a * o.c).max() <= PARALLEL_TOL * rn
                if par:
                    s.track = False
                    break
        return surfaces

    def region_tol(self, j):
        return REGION_TOL * self.terms[j].half_width

    def static_force(self, mode, i, q):
        """Static force on Coulomb term i at q (its state held at 0) with the others in ``mode``."""
        tau, tau0 = self._static_data(mode, i)
        return float(tau @ q + tau0)

    def _static_data(self, mode, i):
        """(tau, tau0) of the static force ``T = tau . q + tau0`` of Coulomb term i in ``mode`` (see :func:`stuck_field`)."""
        m = list(mode)
        m[i] = STUCK
        m = tuple(m)
        st = self._static.get(m)
        if st is None:
            md = self._modes.get(m)
            if md is not None:
                st = md.static
            else:
                Kt, bt = self._affine_sum(m)
                stuck = tuple(k for k in self.coulomb if m[k] == STUCK)
                st = dict(zip(stuck, stuck_field(self.M, Kt, bt, [self.terms[k] for k in stuck])[2]))
            self._static[m] = st
        return st[i]

    def initial_mode(self, q):
        """The mode of a state q (Filippov convention where a Coulomb state is 0).

        Off the band edges, what :meth:`_initial_mode_general` computes, from the terms' numbers read
        once per system (:meth:`_mode_plan`): each freeplay region by value (the band edges and their
        tolerances as :meth:`FreeplaySpring.region` and :meth:`region_tol` give them), the gating
        (Eq. 99) and, where a Coulomb state is 0, its static force. On an edge (the direction of the
        motion decides the region) the general algorithm.
        """
        plan = self._plan
        if plan is None or plan[0] != REGION_TOL:  # (a changed REGION_TOL: made again)
            plan = self._mode_plan()
            if plan is None:
                return self._initial_mode_general(q)
        _, n_terms, coulomb, freeplay = plan
        v = np.asarray(q, dtype=float).tolist()  # the same numbers as Python floats (faster to read one by one)
        mode = [0] * n_terms
        for i, s, _, _ in coulomb:
            x = v[s]
            mode[i] = 1 if x > 0 else (-1 if x < 0 else 0)  # int(_sgn(x))
        regions = []
        for j, s, h, tol, up, down in freeplay:
            x = v[s]
            mode[j] = 1 if x > h else (-1 if x < -h else 0)  # provisional (regions by value)
            # region(x, +1, tol), equal to region(x, -1, tol) off the edges; on an edge: the general algorithm
            if x > up:
                regions.append(1)
            elif x < down:
                regions.append(-1)
            elif abs(x - h) <= tol or abs(x + h) <= tol:
                return self._initial_mode_general(q)
            else:
                regions.append(0)
        for i, _, g, _ in coulomb:  # the provisional gating, as the general algorithm's
            if g is not None and mode[g] == 0:
                mode[i] = 0
        for f, r in zip(freeplay, regions):
            mode[f[0]] = r
        for i, s, g, t in coulomb:
            if g is not None and mode[g] == 0:  # not active (Eq. 99)
                mode[i] = 0
            elif v[s] == 0.0:
                mode[i] = 0
                T = self.static_force(tuple(mode), i, q)
                mode[i] = STUCK if t.sticks(T) else t.slip_mode(T)
        return tuple(mode)

    def _mode_plan(self):
        """What :meth:`initial_mode` reads of the terms, once per system and class: (REGION_TOL, number
        of terms, [(Coulomb term, its state, its gate's term or None, the term)], [(freeplay term, its
        state, h, tol, h + tol, -h - tol)]); None where a subclass or a term redefines what it stands for
        (:meth:`active`, :meth:`region_tol`, :meth:`FreeplaySpring.region`): the general algorithm."""
        cls = type(self)
        key = ("mode_plan", cls)
        st = _structure(self.system)
        plan = st.get(key)
        if plan is None or (plan and plan[0] != REGION_TOL):
            terms = self.terms
            plan = False
            if (cls.active is PiecewiseAffineFlow.active and cls.region_tol is PiecewiseAffineFlow.region_tol
                    and all(type(terms[j]).region is FreeplaySpring.region for j in self.freeplay)):
                coulomb = [(i, terms[i].state, self.gate.get(i), terms[i]) for i in self.coulomb]
                freeplay = []
                for j in self.freeplay:
                    h = terms[j].half_width
                    tol = self.region_tol(j)
                    freeplay.append((j, terms[j].state, h, tol, h + tol, -h - tol))
                plan = (REGION_TOL, len(terms), coulomb, freeplay)
            st[key] = plan
        self._plan = plan or None
        return self._plan

    def _initial_mode_general(self, q):
        """The mode of a state q: the algorithm (the provisional mode's field on a band edge)."""
        terms = self.terms
        v = np.asarray(q, dtype=float).tolist()  # the same numbers as Python floats (faster to read one by one)
        mode = [0] * len(terms)
        for i in self.coulomb:
            mode[i] = int(_sgn(v[terms[i].state]))
        # directions of the freeplay states from a provisional field (regions by value)
        regions = []
        for j in self.freeplay:
            t = terms[j]
            x = v[t.state]
            mode[j] = 1 if x > t.half_width else (-1 if x < -t.half_width else 0)
            # the region whatever the direction (None: on an edge, where the direction decides it)
            tol = self.region_tol(j)
            r = t.region(x, 1.0, tol)
            regions.append(r if r == t.region(x, -1.0, tol) else None)
        for i in self.coulomb:  # the provisional mode is a real one (gated terms off): no extra mode built
            if not self.active(mode, i):
                mode[i] = 0
        if None in regions:
            md = self.mode_data(tuple(mode))
            f = md.field(q)
            for j in self.freeplay:
                t = terms[j]
                mode[j] = t.region(float(q[t.state]), _sgn(f[t.state]), self.region_tol(j))
        else:
            for j, r in zip(self.freeplay, regions):
                mode[j] = r
        for i in self.coulomb:
            t = terms[i]
            if not self.active(mode, i):
                mode[i] = 0
            elif v[t.state] == 0.0:
                mode[i] = 0
                T = self.static_force(tuple(mode), i, q)
                mode[i] = STUCK if t.sticks(T) else t.slip_mode(T)
        return tuple(mode)

    def field(self, mode, q):
        """The vector field q' of the mode at q."""
        return self.mode_data(mode).field(q)

    def state_in_mode(self, mode, q0, t):
        return self.mode_data(mode).state(q0, t)

    def transition(self, mode, t):
        """State transition matrix of the mode over a time t (exact)."""
        return self.mode_data(mode).transition(t)

    # ---- one affine segment: the first event ------------------------------------------
    def _side(self, s, g, gp, gpp, scale):
        """The side of surface s the motion is on or moves to."""
        if abs(g) > SIDE_TOL * scale:
            return 1.0 if g > 0 else -1.0
        if gp != 0.0:
            return 1.0 if gp > 0 else -1.0
        if gpp != 0.0:
            return 1.0 if gpp > 0 else -1.0
        return 0.0

    @_one_thread_at_a_time
    def next_event(self, md, q0, horizon, observe_zero, sides=None):
        """First event of the mode from q0 within ``horizon`` s: (t, surface, side) or None.

        ``sides`` maps surface keys to the side the motion moves to after the event just
        passed (whatever the rounding of the state). The search is the compiled kernel's
        (:func:`shimmylib.exact.kernel.segment`).
        """
        wt = md.watch(observe_zero)
        if md.defective:
            return self._next_event_expm(md, q0, horizon, wt.surfaces, sides)
        if not wt.surfaces:
            return None
        k, t, side = self._kernel_segment(md, observe_zero, q0, horizon, sides, None, False)
        return None if k < 0 else (t, wt.surfaces[k], side)

    def _kernel_segment(self, md, observe_zero, q0, horizon, sides, Phi, advance, q_out=None):
        """The kernel on one segment: (k, dt, side); the state (and Phi) advanced if ``advance``."""
        wt = md.watch(observe_zero)
        if wt.CP is None:
            wt.prepare(md)
        side_in = wt.side_in(sides)
        view = self._table(observe_zero)
        i = view.id_of(md)
        tab = view.tab
        if not tab.m_py[i]:  # through the table row: the driver's compiled specialization of the segment
            buf = view.side_in_buf
            buf[: len(side_in)] = side_in
            return segment_row(*tab.mode_args[:23], i, buf, q0, horizon, _NO_PHI if Phi is None else Phi,
                               Phi is not None, advance, _NO_Q if q_out is None else q_out)
        return segment(md.lam, md.abslam, md.lam_max, md.P, md.Pinv, md.qs, md.augmented, md.fixed_mask,
                       wt.CP, wt.S0, wt.absS0D, wt.fixedside, wt.track, side_in, md.grid, md.grid_exp, md.h,
                       q0, horizon, _NO_PHI if Phi is None else Phi, Phi is not None, advance,
                       _NO_Q if q_out is None else q_out)

    def _next_event_expm(self, md, q0, horizon, surfaces, sides):
        """next_event for a defective mode: states by expm on the grid, roots by bisection-Newton."""
        def q_at(t):
            return md.state(q0, t)

        funcs = []
        f0 = md.field(q0)
        for s in surfaces:
            g0 = float(s.c @ q0) - s.d
            gp0 = float(s.c @ f0)
            size = float(np.abs(s.c).max() * (np.abs(q0).max() + 1e-300) + abs(s.d))
            side = self._side(s, g0, gp0, float(s.c @ (md.A @ f0)), size)
            if s.tags[0][0] == _EXIT:
                side = -float(s.tags[0][2])
            elif sides is not None and s.key in sides:
                side = sides[s.key]
            if side != 0.0:
                funcs.append((s, side, size))
        h = md.h
        t0 = 0.0
        qa = q0
        while t0 < horizon and funcs:
            t1 = min(t0 + h, horizon)
            qb = q_at(t1)
            best = None
            for s, side, size in funcs:
                gb = float(s.c @ qb) - s.d
                if gb * side <= 0:
                    F = lambda t, s=s: (float(s.c @ q_at(t)) - s.d, float(s.c @ md.field(q_at(t))))  # noqa: E731
                    tr = _root(F, t0, t1, side, float(s.c @ qa) - s.d, gb, noise=ROOT_NOISE * size)
                    if best is None or tr < best[0]:
                        best = (tr, s, side)
            if best is not None:
                return best
            t0, qa = t1, qb
        return None

    # ---- the event-driven loop --------------------------------------------------------
    def _at_rest(self, md, q):
        """A stuck mode that never leaves: every exit surface stays uncrossed as t -> oo."""
        re = md.lam.real
        nz = np.abs(md.lam) > CONSTANT_TOL * (np.abs(md.lam).max() + 1e-300)
        if np.any(re[nz] >= 0):
            return False
        horizon = 40.0 / np.abs(re[nz]).min() if np.any(nz) else 1.0
        return self.next_event(md, q, horizon, False) is None

    def _step(self, md, q, horizon, observe_zero, sides, Phi):
        """One segment of the driver :meth:`propagate`: (event (dt, surface, side) or None, the
        state at the event or the horizon, Phi times the segment's transition matrix).

        Here the closed form (the compiled kernel; expm for a defective mode); the smooth flow
        overrides it with DOP853."""
        if md.defective:
            ev = self.next_event(md, q, horizon, observe_zero, sides)
            dt = horizon if ev is None else ev[0]
            return ev, md.state(q, dt), (None if Phi is None else md.transition(dt) @ Phi)
        wt = md.watch(observe_zero)
        if not wt.surfaces:
            return None, md.state(q, horizon), (None if Phi is None else md.transition(horizon) @ Phi)
        q_new = np.empty(self.n)
        k, dt, side = self._kernel_segment(md, observe_zero, q, horizon, sides, Phi, True, q_new)
        return (None if k < 0 else (dt, wt.surfaces[k], side)), q_new, Phi

    def _rests(self, md, q_start, q_end):
        """A stuck segment that met no event: is the gear at rest for ever (from its start state)?"""
        return self._at_rest(md, q_start)

    @_one_thread_at_a_time
    def propagate(self, q0, t_end, *, jacobian=False, observe_zero=False, stop_on=(), max_events=1_000_000,
                  record=True, speed_derivative=False):
        """Propagate q0 over [0, t_end] (or to the first event whose kind is in ``stop_on``).

        ``speed_derivative=True`` also gives ``FlowResult.dq_dspeed``, the derivative of the
        final state with respect to the ground speed V at fixed q0 and t_end (the
        variational equations, see :meth:`_speed_step`).

        Returns
        -------
        FlowResult
        """
        if speed_derivative and not self.system.piecewise_affine:
            raise NotImplementedError("speed_derivative: only for piecewise-affine flows (use a central difference)")
        q = np.array(q0, dtype=float)
        # the compiled driver is specialised on float t_end and int max_events: an int or a numpy
        # scalar here would compile it again (seconds) for the same arithmetic
        t_end, max_events = float(t_end), int(max_events)
        mode = self.initial_mode(q)
        t = 0.0
        Phi = self._eye.copy() if jacobian else None
        sv = np.zeros(self.n) if speed_derivative else None
        events = []
        segments = []
        stopped = None
        at_rest = False
        sides = None
        # closed-form flows: the compiled driver over the modes it has tabulated; the segments it
        # cannot do (a defective mode, a mode without surfaces; every segment of a flow that
        # overrides _step, the smooth flow) are the Python loop's below
        tab = self._table(observe_zero) if type(self)._step is PiecewiseAffineFlow._step else None
        if tab is not None:
            tab.want_sv = bool(speed_derivative)
        while t < t_end:
            md = self.mode_data(mode)
            if tab is not None and not tab.python_segment(md):
                mode, q, t, sides, stopped, at_rest = self._drive(tab, md, q, t, t_end, Phi, sv, sides, events,
                                                                  segments if record else None, stop_on, max_events)
                if stopped or t >= t_end:
                    break
                continue  # a Python segment next
            if record:
                segments.append((t, mode, q.copy()))
            ev, q_new, Phi = self._step(md, q, t_end - t, observe_zero, sides, Phi)
            if sv is not None:
                sv = self._speed_step(md, q, sv, t_end - t if ev is None else ev[0])
            if ev is None:
                if md.stuck and self._rests(md, q, q_new):
                    at_rest = True
                    if STOP_REST in stop_on:
                        stopped = STOP_REST
                q = q_new
                t = t_end
                break
            dt, surf, side = ev
            t += dt
            q, mode, Phi, sides, stopped = self._after_event(md, q_new, surf, side, t, Phi, events, stop_on, max_events)
            if sv is not None and mode != md.key:
                sv = self._speed_jump(md, mode, surf, q, sv)
            if stopped:
                break
        f_end = self.field(mode, q)
        res = FlowResult(q, t, Phi, f_end, events, segments, mode, stopped, at_rest)
        res.dq_dspeed = sv
        return res

    @_one_thread_at_a_time
    def _table(self, observe_zero):
        """The compiled driver's table of this speed (shared by its flows), with or without the zero of the output."""
        tab = self._tables.get(bool(observe_zero))
        if tab is None:
            tab = self._tables[bool(observe_zero)] = _TableView(self, observe_zero)
        return tab

    def _drive(self, tab, md, q, t, t_end, Phi, sv, sides, events, segments, stop_on, max_events):
        """Propagate with the compiled driver (:func:`shimmylib.exact.kernel.drive`) from mode ``md``
        until ``t_end``, a stop, or a mode it cannot do; tabulate on the way the switchings and modes
        it meets first. Returns (mode, q, t, sides, stopped, at_rest)."""
        tab.want_sv = sv is not None
        i = tab.id_of(md)
        T = tab.tab
        side_cur = tab.side_cur
        side_cur.fill(np.nan)
        if sides:
            sd = md.watch(tab.observe_zero).side_in(sides)
            side_cur[: len(sd)] = sd
        jac = Phi is not None
        phi = Phi if jac else _NO_PHI
        want_sv = sv is not None
        svb = sv if want_sv else _NO_Q
        stop_mask = T.stop_mask(tuple(stop_on))
        ev_t, ev_q, ev_tr = tab.ev_t, tab.ev_q, tab.ev_tr
        rec = segments is not None
        seg_t, seg_m, seg_q = tab.seg if rec else tab.no_seg
        q_start = tab.q_start
        k, side, code = -1, 0.0, 0
        stopped = None
        at_rest = False
        last = -1
        while True:
            status, i, t, n_ev, n_seg, k, side, code, lt = drive(
                *T.args(), i, q, t, t_end, phi, jac, svb, want_sv, side_cur, k, side, code, stop_mask,
                len(events), max_events, ev_t, ev_q, ev_tr, rec, seg_t, seg_m, seg_q, q_start)
            if lt >= 0:
                last = lt
            if n_ev:
                events += _switch_events(T.tr_py, ev_t, ev_q, ev_tr, n_ev)
            for e in range(n_seg):
                segments.append((float(seg_t[e]), T.keys[seg_m[e]], seg_q[e].copy()))
            if status == _kernel.MISS:
                tab.add_switch(i, k, side, code, q)  # then apply it: (k, side, code) pending
            elif status == _kernel.NEED_DSPEED:
                tab.add_speed_data(i)
            elif status != _kernel.FULL:
                break
        md = tab.mode_of(i)
        if status == _kernel.STOPPED:
            kind = T.tr_py[last][0]
            stopped = kind if kind in stop_on else STOP_MAX_EVENTS
        elif status == _kernel.DONE_STUCK:
            if self._rests(md, q_start, q):
                at_rest = True
                if STOP_REST in stop_on:
                    stopped = STOP_REST
        sides = T.tr_py[last][3] if last >= 0 else sides
        return md.key, q, t, sides, stopped, at_rest

    def propagate_events(self, q0, t_end, bufs):
        """``propagate(q0, t_end, jacobian=True, record=False)`` through the compiled driver alone, with
        the events left in arrays (for a caller that reads them at most once, e.g. Newton shooting).

        The same propagation as :meth:`propagate` (the same driver, tables and switchings, so the same
        numbers), without its :class:`FlowResult` and :class:`SwitchEvent` objects. ``bufs`` is the
        caller's list ``[ev_t, ev_q, ev_tr]`` of event arrays (grown in place when full; the events of
        the propagation are their first rows). Returns (q, t, Phi, final mode, its A and b (the
        table row's: ``field = A q + b``), number of events, stopped, at_rest), or None where :meth:`propagate`'s Python loop is needed (a segment the
        driver cannot do, or a flow that overrides the segment), and then nothing is propagated.
        :meth:`events_of` turns the arrays into SwitchEvents.
        """
        with self._lock:  # inline: this is the hot path (see _one_thread_at_a_time)
            t_end = float(t_end)
            if type(self)._step is not PiecewiseAffineFlow._step or not t_end > 0.0:
                return None
            q = np.array(q0, dtype=float)
            key = self.initial_mode(q)
            view = self._tables.get(False) or self._table(False)
            view.want_sv = False
            i = view.ids.get(key)  # a row of this speed (its _Mode not needed)
            if i is None:
                i = view.id_of(self.mode_data(key))
            T = view.tab
            if T.m_py[i]:
                return None
            ctx = view.__dict__.get("_events_ctx")
            if ctx is None:  # what every call passes the driver (the view's work arrays)
                ctx = view._events_ctx = (view.side_cur, T.stop_mask(())) + view.no_seg + (view.q_start,)
            side_cur, stop_mask, seg_t, seg_m, seg_q, q_start = ctx
            side_cur.fill(np.nan)
            Phi = self._eye.copy()
            k, side, code = -1, 0.0, 0
            t = 0.0
            n_ev = 0
            ev_t, ev_q, ev_tr = bufs
            while True:
                if n_ev:
                    ev_t, ev_q, ev_tr = bufs[0][n_ev:], bufs[1][n_ev:], bufs[2][n_ev:]
                status, i, t, n_new, _, k, side, code, _ = drive(
                    *T.args(), i, q, t, t_end, Phi, True, _NO_Q, False, side_cur, k, side, code, stop_mask,
                    n_ev, 1_000_000, ev_t, ev_q, ev_tr, False, seg_t, seg_m, seg_q, q_start)
                n_ev += n_new
                if status <= _STOPPED:  # DONE, DONE_STUCK, STOPPED
                    break
                if status == _MISS:
                    view.add_switch(i, k, side, code, q)  # then apply it: (k, side, code) pending
                elif status == _FULL:
                    cap = 2 * len(bufs[0])
                    bufs[:] = [np.resize(bufs[0], cap), np.resize(bufs[1], (cap, self.n)), np.resize(bufs[2], cap)]
                elif status == _NEED_DSPEED:
                    view.add_speed_data(i)
                else:  # PYSEG
                    return None
            stopped = None
            at_rest = False
            if status == _STOPPED:
                stopped = STOP_MAX_EVENTS
            elif status == _DONE_STUCK:
                at_rest = self._rests(view.mode_of(i), q_start, q)
            return q, t, Phi, T.keys[i], T.m_A[i], T.m_b[i], n_ev, stopped, at_rest

    @_one_thread_at_a_time
    def events_of(self, bufs, n_ev):
        """The SwitchEvents of the first ``n_ev`` rows of :meth:`propagate_events`'s event arrays."""
        return _switch_events(self.switchings(), *bufs, n_ev)

    def switchings(self):
        """The Python data of the switchings that :meth:`propagate_events`'s event arrays index (a list
        only ever appended to: the indices of a propagation stay valid)."""
        return self._table(False).tab.tr_py

    # ---- the derivative with respect to the ground speed (variational equations) ----------
    @_one_thread_at_a_time
    def speed_derivative_data(self, md):
        """(dA/dV, db/dV, {i: dtau_i/dV}) of a mode: K(V) = K0 + V K1 enters A linearly.

        Unstuck: ``A = -M^-1 (K + J)``, so ``dA/dV = -M^-1 K1`` and ``db/dV = 0``. Stuck:
        the pinned equations of :func:`stuck_field` are linear in K, so the same solve with
        K1 (and no forcing) gives dA/dV and the static force's ``dtau/dV``.
        """
        d = getattr(md, "dspeed", None)
        if d is None:
            K1 = self.system.stiffness_derivative(self.speed)
            if not md.stuck:
                d = (self._dA_dV, np.zeros(self.n), {})
            else:
                A1, b1, st1 = stuck_field(self.M, K1, np.zeros(self.n), [self.terms[i] for i in md.stuck])
                d = (np.ascontiguousarray(A1), b1, {i: tau for i, (tau, _) in zip(md.stuck, st1)})
            md.dspeed = d
        return d

    @_one_thread_at_a_time
    def _speed_step(self, md, q0, sv, dt):
        """s(dt) of s' = A s + dA/dV q + db/dV over one segment from q0, s(0) = sv, exact for an
        affine mode: in its eigenbasis (:func:`shimmylib.exact.kernel.speed_step`), or for a
        defective mode the exponential of the block matrix [[A, 0, b], [dA/dV, A, db/dV], [0, 0, 0]]."""
        n = self.n
        Ap, bp, _ = self.speed_derivative_data(md)
        if not md.defective:
            view = self._table(False)
            i = view.id_of(md)
            tab = view.tab
            if not tab.m_py[i]:  # through the table row: the driver's compiled specialization
                if not tab.m_hassv[i]:
                    view.add_speed_data(i)
                return speed_step_row(tab.m_ne, tab.m_lam, tab.m_P, tab.m_Pinv, tab.m_qs, tab.m_aug, tab.m_fixed,
                                      tab.m_Ap, tab.m_bp, i, q0, sv, dt)
            return speed_step(md.lam, md.P, md.Pinv, md.qs, md.augmented, md.fixed_mask, q0, sv, Ap, bp, dt)
        B = np.zeros((2 * n + 1, 2 * n + 1))
        B[:n, :n] = md.A
        B[:n, 2 * n] = md.b
        B[n:2 * n, :n] = Ap
        B[n:2 * n, n:2 * n] = md.A
        B[n:2 * n, 2 * n] = bp
        E = scipy.linalg.expm(B * dt)
        return E[n:2 * n, :n] @ q0 + E[n:2 * n, n:2 * n] @ sv + E[n:2 * n, 2 * n]

    def _speed_jump(self, md, new_mode, surf, q, sv):
        """s+ = s- + (f+ - f-) (c . s- + dc/dV . q - dd/dV) / (c . f-) at a switching on ``surf``
        (the saltation of the speed derivative: the event time moves with V). Of the surfaces
        only a stuck term's exit ``tau . q = +-level - tau0`` moves with V (tau0 does not)."""
        fm = self.field(md.key, q)
        fp = self.field(new_mode, q)
        c = surf.c
        num = float(c @ sv)
        tag = surf.tags[0]
        if tag[0] == _EXIT:
            num += float(self.speed_derivative_data(md)[2][tag[1]] @ q)
        return sv + (fp - fm) * (num / float(c @ fm))

    def _after_event(self, md, q, surf, side, t, Phi, events, stop_on, max_events):
        """Switch at an event: the new mode, the exact surface value, the saltation matrix, the record.

        Returns (q, mode, Phi, sides, stopped).
        """
        kind, new_mode, term, peak, sides = self._switch(md, q, surf, side)
        if surf.snap:
            if kind in (REVERSAL, STICK, GRAZE, EXTREMUM):
                q[surf.unit] = 0.0
        if Phi is not None and new_mode != md.key:
            # saltation S = I + (f+ - f-) n^T / (n^T f-)
            saltate(Phi, self.field(md.key, q), self.field(new_mode, q), surf.c)
        events.append(SwitchEvent(t, q.copy(), kind, term, peak))
        stopped = kind if kind in stop_on else (STOP_MAX_EVENTS if len(events) >= max_events else None)
        return q, new_mode, Phi, sides, stopped

    def _switch(self, md, q, surf, side):
        """(kind, new mode, term name, peak?, {surface key: side after}) at an event on ``surf``."""
        kind, mode, term, peak, after = self._switch_side(md, q, surf, side)
        return kind, mode, term, peak, self._sides_after(surf, kind, after)

    def _sides_after(self, surf, kind, after):
        """{surface key: side} after an event of ``kind`` on ``surf`` (the unstuck state's surface too)."""
        sides = {surf.key: after}
        if kind == UNSTICK:
            t = self.terms[surf.tags[0][1]]
            sides[(tuple(self._eye[t.state]), 0.0)] = after
        return sides

    def _switch_side(self, md, q, surf, side):
        mode = list(md.key)
        terms = self.terms
        peak = any(tg[0] == _PEAK for tg in surf.tags)
        direction = -side  # crossing from side `side` to the other
        for tg in surf.tags:
            if tg[0] == _COULOMB and mode[tg[1]] in (1, -1):
                i = tg[1]
                t = terms[i]
                s = mode[i]
                T = self.static_force(md.key, i, q)
                s_new = -s
                if s_new * T > t.level:
                    mode[i] = s_new
                    return REVERSAL, tuple(mode), t.name, peak, float(s_new)
                if t.sticks(T):
                    mode[i] = STUCK
                    return STICK, tuple(mode), t.name, peak, 0.0
                return GRAZE, md.key, t.name, peak, float(s)
            if tg[0] == _EXIT:
                i, sg = tg[1], tg[2]
                mode[i] = sg
                return UNSTICK, tuple(mode), terms[i].name, peak, float(sg)
        for tg in surf.tags:
            if tg[0] == _EDGE:
                j, edge = tg[1], tg[2]
                t = terms[j]
                if edge > 0:
                    r_new = 1 if direction > 0 else 0
                else:
                    r_new = -1 if direction < 0 else 0
                mode[j] = r_new
                for i in self.coulomb:
                    if self.gate.get(i) == j:
                        if self.active(mode, i):
                            if mode[i] == 0:
                                x = q[terms[i].state]
                                mode[i] = int(_sgn(x)) if x != 0 else 0
                        elif mode[i] != STUCK:
                            mode[i] = 0
                kind = BAND_EXIT if r_new != 0 else BAND_ENTRY
                return kind, tuple(mode), t.name, peak, float(direction)
        if peak:
            f = md.field(q)
            acc = float(surf.c @ f) if surf.unit is None else float(f[surf.unit])  # g' on the surface g = 0
            d = math.copysign(1.0, acc) if acc != 0 else -side
            return EXTREMUM, md.key, None, True, d
        if any(tg[0] == _ZERO for tg in surf.tags):
            return (ZERO_UP if direction > 0 else ZERO_DOWN), md.key, None, False, float(direction)
        return "crossing", md.key, None, False, float(direction)
