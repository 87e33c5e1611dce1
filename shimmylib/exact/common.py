"""Small pieces every exact method shares: input checks, the linear mode, the amplitude scale,
the static force, the convergence test, numpy's small linear algebra without its wrappers."""

import cmath
import math

import numpy as np

from ..errors import ShimmyInputError
from ..system.nonlinearities import CoulombFriction, FreeplaySpring
from ..system.system import as_system
from .tolerances import ROUNDING_NOISE

__all__ = ["check_speed", "oscillatory_eigenvector", "amplitude_scale", "static_force", "converged"]


def check_speed(speed):
    """The ground speed as a float, or a one-line ShimmyInputError."""
    if not (isinstance(speed, (int, float, np.floating)) and math.isfinite(speed) and speed > 0):
        raise ShimmyInputError(f"speed: got {speed!r}; expected a finite ground speed above 0 m/s")
    return float(speed)


def oscillatory_eigenvector(system, speed, state_matrix=None, eig=None):
    """Eigenvalue and eigenvector (u[output] = 1) of the linear pair with the highest positive frequency.

    ``state_matrix``: A(V) if already computed (the linear analysis', freeplay springs engaged);
    ``eig``: its ``numpy.linalg.eig`` (eigenvalues, eigenvectors) if already computed.
    """
    system = as_system(system)
    if eig is not None:
        lam, vec = eig
    else:
        A = system.state_matrix(speed) if state_matrix is None else state_matrix
        lam, vec = np.linalg.eig(A)
    k, best = -1, 1e-9
    for i, w in enumerate(lam.imag.tolist()):  # the first of the highest frequencies above 1e-9 rad/s
        if w > best:
            k, best = i, w
    if k < 0:
        raise ShimmyInputError(f"speed: the linear gear has no oscillatory mode at {speed:g} m/s")
    u = vec[:, k] / vec[system.output, k]
    return lam[k], u


def amplitude_scale(system):
    """The natural amplitude scale of the nonlinearities (output unit): the largest of each
    freeplay half width and each friction level over its stiffness (C_cf / k_theta).

    In the friction-only and the freeplay-only cases the piecewise-linear system is
    invariant under q -> c q, C_cf -> c C_cf (resp. theta_fp -> c theta_fp), so every
    amplitude is a multiple of this scale. The stiffness of a friction term is that of a
    freeplay spring on its row, else the gear's reference (torsional) stiffness, else the
    linear stiffness of its row on the output.
    """
    system = as_system(system)
    out = 0.0
    for t in system.nonlinearities:
        if isinstance(t, FreeplaySpring):
            out = max(out, t.half_width)
        elif isinstance(t, CoulombFriction):
            k = [f.stiffness for f in system.terms_of(FreeplaySpring) if f.row == t.row]
            ref = getattr(system.source, "reference_stiffness", None)
            ref = ref() if ref is not None else None
            if k:
                kref = k[0]
            elif ref:
                kref = ref
            else:
                kref = abs(system.linear_stiffness_matrix(0.0)[t.row, system.output])
            out = max(out, t.level / kref)
    return out


def static_force(system, q, term=None, speed=0.0):
    """The static force T on a Coulomb term at q: what its friction must balance to stick.

    Its row of the equations with its state held at 0 (Filippov's convention); for the
    Appendix A gear ``T = -k1 theta - k3 y + k_theta clip(theta, -theta_fp, theta_fp)``.

    Parameters
    ----------
    system : ShimmySystem or ShimmyModel
    q : array_like
        The state (the term's state is taken as 0).
    term : str, optional
        The term's name (default: the system's one Coulomb term).
    speed : float
        V; matters only if the equations the friction enters depend on it (not for Appendix A).
    """
    from .flow import stuck_field

    system = as_system(system)
    cf = [t for t in system.terms_of(CoulombFriction) if term is None or t.name == term]
    if not cf:
        raise ShimmyInputError(f"term: no Coulomb friction term {term or ''} in this system")
    t = cf[0]
    q = np.array(q, dtype=float)
    q[t.state] = 0.0
    K = system.stiffness_matrix(speed)
    b = np.zeros(system.n_states)
    for f in system.terms_of(FreeplaySpring):
        x = q[f.state]
        J, bf = f.affine(1 if x > f.half_width else (-1 if x < -f.half_width else 0))
        K = K + J
        b = b + bf
    _, _, ((tau, tau0),) = stuck_field(system.mass_matrix(), K, b, [t])
    return float(tau @ q + tau0)


def converged(x, rtol):
    """The stated convergence test on a sequence of per-cycle peaks or periods.

    Passes when (a) every successive difference is below ``rtol`` relative and the
    values agree within ``rtol`` (max - min <= rtol |last|), and (b) if the differences
    decay geometrically (largest ratio rho < 1), the tail bound ``|d_last| rho/(1 - rho)``
    is below ``rtol |last|`` too. Differences below 100 eps pass as rounding noise.
    When the differences do not decay (rho >= 1: a noisy sequence, as from the paper's
    fixed-step scheme, whose switchings fall anywhere within a step), (a) alone decides.
    """
    d = np.abs(np.diff(x))
    ref = np.abs(x[1:])
    if np.all(d <= ROUNDING_NOISE * ref):
        return True
    if not (np.all(d <= rtol * ref) and np.ptp(x) <= rtol * abs(x[-1])):
        return False
    ratios = d[1:] / np.maximum(d[:-1], 1e-300)
    rho = float(np.max(ratios))
    if rho >= 1.0:
        return True
    return bool(d[-1] * rho / (1 - rho) <= rtol * ref[-1])


# ---- numpy.linalg on small float arrays, without the wrappers ------------------------------
# numpy.linalg.eig, eigvals, solve and inv call one gufunc of numpy.linalg._umath_linalg each; on the
# 3x3 matrices of the exact flow their checks and conversions cost more than LAPACK (eig of a
# stack of two: 14 us, of which 7 the gufunc). Here the same gufunc with the same signature, under
# an errstate that ignores the floating-point flags (numpy's wrapper turns them into its
# LinAlgError): the same numbers, bit for bit, and the same result types. Where numpy's checks
# or errors matter (a non-finite entry, a singular matrix, a LAPACK failure: the gufunc's NaN
# output) or numpy's private parts are not there, numpy's own function gives the answer.
try:
    from numpy._core.umath import _extobj_contextvar as _EXTOBJ
    from numpy.linalg import _umath_linalg as _GUFUNCS

    with np.errstate(all="ignore"):
        _IGNORE = _EXTOBJ.get()
    _LEAN = all(hasattr(_GUFUNCS, f) for f in ("eig", "eigvals", "solve", "solve1", "inv"))
except (ImportError, AttributeError):  # pragma: no cover - another numpy: its functions
    _LEAN = False

_F8, _C16 = np.dtype(np.float64), np.dtype(np.complex128)


def _finite_sum(a):
    """The sum of a's entries is finite (so is every entry; an overflow says no: numpy's path)."""
    return cmath.isfinite(sum(a.ravel().tolist()))


def eig(a):
    """``numpy.linalg.eig(a)`` of a float64 array (or stack) of square matrices: (w, v), real when
    every eigenvalue of the stack is (numpy's rule), the same bits."""
    if _LEAN and type(a) is np.ndarray and a.dtype == _F8 and a.ndim >= 2 and a.shape[-1] == a.shape[-2] \
            and a.size and _finite_sum(a):
        token = _EXTOBJ.set(_IGNORE)
        try:
            w, v = _GUFUNCS.eig(a, signature="d->DD")
        finally:
            _EXTOBJ.reset(token)
        if _finite_sum(w):
            if not w.imag.any():  # numpy: all(w.imag == 0.0)
                return w.real, v.real
            return w, v
    return tuple(np.linalg.eig(a))


def eigvals(a):
    """``numpy.linalg.eigvals(a)`` of a float64 square matrix (or stack): the same bits and type."""
    if _LEAN and type(a) is np.ndarray and a.dtype == _F8 and a.ndim >= 2 and a.shape[-1] == a.shape[-2] \
            and a.size and _finite_sum(a):
        token = _EXTOBJ.set(_IGNORE)
        try:
            w = _GUFUNCS.eigvals(a, signature="d->D")
        finally:
            _EXTOBJ.reset(token)
        if _finite_sum(w):
            return w if w.imag.any() else w.real  # numpy: all(w.imag == 0) gives the real part
    return np.linalg.eigvals(a)


def solve(a, b):
    """``numpy.linalg.solve(a, b)`` for float64 arrays with b of a's number of dimensions (matrix
    right-hand sides, stacked as a): the same bits."""
    if _LEAN and type(a) is np.ndarray and type(b) is np.ndarray and a.dtype == _F8 and b.dtype == _F8 \
            and a.ndim >= 2 and b.ndim == a.ndim and a.shape[-1] == a.shape[-2] and a.size and b.size:
        token = _EXTOBJ.set(_IGNORE)
        try:
            r = _GUFUNCS.solve(a, b, signature="dd->d")
        finally:
            _EXTOBJ.reset(token)
        if _finite_sum(r):  # (NaN: singular, or a non-finite entry: numpy's answer or error)
            return r
    return np.linalg.solve(a, b)


def inv(a):
    """``numpy.linalg.inv(a)`` of a float64 or complex128 square matrix (or stack): the same bits."""
    if _LEAN and type(a) is np.ndarray and a.dtype in (_F8, _C16) and a.ndim >= 2 and a.shape[-1] == a.shape[-2] \
            and a.size:
        token = _EXTOBJ.set(_IGNORE)
        try:
            r = _GUFUNCS.inv(a, signature="d->d" if a.dtype == _F8 else "D->D")
        finally:
            _EXTOBJ.reset(token)
        if _finite_sum(r):
            return r
    return np.linalg.inv(a)


def solve1(a, b):
    """``numpy.linalg.solve(a, b)`` for a float64 square matrix a and vector b: the same bits."""
    if _LEAN and type(a) is np.ndarray and type(b) is np.ndarray and a.dtype == _F8 and b.dtype == _F8 \
            and a.ndim == 2 and b.ndim == 1 and a.shape[0] == a.shape[1] == b.shape[0] and a.size:
        token = _EXTOBJ.set(_IGNORE)
        try:
            r = _GUFUNCS.solve1(a, b, signature="dd->d")
        finally:
            _EXTOBJ.reset(token)
        if _finite_sum(r):
            return r
    return np.linalg.solve(a, b)
