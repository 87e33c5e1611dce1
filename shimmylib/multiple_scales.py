"""The method of multiple time scales (Secs. II-IV), for any linear system and odd nonlinearity.

The general method works from a system's matrices alone: ``M``, ``K(V)`` and ``dK/dV``
(of a :class:`~shimmylib.system.ShimmySystem`, freeplay springs engaged as in the linear
analysis), and from nonlinear force terms,
each a vectorised function of the state with the affine surfaces ``c . q = d`` across
which it switches. The paper's closed forms for the Appendix A model are kept apart in
:mod:`shimmylib.closed_forms`, and tests hold the two against each other.

Conventions
-----------
* The small parameter is taken as ``epsilon = 1`` with ``V = V0 + V1`` (the alternative the
  paper states after Eq. 41), so ``V1 = V - V0``, ``K^(1) = (V - V0) dK/dV`` and the
  amplitude equation reads, in physical time,

      dA/dt = -G(A),        G(A) = beta_R A + gamma_R + delta_R        (Eqs. 37, 39)

  A cycle is stable when G'(A_LC) > 0. This form is regular at V = V0, where the paper's
  epsilon = |V - V0| vanishes (Fig. 3 has a finite cycle there).
* Sign of gamma and delta (erratum E2, ``data/errata.toml``): Eq. (17) puts the forces on
  the right-hand side with a plus sign and K^(1), M on it with a minus sign, so the
  solvability condition is v^T [f^(+1) - K^(1) u A - (A' + i A psi') M u] = 0 and

      gamma = -v^T f_j^(+1) / alpha,   delta = -v^T f_k^(+1) / alpha    (Eqs. 33-34, corrected)

  which is what the paper's closed forms (Eqs. 68, 89, 113) use.
* Amplitude: the peak of the reference coordinate (theta) is 2A, because u is normalised
  with |u[reference]| = 1 (Eqs. 62, 82).
"""

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from .cycles import Branch, LimitCycle, TurningPoint
from .errors import ShimmyInputError
from .exact.tolerances import (
    ARC_MIN,
    EXTREMUM_XTOL,
    KINK_GRID_START,
    KINK_SIDE,
    ROOT_RTOL,
    ROOT_XTOL,
    SAME_ROOT_RTOL,
    SLOPE_STEP,
    TURNING_XTOL,
)
from .linear import eigenvectors, linear_shimmy_speed
from .system.system import as_system

__all__ = [
    "NonlinearTerm",
    "MultipleScales",
    "model_terms",
    "fourier_coefficient",
    "multiple_scales",
    "limit_cycles",
    "perturbation_branch",
    "DEFAULT_AMPLITUDE_RANGE",
]

#: Peak amplitudes (rad) searched for limit cycles unless told otherwise.
DEFAULT_AMPLITUDE_RANGE = (1e-9, 1.0)

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(24)


@dataclass(frozen=True)
class NonlinearTerm:
    """One nonlinear force vector of Eq. (1).

    Attributes
    ----------
    name : str
    force : callable
        ``force(Q) -> F`` for states ``Q`` of shape (N, n); smooth between switchings.
    surfaces : tuple of (numpy.ndarray, float)
        The affine surfaces ``c . q = d`` across which ``force`` switches.
    coefficient : {"gamma", "delta"}
        Which coefficient of Eq. (30) the term enters: gamma (Eq. 33, the Coulomb friction
        term F_j sgn(q_j)) or delta (Eq. 34, the freeplay term F_k).
    """

    name: str
    force: object
    surfaces: tuple = ()
    coefficient: str = "delta"


def _opposite(a, b):
    """a and b are of opposite signs (a product would overflow or underflow at the extremes:
    1e200 * -1e200 is -inf, 1e-200 * -1e-200 is -0.0, a sign change missed)."""
    return (a < 0 < b) or (b < 0 < a)


def model_terms(model):
    """The system's nonlinearities as NonlinearTerms: Coulomb friction enters gamma, the others delta.

    Each term's force is taken about the linear analysis' stiffness (a freeplay spring
    engaged: F_fp = +k clip(q), Eq. 77). Every term carries all the system's switching
    surfaces (a friction term switches at the freeplay band edges through the Eq. 99 gating).
    """
    system = as_system(model)
    surfaces = tuple(system.switching_surfaces())
    return [NonlinearTerm(t.name, t.linear_residual_force, surfaces, t.enters) for t in system.nonlinearities]


def _switching_angles(u, amplitude, surfaces):
    """Phases psi in [0, 2 pi) where c . q0(psi) = d, with q0 = 2A Re[u e^{i psi}] (Eq. 18)."""
    angles = []
    for c, d in surfaces:
        cu = complex(np.dot(c, u))
        radius = 2.0 * amplitude * abs(cu)
        if radius == 0.0 or abs(d) > radius:
            continue
        phi = np.angle(cu)
        half = np.arccos(min(max(d / radius, -1.0), 1.0))  # the clip of a scalar (np.clip: ~10x slower)
        angles += [(-phi + half) % (2 * np.pi), (-phi - half) % (2 * np.pi)]
    return angles


def fourier_coefficient(force, u, amplitude, surfaces=(), n=1):
    """The complex Fourier coefficient f^(n) of a nonlinear force along q0, Eqs. (24)-(25).

    ``f^(n) = (1/2 pi) int_0^{2 pi} F(q0(psi)) e^{-i n psi} d psi`` with
    ``q0(psi) = 2A Re[u e^{i psi}]`` (Eqs. 18, 26). The switching phases of every surface
    are found in closed form and the integral is split there, each smooth piece by
    24-point Gauss-Legendre quadrature, so the discontinuities of sgn and of the freeplay
    band are integrated exactly rather than smeared over a grid.

    Parameters
    ----------
    force : callable
        Vectorised force, ``force(Q)`` for ``Q`` of shape (N, n) returns shape (N, n).
    u : numpy.ndarray
        Right eigenvector.
    amplitude : float
        A (the peak of the reference coordinate is 2A).
    surfaces : sequence of (c, d)
    n : int
        Harmonic.

    Returns
    -------
    numpy.ndarray (complex), shape (n_states,)
    """
    q0, kernel = _quadrature(u, amplitude, surfaces, n)
    return kernel @ force(q0) / (2 * np.pi)


def _quadrature(u, amplitude, surfaces, n=1):
    """The nodes q0(psi) (shape (N, n_states)) and the weights w e^{-i n psi} of
    :func:`fourier_coefficient`'s split Gauss-Legendre rule (shared by the terms with the same
    switching surfaces)."""
    # the sorted distinct phases (np.unique's values; a Python sort of these few is 6x faster)
    breaks = np.array(sorted({0.0, *_switching_angles(u, amplitude, surfaces), 2 * np.pi}))
    a, b = breaks[:-1], breaks[1:]
    keep = b - a > ARC_MIN
    a, b = a[keep], b[keep]
    half = 0.5 * (b - a)
    psi = (0.5 * (a + b))[:, None] + half[:, None] * _GAUSS_NODES[None, :]
    weights = (half[:, None] * _GAUSS_WEIGHTS[None, :]).ravel()
    psi = psi.ravel()
    q0 = 2.0 * amplitude * np.real(np.outer(np.exp(1j * psi), u))
    return q0, weights * np.exp(-1j * n * psi)


@dataclass(frozen=True)
class MultipleScales:
    """The O(epsilon) multiple-scales solution about one critical speed (Secs. III-IV).

    Parameters
    ----------
    system : object
        Provides ``mass_matrix()``, ``stiffness_matrix(V)`` and ``stiffness_derivative(V)``.
    terms : sequence of NonlinearTerm
        The nonlinear force vectors, each entering gamma (Eq. 33) or delta (Eq. 34).
    critical : shimmylib.linear.CriticalSpeed
        V0 and omega0.
    normalization : {"sin", "cos"}
        How u is normalised (Eq. 62: ``"cos"``; Eqs. 82, 107: ``"sin"``). The cycles do not
        depend on it; alpha, gamma, delta do, as in the paper.
    reference : int
        The coordinate whose peak is the amplitude (theta, the system's ``output``).
    """

    system: object
    terms: tuple
    critical: object
    normalization: str = "sin"
    reference: int = 1

    @cached_property
    def eigenvectors(self):
        """(u, v), Eqs. (21), (36)."""
        return eigenvectors(self.system, self.critical.speed, self.critical.omega, self.normalization, self.reference)

    @property
    def V0(self):
        return self.critical.speed

    @property
    def omega0(self):
        return self.critical.omega

    @cached_property
    def alpha(self):
        """alpha = v^T M u, Eq. (31)."""
        u, v = self.eigenvectors
        return complex(v @ self.system.mass_matrix() @ u)

    @cached_property
    def beta_per_speed(self):
        """v^T (dK/dV) u / alpha: beta of Eq. (32) per unit V1 (s^-1 per m/s)."""
        u, v = self.eigenvectors
        return complex(v @ self.system.stiffness_derivative(self.V0) @ u) / self.alpha

    def beta(self, speed):
        """beta = v^T K^(1) u / alpha, Eq. (32), with K^(1) = (V - V0) dK/dV."""
        return (speed - self.V0) * self.beta_per_speed

    @cached_property
    def _memo(self):
        """The coefficients computed so far, by (amplitude, which): they depend on A only (u, v
        and alpha are taken at V0; the speed enters G through beta alone), so the root finder's
        amplitude grid, the same at every speed, is integrated once per solution object."""
        return {}

    def _coefficient(self, amplitude, coefficients):
        key = (float(amplitude), coefficients) if np.ndim(amplitude) == 0 else None
        if key is not None and key in self._memo:
            return self._memo[key]
        u, v = self.eigenvectors
        rules = {}  # the quadrature of each set of switching surfaces (every term of a system carries the same)

        def coefficient(t):
            rule = rules.get(id(t.surfaces))
            if rule is None:
                rule = rules[id(t.surfaces)] = _quadrature(u, amplitude, t.surfaces)
            q0, kernel = rule
            return kernel @ t.force(q0) / (2 * np.pi)  # fourier_coefficient(t.force, u, amplitude, t.surfaces)

        total = sum(complex(v @ coefficient(t)) for t in self.terms if t.coefficient in coefficients)
        value = -total / self.alpha
        if key is not None and len(self._memo) < 200_000:
            self._memo[key] = value
        return value

    def gamma(self, amplitude):
        """gamma = -v^T f_j^(+1) / alpha, Eqs. (24), (33) (sign corrected, erratum E2)."""
        return self._coefficient(amplitude, ("gamma",))

    def delta(self, amplitude):
        """delta = -v^T f_k^(+1) / alpha, Eqs. (25), (34) (sign corrected, erratum E2)."""
        return self._coefficient(amplitude, ("delta",))

    def nonlinear_coefficient(self, amplitude):
        """gamma + delta (each term's Fourier coefficient computed once)."""
        return self._coefficient(amplitude, ("gamma", "delta"))

    def amplitude_function(self, amplitude, speed):
        """G(A) = beta_R A + gamma_R + delta_R, Eq. (39); dA/dt = -G(A) (Eq. 37)."""
        return self.beta(speed).real * amplitude + self.nonlinear_coefficient(amplitude).real

    def amplitude_slope(self, amplitude, speed, rel_step=SLOPE_STEP):
        """G'(A) = dG/dA (central difference); the cycle is stable when G'(A_LC) > 0 (Sec. IV.B)."""
        h = rel_step * amplitude
        return (self.amplitude_function(amplitude + h, speed) - self.amplitude_function(amplitude - h, speed)) / (2 * h)

    def frequency(self, amplitude, speed):
        """omega = omega0 - [beta_I + (gamma_I + delta_I)/A_LC], Eq. (41) with epsilon = 1 (rad/s)."""
        return self.omega0 - (self.beta(speed).imag + self.nonlinear_coefficient(amplitude).imag / amplitude)

    def kink_amplitudes(self):
        """Amplitudes A at which q0 first touches a switching surface with d != 0 (e.g. 2A = theta_fp)."""
        u, _ = self.eigenvectors
        kinks = set()
        for term in self.terms:
            for c, d in term.surfaces:
                cu = abs(complex(np.dot(c, u)))
                if d != 0 and cu > 0:
                    kinks.add(abs(d) / (2 * cu))
        return sorted(kinks)

    def _amplitude_grid(self, amplitude_range, points_per_decade):
        lo, hi = amplitude_range[0] / 2, amplitude_range[1] / 2  # peak 2A -> A
        n = max(int(np.ceil(np.log10(hi / lo) * points_per_decade)), 8)
        grid = np.geomspace(lo, hi, n)
        for k in self.kink_amplitudes():  # the function has a kink there: put points on both sides
            if lo < k < hi:
                grid = np.r_[grid, k * (1 - KINK_SIDE), k * (1 + KINK_SIDE)]
        return np.unique(grid)

    def amplitude_roots(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60):
        """All roots A_LC > 0 of G(A) = 0 (Eq. 39) at ``speed``, each once.

        The roots are bracketed by sign changes of G on a logarithmic grid of A (with points
        on both sides of every kink), and by the extrema of G between grid points where G
        keeps its sign but may dip through zero (two close roots); each bracket is refined
        by Brent's method. Roots closer than 1e-10 relative are reported once.

        Parameters
        ----------
        speed : float
            V, m/s.
        amplitude_range : (float, float)
            Range of peak amplitude 2A searched, rad.
        points_per_decade : int

        Returns
        -------
        numpy.ndarray
            The roots A (not 2A), ascending.
        """
        grid = self._amplitude_grid(amplitude_range, points_per_decade)
        g = np.array([self.amplitude_function(a, speed) for a in grid])
        brackets = []
        for i in range(len(grid) - 1):
            if g[i] == 0.0:
                brackets.append((grid[i], grid[i]))
            elif _opposite(g[i], g[i + 1]):
                brackets.append((grid[i], grid[i + 1]))
        for i in range(1, len(grid) - 1):  # an extremum that keeps the grid sign may hide two roots
            lower, upper = g[i] <= min(g[i - 1], g[i + 1]), g[i] >= max(g[i - 1], g[i + 1])
            if not ((lower and g[i] > 0) or (upper and g[i] < 0)):
                continue
            sign = 1.0 if lower else -1.0
            res = minimize_scalar(
                lambda a: sign * self.amplitude_function(a, speed),
                bounds=(grid[i - 1], grid[i + 1]),
                method="bounded",
                options={"xatol": EXTREMUM_XTOL * grid[i]},
            )
            if _opposite(sign * res.fun, g[i]):  # G changes sign twice between grid[i-1] and grid[i+1]
                brackets += [(grid[i - 1], res.x), (res.x, grid[i + 1])]
        roots = []
        for a, b in brackets:
            if a == b:
                r = a
            else:
                r = brentq(lambda x: self.amplitude_function(x, speed), a, b, xtol=ROOT_XTOL * a, rtol=ROOT_RTOL, maxiter=200)
            if not any(abs(r - s) <= SAME_ROOT_RTOL * s for s in roots):
                roots.append(r)
        return np.array(sorted(roots))

    def _at_band_edge(self, amplitude):
        from .exact.tolerances import BAND_EDGE_RTOL

        return any(abs(amplitude / k - 1) <= BAND_EDGE_RTOL for k in self.kink_amplitudes())

    def limit_cycles(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE):
        """The perturbation limit cycles at ``speed``: amplitude 2A_LC, Eq. (41) frequency, stability.

        A root at a band edge (:meth:`band_edge_stops`) is no limit cycle and is left out.

        Returns
        -------
        list of LimitCycle
            Sorted by amplitude; ``method="perturbation"``.
        """
        return self.cycles_and_stops(speed, amplitude_range)[0]

    def cycles_and_stops(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE):
        """(:meth:`limit_cycles`, :meth:`band_edge_stops`) from one search for the roots of G."""
        roots = self.amplitude_roots(speed, amplitude_range)
        return ([self.limit_cycle(a, speed) for a in roots if not self._at_band_edge(a)],
                [float(2 * a) for a in roots if self._at_band_edge(a)])

    def band_edge_stops(self, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE):
        """Peaks 2A (rad) of the roots of G at a switching surface's kink (a freeplay band edge).

        With friction gated by the freeplay (Eq. 99), G(A) has a kink at the band edge
        2A = theta_fp: inside the band G < 0 (the free gear grows), and just outside it the
        friction switches on; a friction level far above what the growth can overcome puts a
        root within :data:`~shimmylib.exact.tolerances.BAND_EDGE_RTOL` of the edge. That root
        is no limit cycle: the motion grows to the band edge, the friction switches on and
        holds it there (exact integration: the gear comes to rest stuck at |theta| = theta_fp).
        """
        return self.cycles_and_stops(speed, amplitude_range)[1]

    def limit_cycle(self, amplitude, speed):
        """The LimitCycle of a root A_LC of G at ``speed``: peak 2A, Eq. (41) frequency, sign of G'(A)."""
        return LimitCycle(
            speed=float(speed),
            amplitude=float(2 * amplitude),
            omega=float(self.frequency(amplitude, speed)),
            stable=bool(self.amplitude_slope(amplitude, speed) > 0),
            method="perturbation",
        )

    def branch_speed(self, amplitude):
        """The speed V at which A is a root of G: V = V0 - (gamma_R + delta_R)/(beta'_R A), Eq. (39).

        G is affine in V, so the perturbation branch is the graph of this function of A.
        """
        return self.V0 - self.nonlinear_coefficient(amplitude).real / (self.beta_per_speed.real * amplitude)

    def branch(self, speed_from, speed_to, amplitude_range=DEFAULT_AMPLITUDE_RANGE, points_per_decade=60):
        """The perturbation branch between two speeds, with its turning points.

        The branch V(A) of :meth:`branch_speed` is sampled on a logarithmic grid of A, or of
        A - A_kink above the largest kink (below it, 2A < theta_fp, the motion stays in the
        freeplay band and the equations are linear, so the branch ends there); turning points are the extrema of V(A), located by
        Brent's method to 1e-12 in A, hence far better than 1e-4 in V/V0.

        Returns
        -------
        Branch
        """
        lo_speed, hi_speed = sorted((speed_from, speed_to))
        kinks = [k for k in self.kink_amplitudes() if amplitude_range[0] / 2 < k < amplitude_range[1] / 2]
        hi = amplitude_range[1] / 2
        if kinks:  # V(A) is steep just above the kink 2A = theta_fp: sample A - kink logarithmically
            lo = kinks[-1]
            grid = lo * (1 + np.geomspace(KINK_GRID_START, hi / lo - 1, max(int((9 + np.log10(hi / lo)) * points_per_decade), 16)))
        else:
            lo = amplitude_range[0] / 2
            grid = np.geomspace(lo, hi, max(int(np.log10(hi / lo) * points_per_decade), 16))
        speeds = np.array([self.branch_speed(a) for a in grid])
        turning = []
        for i in range(1, len(grid) - 1):
            d1, d2 = speeds[i] - speeds[i - 1], speeds[i + 1] - speeds[i]
            if d1 * d2 < 0:
                sign = 1.0 if d1 < 0 else -1.0  # minimum or maximum of V(A)
                res = minimize_scalar(
                    lambda a: sign * self.branch_speed(a),
                    bounds=(grid[i - 1], grid[i + 1]),
                    method="bounded",
                    options={"xatol": TURNING_XTOL * grid[i]},
                )
                v = sign * res.fun
                if lo_speed <= v <= hi_speed:
                    turning.append(TurningPoint(speed=float(v), amplitude=float(2 * res.x)))
        points = [self.limit_cycle(a, v) for a, v in zip(grid, speeds) if lo_speed <= v <= hi_speed]
        low = "2A reaches theta_fp (the motion stays in the freeplay band below)" if kinks else f"2A = {2 * lo:.3g} rad"
        return Branch(
            points=points,
            turning_points=turning,
            end_reason=(
                f"{self._branch_end(grid, speeds, 0, low)}; "
                f"{self._branch_end(grid, speeds, -1, f'2A = {2 * hi:.3g} rad, the largest searched,')}"
                "; points kept in the speed range asked for"
            ),
            reference_speed=self.V0,
        )

    # ---- issue 12: no negative speed ratio in a message --------------------------------
    def _branch_end(self, grid, speeds, end, label):
        """Where the sampled branch V(A) ends, in words that hold for V(A) <= 0 too.

        V(A) = V0 - (gamma_R + delta_R)/(beta'_R A) of Eq. (39) is a first-order
        extrapolation in V; it can fall through zero (e.g. as 2A -> theta_fp, where the
        freeplay band takes away nearly all of k_theta, no small perturbation of the gear at
        V0). A speed at or below zero is no ground speed, so the end is then given as the
        amplitude at which V(A) crosses zero.
        """
        if speeds[end] > 0:
            return f"{label} at V/V0 = {speeds[end] / self.V0:.5g}"
        positive = np.flatnonzero(speeds > 0)
        if len(positive) == 0:
            return f"{label}, with V(A) of Eq. (39) at or below zero speed over the whole amplitude range"
        j = positive[0] if end == 0 else positive[-1]
        k = j - 1 if end == 0 else j + 1
        a0 = brentq(self.branch_speed, *sorted((grid[j], grid[k])), xtol=1e-15 * grid[j], rtol=1e-13)
        side = "below" if end == 0 else "above"
        return (f"{label}; V(A) of Eq. (39) falls through zero speed at 2A = {2 * a0:.4g} rad and is no ground "
                f"speed {side} it (a first-order extrapolation in V far outside its range: the nonlinear term is "
                "no small perturbation there)")
    # ---- end issue 12 ------------------------------------------------------------------


@lru_cache(maxsize=128)
def _cached_multiple_scales(system, normalization):
    return MultipleScales(system, tuple(model_terms(system)), linear_shimmy_speed(system), normalization,
                          system.output)


def multiple_scales(model, normalization=None, critical=None):
    """The :class:`MultipleScales` solution of a system about its V0.

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    normalization : {"sin", "cos"}, optional
        Default: the paper's choice, ``"cos"`` without a freeplay term (Eq. 62), ``"sin"``
        with one (Eqs. 82, 107).
    critical : CriticalSpeed, optional
        Default: the lowest destabilizing critical speed (the paper's V0).
    """
    system = as_system(model)
    if normalization is None:
        normalization = "sin" if system.has_freeplay else "cos"
    if critical is None:  # the same system (frozen, hashable) gives the same solution: compute it once
        return _cached_multiple_scales(system, normalization)
    return MultipleScales(system, tuple(model_terms(system)), critical, normalization, system.output)


def band_edge_note(stops):
    """The note for band-edge stops (peaks in rad): what they are, since they are no limit cycles."""
    return [f"a root at the freeplay band edge (peak {x:.6g} rad) is no limit cycle: the motion grows to the band "
            "edge, where the friction switches on and holds the gear (it comes to rest stuck there)" for x in stops]


def limit_cycles(model, speed, amplitude_range=DEFAULT_AMPLITUDE_RANGE, *, full_output=False):
    """All perturbation limit cycles of a ShimmyModel at ground speed ``speed`` (m/s).

    Returns
    -------
    list of LimitCycle
        Sorted by amplitude (peak theta, rad); empty if there is none. A root at a freeplay
        band edge is no cycle (:meth:`MultipleScales.band_edge_stops`).
    notes : list of str
        Only with ``full_output``: one per band-edge stop.
    """
    if not speed > 0:
        raise ShimmyInputError(f"speed: got {speed!r} m/s; expected a ground speed greater than zero")
    if not as_system(model).nonlinearities:
        return ([], []) if full_output else []  # the linear gear: no isolated cycle
    cycles, stops = multiple_scales(model).cycles_and_stops(speed, amplitude_range)
    return (cycles, band_edge_note(stops)) if full_output else cycles


def perturbation_branch(model, speed_from, speed_to, amplitude_range=DEFAULT_AMPLITUDE_RANGE):
    """The perturbation branch of a ShimmyModel between two speeds (m/s), with turning points."""
    for name, v in (("from", speed_from), ("to", speed_to)):
        if not v > 0:
            raise ShimmyInputError(f"{name}: got {v!r} m/s; expected a ground speed greater than zero")
    if not as_system(model).nonlinearities:
        raise ShimmyInputError("coulomb/freeplay: both are zero; a branch needs at least one nonlinearity")
    ms = multiple_scales(model)
    branch = ms.branch(speed_from, speed_to, amplitude_range)
    if not branch.points:
        raise ShimmyInputError(
            f"from/to: no perturbation limit cycle between V/V0 = {speed_from / ms.V0:.6g} and {speed_to / ms.V0:.6g}"
        )
    return branch
