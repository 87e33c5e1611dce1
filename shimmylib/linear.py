"""Linear shimmy analysis (Sec. III.A): critical speeds, the shimmy frequency, eigenvectors.

This is the general method, valid for any :class:`~shimmylib.system.ShimmySystem` (or an
object with ``mass_matrix()``, ``stiffness_matrix(V)`` and ``stiffness_derivative(V)``);
each freeplay spring is taken as engaged (its full stiffness, Eq. A26), as in the paper. The paper's closed forms for the Appendix A
model are in :mod:`shimmylib.closed_forms`; tests hold the two against each other.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .errors import ShimmyInputError
from .system.system import as_system
from .units import Q_

__all__ = [
    "CriticalSpeed",
    "eigenvalues",
    "critical_speeds",
    "linear_shimmy_speed",
    "characteristic_matrix",
    "eigenvectors",
    "DEFAULT_SPEED_RANGE",
    "linear_stiffness",
    "speed_range_stability",
]

#: Ground speeds (m/s) scanned for critical speeds unless told otherwise.
DEFAULT_SPEED_RANGE = (0.01, 500.0)


@dataclass(frozen=True)
class CriticalSpeed:
    """A ground speed at which a pair of eigenvalues crosses the imaginary axis.

    Attributes
    ----------
    speed : float
        V (m/s).
    omega : float
        The frequency of the crossing pair, omega_0 (rad/s).
    crossing : str
        ``"destabilizing"`` if the pair moves into the right half-plane as V
        increases, ``"stabilizing"`` if it moves out.
    """

    speed: float
    omega: float
    crossing: str

    @property
    def frequency_hz(self):
        return self.omega / (2 * np.pi)

    def as_dict(self):
        """The JSON form of the command-line contract."""
        return {
            "speed_m_s": self.speed,
            "speed_in_s": Q_(self.speed, "m/s").to("in/s").magnitude,
            "omega_rad_s": self.omega,
            "frequency_hz": self.frequency_hz,
            "crossing": self.crossing,
        }


def linear_stiffness(system, speed):
    """K(V) of the linear analysis: the system's stiffness with every freeplay spring engaged."""
    system = as_system(system)
    f = getattr(system, "linear_stiffness_matrix", None)
    return f(speed) if f is not None else system.stiffness_matrix(speed)


def eigenvalues(model, speed):
    """Eigenvalues s of the linear system, det(s M + K(V)) = 0 (Eqs. 15, 23 with s = i omega)."""
    model = as_system(model)
    return np.linalg.eigvals(-np.linalg.solve(model.mass_matrix(), linear_stiffness(model, speed)))


def _unstable_counts(lam):
    """(every eigenvalue, oscillatory eigenvalues with omega > 0) in the right half-plane, for
    eigenvalues ``lam`` (the last axis)."""
    right = lam.real > 0
    return np.sum(right, axis=-1), np.sum(right & (lam.imag > 0), axis=-1)


def _unstable_state(model, speed):
    """:func:`_unstable_counts` at one speed, as a tuple of int."""
    n_right, n_osc = _unstable_counts(eigenvalues(model, speed))
    return int(n_right), int(n_osc)


def _eigenvalues_on(model, speeds):
    """:func:`eigenvalues` at each of ``speeds`` (rows), in one stacked solve and eigenvalue call:
    LAPACK's same routines on the same matrices, so the same numbers, without a numpy call per speed."""
    K = np.array([linear_stiffness(model, v) for v in speeds])
    return np.linalg.eigvals(-np.linalg.solve(model.mass_matrix(), K))


def _unstable_states_on(model, speeds):
    """:func:`_unstable_state` at each of ``speeds`` (a list of (int, int))."""
    n_right, n_osc = _unstable_counts(_eigenvalues_on(model, speeds))
    return list(zip(n_right.tolist(), n_osc.tolist()))


def _oscillatory(lam):
    """The eigenvalues of ``lam`` with omega > 0 (one of each complex pair)."""
    return lam[lam.imag > 0]


def _critical_pair_real_part(model, speed, omega_guess):
    lam = _oscillatory(eigenvalues(model, speed))
    return lam[np.argmin(abs(lam.imag - omega_guess))].real


def _is_pair_crossing(state_a, state_b):
    """Whether the change of :func:`_unstable_state` from ``state_a`` to ``state_b`` (across a
    bracket narrower than 1e-9 V) is a complex pair crossing the imaginary axis.

    A pair crossing changes the count of right-half-plane eigenvalues by 2 and that of the
    oscillatory ones by 1, in the same direction. The other changes are not critical speeds:
    a real eigenvalue through s = 0 (det K(V) = 0, a static divergence) changes only the
    first count, by 1; two real right-half-plane eigenvalues merging into a complex pair
    (or a pair splitting onto the real axis) changes only the second, with no crossing.
    """
    d_right, d_osc = state_b[0] - state_a[0], state_b[1] - state_a[1]
    return abs(d_osc) == 1 and d_right == 2 * d_osc


def critical_speeds(model, speed_range=DEFAULT_SPEED_RANGE, samples=600):
    """Every critical speed of the linear system in ``speed_range``, from the eigenvalues.

    A critical speed is a root in V of the real part of a complex pair of eigenvalues
    of ``-M^-1 K(V)`` (the condition det L0 = 0 of Eq. 23, with omega_0 > 0): a pair
    crossing the imaginary axis. The speeds are bracketed on a logarithmic grid by a change
    in the counts of eigenvalues in the right half-plane (all, and the oscillatory ones),
    each change is isolated by bisection on those counts, kept only if it is a pair
    crossing (:func:`_is_pair_crossing`: not a real eigenvalue through 0, nor two real
    unstable eigenvalues merging into an unstable complex pair), and polished by Brent's
    method on the real part of the crossing pair.

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed_range : (float, float)
        Lowest and highest ground speed scanned, m/s.
    samples : int
        Grid points of the scan.

    Returns
    -------
    list of CriticalSpeed
        Sorted by speed; empty if no pair crosses in ``speed_range``.
    """
    model = as_system(model)
    lo, hi = speed_range
    if not (0 < lo < hi):
        raise ShimmyInputError(f"speed_range: got {speed_range!r}; expected 0 < low < high (m/s)")
    grid = np.geomspace(lo, hi, samples)
    states = _unstable_states_on(model, grid)
    found = []
    for a, b_end, sa, sb_end in zip(grid[:-1], grid[1:], states[:-1], states[1:]):
        while sa != sb_end:  # every change of the counts within (a, b_end), in turn
            b, sb = b_end, sb_end
            for _ in range(60):  # bisect on the counts to isolate a change
                mid = 0.5 * (a + b)
                s_mid = _unstable_state(model, mid)
                if s_mid == sa:
                    a = mid
                else:
                    b, sb = mid, s_mid
                if b - a < 1e-9 * b:
                    break
            if _is_pair_crossing(sa, sb):
                found.append(_polished(model, a, b, "destabilizing" if sb[1] > sa[1] else "stabilizing"))
            a, sa = b, sb
    return found


def _polished(model, a, b, crossing):
    """The critical speed in the bracket [a, b] of a pair crossing, by Brent's method."""
    v_mid = 0.5 * (a + b)
    lam = _oscillatory(eigenvalues(model, v_mid))
    omega_guess = lam[np.argmin(abs(lam.real))].imag
    fa = _critical_pair_real_part(model, a, omega_guess)
    fb = _critical_pair_real_part(model, b, omega_guess)
    v = (
        brentq(lambda s: _critical_pair_real_part(model, s, omega_guess), a, b, xtol=1e-14, rtol=1e-15)
        if fa * fb < 0
        else v_mid
    )
    lam = _oscillatory(eigenvalues(model, v))
    omega = float(lam[np.argmin(abs(lam.real))].imag)
    return CriticalSpeed(float(v), omega, crossing)


def speed_range_stability(model, speed_range=DEFAULT_SPEED_RANGE, samples=600):
    """What the eigenvalues say about the linear gear over a speed range (issue 12).

    Every eigenvalue of ``-M^-1 K(V)`` is computed at each speed of the logarithmic grid
    of :func:`critical_speeds`.

    Returns
    -------
    str
        ``"stable"`` if every eigenvalue has a negative real part at every speed of the
        grid, ``"unstable"`` if at every speed some eigenvalue has a positive real part,
        else ``"mixed"``.
    """
    model = as_system(model)
    lo, hi = speed_range
    if not (0 < lo < hi):
        raise ShimmyInputError(f"speed_range: got {speed_range!r}; expected 0 < low < high (m/s)")
    unstable = (np.max(_eigenvalues_on(model, np.geomspace(lo, hi, samples)).real, axis=1) > 0).tolist()
    if not any(unstable):
        return "stable"
    return "unstable" if all(unstable) else "mixed"


def linear_shimmy_speed(model, speed_range=DEFAULT_SPEED_RANGE):
    """The paper's V0: the lowest destabilizing critical speed (Sec. II).

    Raises
    ------
    ShimmyInputError
        If the gear has no destabilizing critical speed in ``speed_range``; the message
        says what the eigenvalues show instead (:func:`speed_range_stability`).
    """
    for c in critical_speeds(model, speed_range):
        if c.crossing == "destabilizing":
            return c
    state = speed_range_stability(model, speed_range)
    what = {"stable": "stable at every speed scanned", "unstable": "unstable at every speed scanned",
            "mixed": "stable at some speeds and unstable at others, with no oscillatory pair crossing into instability"}
    raise ShimmyInputError(
        f"params: this gear has no destabilizing critical speed between {speed_range[0]:g} and "
        f"{speed_range[1]:g} m/s (the linear gear is {what[state]}); expected one for a limit-cycle analysis"
    )


def characteristic_matrix(model, speed, omega):
    """L0 = i omega M + K(V), Eq. (22)."""
    model = as_system(model)
    return 1j * omega * model.mass_matrix() + linear_stiffness(model, speed)


def eigenvectors(model, speed, omega, normalization="sin", reference=None):
    """Right and left eigenvectors u, v of L0 (Eqs. 21 and 36), normalised as the paper does.

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed, omega : float
        V0 (m/s) and omega0 (rad/s) of a critical speed.
    normalization : {"sin", "cos"}
        ``"cos"``: u[reference] = 1, so that q_ref0 = 2A cos(psi) (Eq. 62, friction only);
        ``"sin"``: u[reference] = -i, so that q_ref0 = 2A sin(psi) (Eqs. 82, 107).
    reference : int, optional
        The coordinate whose peak is the amplitude; default the system's ``output``
        (theta, index 1, in the paper).

    Returns
    -------
    u, v : numpy.ndarray (complex)
        L0 u = 0 and L0^T v = 0, with v[0] = 1 (Eqs. 63, 83, 108).
    """
    if normalization not in ("sin", "cos"):
        raise ShimmyInputError(f"normalization: got {normalization!r}; expected 'sin' or 'cos'")
    if reference is None:
        reference = getattr(as_system(model), "output", 1)
    L0 = characteristic_matrix(model, speed, omega)
    u = np.linalg.svd(L0)[2][-1].conj()
    v = np.linalg.svd(L0.T)[2][-1].conj()
    u = u / u[reference] * (1.0 if normalization == "cos" else -1j)
    v = v / v[0]
    return u, v
