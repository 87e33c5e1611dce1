"""The orifice (quadratic) shimmy damper, the first term that is not piecewise affine:
its Fourier coefficient (multiple scales) and the event-located DOP853 flow behind shooting."""

import numpy as np
import pytest
from scipy.integrate import quad

from shimmylib import QuadraticDamper, appendix_a_system, appendix_b
from shimmylib import multiple_scales as ms
from shimmylib.exact import periodic_orbit, stable_limit_cycle
from shimmylib.exact.smooth import SmoothFlow
from shimmylib.multiple_scales import fourier_coefficient
from shimmylib.units import Q_

V0 = 4.985013233598139
#: 50 lbf*in*s**2/rad**2, the issue's example damper, in SI.
C_DAMPER = Q_("50 lbf*in*s**2/rad**2").to("N*m*s**2/rad**2").m


def _with_damper(coefficient, coulomb="100 lbf*in", freeplay="1e-4 rad"):
    base = appendix_a_system(appendix_b(), coulomb, freeplay)
    return base, base.with_nonlinearities(base.nonlinearities + (QuadraticDamper("damper", 0, 0, coefficient=coefficient),))


def test_fourier_coefficient_of_the_damper_equals_the_closed_form_and_quadrature():
    """-c x|x| along q0 = 2A Re(u e^{i psi}): f^(1)[row] = -c (2A)^2 |u_s| u_s 4/(3 pi), and the same by quad."""
    _, s = _with_damper(C_DAMPER)
    damper = s.nonlinearities[-1]
    u = np.array([40.0 - 30.0j, -1.0j, 2e-3 + 1e-3j])
    for A in (1e-5, 3e-4, 2e-2):
        f = fourier_coefficient(damper.force, u, A, damper.surfaces)
        closed = -C_DAMPER * (2 * A) ** 2 * abs(u[0]) * u[0] * 4 / (3 * np.pi)
        assert f[0] == pytest.approx(closed, rel=1e-12)
        assert np.all(f[1:] == 0)

        def part(psi, k):
            q = 2 * A * np.real(u * np.exp(1j * psi))
            val = damper.force(q[None, :])[0, 0] * np.exp(-1j * psi)
            return (val.real, val.imag)[k] / (2 * np.pi)

        re = quad(part, 0, 2 * np.pi, args=(0,), epsabs=0, epsrel=1e-12, limit=200)[0]
        im = quad(part, 0, 2 * np.pi, args=(1,), epsabs=0, epsrel=1e-12, limit=200)[0]
        assert f[0] == pytest.approx(re + 1j * im, rel=1e-9)


def test_perturbation_cycles_tend_to_those_without_the_damper():
    base, _ = _with_damper(0.0)
    (ref,) = ms.limit_cycles(base, 0.92 * V0)
    diffs = []
    for c in (1e-2 * C_DAMPER, 1e-3 * C_DAMPER):
        _, s = _with_damper(c)
        (lc,) = ms.limit_cycles(s, 0.92 * V0)
        diffs.append(abs(lc.amplitude / ref.amplitude - 1))
    # first order in c: ten times less damping, about ten times closer (within 20 %)
    assert diffs[0] / diffs[1] == pytest.approx(10, rel=0.2)
    assert diffs[1] < 1e-4


def test_shooting_equals_long_integration_with_the_damper():
    _, s = _with_damper(C_DAMPER)
    V = 0.92 * V0
    lc_int = stable_limit_cycle(s, V, rtol=1e-8)
    lc, info = periodic_orbit(s, V, lc_int, full_output=True)
    assert lc.stable and info.residual <= 1e-10
    # long integration converged to 1e-8 per cycle; DOP853 at rtol 1e-11 in both
    assert lc.amplitude == pytest.approx(lc_int.amplitude, rel=1e-7)
    assert lc.omega == pytest.approx(lc_int.omega, rel=1e-7)
    assert abs(lc.multipliers[0] - 1) < 1e-8  # the trivial multiplier, to the integrator's tolerance


def test_smooth_flow_equals_the_exact_flow_without_the_damper():
    """The DOP853 flow with the damper's coefficient 0 is the closed-form flow (independent methods)."""
    base, s = _with_damper(0.0)
    from shimmylib.exact.flow import PiecewiseAffineFlow

    s = base.with_nonlinearities(base.nonlinearities + (QuadraticDamper("damper", 0, 0, coefficient=1e-30),))
    q0 = np.array([0.01, 5e-4, 0.0])
    a = PiecewiseAffineFlow(base, 0.92 * V0).propagate(q0, 0.2, jacobian=True)
    b = SmoothFlow(s, 0.92 * V0).propagate(q0, 0.2, jacobian=True)
    assert [e.kind for e in a.events] == [e.kind for e in b.events]
    assert np.abs(a.q - b.q).max() <= 1e-8 * np.abs(a.q).max()
    assert np.abs(a.Phi - b.Phi).max() <= 1e-6 * np.abs(a.Phi).max()


def test_shooting_cycles_tend_to_those_without_the_damper():
    base, _ = _with_damper(0.0)
    V = 0.92 * V0
    ref = periodic_orbit(base, V, (1.9e-4, 44.6))
    diffs = []
    for c in (1e-2 * C_DAMPER, 1e-3 * C_DAMPER):
        _, s = _with_damper(c)
        lc = periodic_orbit(s, V, ref)
        diffs.append(abs(lc.amplitude / ref.amplitude - 1))
    assert diffs[0] / diffs[1] == pytest.approx(10, rel=0.2)
    assert diffs[1] < 1e-4
