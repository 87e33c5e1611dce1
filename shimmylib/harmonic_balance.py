"""Harmonic balance (first harmonic, describing function) at the true speed.

The multiple-scales solution (:mod:`shimmylib.multiple_scales`) expands the linear part
about V0 and omega0. Harmonic balance keeps the whole linear part ``L(s, V) = s M + K(V)``
at the true speed V and truncates only the higher harmonics of the motion (the
Krylov-Bogoliubov / describing-function method of the paper's introduction).

The first-harmonic balance
--------------------------
A cycle is approximated by ``q(t) = Re[X u e^{i omega t}]`` with ``u`` normalised so that
the output coordinate (theta) is ``X cos(omega t)``: ``X`` is its peak. Substituted in
``M q' + K(V) q = F(q)`` (Eq. 1) and keeping the ``e^{i omega t}`` terms,

    (i omega M + K(V)) X u = F1(X u),     F1(Q) = (1/pi) int_0^{2 pi} F(Re[Q e^{i psi}]) e^{-i psi} d psi

``F1`` is twice the Fourier coefficient f^(+1) of Eqs. (24)-(25) along ``q0 = Re[Q e^{i psi}]``
and is computed by the same switching-phase quadrature as the multiple-scales method
(:func:`shimmylib.multiple_scales.fourier_coefficient`, here batched over many phasors:
:func:`first_harmonics`), generic for any term, the Eq. (99) gating included (it is in
the terms' forces and switching surfaces).

When every nonlinear force acts in one row ``r`` of the equations (the torque row of the
Appendix A gear; "single input"), the other rows are linear and fix ``u`` from omega
alone: ``u(s) = L(s)^-1 e_r / G(s)`` with ``G(s) = e_out^T L(s)^-1 e_r`` the transfer
function from the force row to the output. The balance is then one complex equation,

    D(X, s) = 1 / G(s) + N(X, s) = 0  at s = i omega,     N(X, s) = -e_r^T F1(X u(s)) / X

(equivalently ``det(L(i omega, V) + N e_r e_out^T) = 0``), with ``N`` the describing
function of all the terms together (the torque per unit peak output, with its phase).
Its roots (X, omega) are found by a method that cannot miss a close pair: for each X
on a logarithmic grid (with points on both sides of every switching amplitude, where N
has a kink) the frequency equation Re D = 0 is solved for every omega in a frequency
range (sign changes and extrema on a grid, Brent), and the amplitude equation g(X) = Im D(X, i omega(X))
is bracketed in X by sign changes and by its extrema between grid points, as
:meth:`shimmylib.multiple_scales.MultipleScales.amplitude_roots` does. Each branch
omega_k(X) of the frequency equation is followed over the runs of grid points with the same
number of frequency roots; in a grid cell where that number changes (a fold of the
frequency curve) no root is sought. The Appendix A gear has one frequency root at every X
(Re D = k1 - I omega^2 + ... falls monotonically with omega; tested). Nor is a root sought
in a frequency cell where the computed Re D is rounding at both ends and Im D is not
(:func:`_rounding_points`: a term integrated by quadrature far larger than Re D, such as
an orifice damper of 1e30 lbf*in*s**2/rad**2): D has no zero there whatever the sign of
that rounding.

Cost: the root search evaluates D on the imaginary axis only (:meth:`HarmonicBalance.axis_balance`),
where a term may supply its describing function in closed form (:func:`term_closed_forms`:
the built-in freeplay and gated Coulomb terms do); the other terms go through the
quadrature, the linear part is solved once per frequency for the whole amplitude grid.
Stability (below) and :meth:`HarmonicBalance.balance` always use the quadrature, which the
tests hold the closed forms and the roots against.

Stability (generalised Loeb criterion)
--------------------------------------
The quasi-static characteristic equation of the describing-function system is
``D(X, s) = 0`` with ``s = sigma + i omega``; a cycle is the root with sigma = 0. Perturb the
amplitude, X -> X + dX: the root moves by (d sigma, d omega) with
``D_sigma d sigma + D_omega d omega = -D_X dX``, so

    d sigma / dX = -det[D_X, D_omega] / det[D_sigma, D_omega],    det[a, b] = Im(conj(a) b)

and the cycle is stable when ``d sigma / dX < 0`` (a larger amplitude decays, a smaller one
grows). This is Loeb's criterion (J. M. Loeb, "Advances in nonlinear servo theory", in
*Frequency Response*, R. Oldenburger ed., Macmillan 1956; A. Gelb and W. E. Vander Velde,
*Multiple-Input Describing Functions and Nonlinear System Design*, McGraw-Hill 1968,
Sec. 2.6: for N analytic in s it reads ``U_X W_omega - U_omega W_X > 0`` with D = U + i W).
Here N is not analytic in s (the friction term's first harmonic follows the phase of
theta_dot, ``N ~ s / |s|``), so ``D_sigma`` is computed from its definition: N at complex s is
the first harmonic along the motion with phasor ``u(s)`` (theta_dot's phasor is ``s X``), by
central differences. The criterion speaks only for the cycle's own mode; the cycle is also
called unstable if another eigenvalue of the equivalent linear system (N frozen at the
cycle as stiffness Re N and viscous damping Im N / omega on the output) lies in the right
half-plane.

Closed forms for the Appendix A gear
------------------------------------
Both built-in terms act in the torque row on theta and theta_dot, so N = N(X) only:

* freeplay (Eq. 3): the net spring k_theta (theta - clip(theta)) is a dead zone of half width
  theta_fp: :func:`dead_zone_describing_function`; the term's own N is that minus k_theta
  (K(V) holds the full k_theta).
* gated Coulomb friction (Eqs. 2, 99): with theta = X cos psi, theta_dot = -X omega sin psi and
  the friction on only where |cos psi| >= r = theta_fp / X, the first harmonic of the torque
  ``-C sgn(theta_dot)`` is ``-i (C/pi) int sgn(sin psi) sin psi [|cos psi| >= r] d psi =
  -i (4 C / pi) (1 - r)``: an equivalent viscous damping
  ``c_eq = 4 C (1 - theta_fp / X) / (pi X omega)`` (:func:`coulomb_equivalent_damping`);
  without gating (or without freeplay) r = 0, the classical ``4 C / (pi X omega)``.
"""

from functools import cached_property

import numpy as np
import scipy.linalg
from scipy.optimize import brentq, minimize_scalar, root

from .cycles import Branch, LimitCycle, TurningPoint
from .errors import ShimmyInputError
from .exact.tolerances import (
    ARC_MIN,
    EXTREMUM_XTOL,
    FLAT_NOISE,
    KINK_GRID_START,
    KINK_SIDE,
    ROOT_RTOL,
    ROOT_XTOL,
    SAME_ROOT_RTOL,
    SLOPE_STEP,
    TURNING_XTOL,
)
from .multiple_scales import _opposite

__all__ = [
    "METHOD",
    "HarmonicBalance",
    "system_terms",
    "output_index",
    "first_harmonics",
    "term_closed_forms",
    "harmonic_balance",
    "limit_cycles",
    "harmonic_balance_branch",
    "dead_zone_describing_function",
    "coulomb_equivalent_damping",
    "gear_describing_function",
    "claim_value",
    "control_loop",
    "control_intersections",
    "DEFAULT_AMPLITUDE_RANGE",
]

#: The method name in results, the CLI and the JSON.
METHOD = "harmonic-balance"

#: Peak amplitudes X (rad) searched for cycles unless told otherwise (as the perturbation method).
DEFAULT_AMPLITUDE_RANGE = (1e-9, 1.0)

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(24)  # as multiple_scales.fourier_coefficient

#: A sign change of Re D whose converged |Re D| is above this fraction of the bracket's end
#: values is a pole of 1/G (a zero of the transfer function on the axis), not a root.
_POLE_TOL = 1e-6

#: Re D(X, i omega) at a point is rounding (unresolved) when ``|Re D| < _RESOLUTION |N_q|``, N_q the
#: part of N integrated by quadrature (:func:`_rounding_points`). The first harmonic of a term in
#: phase with theta_dot (an orifice damper: N = i (8/3 pi) c X omega**2, no real part) comes out
#: with a real part of rounding: the quadrature's (at most 2.7e-13 |N_q| on the damper gear, X
#: from 1e-9 to 1 rad, omega from 1 to 1e4 rad/s) plus the phase error of the computed phasor
#: u(i omega), which grows with the speed (|u_theta_dot / (i omega) - 1| = 9e-14 at V/V0 = 1.2,
#: 2e-11 at 1e3, 1.9e-8 at 1e6); any coefficient c (the force is linear in c). On the damper gear
#: at c = 50 and 1e4 lbf*in*s**2/rad**2 every point of the scan grid has |Re D| above 5.7e-3 |N_q|
#: (V/V0 = 0.5 to 31; tests/test_hb_absurd.py). The bound sits between the two: 50x above the
#: largest rounding, 5700x below the smallest real value.
_RESOLUTION = 1e-6


# ------------------------------------------------------------------------------------------
# the adapter to the one gear definition (switching to ShimmySystem: change these two)
# ------------------------------------------------------------------------------------------
def system_terms(system):
    """The nonlinear terms of ``system`` (each with ``.force(Q)`` and ``.surfaces``)."""
    from .multiple_scales import model_terms

    return tuple(model_terms(system))


def output_index(system):
    """The index of the reported output coordinate (theta) in the state vector."""
    from .system.system import as_system

    return getattr(as_system(system), "output", 1)


def _linear_stiffness(system, speed):
    """K(V) paired with the terms of :func:`system_terms` (freeplay springs engaged, issue 8)."""
    from .linear import linear_stiffness

    return linear_stiffness(system, speed)


def term_closed_forms(system, terms):
    """Closed-form describing functions of the built-in terms, one per term (None: use the quadrature).

    A closed form is ``N_term(X, omega)``, vectorised (broadcast), valid on the imaginary axis
    s = i omega, in the convention of :meth:`HarmonicBalance.balance` (the term's force per
    unit peak output, ``-e_r^T F1 / X``). The system's own terms supply them by their kind:

    * a :class:`~shimmylib.system.FreeplaySpring` on the output coordinate (Eq. 3) gives
      ``N_dz(X) - k`` (:func:`dead_zone_describing_function`; the linear part holds k engaged);
    * a :class:`~shimmylib.system.CoulombFriction` on the output's rate (the row
      ``q_out' = q_state`` of the system), gated (Eq. 99) by a freeplay on the output or not
      gated, gives ``i omega c_eq(X, omega)`` (:func:`coulomb_equivalent_damping`).

    Any other term, or a built-in term in another geometry, gets None and is integrated by
    the switching-phase quadrature.
    """
    from .system import CoulombFriction, FreeplaySpring
    from .system.system import as_system

    sys_ = as_system(system)
    out_index = sys_.output
    by_name = {t.name: t for t in sys_.nonlinearities}
    # the output's rate: q_out' = q_j exactly, at every speed (a kinematic row)
    rows = [sys_.state_matrix(v)[out_index] for v in (0.0, 1.0)]
    rate = None
    for j in range(sys_.n_states):
        e = np.zeros(sys_.n_states)
        e[j] = 1.0
        if all(np.allclose(r, e, rtol=0, atol=1e-12 * max(1.0, np.abs(r).max())) for r in rows):
            rate = j
    out = []
    for t in terms:
        term = by_name.get(t.name)
        f = None
        if isinstance(term, FreeplaySpring) and term.state == out_index:

            def f(X, omega, k=term.stiffness, fp=term.half_width):
                return np.broadcast_to(dead_zone_describing_function(X, k, fp) - k, np.broadcast_shapes(np.shape(X), np.shape(omega)))

        elif isinstance(term, CoulombFriction) and rate is not None and term.state == rate:
            gate = term.gate if term.gated_by else ()
            if not gate or gate[0] == out_index:
                fp = gate[1] if gate else 0.0

                def f(X, omega, c=term.level, fp=fp, gated=bool(gate)):
                    return 1j * omega * coulomb_equivalent_damping(X, omega, c, fp, gated)

        out.append(f)
    return out


# ------------------------------------------------------------------------------------------
# first harmonics by switching-phase quadrature
# ------------------------------------------------------------------------------------------
def first_harmonics(force, phasors, surfaces=()):
    """First-harmonic coefficients F1 of a force along the motions ``Re[Q e^{i psi}]``.

    ``F1(Q) = (1/pi) int_0^{2 pi} F(Re[Q e^{i psi}]) e^{-i psi} d psi``, i.e. twice the f^(+1) of
    Eqs. (24)-(25) with ``2 A u = Q``. The same quadrature as
    :func:`shimmylib.multiple_scales.fourier_coefficient` (the integral split at the
    switching phases of every surface, found in closed form, and each piece by 24-point
    Gauss-Legendre), batched over many phasors: surfaces a motion does not reach give
    empty pieces of zero weight.

    Parameters
    ----------
    force : callable
        Vectorised force, ``force(Q)`` for states of shape (N, n) returns (N, n).
    phasors : array_like (complex), shape (B, n) or (n,)
    surfaces : sequence of (c, d)

    Returns
    -------
    numpy.ndarray (complex), shape (B, n) (or (n,) for one phasor)
    """
    Q = np.asarray(phasors, dtype=complex)
    single = Q.ndim == 1
    Q = np.atleast_2d(Q)
    B, n = Q.shape
    breaks = [np.zeros(B), np.full(B, 2 * np.pi)]
    for c, d in surfaces:
        cq = Q @ np.asarray(c, dtype=float)
        radius = np.abs(cq)
        reach = (radius > 0) & (abs(d) <= radius)
        phi = np.angle(cq)
        half = np.arccos(np.clip(d / np.where(radius > 0, radius, 1.0), -1.0, 1.0))
        breaks += [np.where(reach, (-phi + half) % (2 * np.pi), 0.0), np.where(reach, (-phi - half) % (2 * np.pi), 0.0)]
    breaks = np.sort(np.column_stack(breaks), axis=1)
    a, b = breaks[:, :-1], breaks[:, 1:]
    half = 0.5 * (b - a)
    half = np.where(b - a > ARC_MIN, half, 0.0)
    psi = (0.5 * (a + b))[..., None] + half[..., None] * _GAUSS_NODES  # (B, pieces, 24)
    w = (half[..., None] * _GAUSS_WEIGHTS).reshape(B, -1) / np.pi
    psi = psi.reshape(B, -1)
    cos, sin = np.cos(psi), np.sin(psi)
    q = Q.real[:, None, :] * cos[..., None] - Q.imag[:, None, :] * sin[..., None]  # Re[Q e^{i psi}], (B, P, n)
    F = np.asarray(force(q.reshape(-1, n)), dtype=float).reshape(B, -1, n)
    out = np.einsum("bp,bpn->bn", w * cos, F) - 1j * np.einsum("bp,bpn->bn", w * sin, F)
    return out[0] if single else out


# ------------------------------------------------------------------------------------------
# the describing-function system
# ------------------------------------------------------------------------------------------
class HarmonicBalance:
    """First-harmonic balance of a system ``M q' + K(V) q = sum of terms`` (see the module).

    Parameters
    ----------
    system : object
        Provides ``mass_matrix()`` and ``stiffness_matrix(V)``.
    terms : sequence
        Nonlinear terms with ``.force(Q)`` (vectorised, (N, n) -> (N, n)) and ``.surfaces``.
    output : int
        Index of the output coordinate whose peak is the amplitude X (theta).
    frequency_range : (float, float), optional
        omega (rad/s) searched for the frequency equation. Default: 1e-2 to 1e2 times the
        largest eigenvalue modulus of the linear system at the speed asked for.
    frequency_points : int
        Grid points of the frequency scan (logarithmic; two roots between grid points are
        caught by the extremum check, as in amplitude).

    Raises
    ------
    ShimmyInputError
        If the nonlinear forces act in more than one row (the method needs a single input).
    """

    def __init__(self, system, terms, output, frequency_range=None, frequency_points=32, closed_forms=None):
        self.system = system
        self.terms = tuple(terms)
        closed = list(closed_forms) if closed_forms is not None else [None] * len(self.terms)
        if len(closed) != len(self.terms):
            raise ValueError("closed_forms: one entry (a callable or None) per term")
        self._closed = [f for f in closed if f is not None]
        self._generic = tuple(t for t, f in zip(self.terms, closed) if f is None)
        self._generic_surfaces = _unique_surfaces(self._generic)
        self.output = int(output)
        self.frequency_range = frequency_range
        self.frequency_points = int(frequency_points)
        self.M = np.asarray(system.mass_matrix(), dtype=float)
        self.n = self.M.shape[0]
        self.input_row = self._input_row()

    def _input_row(self):
        """The one row in which the nonlinear forces act (found by sampling states)."""
        if not self.terms:
            return None
        rng = np.random.default_rng(12345)
        q = rng.standard_normal((400, self.n)) * np.geomspace(1e-9, 1e2, 400)[:, None]
        rows = set()
        for t in self.terms:
            F = np.asarray(t.force(q))
            rows |= set(np.flatnonzero(np.any(F != 0, axis=0)).tolist())
        if len(rows) > 1:
            raise ShimmyInputError(
                f"method: harmonic balance needs the nonlinear forces in one row of the equations; "
                f"they act in rows {sorted(rows)}"
            )
        return rows.pop() if rows else None

    @cached_property
    def surfaces(self):
        """Every switching surface (c, d) of the terms, each once."""
        return _unique_surfaces(self.terms)

    # ---- linear part ---------------------------------------------------------------------
    def linear_response(self, s, speed):
        """(1/G(s), u(s)): ``G = e_out^T L(s)^-1 e_r`` and ``u = L^-1 e_r / G`` (u[out] = 1), vectorised in s."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        K = np.asarray(_linear_stiffness(self.system, speed), dtype=float)
        L = s[:, None, None] * self.M + K
        e = np.zeros((len(s), self.n, 1), dtype=complex)
        e[:, self.input_row, 0] = 1.0
        x = np.linalg.solve(L, e)[..., 0]
        g = x[:, self.output]
        return 1.0 / g, x / g[:, None]

    # ---- describing function and the balance ----------------------------------------------
    def describing_function(self, amplitude, s, speed):
        """N(X, s) = -e_r^T F1(X u(s)) / X, all terms together, vectorised in s."""
        _, u = self.linear_response(s, speed)
        return self._df(amplitude, u)

    def _force(self, q):
        return sum(t.force(q) for t in self.terms)

    def _df(self, amplitude, u):
        # one quadrature for all terms, split at the switching phases of every surface (each
        # piece stays smooth for every term, so the sum is integrated as each term alone)
        F1 = first_harmonics(self._force, amplitude * u, self.surfaces)
        return -F1[:, self.input_row] / amplitude

    def balance(self, amplitude, s, speed):
        """D(X, s) = 1/G(s) + N(X, s); a cycle is a root at s = i omega (vectorised in s)."""
        inv_g, u = self.linear_response(s, speed)
        return inv_g + self._df(amplitude, u)

    def axis_balance(self, amplitude, omega, speed, response=None, quadrature_size=False):
        """D(X, i omega) on the imaginary axis, as :meth:`balance`, the terms' closed forms used where given.

        ``amplitude`` and ``omega`` broadcast; ``response`` is ``linear_response(1j * omega,
        speed)`` if already computed (omega 1-d). The terms without a closed form are
        integrated by :func:`first_harmonics`. With ``quadrature_size``, also ``|N_q|``, the
        modulus of the part of N so integrated (0 where every term has a closed form): the
        scale of the rounding of D (:func:`_rounding_points`).
        """
        omega = np.asarray(omega, dtype=float)
        inv_g, u = self.linear_response(1j * omega.ravel(), speed) if response is None else response
        inv_g, u = inv_g.reshape(omega.shape), u.reshape(omega.shape + (self.n,))
        if quadrature_size:
            N, size = self._axis_df(amplitude, omega, u, quadrature_size=True)
            return inv_g + N, size
        return inv_g + self._axis_df(amplitude, omega, u)

    def _axis_df(self, amplitude, omega, u, quadrature_size=False):
        X = np.asarray(amplitude, dtype=float)
        shape = np.broadcast_shapes(X.shape, omega.shape)
        N = np.zeros(shape, dtype=complex)
        for f in self._closed:
            N = N + f(X, omega)
        if self._generic:
            Xb = np.broadcast_to(X, shape).ravel()
            Q = Xb[:, None] * np.broadcast_to(u, shape + (self.n,)).reshape(-1, self.n)
            force = lambda q: sum(t.force(q) for t in self._generic)  # noqa: E731
            F1 = first_harmonics(force, Q, self._generic_surfaces)[:, self.input_row]
            N_q = (F1 / Xb).reshape(shape)
            N = N - N_q
        if quadrature_size:
            return N, (np.abs(N_q) if self._generic else np.zeros(shape))
        return N

    def _d(self, amplitude, omega, speed):
        """:meth:`axis_balance` at one (X, omega) (the same operations, without the batching)."""
        e = np.zeros(self.n, dtype=complex)
        e[self.input_row] = 1.0
        x = np.linalg.solve(1j * omega * self.M + np.asarray(_linear_stiffness(self.system, speed), dtype=float), e)
        g = x[self.output]
        return complex(1.0 / g + self._axis_df(amplitude, np.asarray(float(omega)), x / g))

    # ---- frequency equation -----------------------------------------------------------------
    def frequency_grid(self, speed):
        """The omega grid (rad/s) of the frequency scan at ``speed``."""
        if self.frequency_range is not None:
            lo, hi = self.frequency_range
        else:
            K = np.asarray(_linear_stiffness(self.system, speed), dtype=float)
            lam = scipy.linalg.eigvals(-K, self.M)
            lam = lam[np.isfinite(lam)]
            ref = float(np.max(np.abs(lam))) if lam.size and np.max(np.abs(lam)) > 0 else 1.0
            lo, hi = 1e-2 * ref, 1e2 * ref
        grid = np.geomspace(lo, hi, self.frequency_points)
        for w in self.transfer_zeros(speed):  # 1/G has a pole there: a sign change of Re D that is no root
            if w.imag > 0 and lo < w.imag < hi:
                h = max(2 * abs(w.real) / abs(w), 1e-9)
                grid = np.r_[grid, w.imag * (1 - h), w.imag * (1 + h)]
        return np.unique(grid)

    def transfer_zeros(self, speed):
        """Zeros s of G(s) (force row -> output): det [[s M + K, e_r], [e_out^T, 0]] = 0."""
        n = self.n
        A = np.zeros((n + 1, n + 1))
        B = np.zeros((n + 1, n + 1))
        A[:n, :n] = np.asarray(_linear_stiffness(self.system, speed), dtype=float)
        A[self.input_row, n] = 1.0
        A[n, self.output] = 1.0
        B[:n, :n] = self.M
        z = scipy.linalg.eigvals(-A, B)
        return z[np.isfinite(z)]

    def frequency_roots(self, amplitude, speed, grid=None):
        """Every omega in the scanned range with Re D(X, i omega) = 0 (ascending)."""
        grid = self.frequency_grid(speed) if grid is None else grid
        d, size = self.axis_balance(amplitude, grid, speed, quadrature_size=True)
        re = d.real
        rounding = _rounding_points(d, size)
        roots = []
        for i in range(len(grid) - 1):
            if rounding[i] and rounding[i + 1]:
                continue  # D has no zero in this cell, whatever the sign of its rounding Re D
            if re[i] == 0.0:
                roots.append(grid[i])
            elif _opposite(re[i], re[i + 1]):
                roots.append(self._omega_in(amplitude, speed, grid[i], grid[i + 1]))
        roots += self._hidden_pairs(amplitude, speed, grid, re, rounding)
        return np.array(sorted(r for r in roots if r is not None))

    def _hidden_pairs(self, amplitude, speed, grid, re, rounding):
        """Two close roots of Re D between grid points: an extremum that keeps the grid sign but
        dips through zero (found by minimising |Re D| there, then Brent on each side). None is
        sought around a point whose neighbourhood is rounding (:func:`_rounding_points`)."""
        found = []
        noise = FLAT_NOISE * np.max(np.abs(re))
        for j in range(1, len(grid) - 1):
            lower = re[j] < min(re[j - 1], re[j + 1]) - noise
            upper = re[j] > max(re[j - 1], re[j + 1]) + noise
            if not ((lower and re[j] > 0) or (upper and re[j] < 0)):
                continue
            if rounding[j - 1] and rounding[j] and rounding[j + 1]:
                continue
            sign = 1.0 if lower else -1.0
            res = minimize_scalar(
                lambda w: sign * self._d(amplitude, w, speed).real,
                bounds=(grid[j - 1], grid[j + 1]), method="bounded", options={"xatol": EXTREMUM_XTOL * grid[j]},
            )
            if sign * res.fun * re[j] < 0:
                found += [self._omega_in(amplitude, speed, grid[j - 1], res.x), self._omega_in(amplitude, speed, res.x, grid[j + 1])]
        return [w for w in found if w is not None]

    def _omega_in(self, amplitude, speed, lo, hi):
        """The root of Re D in [lo, hi] (a sign change), or None if the change is a pole (a zero of G)."""
        f = lambda w: self._d(amplitude, w, speed).real  # noqa: E731
        w = brentq(f, lo, hi, xtol=1e-14 * lo, rtol=1e-15, maxiter=200)
        return w if abs(f(w)) <= _POLE_TOL * max(abs(f(lo)), abs(f(hi))) else None

    def _omega_near(self, amplitude, speed, guess, grid):
        """The root of Re D nearest ``guess`` (searched in the grid cells around it first)."""
        j = int(np.clip(np.searchsorted(grid, guess), 1, len(grid) - 1))
        for width in (1, 3, len(grid)):
            lo_i, hi_i = max(j - width, 0), min(j + width, len(grid) - 1)
            sub = grid[lo_i : hi_i + 1]
            roots = self.frequency_roots(amplitude, speed, sub)
            if roots.size:
                return float(roots[np.argmin(abs(np.log(roots / guess)))])
        raise RuntimeError(f"harmonic balance: no frequency root at X = {amplitude:.6g} rad")

    # ---- amplitude equation and all roots ----------------------------------------------------
    def _kinks(self, grid, omegas, speed):
        """Amplitudes where X |c . u(i omega(X))| = |d| for a surface with d != 0 (N has a kink)."""
        kinks = []
        ok = np.array([w is not None for w in omegas])
        if not ok.any():
            return kinks
        xs = grid[ok]
        ws = np.array([w for w in omegas if w is not None])
        _, u = self.linear_response(1j * ws, speed)
        for c, d in self.surfaces:
            if d == 0:
                continue
            cu = np.abs(u @ c)
            h = xs * cu - abs(d)
            for i in np.flatnonzero(h[:-1] * h[1:] < 0):
                if abs(cu[i] - cu[i + 1]) <= 1e-12 * cu[i]:  # c . u does not depend on omega (a surface on the output)
                    kinks.append(abs(d) / cu[i])
                else:
                    kinks.append(self._kink_refine(c, d, xs[i], xs[i + 1], ws[i], speed))
        return sorted(set(kinks))

    def _kink_refine(self, c, d, a, b, w0, speed):
        fgrid = self.frequency_grid(speed)

        def h(x):
            w = self._omega_near(x, speed, w0, fgrid)
            return x * abs(complex(self.linear_response(1j * w, speed)[1][0] @ c)) - abs(d)

        return brentq(h, a, b, xtol=ROOT_XTOL * a, rtol=ROOT_RTOL)

    def _amplitude_grid(self, amplitude_range, points_per_decade):
        lo, hi = amplitude_range
        n = max(int(np.ceil(np.log10(hi / lo) * points_per_decade)), 8)
        return np.geomspace(lo, hi, n)

    def _scan(self, speed, grid, chunk=64, tol=1e-14, max_iter=60):
        """Every root omega of Re D(X, i omega) = 0 for each X of ``grid`` (a list of arrays).

        The same sign-change search as :meth:`frequency_roots`, batched: D on the whole
        (X, omega) grid at once, then every bracket refined together by the Illinois
        variant of regula falsi to ``tol`` relative in omega.
        """
        fgrid = self.frequency_grid(speed)
        response = self.linear_response(1j * fgrid, speed)  # the linear part once for every X
        d = np.empty((len(grid), len(fgrid)), dtype=complex)
        size = np.empty((len(grid), len(fgrid)))
        for k in range(0, len(grid), chunk):
            xs = grid[k : k + chunk]
            d[k : k + chunk], size[k : k + chunk] = self.axis_balance(xs[:, None], fgrid[None, :], speed, response,
                                                                      quadrature_size=True)
        re = np.ascontiguousarray(d.real)
        rounding = _rounding_points(d, size)
        resolved = ~(rounding[:, :-1] & rounding[:, 1:])  # cells where D may vanish
        a_, b_ = re[:, :-1], re[:, 1:]  # opposite signs (as _opposite: a product can overflow or underflow)
        ix, jw = np.nonzero((((a_ < 0) & (b_ > 0)) | ((a_ > 0) & (b_ < 0))) & resolved)
        exact = [np.flatnonzero((re[i, :-1] == 0.0) & resolved[i]) for i in range(len(grid))]
        a, b = fgrid[jw].copy(), fgrid[jw + 1].copy()
        fa, fb = re[ix, jw].copy(), re[ix, jw + 1].copy()
        xs = grid[ix]
        w = a.copy()
        end_size = np.maximum(np.abs(fa), np.abs(fb))
        f_last = np.full(len(a), np.inf)
        active = np.ones(len(a), dtype=bool)
        for _ in range(max_iter):  # Illinois: b is the newest point, a the other end of the bracket
            if not active.any():
                break
            k = np.flatnonzero(active)
            c = (a[k] * fb[k] - b[k] * fa[k]) / (fb[k] - fa[k])
            fc = self._re_d(xs[k], c, speed)
            flip = fc * fb[k] < 0
            a[k] = np.where(flip, b[k], a[k])
            fa[k] = np.where(flip, fb[k], 0.5 * fa[k])
            b[k], fb[k] = c, fc
            done = (np.abs(c - w[k]) <= tol * c) | (fc == 0)
            w[k], f_last[k] = c, fc
            active[k[done]] = False
        out = [list(fgrid[e]) for e in exact]
        for i, r, f, e in zip(ix, w, f_last, end_size):
            if abs(f) <= _POLE_TOL * e:  # else a pole of 1/G, not a root
                out[i].append(float(r))
        # interior extrema that keep the sign of the grid values may hide two close roots
        inner = re[:, 1:-1]
        noise = FLAT_NOISE * np.max(np.abs(re), axis=1, keepdims=True)
        lower = (inner < np.minimum(re[:, :-2], re[:, 2:]) - noise) & (inner > 0)
        upper = (inner > np.maximum(re[:, :-2], re[:, 2:]) + noise) & (inner < 0)
        seek = (lower | upper) & ~(rounding[:, :-2] & rounding[:, 1:-1] & rounding[:, 2:])
        for i in np.flatnonzero(np.any(seek, axis=1)):
            out[i] += self._hidden_pairs(float(grid[i]), speed, fgrid, re[i], rounding[i])
        return [np.array(sorted(o)) for o in out]

    def _re_d(self, xs, ws, speed):
        return self.axis_balance(xs, ws, speed).real

    def roots(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60):
        """All roots (X, omega) of D(X, i omega) = 0 at ``speed``, X ascending.

        Parameters
        ----------
        speed : float
            V, m/s.
        amplitude_range : (float, float)
            Peak amplitudes X searched, rad.
        points_per_decade : int

        Returns
        -------
        list of (float, float)
            (X, omega) in rad and rad/s, each root once.
        """
        if self.input_row is None:
            return []
        lo, hi = amplitude_range
        if not (0 < lo < hi):
            raise ShimmyInputError(f"amplitude_range: got {amplitude_range!r}; expected 0 < low < high (rad)")
        fgrid = self.frequency_grid(speed)
        grid = self._amplitude_grid(amplitude_range, points_per_decade)
        omegas = self._scan(speed, grid)
        first = [w[0] if w.size == 1 else None for w in omegas]
        kinks = [k for k in self._kinks(grid, first, speed) if lo < k < hi]
        if kinks:  # N has a kink there: put points on both sides
            extra = np.array([k * f for k in kinks for f in (1 - KINK_SIDE, 1 + KINK_SIDE)])
            grid = np.r_[grid, extra]
            omegas = omegas + self._scan(speed, extra)
            order = np.argsort(grid)
            grid, omegas = grid[order], [omegas[i] for i in order]
        found = []
        i = 0
        while i < len(grid) - 1:  # runs of grid points with the same number of frequency roots
            j = i
            while j + 1 < len(grid) and omegas[j + 1].size == omegas[i].size:
                j += 1
            for k in range(omegas[i].size):
                xs = grid[i : j + 1]
                ws = np.array([omegas[m][k] for m in range(i, j + 1)])
                found += self._roots_on_branch(speed, xs, ws, fgrid)
            i = j + 1 if j > i else i + 1
        roots = []
        for x, w in sorted(found):
            if not any(abs(x - x2) <= SAME_ROOT_RTOL * x2 and abs(w - w2) <= 1e-8 * w2 for x2, w2 in roots):
                roots.append((float(x), float(w)))
        return roots

    def _roots_on_branch(self, speed, xs, ws, fgrid):
        """Roots of g(X) = Im D(X, i omega_k(X)) along one branch omega_k of the frequency equation."""
        if len(xs) < 2:
            return []
        g = self.axis_balance(xs, ws, speed).imag

        def omega_at(x):
            return self._omega_near(x, speed, float(np.exp(np.interp(np.log(x), np.log(xs), np.log(ws)))), fgrid)

        def gfun(x):
            return self._d(x, omega_at(x), speed).imag

        brackets = []
        for i in range(len(xs) - 1):
            if g[i] == 0.0:
                brackets.append((xs[i], xs[i]))
            elif _opposite(g[i], g[i + 1]):
                brackets.append((xs[i], xs[i + 1]))
        noise = FLAT_NOISE * np.max(np.abs(g))  # where N does not depend on X (e.g. inside the freeplay band) g is flat
        for i in range(1, len(xs) - 1):  # an extremum that keeps the grid sign may hide two roots
            lower = g[i] < min(g[i - 1], g[i + 1]) - noise
            upper = g[i] > max(g[i - 1], g[i + 1]) + noise
            if not ((lower and g[i] > 0) or (upper and g[i] < 0)):
                continue
            sign = 1.0 if lower else -1.0
            res = minimize_scalar(
                lambda x: sign * gfun(x), bounds=(xs[i - 1], xs[i + 1]), method="bounded", options={"xatol": EXTREMUM_XTOL * xs[i]}
            )
            if _opposite(sign * res.fun, g[i]):
                brackets += [(xs[i - 1], res.x), (res.x, xs[i + 1])]
        out = []
        for a, b in brackets:
            x = a if a == b else brentq(gfun, a, b, xtol=ROOT_XTOL * a, rtol=ROOT_RTOL, maxiter=200)
            out.append((x, omega_at(x)))
        return out

    # ---- stability ------------------------------------------------------------------------
    def growth_slope(self, amplitude, omega, speed, rel_step=SLOPE_STEP):
        """d sigma / dX of the generalised Loeb criterion (see the module); < 0 is stable."""
        hx, hw = rel_step * amplitude, rel_step * omega
        s = 1j * omega
        dx = (self.balance(amplitude + hx, s, speed)[0] - self.balance(amplitude - hx, s, speed)[0]) / (2 * hx)
        pair = self.balance(amplitude, np.array([s + 1j * hw, s - 1j * hw, s + hw, s - hw]), speed)
        dw = (pair[0] - pair[1]) / (2 * hw)
        dsig = (pair[2] - pair[3]) / (2 * hw)
        return -np.imag(np.conj(dx) * dw) / np.imag(np.conj(dsig) * dw)

    def equivalent_eigenvalues(self, amplitude, omega, speed):
        """Eigenvalues of the equivalent linear system, N frozen at the cycle (Re N stiffness, Im N / omega damping)."""
        N = complex(self.describing_function(amplitude, 1j * omega, speed)[0])
        E = np.zeros((self.n, self.n))
        E[self.input_row, self.output] = 1.0
        K = np.asarray(_linear_stiffness(self.system, speed), dtype=float) + N.real * E
        M = self.M + (N.imag / omega) * E
        lam = scipy.linalg.eigvals(-K, M)
        return lam[np.isfinite(lam)]

    def is_stable(self, amplitude, omega, speed):
        """Loeb: d sigma/dX < 0, and every other equivalent-linear eigenvalue in the left half-plane."""
        if not self.growth_slope(amplitude, omega, speed) < 0:
            return False
        lam = list(self.equivalent_eigenvalues(amplitude, omega, speed))
        for target in (1j * omega, -1j * omega):  # the cycle's own pair
            if lam:
                lam.pop(int(np.argmin([abs(x - target) for x in lam])))
        return all(x.real < -1e-9 * omega for x in lam)

    def limit_cycle(self, amplitude, omega, speed):
        """The LimitCycle of a root: peak X of the output, frequency omega, Loeb stability."""
        return LimitCycle(
            speed=float(speed),
            amplitude=float(amplitude),
            omega=float(omega),
            stable=bool(self.is_stable(amplitude, omega, speed)),
            method=METHOD,
        )

    def _at_band_edge(self, x):
        from .exact.tolerances import BAND_EDGE_RTOL
        from .system.nonlinearities import FreeplaySpring
        from .system.system import as_system

        edges = [t.half_width for t in as_system(self.system).terms_of(FreeplaySpring)
                 if t.state == output_index(self.system) and t.half_width > 0]
        return any(abs(x / h - 1) <= BAND_EDGE_RTOL for h in edges)

    def limit_cycles(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60):
        """Every harmonic-balance cycle at ``speed`` (list of LimitCycle, by amplitude); a root at a
        freeplay band edge (:meth:`band_edge_stops`) is no limit cycle and is left out."""
        return self.cycles_and_stops(speed, amplitude_range, points_per_decade)[0]

    def cycles_and_stops(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60):
        """(:meth:`limit_cycles`, :meth:`band_edge_stops`) from one search for the roots."""
        roots = self.roots(speed, amplitude_range, points_per_decade)
        return ([self.limit_cycle(x, w, speed) for x, w in roots if not self._at_band_edge(x)],
                [x for x, _ in roots if self._at_band_edge(x)])

    def band_edge_stops(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60):
        """Peaks X (rad) of the roots at a freeplay band edge: the motion sticks there, no cycle
        (:meth:`shimmylib.multiple_scales.MultipleScales.band_edge_stops`)."""
        return self.cycles_and_stops(speed, amplitude_range, points_per_decade)[1]

    # ---- branch in speed ----------------------------------------------------------------------
    def solve_speed(self, amplitude, speed_guess, omega_guess):
        """(V, omega) with D(X, i omega; V) = 0 at fixed X, by Newton-type iteration from a guess."""
        scale = float(np.max(np.abs(_linear_stiffness(self.system, speed_guess))))

        def f(z):
            v, w = z[0] * speed_guess, z[1] * omega_guess
            if v <= 0 or w <= 0:
                return [1e3, 1e3]
            d = self._d(amplitude, w, v) / scale
            return [d.real, d.imag]

        sol = root(f, [1.0, 1.0], method="hybr", options={"xtol": 1e-13})
        r = np.abs(f(sol.x))
        if not sol.success and not np.all(r < 1e-11):
            return None
        if not np.all(r < 1e-9):
            return None
        return float(sol.x[0] * speed_guess), float(sol.x[1] * omega_guess)


def harmonic_balance(system, frequency_range=None):
    """The :class:`HarmonicBalance` of a system of the one gear definition (built-in terms in closed form)."""
    terms = system_terms(system)
    return HarmonicBalance(system, terms, output_index(system), frequency_range, closed_forms=term_closed_forms(system, terms))


def _rounding_points(d, quadrature_size):
    """Where the real part of the balance D(X, i omega) is rounding and its imaginary part is not (bool, shape of ``d``).

    ``N_q`` (``quadrature_size`` is ``|N_q|``) is the part of the describing function integrated
    by quadrature (:meth:`HarmonicBalance.axis_balance`); its computed value carries a rounding
    error of 1e-13 |N_q| (the quadrature) to 2e-8 |N_q| (the phasor at V/V0 = 1e6; see
    :data:`_RESOLUTION`). A point is rounding when

        |Re D| < _RESOLUTION |N_q|   and   |Im D| >= _RESOLUTION |N_q|:

    the sign of the computed Re D says nothing there, while D certainly does not vanish. A
    term much larger than the balance's real part does this (an orifice damper of 1e30
    lbf*in*s**2/rad**2: |N_q| ~ 1e20 N*m/rad at X = 1e-9 rad, omega = 1 rad/s, Re D ~ 1e5
    N*m/rad). The closed forms (:func:`term_closed_forms`) have no such error (the Coulomb
    term's is exactly imaginary), so a gear without a quadrature term has no rounding point.
    In a grid cell whose two ends are rounding points with Im D of one sign, D has no zero (as
    everywhere in the scan, Im D is taken not to turn back across zero between grid points
    unseen), so no frequency root is sought there: a sign change of a rounding Re D is no
    root of the balance.
    """
    floor = _RESOLUTION * quadrature_size
    im_sign = np.sign(d.imag)
    rounding = (np.abs(d.real) < floor) & (np.abs(d.imag) >= floor) & (im_sign != 0)
    # a cell is rounding only with one sign of Im D at its ends: a point where Im D changes sign
    # against a neighbour is not rounding
    flips = im_sign[..., :-1] * im_sign[..., 1:] < 0
    rounding[..., :-1] &= ~flips
    rounding[..., 1:] &= ~flips
    return rounding


def _unique_surfaces(terms):
    seen = []
    for t in terms:
        for c, d in t.surfaces:
            if not any(np.array_equal(c, c2) and d == d2 for c2, d2 in seen):
                seen.append((np.asarray(c, dtype=float), float(d)))
    return seen


def _check_speed(name, v):
    if not (isinstance(v, (int, float)) and v == v and 0 < v < float("inf")):
        raise ShimmyInputError(f"{name}: got {v!r} m/s; expected a ground speed greater than zero")
    return float(v)


def limit_cycles(system, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, *, full_output=False):
    """All harmonic-balance limit cycles of a system at ground speed ``speed`` (m/s).

    Returns
    -------
    list of LimitCycle
        Sorted by amplitude (peak theta, rad), ``method="harmonic-balance"``; empty if none
        (and for the linear gear). A root at a freeplay band edge is no cycle
        (:meth:`HarmonicBalance.band_edge_stops`).
    notes : list of str
        Only with ``full_output``: one per band-edge stop.
    """
    from .multiple_scales import band_edge_note

    speed = _check_speed("speed", speed)
    cycles, stops = harmonic_balance(system).cycles_and_stops(speed, amplitude_range)
    return (cycles, band_edge_note(stops)) if full_output else cycles


def harmonic_balance_branch(system, speed_from, speed_to, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60,
                            seeds=3):
    """The harmonic-balance branch between two speeds, with its turning points.

    The branch is traced as V(X): at each X of a logarithmic grid (of X - X_kink above the
    largest switching amplitude, as :meth:`MultipleScales.branch`) the balance
    D(X, i omega; V) = 0 is solved for (V, omega), starting from the previous point. The
    curves are seeded by the cycles :func:`limit_cycles` finds at ``seeds`` speeds evenly
    spaced over the range, and if none has a cycle at ``seeds + 1`` speeds between those (a
    curve is traced once however many seeds lie on it; a curve that lies in the range only
    between the seed speeds is missed). Turning
    points are the extrema of V(X), refined by Brent's method in X.

    Returns
    -------
    Branch
        ``reference_speed`` is the linear shimmy speed V0. An empty branch (no cycle in the
        range) is an answer.
    """
    from .linear import linear_shimmy_speed

    v_from, v_to = sorted((_check_speed("from", speed_from), _check_speed("to", speed_to)))
    hb = harmonic_balance(system)
    v0 = linear_shimmy_speed(system).speed
    if hb.input_row is None:
        return Branch(points=[], end_reason="no nonlinear term: no isolated cycle", reference_speed=v0)
    lo, hi = amplitude_range
    kink = max([abs(d) for c, d in hb.surfaces if d != 0 and abs(c[hb.output]) > 0 and np.count_nonzero(c) == 1] or [0.0])
    if lo < kink < hi:
        grid = kink * (1 + np.geomspace(KINK_GRID_START, hi / kink - 1, max(int((9 + np.log10(hi / kink)) * points_per_decade), 16)))
    else:
        grid = np.geomspace(lo, hi, max(int(np.log10(hi / lo) * points_per_decade), 16))
    curves = []
    tried = np.linspace(v_from, v_to, seeds)
    more = np.linspace(v_from, v_to, 2 * seeds + 1)[1::2]  # if the first seeds find nothing: between them
    for k, v in enumerate(np.r_[tried, more]):
        if k >= len(tried) and curves:
            break
        for cyc in hb.limit_cycles(float(v), amplitude_range):
            if any(_on_curve(hb, curve[0], cyc) for curve in curves):
                continue
            curves.append(_trace(hb, grid, cyc))
    points, turning, reasons = [], [], []
    for curve, end_low, end_high in curves:
        xs = np.array([p[0] for p in curve])
        vs = np.array([p[1] for p in curve])
        for i in range(1, len(curve) - 1):
            d1, d2 = vs[i] - vs[i - 1], vs[i + 1] - vs[i]
            if d1 * d2 < 0:
                tp = _turning_point(hb, curve, i, 1.0 if d1 < 0 else -1.0)
                if tp is not None and v_from <= tp.speed <= v_to:
                    if not any(abs(tp.speed - t.speed) <= 1e-9 * t.speed and abs(tp.amplitude - t.amplitude) <= 1e-6 * t.amplitude
                               for t in turning):
                        turning.append(tp)
        for x, v, w in curve:
            if v_from <= v <= v_to:
                points.append(hb.limit_cycle(x, w, v))
        reasons.append(
            f"X = {xs[0]:.4g} rad at V/V0 = {vs[0] / v0:.5g} ({end_low}) to X = {xs[-1]:.4g} rad at V/V0 = "
            f"{vs[-1] / v0:.5g} ({end_high})"
        )
    return Branch(
        points=points,
        turning_points=sorted(turning, key=lambda t: t.speed),
        end_reason=("; ".join(f"curve {k + 1} traced from {r}" for k, r in enumerate(reasons))
                    or f"no cycle at the {len(tried) + len(more)} seed speeds")
        + "; points kept in the speed range asked for",
        reference_speed=v0,
    )


def _on_curve(hb, curve, cycle):
    """Whether ``cycle`` lies on a traced curve: V solved at its X from the nearest curve point."""
    xs = np.array([p[0] for p in curve])
    if not (xs.min() <= cycle.amplitude <= xs.max()):
        return False
    near = np.argsort(abs(np.log(xs / cycle.amplitude)))[:2]
    for i in near:
        sol = hb.solve_speed(cycle.amplitude, curve[i][1], curve[i][2])
        if sol is not None and abs(sol[0] - cycle.speed) <= 1e-7 * cycle.speed and abs(sol[1] - cycle.omega) <= 1e-6 * cycle.omega:
            return True
    return False


def _trace(hb, grid, cycle):
    """Points (X, V, omega) of the curve through ``cycle`` along the grid of X both ways, and why each end ends."""
    start = int(np.searchsorted(grid, cycle.amplitude))
    seed = (cycle.amplitude, cycle.speed, cycle.omega)
    sides, ends = [], []
    for idx in (range(start, len(grid)), range(start - 1, -1, -1)):
        pts, (v, w) = [], (cycle.speed, cycle.omega)
        end = "the end of the amplitude grid"
        for i in idx:
            sol = hb.solve_speed(float(grid[i]), v, w)
            if sol is None:
                end = f"no solution for V at the next X = {grid[i]:.4g} rad (the curve may fold in X)"
                break
            v, w = sol
            pts.append((float(grid[i]), v, w))
        sides.append(pts)
        ends.append(end)
    return sides[1][::-1] + [seed] + sides[0], ends[1], ends[0]


def _turning_point(hb, curve, i, sign):
    x0, v0, w0 = curve[i]
    cache = {}

    def speed_at(x):
        sol = hb.solve_speed(x, v0, w0)
        if sol is None:
            return np.inf
        cache[x] = sol
        return sign * sol[0]

    res = minimize_scalar(speed_at, bounds=(curve[i - 1][0], curve[i + 1][0]), method="bounded", options={"xatol": TURNING_XTOL * x0})
    if not np.isfinite(res.fun):
        return None
    return TurningPoint(speed=float(sign * res.fun), amplitude=float(res.x))


# ------------------------------------------------------------------------------------------
# closed-form describing functions of the built-in terms
# ------------------------------------------------------------------------------------------
def dead_zone_describing_function(amplitude, stiffness, half_width):
    """The standard dead-zone describing function: spring ``k (x - clip(x, -a, a))`` at peak X.

    ``N = k [1 - (2/pi) (asin(a/X) + (a/X) sqrt(1 - (a/X)^2))]`` for X > a, else 0.
    Vectorised over ``amplitude``.
    """
    X = np.asarray(amplitude, dtype=float)
    r = np.clip(half_width / X, 0.0, 1.0) if half_width > 0 else np.zeros_like(X)
    return stiffness * (1 - (2 / np.pi) * (np.arcsin(r) + r * np.sqrt(1 - r**2)))


def coulomb_equivalent_damping(amplitude, omega, friction, freeplay=0.0, gated=True):
    """Equivalent viscous damping of Coulomb friction C sgn(theta_dot), gated by freeplay (Eq. 99).

    ``c_eq = 4 C (1 - theta_fp / X) / (pi X omega)`` for X > theta_fp (gated), 0 for X <= theta_fp;
    ``4 C / (pi X omega)`` without gating (see the module docstring for the derivation).
    """
    X = np.asarray(amplitude, dtype=float)
    r = np.clip(freeplay / X, 0.0, 1.0) if (gated and freeplay > 0) else np.zeros_like(X)
    return 4 * friction * (1 - r) / (np.pi * X * omega)


def gear_describing_function(model, amplitude, omega):
    """Closed-form N(X, omega) of the Appendix A gear's terms, in the convention of :meth:`HarmonicBalance.balance`.

    ``N = [N_dz(X) - k_theta] + i omega c_eq(X, omega)`` when freeplay acts (K(V) holds k_theta),
    ``i omega c_eq`` with friction only.
    """
    nl = model.nonlinear
    N = 0.0 + 0.0j
    if nl.has_freeplay:
        k = model.gear.torsional_stiffness
        N = N + dead_zone_describing_function(amplitude, k, nl.freeplay) - k
    if nl.has_friction:
        c = coulomb_equivalent_damping(amplitude, omega, nl.coulomb_friction, nl.freeplay, nl.friction_gated_by_freeplay)
        N = N + 1j * omega * c
    return N


# ------------------------------------------------------------------------------------------
# for the scorecard and for python-control
# ------------------------------------------------------------------------------------------
def claim_value(system, speed, stability, quantity):
    """The harmonic-balance value of a claim: the amplitude (rad) or frequency (Hz) of a cycle.

    Parameters
    ----------
    system : ShimmyModel
    speed : float
        V, m/s (V/V0 times the study's V0).
    stability : {"stable", "unstable"}
        Which cycle (the largest of that stability, as :func:`shimmylib.claims.select_cycle`
        does without a partner).
    quantity : {"amplitude", "frequency"}

    Returns
    -------
    float or None
        None if harmonic balance finds no cycle of that stability.
    """
    want = stability == "stable"
    cycles = [c for c in limit_cycles(system, speed) if c.stable == want]
    if not cycles:
        return None
    c = max(cycles, key=lambda c: c.amplitude)
    return c.amplitude if quantity == "amplitude" else c.frequency_hz


def control_loop(model, speed, gain=1.0):
    """The Appendix A gear as a nondimensional python-control describing-function loop at speed V.

    Returns ``(H, F, theta_ref, omega_ref)``. The loop is written in the units ``theta_ref``
    (theta_fp, or C_cf / k_theta without freeplay) for theta, ``k_theta theta_ref`` for the torque
    and ``1 / omega_ref`` (omega_ref = sqrt(k_theta / I_theta)) for time, so its numbers are of
    order one: python-control's intersection search rejects segments whose cross product is
    below an absolute 1e-8, which the dimensional compliances (~1e-5 rad per N m) never
    exceed, and its refinement (BFGS on |1 + H N|^2, gradient tolerance 1e-5) is accurate
    only for variables of order one. ``H`` is the state-space system from the torque row to theta with the
    torsional spring k_theta taken out of K(V) (k1 -> k2), and ``F`` a
    ``control.DescribingFunctionNonlinearity`` for the torque ``dz(x) + c sgn(x') [|x| >= 1]``
    (x = theta / theta_ref, c = C_cf / (k_theta theta_ref)) fed back negatively (``u = -F(x)``), so that
    python-control's ``H(i w) N(a) = -1`` is this gear's first-harmonic balance, with
    X = a theta_ref and omega = w omega_ref. ``gain`` multiplies H and divides F (the torque
    unit is ``k_theta theta_ref / gain``): the balance H N = -1 is unchanged, the curves
    python-control intersects are scaled by ``gain``.

    The Coulomb term depends on theta_dot, not on theta alone. For a sinusoidal theta,
    sgn(theta_dot) is the direction in which theta moves, so ``F`` is a memory nonlinearity
    of theta (like python-control's backlash): its ``__call__`` remembers the last input to
    know that direction, and its describing function is complex,
    ``N = N_dz(a) + i 4 c (1 - 1 / a) / (pi a)``: independent of omega, the phase of the
    Coulomb term being that of theta_dot whatever omega (equivalently: the equivalent damping
    c_eq of :func:`coulomb_equivalent_damping` times i omega).
    """
    import control

    nl = model.nonlinear
    k_theta = model.gear.torsional_stiffness
    theta_ref = nl.freeplay if nl.has_freeplay else nl.coulomb_friction / k_theta
    if not theta_ref > 0:
        raise ShimmyInputError("coulomb/freeplay: both are zero; a describing-function loop needs a nonlinearity")
    fp = 1.0 if nl.has_freeplay else 0.0  # band half width in units of theta_ref
    c = nl.coulomb_friction / (k_theta * theta_ref)
    gated = nl.friction_gated_by_freeplay and nl.has_freeplay
    out = output_index(model)
    K = np.array(model.stiffness_matrix(speed), dtype=float)
    if nl.has_freeplay:
        K[0, out] -= k_theta
    M = np.asarray(model.mass_matrix(), dtype=float)
    omega_ref = float(np.sqrt(k_theta / model.gear.moment_of_inertia))  # time in units of 1 / omega_ref
    A = -np.linalg.solve(M, K) / omega_ref
    B = np.linalg.solve(M, np.eye(3)[:, [0]]) * (k_theta * theta_ref * gain / omega_ref)  # input: torque / (k_theta theta_ref / gain)
    C = np.eye(3)[[out], :] / theta_ref  # output: theta / theta_ref
    H = control.ss(A, B, C, np.zeros((1, 1)))

    class GearNonlinearity(control.DescribingFunctionNonlinearity):
        """Dead-zone torsional spring plus Coulomb friction gated by the freeplay band (Eq. 99), nondimensional."""

        def __init__(self):
            super().__init__()
            self.previous = 0.0

        def __call__(self, x):
            direction = np.sign(x - self.previous)
            self.previous = x
            spring = x - np.clip(x, -fp, fp) if fp > 0 else 0.0
            on = abs(x) >= fp if gated else True
            return (spring + (c * direction if on else 0.0)) / gain

        def _isstatic(self):
            return False

        def describing_function(self, a):
            if a < 0:
                raise ValueError("cannot evaluate describing function for A < 0")
            n = dead_zone_describing_function(a, 1.0, fp) if fp > 0 else 0.0
            if c > 0 and a > 0:  # i omega c_eq(X, omega): omega cancels
                n = n + 1j * float(coulomb_equivalent_damping(a, 1.0, c, fp, gated))
            return complex(n) / gain

    return H, GearNonlinearity(), theta_ref, omega_ref


def control_intersections(model, speed, amplitudes=None, frequencies=None, window=0.01, points=201, gain=1e4):
    """The (X, omega) of python-control's ``describing_function_response`` on :func:`control_loop`.

    python-control intersects the Nyquist curve H(i w) with -1/N(a) segment by segment on the
    grids given and refines each crossing with BFGS; with the default gradient tolerance the
    refinement stops at about 1e-4 relative here. So the search is done twice, both times by
    python-control alone: on the coarse grids given, then on fine grids (``points`` values
    over +-``window`` relative) around each crossing the first pass found, whose segment
    intersection is accurate to O((window / points)^2). The loop is built with ``gain``
    (:func:`control_loop`) so that python-control's absolute 1e-8 threshold on the cross
    product of two segments stays far below the products of these short segments.

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        V, m/s.
    amplitudes, frequencies : array_like, optional
        Coarse grids, in units of theta_ref and omega_ref (default: 1.0001 to 1e3 and 0.02 to
        20, logarithmic).

    Returns
    -------
    list of (float, float)
        Peak theta X (rad) and omega (rad/s), ascending in X.
    """
    import warnings

    import control

    H, F, theta_ref, omega_ref = control_loop(model, speed, gain)
    lo = 1.0001 if model.nonlinear.has_freeplay else 1e-2
    A = np.geomspace(lo, 1e3, 240) if amplitudes is None else np.asarray(amplitudes, dtype=float)
    W = np.geomspace(0.02, 20, 480) if frequencies is None else np.asarray(frequencies, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        coarse = control.describing_function_response(H, F, A, W).intersections
        found = []
        for a, w in coarse:
            fine = control.describing_function_response(
                H, F, np.linspace(a * (1 - window), a * (1 + window), points),
                np.linspace(w * (1 - window), w * (1 + window), points), refine=False,
            ).intersections
            if fine:
                a, w = min(fine, key=lambda p: abs(p[0] - a) + abs(p[1] - w))
            found.append((float(a * theta_ref), float(w * omega_ref)))
    return sorted(found)
