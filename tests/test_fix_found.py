"""Two bugs a QA pass found (helper "fix").

A. A softer gear (Appendix B with k_theta = 3e4 N*m/rad, or the [state_space] Appendix B file
   without its freeplay entry) has two unstable real eigenvalues at low speed that merge into
   an unstable complex pair: the count of unstable oscillatory eigenvalues changes with no
   crossing of the imaginary axis, and ``critical_speeds`` took it for a critical speed and
   crashed ("argmin of an empty sequence"). A merger is not a critical speed; these gears have
   one stabilizing crossing near 156 m/s and no V0.
B. ``--method integration`` on a stiff-damped gear (C_theta = 5000 N*m*s/rad, k_theta = 5e4
   N*m/rad) at 5 m/s decayed inside the freeplay band to subnormal numbers and ran until the
   time limit; it now answers "decayed" once the in-band linear flow provably keeps the motion
   inside the band for ever (``in_band_for_ever``).
"""

from pathlib import Path

import numpy as np
import pytest

from shimmylib import api, appendix_b, linear
from shimmylib.cli import main
from shimmylib.exact.simulation import in_band_for_ever, simulate, stable_limit_cycle
from shimmylib.parameters import APPENDIX_B_FILE
from shimmylib.system import appendix_a_system
from shimmylib.system.system import as_system

DATA = Path(__file__).parent / "data"


def _gear_file(tmp_path, name, **lines):
    """data/appendix_b.toml with the [gear] (and [paper_si]) lines of ``lines`` replaced."""
    text = Path(APPENDIX_B_FILE).read_text().splitlines()
    out = []
    for line in text:
        key = line.split("=")[0].strip()
        out.append(f'{key} = "{lines[key]}"' if key in lines and "=" in line else line)
    path = tmp_path / name
    path.write_text("\n".join(out) + "\n")
    return path


def _state_space_without_freeplay(tmp_path):
    """tests/data/appendix_b_state_space.toml without its freeplay [[nonlinearity]] (the friction ungated)."""
    s = (DATA / "appendix_b_state_space.toml").read_text()
    i = s.index('[[nonlinearity]]\nname = "torque_link"')
    j = s.index('[[nonlinearity]]\nname = "strut"')
    s = (s[:i] + s[j:]).replace('gated_by = "torque_link"\n', "")
    path = tmp_path / "no_freeplay.toml"
    path.write_text(s)
    return path


@pytest.fixture
def soft_gear(tmp_path):
    return _gear_file(tmp_path, "soft.toml", torsional_stiffness="3e4 N*m/rad")


def _pair_crossings_from_the_determinant(system, speeds):
    """Independent of linear.py: the roots s of det(s M + K(V)) (a polynomial of degree n in s,
    its coefficients from det at n + 1 points, its roots by numpy.roots) on each speed of a fine
    grid; returns the intervals (V_a, V_b, "destabilizing"/"stabilizing") over which the real
    part of a complex pair changes sign. Only grid speeds with exactly one complex pair count;
    a pair appearing off the real axis (a merger of real roots) changes no sign of a pair."""
    M = system.mass_matrix()
    n = M.shape[0]
    nodes = np.exp(2j * np.pi * np.arange(n + 1) / (n + 1)) * 50.0  # any n + 1 distinct points
    vander = np.vander(nodes, n + 1)
    real_parts = []
    for v in speeds:
        K = linear.linear_stiffness(system, v)
        coeffs = np.linalg.solve(vander, np.array([np.linalg.det(s * M + K) for s in nodes]))
        roots = np.roots(coeffs.real)
        pair = roots[roots.imag > 1e-6 * np.abs(roots)]
        real_parts.append(pair[0].real if len(pair) == 1 else None)
    out = []
    for va, vb, ra, rb in zip(speeds[:-1], speeds[1:], real_parts[:-1], real_parts[1:]):
        if ra is not None and rb is not None and (ra > 0) != (rb > 0):
            out.append((va, vb, "destabilizing" if rb > 0 else "stabilizing"))
    return out


def _soft_systems(tmp_path):
    soft = _gear_file(tmp_path, "soft.toml", torsional_stiffness="3e4 N*m/rad")
    return [as_system(api.system_from_file(soft)[0]), as_system(api.system_from_file(_state_space_without_freeplay(tmp_path))[0])]


def test_soft_gears_have_one_stabilizing_crossing_as_the_determinant_says(tmp_path):
    grid = np.geomspace(*linear.DEFAULT_SPEED_RANGE, 6000)  # 10 x the scan's grid
    for system in _soft_systems(tmp_path):
        lam_low = linear.eigenvalues(system, 0.01)
        # the reported cause: two unstable real eigenvalues at low speed (they merge near 0.1-1 m/s)
        assert np.sum((lam_low.real > 0) & (lam_low.imag == 0)) == 2
        found = linear.critical_speeds(system)
        expected = _pair_crossings_from_the_determinant(system, grid)
        assert len(expected) == 1 and expected[0][2] == "stabilizing"
        assert [c.crossing for c in found] == [e[2] for e in expected]
        for c, (va, vb, _) in zip(found, expected):
            assert va <= c.speed <= vb  # within one step of the independent grid (0.18 % in V)
            # at the critical speed the pair is on the imaginary axis: Re s / |s| at rounding level
            # (the root's relative error, cond ~ 1, times a few eps, allowed 1e-9)
            lam = linear.eigenvalues(system, c.speed)
            pair = lam[np.argmin(np.abs(lam.imag - c.omega))]
            assert abs(pair.real) <= 1e-9 * abs(pair)
        with pytest.raises(api.ShimmyInputError, match="no destabilizing critical speed"):
            linear.linear_shimmy_speed(system)


def test_paper_gear_critical_speeds_unchanged_and_as_the_determinant_says():
    system = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    found = linear.critical_speeds(system)
    # before the fix (commit 54db324): V0 = 4.985013233598139 m/s, the second 151.0863790291185
    # m/s (V/V0 = 30.31, Sec. III.A); bit for bit (the bracketing counts change at the same grid
    # intervals and bisect to the same brackets on this gear)
    assert [(c.speed, c.crossing) for c in found] == [(4.985013233598139, "destabilizing"),
                                                      (151.0863790291185, "stabilizing")]
    assert round(found[1].speed / found[0].speed, 2) == 30.31
    expected = _pair_crossings_from_the_determinant(system, np.geomspace(*linear.DEFAULT_SPEED_RANGE, 6000))
    assert [e[2] for e in expected] == [c.crossing for c in found]
    assert all(va <= c.speed <= vb for c, (va, vb, _) in zip(found, expected))


def test_cli_on_the_soft_gear_answers(soft_gear, capsys):
    assert main(["critical", "--params", str(soft_gear)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and out[1].split()[-1] == "stabilizing"
    assert float(out[1].split()[0]) == pytest.approx(156.31, abs=0.01)  # the printed 6 digits
    status = main(["limit-cycles", "--params", str(soft_gear), "--speed-ratio", "1.1"])
    err = capsys.readouterr().err.strip()
    assert status != 0 and "\n" not in err and "no destabilizing critical speed V0" in err


# ---- B ----------------------------------------------------------------------------------------
@pytest.fixture
def stiff_gear(tmp_path):
    path = _gear_file(tmp_path, "stiff.toml", torsional_damping="5000 N*m*s/rad", torsional_stiffness="5e4 N*m/rad")
    system, sources = api.system_from_file(path, freeplay="1e-4 rad")
    assert sources["coulomb_friction"].startswith("[nonlinear]")  # the file's 100 lbf*in, gated
    return as_system(system)


def test_stiff_gear_integration_answers_decayed_after_one_chunk(stiff_gear):
    cycle, info = stable_limit_cycle(stiff_gear, 5.0, full_output=True)
    assert cycle is None and info["outcome"] == "decayed"
    period0 = info["max_time"] / 4000  # max_periods linear periods
    assert info["time"] == pytest.approx(20 * period0, rel=1e-12)  # the first 20-period chunk
    # independent: the exact flow from the same start, 60 periods; after the first chunk |theta|
    # stays inside the band and its peaks fall (no cycle): every later peak below the first chunk's last
    from shimmylib.exact.common import amplitude_scale, oscillatory_eigenvector

    _, u = oscillatory_eigenvector(stiff_gear, 5.0)
    traj = simulate(stiff_gear, 5.0, (10 * amplitude_scale(stiff_gear) * u).real, 60 * period0)
    t, th = traj.peaks()
    late = np.abs(th[t > 20 * period0])
    assert np.all(late < 1e-4) and late[-1] < 1e-10 * late[0]


def test_in_band_bound_holds_and_rejects_a_state_that_leaves(stiff_gear):
    decays = in_band_for_ever(stiff_gear, 5.0)
    assert decays is not None
    h = 1e-4
    period0 = 2 * np.pi / abs(oscillatory_lambda(stiff_gear, 5.0).imag)
    # a state inside the band (theta = 0) with a rate that carries theta past the band edge
    q_out = np.array([0.0, 0.0, 0.0])
    q_out[stiff_gear.index("theta_dot")] = 0.05  # rad/s
    traj = simulate(stiff_gear, 5.0, q_out, 5 * period0)
    assert np.max(np.abs(traj.sample(np.linspace(0, 5 * period0, 2001))[:, stiff_gear.output])) > h  # it leaves
    assert decays(q_out) is False
    # a state the test accepts: the exact motion stays below half the band for 20 periods
    q_in = q_out * 1e-3
    assert decays(q_in) is True
    traj = simulate(stiff_gear, 5.0, q_in, 20 * period0)
    assert np.max(np.abs(traj.sample(np.linspace(0, 20 * period0, 4001))[:, stiff_gear.output])) <= 0.5 * h


def oscillatory_lambda(system, speed):
    from shimmylib.exact.common import oscillatory_eigenvector

    return oscillatory_eigenvector(system, speed)[0]


def test_in_band_test_does_not_apply_to_the_paper_gear_below_its_second_crossing():
    # in the band (k_theta disengaged) the paper gear is unstable up to about 157 m/s
    system = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    assert all(in_band_for_ever(system, v) is None for v in (1.0, 4.985, 10.0, 100.0, 150.0))


def test_in_band_test_does_not_apply_when_friction_acts_in_the_band(tmp_path):
    # ungated friction acts inside the band (the gear sticks: outcome "rest", STOP_REST), so the
    # in-band equations are not linear and the test must not apply
    path = _gear_file(tmp_path, "stiff.toml", torsional_damping="5000 N*m*s/rad", torsional_stiffness="5e4 N*m/rad")
    system = as_system(api.system_from_file(path, freeplay="1e-4 rad", friction_gated_by_freeplay=False)[0])
    assert in_band_for_ever(system, 5.0) is None
    cycle, info = stable_limit_cycle(system, 5.0, full_output=True)
    assert cycle is None and info["outcome"] == "rest"
