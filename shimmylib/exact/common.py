"""Small pieces every exact method shares: input checks, the linear mode, the amplitude scale,
the static force, the convergence test."""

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
