"""Each erratum with a `check` has its evidence recomputed here."""

import numpy as np
import pytest

from shimmylib import closed_forms as cf
from shimmylib.errata import load_errata
from shimmylib.linear import linear_shimmy_speed
from shimmylib.multiple_scales import limit_cycles, multiple_scales

ERRATA = {e.id: e for e in load_errata()}


def test_errata_file_is_complete():
    assert len(ERRATA) >= 5
    for e in ERRATA.values():
        assert e.equations and e.printed and e.corrected and e.evidence
        assert e.kind in {"formula", "sign", "typographical", "ambiguity"}
        assert e.check in {"", "omega0", "gamma_sign", "friction_below_v0"}


def test_e1_omega0(linear_model):
    e = next(e for e in ERRATA.values() if e.check == "omega0")
    c = linear_shimmy_speed(linear_model)
    corrected = cf.shimmy_frequency(linear_model, c.speed)
    printed = cf.shimmy_frequency(linear_model, c.speed, printed=True)
    assert corrected == pytest.approx(c.omega, rel=1e-12)
    # the numbers quoted in the evidence are the ones computed
    for value in (f"{c.omega:.3f} rad/s", f"{c.frequency_hz:.3f} Hz", f"{printed:.3f} rad/s", f"{printed / (2 * np.pi):.3f} Hz"):
        assert value in e.evidence.replace("\n", " "), value
    assert f"{100 * (printed / c.omega - 1):.2f} %" in e.evidence


def test_e2_gamma_sign(case_model):
    m = case_model("friction")
    ms = multiple_scales(m)
    for A in (1e-4, 1e-3):
        general = ms.gamma(A)
        closed = cf.gamma(m, ms.V0, ms.omega0, A)  # Eq. (68)
        assert general == pytest.approx(closed, rel=1e-12)
        printed_sign = -general  # gamma = +v^T f^(1) / alpha, as Eq. (33) is printed
        assert np.sign(printed_sign.real) != np.sign(closed.real)
    mb = case_model("both")
    msb = multiple_scales(mb)
    for A in (6e-5, 1e-3):
        assert msb.delta(A) == pytest.approx(cf.delta(mb, msb.V0, msb.omega0, A), rel=1e-12)  # Eq. (89)-(90)
        assert msb.gamma(A) == pytest.approx(cf.gamma(mb, msb.V0, msb.omega0, A), rel=1e-12)  # Eq. (113)


def test_e6_no_friction_only_cycle_below_v0(case_model, V0):
    m = case_model("friction")
    ms = multiple_scales(m)
    assert ms.gamma(1e-3).real > 0
    assert all(limit_cycles(m, r * V0) == [] for r in (0.3, 0.6, 0.9, 0.99))
