"""The scan's scalar Newton path (one other unknown: the Appendix A gear) against its general
path (the full DP of ``section_return`` and the array Newton iteration), on several gears:
the same scan tables, the same rest boundaries and the same cycles, bit for bit (issue 10:
the section-map scans made cheaper without changing what they find)."""

from pathlib import Path

import numpy as np
import pytest

from shimmylib import api, appendix_b
from shimmylib.exact import scan
from shimmylib.exact.section import ShootingProblem
from shimmylib.exact.shooting import default_amplitude_range, limit_cycles
from shimmylib.system import appendix_a_system
from shimmylib.system.system import as_system

DATA = Path(__file__).parent / "data"


def _gears():
    b = appendix_b()
    yield "both", appendix_a_system(b, "100 lbf*in", "1e-4 rad"), (0.61, 0.92, 1.2)
    yield "friction", appendix_a_system(b, "100 lbf*in", "0 rad"), (0.92, 1.5)
    yield "fig5", appendix_a_system(b, "500 lbf*in", "1e-3 rad"), (0.8, 1.3)
    nose, _ = api.system_from_file(DATA / "nose_gear.toml", coulomb_friction="10 N*m", freeplay="2e-4 rad")
    yield "nose", as_system(nose), (0.61, 4.0)
    ss, _ = api.system_from_file(DATA / "appendix_b_state_space.toml", coulomb_friction="100 lbf*in",
                                 freeplay="1e-4 rad")
    yield "state space", as_system(ss), (0.92,)


GEARS = list(_gears())


def _general(p, w, y, max_iter=30):
    return scan._reduced_map_general(p, w, y, max_iter)


def _same(rows_a, rows_b):
    assert len(rows_a) == len(rows_b)
    for ra, rb in zip(rows_a, rows_b):
        for u, v in zip(ra, rb):
            assert (u is None) == (v is None)
            if u is not None:
                assert np.array_equal(np.asarray(u), np.asarray(v)), (ra, rb)


def _tables(system, speed):
    lo, hi = default_amplitude_range(system)
    grid = np.geomspace(1e-2 * lo, hi, 36)
    out = []
    for half in (True, False):
        rows = scan.scan_section_map(system, speed, grid, half_period=half)
        near = scan.continued_scan(system, speed, grid[:12], half_period=half)
        out.append((rows, near, scan.rest_boundaries(ShootingProblem(system, speed, half=half), near)))
    return out


@pytest.mark.parametrize("name,system,ratios", GEARS, ids=[g[0] for g in GEARS])
def test_scalar_scan_is_the_general_scan(name, system, ratios, monkeypatch):
    assert len(ShootingProblem(system, 1.0).rest) == 1  # the scalar path is the one taken
    V0 = api.reference_speed(system).speed
    for r in ratios:
        fast = _tables(system, r * V0)
        with monkeypatch.context() as m:
            m.setattr(scan, "reduced_map", _general)
            ref = _tables(system, r * V0)
        returned = 0
        for (a1, b1, c1), (a2, b2, c2) in zip(fast, ref):
            _same(a1, a2)
            _same(b1, b2)
            _same(c1, c2)
            returned += sum(row[1] is not None for row in a1)
        assert returned > 0  # the comparison covers trials that return, not only rests


def test_the_same_cycles_by_either_path(monkeypatch):
    """limit_cycles (scans, bracket refinement, the reduced-map fallback of Newton) by either path."""
    from shimmylib.exact import shooting

    system = GEARS[0][1]
    V0 = api.reference_speed(system).speed
    ratios = (0.61, 0.92, 1.2)
    fast = [limit_cycles(system, r * V0, use_perturbation=False) for r in ratios]
    monkeypatch.setattr(scan, "reduced_map", _general)
    monkeypatch.setattr(shooting, "reduced_map", _general)
    ref = [limit_cycles(system, r * V0, use_perturbation=False) for r in ratios]
    assert sum(map(len, ref)) >= 3
    for cs, cr in zip(fast, ref):
        assert [(c.amplitude, c.omega, c.stable) for c in cs] == [(c.amplitude, c.omega, c.stable) for c in cr]
