"""The paper's closed forms for the Appendix A model (Sec. V), as printed or as corrected.

These are kept apart from the general method (:mod:`shimmylib.linear`,
:mod:`shimmylib.multiple_scales`) so that tests can hold one against the other. Where a
printed formula is wrong, the function computes the corrected form by default and the
printed one on request (``printed=True``); the erratum is in ``data/errata.toml``.

The small parameter is epsilon = 1 with V1 = V - V0 (the paper's alternative after
Eq. 41), as in :mod:`shimmylib.multiple_scales`.
"""

import numpy as np

from .errors import ShimmyInputError

__all__ = [
    "critical_speeds",
    "shimmy_frequency",
    "eigenvectors",
    "alpha",
    "beta",
    "gamma",
    "delta",
    "amplitude_function",
    "frequency",
    "friction_only_amplitude",
]


def _gear(model):
    g = model.gear
    return g.moment_of_inertia, g.torsional_damping, g.relaxation_length


def critical_speeds(model):
    """Both roots V0 of Eq. (60) (= Eqs. 80, 105), ascending, m/s.

    ``V0^2 + V0 (lambda C/I + k3 k4 lambda / C) + k1 lambda^2 / I = 0``
    """
    I, C, lam = _gear(model)
    if C == 0:
        raise ShimmyInputError("torsional_damping: got 0; Eq. (60) divides by C_theta, expected a value above 0")
    b = lam * C / I + model.k3 * model.k4 * lam / C
    c = model.k1 * lam**2 / I
    disc = b * b - 4 * c
    if disc < 0:
        return []
    r = np.sqrt(disc)
    return sorted(v for v in ((-b - r) / 2, (-b + r) / 2) if v > 0)


def shimmy_frequency(model, speed, printed=False):
    """omega0 at a critical speed, Eq. (61) (= Eqs. 81, 106), rad/s.

    Corrected (erratum E1): ``omega0^2 = (lambda k1 + C V0) / (I lambda)``, from the imaginary
    part of det L0 = 0. As printed the paper has k_theta in place of k1.
    """
    I, C, lam = _gear(model)
    k = model.gear.torsional_stiffness if printed else model.k1
    return float(np.sqrt((lam * k + C * speed) / (I * lam)))


def eigenvectors(model, speed, omega, normalization="cos"):
    """u and v, Eqs. (62)-(63) (``"cos"``) and Eqs. (82)-(83), (107)-(108) (``"sin"``)."""
    I, _, lam = _gear(model)
    p = speed + 1j * lam * omega
    v = np.array([1.0, -model.k3 / p, 1j * I * omega])
    if normalization == "cos":
        u = np.array([1j * omega, 1.0, -model.k4 * speed / p])
    elif normalization == "sin":
        u = np.array([omega, -1j, 1j * model.k4 * speed / p])
    else:
        raise ShimmyInputError(f"normalization: got {normalization!r}; expected 'sin' or 'cos'")
    return u, v


def alpha(model, speed, omega, normalization="cos"):
    """alpha = alpha_R + i alpha_I: Eqs. (64)-(66) (``"cos"``), Eqs. (84)-(86), (109)-(111) (``"sin"``)."""
    I, C, lam = _gear(model)
    k34 = model.k3 * model.k4
    D = speed**2 + lam**2 * omega**2
    a1 = C + lam * k34 * speed * (speed**2 - lam**2 * omega**2) / D**2  # Eq. (65)
    a2 = 2 * I * omega - 2 * k34 * speed**2 * lam**2 * omega / D**2  # Eq. (66)
    if normalization == "cos":
        return complex(a1, a2)
    if normalization == "sin":
        return complex(a2, -a1)  # Eqs. (84)-(85): alpha_R = (66), alpha_I = -(65)
    raise ShimmyInputError(f"normalization: got {normalization!r}; expected 'sin' or 'cos'")


def beta(model, speed, omega, V1, normalization="cos"):
    """beta, Eq. (67) (``"cos"``) or Eqs. (87), (112) (``"sin"``)."""
    _, _, lam = _gear(model)
    k34 = model.k3 * model.k4
    D = speed**2 + lam**2 * omega**2
    a = alpha(model, speed, omega, normalization)
    if normalization == "cos":
        num = complex(-2 * lam**2 * speed * omega**2, lam**3 * omega**3 - lam * omega * speed**2)
    else:
        num = complex(lam**3 * omega**3 - lam * omega * speed**2, 2 * lam**2 * speed * omega**2)
    return V1 * k34 * num / (a * D**2)


def gamma(model, speed, omega, amplitude, epsilon=1.0, normalization=None):
    """gamma, Coulomb friction: Eqs. (68)-(70) (no freeplay) or Eqs. (113)-(115) (gated by freeplay).

    With freeplay and the Eq. (99) gating, ``gamma = 2 C_cf [1 - theta_fp/(2A)] / (pi eps alpha)``
    (Eq. 113, ``"sin"`` normalisation); without freeplay ``gamma = 2 i C_cf / (pi eps alpha)``
    (Eq. 68, ``"cos"``). Valid for 2A >= theta_fp.
    """
    nl = model.nonlinear
    Ccf, fp = nl.coulomb_friction, nl.freeplay
    if normalization is None:
        normalization = "sin" if nl.has_freeplay else "cos"
    a = alpha(model, speed, omega, normalization)
    gate = (1 - fp / (2 * amplitude)) if (nl.has_freeplay and nl.friction_gated_by_freeplay) else 1.0
    rotate = 1j if normalization == "cos" else 1.0  # Eq. (68) vs Eq. (113): alpha_sin = -i alpha_cos
    return rotate * 2 * Ccf * gate / (np.pi * epsilon * a)


def delta(model, speed, omega, amplitude, epsilon=1.0):
    """delta = delta_R + i delta_I, freeplay: Eqs. (88)-(93), (116)-(121) (``"sin"`` normalisation).

    ``delta = g S(A)`` with ``S = A psi_fp + (theta_fp/2) sqrt(1 - (theta_fp/2A)^2)``,
    ``psi_fp = asin(theta_fp/2A)`` and ``g1 + i g2 = 2 k_theta (alpha_I + i alpha_R) / (pi eps |alpha|^2)``.
    Valid for 2A >= theta_fp.
    """
    fp = model.nonlinear.freeplay
    x = fp / (2 * amplitude)
    if x > 1:
        raise ShimmyInputError(f"amplitude: got 2A = {2 * amplitude:g} rad; Eq. (89) needs 2A >= theta_fp = {fp:g} rad")
    a = alpha(model, speed, omega, "sin")
    kth = model.gear.torsional_stiffness
    g1 = 2 * kth / (np.pi * epsilon) * a.imag / abs(a) ** 2  # Eq. (92)
    g2 = 2 * kth / (np.pi * epsilon) * a.real / abs(a) ** 2  # Eq. (93)
    S = amplitude * np.arcsin(x) + (fp / 2) * np.sqrt(1 - x * x)  # Eqs. (89), (91)
    return complex(g1 * S, g2 * S)


def _coefficients(model, speed, amplitude, V0, omega0):
    nl = model.nonlinear
    normalization = "sin" if nl.has_freeplay else "cos"
    b = beta(model, V0, omega0, speed - V0, normalization)
    g = gamma(model, V0, omega0, amplitude, normalization=normalization) if nl.has_friction else 0j
    d = delta(model, V0, omega0, amplitude) if nl.has_freeplay else 0j
    return b, g, d


def amplitude_function(model, amplitude, speed, V0, omega0):
    """G(A) = beta_R A + gamma_R + delta_R, Eq. (39), from the closed forms (epsilon = 1)."""
    b, g, d = _coefficients(model, speed, amplitude, V0, omega0)
    return b.real * amplitude + g.real + d.real


def frequency(model, amplitude, speed, V0, omega0):
    """omega, Eq. (41) (= Eq. 47 for friction only, Eq. 51 for freeplay only), epsilon = 1, rad/s."""
    b, g, d = _coefficients(model, speed, amplitude, V0, omega0)
    return omega0 - (b.imag + (g.imag + d.imag) / amplitude)


def friction_only_amplitude(model, speed, V0, omega0):
    """Peak amplitude 2 A_LC = 2 |gamma_R / beta_R| of Eq. (46), friction only; nan if G has no root."""
    b = beta(model, V0, omega0, speed - V0, "cos")
    g = gamma(model, V0, omega0, 1.0, normalization="cos")
    a = -g.real / b.real
    return 2 * a if a > 0 else float("nan")
