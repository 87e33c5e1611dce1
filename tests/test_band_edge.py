"""Issue 8 item: the degenerate band-edge root. With friction gated by the freeplay (Eq. 99) and a
friction level far above what the growth inside the band can overcome (C_cf = 1e12 lbf*in,
theta_fp = 1e-4 rad, V/V0 = 1.3), G(A) has its root at the kink 2A = theta_fp. That is no limit
cycle: exact integration shows the gear growing to the band edge and coming to rest stuck there."""

import numpy as np
import pytest

from shimmylib import ShimmyModel, api, appendix_b, nonlinearities_from
from shimmylib import harmonic_balance as hb
from shimmylib import multiple_scales as ms
from shimmylib.exact.simulation import simulate
from shimmylib.exact.tolerances import BAND_EDGE_RTOL, ROUNDING_NOISE

V0 = 4.985013233598139
FP = 1e-4


@pytest.fixture(scope="module")
def absurd():
    return ShimmyModel(appendix_b(), nonlinearities_from("1e12 lbf*in", f"{FP} rad"))


def test_perturbation_and_harmonic_balance_report_a_band_edge_stop_not_a_cycle(absurd):
    assert ms.limit_cycles(absurd, 1.3 * V0) == []
    assert hb.limit_cycles(absurd, 1.3 * V0) == []
    (p,) = ms.multiple_scales(absurd).band_edge_stops(1.3 * V0)
    (h,) = hb.harmonic_balance(absurd).band_edge_stops(1.3 * V0)
    assert abs(p / FP - 1) <= BAND_EDGE_RTOL and abs(h / FP - 1) <= BAND_EDGE_RTOL
    for method in ("perturbation", "harmonic-balance"):
        cycles, notes = api.limit_cycles(absurd, 1.3 * V0, method=method, full_output=True)
        assert cycles == [] and any("band edge" in n and "no limit cycle" in n for n in notes)


@pytest.mark.parametrize("q0", [[1e-3, 0.0, 0.0], [0.0, 5e-5, 0.0], [0.0, -2e-5, 1e-6]])
def test_exact_integration_comes_to_rest_stuck_at_the_band_edge(absurd, q0):
    """Independent physics: the exact flow from inside the band grows to |theta| = theta_fp and
    sticks there for ever (the friction outside the band holds it)."""
    r = simulate(absurd, 1.3 * V0, np.array(q0), 5.0)
    assert r.at_rest and r.events[-1].kind == "stick"
    theta_dot, theta, _ = r.states[-1]
    assert theta_dot == 0.0
    # on the band edge (the friction engages just outside it; the overshoot at the last crossing,
    # I theta_dot^2 / (2 C_cf), is below 1e-14 rad), to the rounding of the closed form: its particular
    # solution lies at the friction's static deflection C_cf / k_theta = 4.04e5 rad, one ulp of which
    # is 9e-11 rad (measured: 5e-11 and 1.2e-10 rad; 1e-12 rad at C_cf = 1e10 lbf*in). A bound of 1e-6
    # relative, 1e-10 rad, held on one CPU and failed on another (AMD EPYC, 2026-12-24)
    static_deflection = absurd.nonlinear.coulomb_friction / absurd.gear.torsional_stiffness
    assert abs(abs(theta) - FP) <= ROUNDING_NOISE * static_deflection  # 9e-9 rad, 9e-5 of theta_fp


def test_an_ordinary_gear_has_no_band_edge_stop(case_model):
    """Fig. 3 (100 lbf*in): its cycles at 1.3 V0 are far from the band edge (1.465e-4 rad > 1e-4)."""
    m = case_model("both")
    s = ms.multiple_scales(m)
    assert s.band_edge_stops(1.3 * V0) == []
    assert [c.stable for c in ms.limit_cycles(m, 1.3 * V0)] == [True, False]
    assert hb.harmonic_balance(m).band_edge_stops(1.3 * V0) == []


def test_friction_only_above_the_model_range_has_no_cycle_by_every_method(capsys):
    """C_cf = 1e12 lbf*in without freeplay: the friction's amplitude scale C_cf / k_theta is 4.04e5 rad,
    so the default shooting range (1e-2 of the scale up to the 1 rad cap) is empty. Shooting answers
    "no cycle" as perturbation and harmonic balance do (it used to stop with an error about an
    amplitude_range the user never gave); a range the user gives inverted is still an error."""
    from shimmylib.cli import main
    from shimmylib.errors import ShimmyInputError
    from shimmylib.exact.shooting import default_amplitude_range
    from shimmylib.exact.shooting import limit_cycles as shooting_cycles

    m = ShimmyModel(appendix_b(), nonlinearities_from("1e12 lbf*in", "0 rad"))
    lo, hi = default_amplitude_range(m.system)
    assert lo == pytest.approx(4041.87, rel=1e-5) and hi == 1.0
    assert shooting_cycles(m, 1.2 * V0) == [] == ms.limit_cycles(m, 1.2 * V0) == hb.limit_cycles(m, 1.2 * V0)
    with pytest.raises(ShimmyInputError, match="amplitude_range"):
        shooting_cycles(m, 1.2 * V0, amplitude_range=(lo, hi))
    assert main(["limit-cycles", "--speed-ratio", "1.2", "--coulomb", "1e12 lbf*in", "--method", "shooting"]) in (0, None)
    assert "no limit cycle found by shooting" in capsys.readouterr().out
