"""The scan finds the stable stick-slip cycles near the freeplay band (issue 8 item, noticed in
the closing note): the nose gear (tests/data/nose_gear.toml, C_cf = 10 N*m, theta_fp = 2e-4 rad)
at 0.61 and 4.0 V0, checked against long exact integration settling on the cycle."""

from pathlib import Path

import numpy as np
import pytest

from shimmylib import api
from shimmylib.exact import limit_cycles, stable_limit_cycle
from shimmylib.exact.scan import continued_scan, scan_section_map

NOSE = Path(__file__).parent / "data" / "nose_gear.toml"


@pytest.fixture(scope="module")
def nose():
    system, _ = api.system_from_file(NOSE, coulomb_friction="10 N*m", freeplay="2e-4 rad")
    return system, api.reference_speed(system).speed


@pytest.mark.parametrize("ratio", [0.61, 4.0])
def test_scan_finds_the_cycle_long_integration_settles_on(nose, ratio):
    system, V0 = nose
    settled = stable_limit_cycle(system, ratio * V0, initial_amplitude=5e-4, rtol=1e-10)  # independent
    found = [c for c in limit_cycles(system, ratio * V0) if c.stable]
    assert found, "no stable cycle found by the scan"
    near = min(found, key=lambda c: abs(c.amplitude - settled.amplitude))
    # long integration converged to 1e-10 per cycle; shooting to a 1e-12 residual
    assert near.amplitude == pytest.approx(settled.amplitude, rel=1e-8)
    assert near.omega == pytest.approx(settled.omega, rel=1e-8)
    assert near.amplitude < 2 * 2e-4  # within two band widths: the window the old scan missed


def test_following_y_down_the_grid_reaches_the_window_the_linear_mode_misses(nose):
    """At 0.61 V0 every trial started from the linear mode's y comes to rest near the band; with y
    followed down the grid, the full map returns there and changes sign across the cycle."""
    system, V0 = nose
    grid = np.geomspace(2e-6, 1.0, 72)
    near = grid[grid <= 2e-3]
    old = scan_section_map(system, 0.61 * V0, near, half_period=False)
    new = continued_scan(system, 0.61 * V0, near, half_period=False)
    window = [k for k, a in enumerate(near) if 1.1e-4 < a < 1.3e-4]
    assert window and all(old[k][1] is None for k in window)
    assert any(new[k][1] is not None and new[k][1] > 0 for k in window)
