"""Harmonic balance on absurd but valid gears: a quick answer, and the right one.

The orifice damper of 1e30 lbf*in*s**2/rad**2 on the Fig. 3 gear (issue 8's damper gear) makes
the first harmonic of the damper ~1e20 N*m/rad at the smallest amplitude scanned, while the
real part of the balance is ~1e5 N*m/rad: the quadrature's rounding (~1e-13 of the damper's
first harmonic) swamps Re D, and the scan used to refine every sign change of that rounding
(26 s for "no limit cycle"). A grid cell where Re D is rounding at both ends and Im D is not
(:func:`shimmylib.harmonic_balance._rounding_points`) has no zero of the balance, so no
frequency root is sought there.
"""

from pathlib import Path

import numpy as np
import pytest

from shimmylib import harmonic_balance as hbm
from shimmylib.api import reference_speed
from shimmylib.system import load_system

DATA = Path(__file__).parent / "data"
X_MIN = hbm.DEFAULT_AMPLITUDE_RANGE[0]  # 1e-9 rad, the smallest amplitude scanned


def _damper_gear(coefficient):
    """The Fig. 3 gear (100 lbf*in, 1e-4 rad) with the orifice damper's coefficient replaced."""
    system = load_system(DATA / "appendix_b_state_space_damper.toml")
    return system.with_parameter("damper.coefficient", coefficient)


@pytest.fixture(scope="module")
def huge_damper():
    """(system, HarmonicBalance, V = 1.2 V0, damper coefficient c in SI) for c = 1e30 lbf*in*s**2/rad**2."""
    system = _damper_gear("1e30 lbf*in*s**2/rad**2")
    c = next(t.coefficient for t in system.nonlinearities if t.name == "damper")
    return system, hbm.harmonic_balance(system), 1.2 * reference_speed(system).speed, c


def _damper_describing_function(c, amplitude, omega):
    """Im N of the damper -c theta_dot |theta_dot| at theta = X cos(omega t): (8 / 3 pi) c X omega**2.

    The first harmonic of -c v|v| for v = -V sin psi is (8 / 3 pi) c V**2 sin psi (Gelb and
    Vander Velde 1968, the quadratic damper); with V = X omega and N = torque per unit X in
    the phase of theta_dot, N = i (8 / 3 pi) c X omega**2: pure damping, no real part.
    """
    return 8.0 / (3.0 * np.pi) * c * amplitude * omega**2


def test_huge_damper_has_no_cycle_because_its_damping_at_the_smallest_amplitude_exceeds_the_linear_part(huge_damper):
    """No limit cycle, and why: Im D > 0 at every (X, omega) scanned.

    D = 1/G + N_freeplay + N_friction + N_damper. N_freeplay is real (the dead zone), Im
    N_friction = 4 C (1 - theta_fp / X) / (pi X) >= 0, and Im N_damper grows as X. So at every
    X >= X_MIN, Im D >= Im(1/G) + Im N_damper(X_MIN), which is > 0 when the damper's damping at
    the smallest amplitude exceeds |Im 1/G|, the linear part's damping term (of either sign)
    at every omega of the scan: a balance needs Im D = 0, so there is no cycle.
    """
    system, hb, speed, c = huge_damper
    omega = hb.frequency_grid(speed)
    inv_g, u = hb.linear_response(1j * omega, speed)
    # theta_dot (state 2) is the rate of theta (state 0, the output): its phasor is i omega per unit X
    # (the linear solve's rounding, 9e-14 here; 1e-12 allowed)
    np.testing.assert_allclose(u[:, 2], 1j * omega, rtol=1e-12)
    damping = _damper_describing_function(c, X_MIN, omega)
    # the code's quadrature is the closed form (24-point Gauss-Legendre on sin^3 pieces: 2e-14 here)
    d, quadrature = hb.axis_balance(X_MIN, omega, speed, quadrature_size=True)
    np.testing.assert_allclose(quadrature, damping, rtol=1e-12)
    # the physical reason: the damper's damping at X_MIN beats the linear part at every omega
    # (by a factor of more than 1e9 for this damper; 1 is what the argument needs)
    assert np.all(damping > np.abs(inv_g.imag))
    assert np.all(d.imag > 0)
    assert hbm.limit_cycles(system, speed) == []


def _counting(hb, monkeypatch):
    """Count the evaluations of D that refine a root (Brent, the hidden-pair minimisation, regula falsi)."""
    calls = {"_d": 0, "_re_d": 0}
    for name in calls:
        method = getattr(hb, name)

        def counted(*args, _method=method, _name=name):
            calls[_name] += 1
            return _method(*args)

        monkeypatch.setattr(hb, name, counted)
    return calls


def test_rounding_of_re_d_is_not_searched_for_roots(huge_damper, monkeypatch):
    """The guard itself: at X_MIN the computed Re D is rounding on the whole frequency grid, so no
    frequency root is sought (no evaluation of D to refine one), although the true Re D (the
    damper has no real part) has one.

    Without the guard the scan brackets a dozen sign changes of the rounding at every X and
    refines each (and the hidden-pair search minimises the rounding): the 26 s of the bug,
    whose every refined "root" then failed the pole test, so that the answer was the same.
    """
    _, hb, speed, _ = huge_damper
    omega = hb.frequency_grid(speed)
    d, quadrature = hb.axis_balance(X_MIN, omega, speed, quadrature_size=True)
    assert np.all(np.abs(d.real) < hbm._RESOLUTION * quadrature)  # rounding everywhere
    assert np.count_nonzero(d.real[:-1] * d.real[1:] < 0) > 1  # and its sign flips (the noise the scan refined)
    # the true Re D: 1/G + the freeplay's (real) dead-zone N, the damper contributing nothing
    # (the friction's closed form is exactly imaginary): it does change sign once on the grid ...
    true_re = hb.linear_response(1j * omega, speed)[0].real + sum(f(X_MIN, omega) for f in hb._closed).real
    assert np.count_nonzero(true_re[:-1] * true_re[1:] < 0) == 1
    # ... but D has no zero there (Im D > 0: the test above), and no root is sought in rounding
    calls = _counting(hb, monkeypatch)
    assert hb.frequency_roots(X_MIN, speed).size == 0
    assert all(w.size == 0 for w in hb._scan(speed, np.geomspace(X_MIN, 1.0, 5)))
    assert calls == {"_d": 0, "_re_d": 0}


def test_ordinary_damper_roots_are_still_refined(monkeypatch):
    """The other side of the guard: on the damper gear at c = 50 lbf*in*s**2/rad**2 the frequency
    root at each X is refined (regula falsi in the scan, Brent in frequency_roots) and found once."""
    system = _damper_gear("50 lbf*in*s**2/rad**2")
    hb = hbm.harmonic_balance(system)
    speed = 1.2 * reference_speed(system).speed
    calls = _counting(hb, monkeypatch)
    X = np.geomspace(X_MIN, 1.0, 5)
    scanned = hb._scan(speed, X)
    assert [w.size for w in scanned] == [1] * 5
    assert calls["_re_d"] > 0
    for x, w in zip(X, scanned):
        assert hb.frequency_roots(float(x), speed) == pytest.approx(w, rel=1e-12)  # Brent and regula falsi: 1e-14
    assert calls["_d"] > 0


def test_huge_damper_branch_is_empty(huge_damper):
    """The branch from V0/2 to 2 V0: no cycle at any seed speed (the damping argument holds at every
    speed: Im N_damper does not depend on V)."""
    system, hb, speed, _ = huge_damper
    v0 = speed / 1.2
    branch = hbm.harmonic_balance_branch(system, 0.5 * v0, 2.0 * v0)
    assert branch.points == []
    assert branch.end_reason.startswith("no cycle at the 6 seed speeds")


@pytest.mark.parametrize("coefficient", ["50 lbf*in*s**2/rad**2", "1e4 lbf*in*s**2/rad**2"])
def test_ordinary_dampers_have_no_rounding_point(coefficient):
    """The floor sits far from every real value: on the damper gear at c = 50 and 1e4
    lbf*in*s**2/rad**2 no point of the scan grid is rounding (the scan is the one without the
    guard): |Re D| is above 1e3 times the floor everywhere on the grid (5.7e-3 |N_q| is the
    smallest, c = 1e4 at V/V0 = 0.5), at the sign changes of Re D included."""
    system = _damper_gear(coefficient)
    hb = hbm.harmonic_balance(system)
    v0 = reference_speed(system).speed
    X = hb._amplitude_grid(hbm.DEFAULT_AMPLITUDE_RANGE, 60)
    for ratio in (0.5, 1.2, 2.0):
        omega = hb.frequency_grid(ratio * v0)
        d, quadrature = hb.axis_balance(X[:, None], omega[None, :], ratio * v0, quadrature_size=True)
        assert not np.any(hbm._rounding_points(d, quadrature))
        assert np.count_nonzero(d.real[:, :-1] * d.real[:, 1:] < 0) >= len(X)  # a root of Re D at every X
        assert np.all(np.abs(d.real) > 1e3 * hbm._RESOLUTION * quadrature)


@pytest.mark.parametrize("ratio", [1.2, 1e6])
def test_rounding_is_below_the_floor(huge_damper, ratio):
    """The rounding the floor stands for: the damper's first harmonic has no real part; the code
    gives one of at most 2.7e-13 of its modulus at V/V0 = 1.2 (the quadrature) and 1.9e-8 at
    V/V0 = 1e6 (the phasor u of the linear solve), over the whole scan grid. The floor is more
    than 10 times the larger."""
    system, hb, speed, _ = huge_damper
    speed = ratio * speed / 1.2
    X = hb._amplitude_grid(hbm.DEFAULT_AMPLITUDE_RANGE, 60)
    omega = hb.frequency_grid(speed)
    d, quadrature = hb.axis_balance(X[:, None], omega[None, :], speed, quadrature_size=True)
    true_re = hb.linear_response(1j * omega, speed)[0].real + sum(f(X[:, None], omega) for f in hb._closed).real
    assert np.max(np.abs(d.real - true_re) / quadrature) < hbm._RESOLUTION / 10
    # and so at 1e6 V0 too the gear answers at once, with no cycle: Im D > 0 on the whole grid
    assert np.all(d.imag > 0)
    assert hbm.limit_cycles(system, speed) == []


def test_vanishing_damper_gives_the_cycles_of_the_gear_without_it():
    """c = 1e-30 lbf*in*s**2/rad**2 (N_q ~ 1e-34 N*m/rad): the guard's floor is far below every Re
    D, the cycles are those of the same gear with no damper (tests/data/appendix_b_state_space.toml)
    to the root finder's tolerance (1e-9 relative allowed; the damper shifts them by ~1e-35)."""
    tiny = _damper_gear("1e-30 lbf*in*s**2/rad**2")
    plain = load_system(DATA / "appendix_b_state_space.toml")
    speed = 1.2 * reference_speed(plain).speed
    with_tiny, without = hbm.limit_cycles(tiny, speed), hbm.limit_cycles(plain, speed)
    assert len(without) == 2
    assert len(with_tiny) == len(without)
    for a, b in zip(with_tiny, without):
        assert a.amplitude == pytest.approx(b.amplitude, rel=1e-9)
        assert a.omega == pytest.approx(b.omega, rel=1e-9)
        assert a.stable == b.stable
