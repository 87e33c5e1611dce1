"""The critical-speed scan's eigenvalues in one stacked call (issue 10: ``make test`` time) are
the per-speed eigenvalues, bit for bit, on several gears; the critical speeds and the stability
verdict are those of the per-speed scan."""

from pathlib import Path

import numpy as np
import pytest

from shimmylib import api, appendix_b, linear
from shimmylib.system import appendix_a_system
from shimmylib.system.system import as_system

DATA = Path(__file__).parent / "data"


def _gears():
    b = appendix_b()
    yield "appendix b", appendix_a_system(b, "100 lbf*in", "1e-4 rad")
    yield "stiff damping", as_system(api.with_parameter(appendix_a_system(b), "torsional_damping", "40000 lbf*in*s/rad"))
    for name, kw in (("nose_gear.toml", {"coulomb_friction": "10 N*m", "freeplay": "2e-4 rad"}),
                     ("appendix_b_state_space.toml", {"coulomb_friction": "100 lbf*in"})):
        system, _ = api.system_from_file(DATA / name, **kw)
        yield name, as_system(system)


GEARS = list(_gears())


def _per_speed_counts(model, speeds):
    return [linear._unstable_state(model, v) for v in speeds]


@pytest.mark.parametrize("name,system", GEARS, ids=[g[0] for g in GEARS])
def test_stacked_eigenvalues_are_the_per_speed_ones(name, system, monkeypatch):
    grid = np.geomspace(*linear.DEFAULT_SPEED_RANGE, 600)
    stacked = linear._eigenvalues_on(system, grid)
    for k in range(0, 600, 7):
        assert np.array_equal(stacked[k], linear.eigenvalues(system, grid[k]).astype(stacked.dtype))
    assert linear._unstable_states_on(system, grid) == _per_speed_counts(system, grid)
    fast = linear.critical_speeds(system)
    verdict = linear.speed_range_stability(system)
    monkeypatch.setattr(linear, "_unstable_states_on", _per_speed_counts)
    monkeypatch.setattr(linear, "_eigenvalues_on", lambda m, vs: np.array([linear.eigenvalues(m, v) for v in vs]))
    assert fast == linear.critical_speeds(system)
    assert verdict == linear.speed_range_stability(system)


def test_the_stacked_scan_finds_the_paper_v0():
    # Appendix B: V0 = 196.26 in/s = 4.985 m/s (the paper's Sec. II value, tests/test_linear.py)
    v0 = linear.linear_shimmy_speed(GEARS[0][1]).speed
    assert v0 == pytest.approx(4.985, abs=1e-3)
