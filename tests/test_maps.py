"""Tests of shimmylib.maps: Hopf curves, fold-of-cycles curves, the similarity law."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from shimmylib import Q_, ShimmyInputError, ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.linear import critical_speeds, linear_shimmy_speed
from shimmylib.maps import (
    closed_form_fold_end_ratio,
    curve_at_freeplay,
    exact_fold_curves,
    extrapolated_end,
    hopf_curves,
    large_amplitude_coefficients,
    perturbation_fold_curves,
    ratio_points,
    scale_nonlinearities,
    with_parameter,
)
from shimmylib.multiple_scales import limit_cycles as mp_limit_cycles
from shimmylib.multiple_scales import perturbation_branch
from shimmylib.orbits import continue_branch
from shimmylib.orbits import limit_cycles as orbits_limit_cycles


# ---------------------------------------------------------------------------------------
# Hopf curves: continued, then held against independent root finds of linear.critical_speeds
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, lo, hi",
    [("torsional_damping", 0.0, 600.0), ("mechanical_trail", -0.05, 0.2), ("relaxation_length", 0.15, 0.4)],
)
def test_hopf_curves_pass_through_every_critical_speed(linear_model, name, lo, hi):
    curves = hopf_curves(linear_model, name, lo, hi)
    assert curves
    for p in np.linspace(lo, hi, 4)[1:]:  # interior and end values, not the start grid only
        ref = critical_speeds(with_parameter(linear_model, name, float(p)))
        ours = []
        for c in curves:
            P = np.array([(q.value, q.speed, q.omega) for q in c.points])
            for a, b in zip(P[:-1], P[1:]):
                if min(a[0], b[0]) <= p <= max(a[0], b[0]) and a[0] != b[0]:
                    f = (p - a[0]) / (b[0] - a[0])
                    ours.append(a + f * (b - a))
        assert len(ours) == len(ref), (p, ours, ref)
        ours.sort(key=lambda r: r[1])
        for o, r in zip(ours, ref):
            # linear interpolation between continuation points (up to 0.5 V0 apart): its chord
            # error; every point itself is a critical speed to 1e-8 (next test)
            assert o[1] == pytest.approx(r.speed, rel=3e-2)
            assert o[2] == pytest.approx(r.omega, rel=3e-2)


def test_hopf_curve_points_are_critical_speeds_to_rounding(linear_model):
    curves = hopf_curves(linear_model, "torsional_damping", 0.0, 600.0)
    for c in curves:
        for q in c.points[:: max(len(c.points) // 6, 1)]:
            ref = critical_speeds(with_parameter(linear_model, "torsional_damping", q.value), (0.5 * q.speed, 2 * q.speed))
            near = min(ref, key=lambda r: abs(r.speed - q.speed))
            assert q.speed == pytest.approx(near.speed, rel=1e-8)
            assert q.omega == pytest.approx(near.omega, rel=1e-8)


def test_hopf_curve_does_not_depend_on_friction(linear_model, V0):
    (low, high) = hopf_curves(linear_model, "coulomb_friction", 0.0, 50.0)
    assert all(q.speed == pytest.approx(V0, rel=1e-12) for q in low.points)
    assert low.points[0].value == 0.0 and low.points[-1].value == 50.0


def test_with_parameter_names_the_parameter(linear_model):
    with pytest.raises(ShimmyInputError, match="vary: unknown parameter 'stiffnes'"):
        with_parameter(linear_model, "stiffnes", 1.0)
    with pytest.raises(ShimmyInputError, match="torsional_damping"):
        with_parameter(linear_model, "torsional_damping", -1.0)
    m = with_parameter(linear_model, "coulomb_friction", 2.0)
    assert isinstance(m, ShimmyModel) and m.nonlinear.coulomb_friction == 2.0
    assert with_parameter(linear_model, "mechanical_trail", -0.01).gear.mechanical_trail == -0.01


# ---------------------------------------------------------------------------------------
# perturbation fold curves (G = 0, dG/dA = 0 of Eq. 39 continued in p)
# ---------------------------------------------------------------------------------------
LBFIN = Q_(1, "lbf*in").to("N*m").m
FIG4_FRICTION = (25.0, 50.0, 100.0)  # lbf*in at theta_fp = 1e-4 rad (data/claims.toml)
FIG5_FREEPLAY = (0.0005, 0.00075, 0.0010, 0.0015)  # rad at Ccf = 500 lbf*in


def _branch_turning_point(model, V0, method, top=2.0):
    """V/V0 of the fold ending the stable branch, by one-parameter continuation in V (0.92 to top V0)."""
    if method == "perturbation":
        b = perturbation_branch(model, 0.92 * V0, top * V0)
    else:
        b = continue_branch(model, 0.92 * V0, top * V0)
    return max((t for t in b.turning_points), key=lambda t: t.speed, default=None)


@pytest.fixture(scope="module")
def fold_in_friction(gear):
    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    stations = [c * LBFIN for c in FIG4_FRICTION] + [500.0 * 1e-4 / fp * LBFIN for fp in FIG5_FREEPLAY]
    return m, *perturbation_fold_curves(m, "coulomb_friction", 20 * LBFIN, 400 * LBFIN, stations=stations)


def test_perturbation_fold_curve_meets_the_fig4_turning_points(gear, V0, fold_in_friction):
    m, curves, _ = fold_in_friction
    assert len(curves) == 1
    for c in FIG4_FRICTION:
        mc = ShimmyModel(gear, nonlinearities_from(f"{c} lbf*in", "1e-4 rad"))
        tp = _branch_turning_point(mc, V0, "perturbation")
        on = curves[0].at(c * LBFIN)
        if tp is None:  # 25 lbf*in: below the end of the fold curve, no turning point (paper: none)
            assert on == [] and c * LBFIN < min(q.value for q in curves[0].points)
            continue
        assert len(on) == 1
        assert on[0].speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)
        assert on[0].amplitude == pytest.approx(tp.amplitude, rel=1e-3)


def test_perturbation_fold_curve_in_freeplay_meets_the_fig5_turning_points(gear, V0):
    m = ShimmyModel(gear, nonlinearities_from("500 lbf*in", "1e-3 rad"))
    curves, ends = perturbation_fold_curves(m, "freeplay", 2e-4, 3e-3, stations=FIG5_FREEPLAY)
    assert len(curves) == 1
    for fp in FIG5_FREEPLAY:
        mf = ShimmyModel(gear, nonlinearities_from("500 lbf*in", f"{fp} rad"))
        tp = _branch_turning_point(mf, V0, "perturbation")
        (on,) = curves[0].at(fp)
        assert on.speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)
        assert on.amplitude == pytest.approx(tp.amplitude, rel=1e-3)
    # the curve ends on V = V0 at the largest freeplay, theta_fp = C_cf / (k_theta r*)
    (end,) = ends
    r_star = closed_form_fold_end_ratio(m)
    assert end.value == pytest.approx(500 * LBFIN / (gear.torsional_stiffness * r_star), rel=1e-9)
    assert end.speed == pytest.approx(V0, rel=1e-12)


def test_fold_curve_end_from_the_large_amplitude_limit(gear, V0, fold_in_friction):
    """The end C* / (k_theta theta_fp) = -alpha_I/alpha_R (closed form, Eqs. 109-111) equals the general
    method's G_inf(C*) = 0, and the continued curve runs into it: amplitude growing as 1/(C - C*) and
    V - V0 as (C - C*)^2, so C extrapolated linearly in 1/A from the last points lands on C*."""
    m, curves, ends = fold_in_friction
    (end,) = ends
    r_star = closed_form_fold_end_ratio(m)
    assert end.value / (gear.torsional_stiffness * 1e-4) == pytest.approx(r_star, rel=1e-9)
    pts = sorted(curves[0].points, key=lambda q: q.value)[:6]
    y = np.array([1 / q.amplitude for q in pts])
    c = np.array([q.value for q in pts])
    slope, intercept = np.polyfit(y[:3], c[:3], 1)
    assert intercept == pytest.approx(end.value, rel=1e-3)
    assert pts[0].speed / V0 - 1 < 1e-4 and pts[0].amplitude > 1e2 * 1e-4
    # V - V0 shrinks like (C - C*)^2
    dv = np.array([q.speed / V0 - 1 for q in pts[:4]])
    dc = c[:4] - end.value
    assert np.allclose(dv / dc**2, dv[0] / dc[0] ** 2, rtol=0.2)


def test_large_amplitude_coefficients_are_the_relay_limits(gear):
    """G_inf, G_1 fitted from the general method equal the relay limits of Eqs. (113), (117)."""
    from shimmylib.closed_forms import alpha
    from shimmylib.multiple_scales import multiple_scales

    C, fp = 100 * LBFIN, 1e-4
    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    ms = multiple_scales(m)
    a = alpha(m, ms.V0, ms.omega0, "sin")
    g_inf = 2 * C * a.real / (np.pi * abs(a) ** 2)
    d_inf = 2 * gear.torsional_stiffness * fp * a.imag / (np.pi * abs(a) ** 2)
    G_inf, G_1, _ = large_amplitude_coefficients(ms)
    assert G_inf == pytest.approx(g_inf + d_inf, rel=1e-9)
    assert G_1 == pytest.approx(-g_inf * fp / 2, rel=1e-6)


def test_perturbation_fold_curve_in_torsional_damping(gear, V0):
    """Any gear parameter: at each station the fold equals the one-parameter branch's turning point."""
    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    base = gear.torsional_damping
    stations = [0.8 * base, 1.2 * base]
    curves, _ = perturbation_fold_curves(m, "torsional_damping", 0.7 * base, 1.3 * base, stations=stations)
    assert curves
    for cval in stations:
        mc = with_parameter(m, "torsional_damping", cval)
        tp = _branch_turning_point(mc, linear_shimmy_speed(mc).speed, "perturbation", top=4.0)
        on = [q for c in curves for q in c.at(cval)]
        assert len(on) == 1
        assert on[0].speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)


# ---------------------------------------------------------------------------------------
# the similarity law: C_cf -> k C_cf, theta_fp -> k theta_fp scales amplitudes by k
# ---------------------------------------------------------------------------------------
@settings(max_examples=12, deadline=None)
@given(
    k=st.floats(0.05, 20.0),
    ratio=st.floats(0.3, 2.5),
    friction=st.floats(5.0, 800.0),
    freeplay=st.floats(2e-5, 3e-3),
)
def test_similarity_law_perturbation_cycles(gear, V0, k, ratio, friction, freeplay):
    m = ShimmyModel(gear, nonlinearities_from(f"{friction} lbf*in", f"{freeplay} rad"))
    mk = scale_nonlinearities(m, k)
    a = mp_limit_cycles(m, ratio * V0, amplitude_range=(1e-9, 0.5))
    b = mp_limit_cycles(mk, ratio * V0, amplitude_range=(1e-9 * k, 0.5 * k))
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert y.amplitude == pytest.approx(k * x.amplitude, rel=1e-8)
        assert y.omega == pytest.approx(x.omega, rel=1e-10)
        assert y.stable == x.stable


@settings(max_examples=8, deadline=None)
@given(k=st.floats(0.1, 10.0), friction=st.floats(40.0, 800.0), freeplay=st.floats(5e-5, 2e-3))
@example(k=2.0, friction=454.0, freeplay=0.0017061762687225705)  # the fold at 0.61 rad, found by CI
def test_similarity_law_perturbation_turning_points(gear, V0, k, friction, freeplay):
    m = ShimmyModel(gear, nonlinearities_from(f"{friction} lbf*in", f"{freeplay} rad"))
    # the law maps amplitude A to k A: the scaled gear is searched on the scaled amplitude range
    # (a fold at 0.61 rad of the gear is at 1.22 rad of the gear with k = 2, past the default 1 rad)
    a = perturbation_branch(m, 0.5 * V0, 10 * V0, amplitude_range=(1e-9, 1.0)).turning_points
    b = perturbation_branch(scale_nonlinearities(m, k), 0.5 * V0, 10 * V0, amplitude_range=(1e-9 * k, k)).turning_points
    assert len(a) == len(b)
    for x, y in zip(a, b):  # each located to 1e-13 in A by its own search (different grids)
        assert y.speed == pytest.approx(x.speed, rel=1e-9) and y.amplitude == pytest.approx(k * x.amplitude, rel=1e-5)


@pytest.mark.parametrize("ratio, k", [(1.32, 3.0), (0.92, 0.4)])
def test_similarity_law_exact_cycles(gear, V0, ratio, k):
    """Shooting (orbits.limit_cycles, found independently for each gear) obeys the law too."""
    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    a = orbits_limit_cycles(m, ratio * V0)
    b = orbits_limit_cycles(scale_nonlinearities(m, k), ratio * V0)
    assert a and len(a) == len(b)
    for x, y in zip(a, b):
        assert y.amplitude == pytest.approx(k * x.amplitude, rel=1e-7)
        assert y.omega == pytest.approx(x.omega, rel=1e-9)
        assert y.stable == x.stable
        assert np.allclose(np.abs(y.multipliers), np.abs(x.multipliers), rtol=1e-5, atol=1e-9)


def test_fold_curve_at_one_freeplay_gives_the_fig5_turning_points(gear, V0, fold_in_friction):
    """The curve in (V, C_cf) at theta_fp = 1e-4 rad, read at C_cf = 500 lbf*in x 1e-4 / theta_fp,
    is the Fig. 5 turning point at theta_fp (amplitude x theta_fp / 1e-4), by the similarity law."""
    m, curves, _ = fold_in_friction
    for fp in FIG5_FREEPLAY:
        moved = curve_at_freeplay(curves[0], 1e-4, fp)
        (on,) = moved.at(500 * LBFIN)
        mf = ShimmyModel(gear, nonlinearities_from("500 lbf*in", f"{fp} rad"))
        tp = _branch_turning_point(mf, V0, "perturbation")
        assert on.speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)
        assert on.amplitude == pytest.approx(tp.amplitude, rel=1e-3)



def test_fold_curves_in_friction_and_in_freeplay_are_one_ratio_curve(gear, fold_in_friction):
    """Against C_cf / (k_theta theta_fp), the curve continued in C_cf (theta_fp = 1e-4 rad) and the
    one continued in theta_fp (C_cf = 500 lbf*in) coincide: same V and amplitude / theta_fp at equal r."""
    m, curves, _ = fold_in_friction
    mf = ShimmyModel(gear, nonlinearities_from("500 lbf*in", "1e-3 rad"))
    by_fp, _ = perturbation_fold_curves(mf, "freeplay", 4e-4, 2e-3, stations=[1e-3, 5e-4])
    a = {round(r, 9): (v, x) for v, r, x in ratio_points(curves[0], m)}
    b = {round(r, 9): (v, x) for v, r, x in ratio_points(by_fp[0], mf)}
    common = sorted(set(a) & set(b))
    assert len(common) >= 2  # the stations r = 500e-4/theta_fp / (k_theta 1e-4) of both curves
    for r in common:
        assert b[r][0] == pytest.approx(a[r][0], rel=1e-9)
        assert b[r][1] == pytest.approx(a[r][1], rel=1e-7)


# ---------------------------------------------------------------------------------------
# exact fold curves (augmented shooting system continued in (V, p))
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def exact_fold_in_friction(gear):
    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    stations = [c * LBFIN for c in FIG4_FRICTION] + [500.0 * 1e-4 / fp * LBFIN for fp in FIG5_FREEPLAY]
    return m, *exact_fold_curves(m, "coulomb_friction", 20 * LBFIN, 110 * LBFIN, stations=stations,
                                 seeds=[100 * LBFIN])


def test_exact_fold_curve_meets_the_fig4_turning_points(gear, V0, exact_fold_in_friction):
    m, curves, _ = exact_fold_in_friction
    assert len(curves) == 1
    for c in FIG4_FRICTION:
        mc = ShimmyModel(gear, nonlinearities_from(f"{c} lbf*in", "1e-4 rad"))
        tp = _branch_turning_point(mc, V0, "exact")
        on = curves[0].at(c * LBFIN)
        if tp is None:  # 25 lbf*in: below the end of the fold curve
            assert on == [] and c * LBFIN < min(q.value for q in curves[0].points)
            continue
        (on,) = on
        assert on.speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)
        assert on.amplitude == pytest.approx(tp.amplitude, rel=1e-3)


def test_exact_fold_curve_gives_the_fig5_turning_points_by_similarity(gear, V0, exact_fold_in_friction):
    _, curves, _ = exact_fold_in_friction
    for fp in FIG5_FREEPLAY:
        (on,) = curve_at_freeplay(curves[0], 1e-4, fp).at(500 * LBFIN)
        mf = ShimmyModel(gear, nonlinearities_from("500 lbf*in", f"{fp} rad"))
        tp = _branch_turning_point(mf, V0, "exact")
        assert on.speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)
        assert on.amplitude == pytest.approx(tp.amplitude, rel=1e-3)


def test_exact_fold_curve_in_freeplay_meets_the_fig5_turning_points(gear, V0):
    m = ShimmyModel(gear, nonlinearities_from("500 lbf*in", "1e-3 rad"))
    curves, _ = exact_fold_curves(m, "freeplay", 4.5e-4, 1.6e-3, stations=FIG5_FREEPLAY, seeds=[1e-3],
                                  amplitude_max=0.05)
    assert len(curves) == 1
    for fp in FIG5_FREEPLAY:
        mf = ShimmyModel(gear, nonlinearities_from("500 lbf*in", f"{fp} rad"))
        tp = _branch_turning_point(mf, V0, "exact")
        (on,) = curves[0].at(fp)
        assert on.speed / V0 == pytest.approx(tp.speed / V0, abs=1e-3)
        assert on.amplitude == pytest.approx(tp.amplitude, rel=1e-3)


def test_exact_fold_curve_ends_where_the_perturbation_curve_ends(gear, V0, exact_fold_in_friction):
    """Continued to large amplitude, the exact curve runs to V0; extrapolated to 1/A = 0 it lands on the
    end of the large-amplitude limit, C*/(k_theta theta_fp) = -alpha_I/alpha_R, within 1e-3."""
    m, curves, ends = exact_fold_in_friction
    (end,) = ends
    r_star = closed_form_fold_end_ratio(m)
    assert end.value / (gear.torsional_stiffness * 1e-4) == pytest.approx(r_star, rel=1e-9)
    ext = extrapolated_end(curves[0])
    assert ext.value / (gear.torsional_stiffness * 1e-4) == pytest.approx(r_star, rel=1e-3)
    assert ext.speed / V0 == pytest.approx(1.0, abs=1e-4)
    assert max(q.amplitude for q in curves[0].points) > 100 * 1e-4


# ---------------------------------------------------------------------------------------
# shimmy map: the JSON contract of issue 9
# ---------------------------------------------------------------------------------------
def _run_cli(capsys, *argv):
    from shimmylib.cli import main

    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_cli_map_json_contract(capsys, V0):
    import json

    status, out, err = _run_cli(capsys, "map", "--vary", "coulomb_friction", "--from", "20 lbf*in", "--to",
                                "400 lbf*in", "--freeplay", "1e-4 rad", "--method", "perturbation", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert set(data) == {"parameter", "unit", "curves", "fold_ends"}
    assert data["parameter"] == "coulomb_friction" and data["unit"] == "lbf*in"
    kinds = [c["kind"] for c in data["curves"]]
    assert set(kinds) <= {"hopf", "fold", "grazing", "sticking"} and "hopf" in kinds and "fold" in kinds
    for c in data["curves"]:
        for p in c["points"]:
            assert set(p) == {"speed_ratio", "value", "amplitude_rad"}
            assert 20 - 1e-9 <= p["value"] <= 400 + 1e-9  # in lbf*in, the unit of --from
    fold = next(c for c in data["curves"] if c["kind"] == "fold")
    at100 = min(fold["points"], key=lambda p: abs(p["value"] - 100))
    assert at100["value"] == pytest.approx(100, rel=0.2)  # a point near Fig. 3's friction ...
    (end,) = data["fold_ends"]  # ... and the end: C* = r* k_theta theta_fp, in lbf*in
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    r_star = closed_form_fold_end_ratio(m)
    assert end["value"] == pytest.approx(r_star * m.gear.torsional_stiffness * 1e-4 / LBFIN, rel=1e-9)
    assert end["speed_ratio"] == pytest.approx(1.0, abs=1e-12)


def test_cli_map_value_in_the_unit_of_from(capsys):
    import json

    status, out, _ = _run_cli(capsys, "map", "--vary", "coulomb_friction", "--from", "2 N*m", "--to", "12 N*m",
                              "--freeplay", "1e-4 rad", "--json")
    assert status == 0
    data = json.loads(out)
    assert data["unit"] == "N*m"
    (end,) = data["fold_ends"]
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    assert end["value"] == pytest.approx(closed_form_fold_end_ratio(m) * m.gear.torsional_stiffness * 1e-4, rel=1e-9)


def test_cli_map_empty_range_is_an_answer(capsys):
    """Friction between 1 and 10 lbf*in at theta_fp = 1e-4 rad lies below the fold end: no fold curve, exit 0."""
    import json

    status, out, err = _run_cli(capsys, "map", "--vary", "coulomb_friction", "--from", "1 lbf*in", "--to",
                                "10 lbf*in", "--freeplay", "1e-4 rad", "--json")
    assert status == 0 and err == ""
    data = json.loads(out)
    assert [c for c in data["curves"] if c["kind"] == "fold"] == [] and data["fold_ends"] == []


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--vary", "stiffnes", "--from", "1 N*m/rad", "--to", "2 N*m/rad"], "vary: unknown parameter 'stiffnes'"),
        (["--vary", "freeplay", "--from", "1 lbf*in", "--to", "2 lbf*in"], "freeplay: got '1 lbf*in'"),
        (["--vary", "coulomb_friction", "--from", "-1 lbf*in", "--to", "2 lbf*in"], "coulomb_friction"),
        (["--vary", "coulomb_friction", "--from", "1 lbf*in", "--to", "2 lbf*in", "--method", "magic"], "--method"),
    ],
)
def test_cli_map_bad_input_exit_2(capsys, argv, fragment):
    status, out, err = _run_cli(capsys, "map", *argv)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and fragment in err


# ---------------------------------------------------------------------------------------
# region map
# ---------------------------------------------------------------------------------------
def test_region_map_agrees_with_the_limit_cycles(gear, V0):
    """The regions read from the sampled branch V_b(A) equal those from the roots of G found by
    multiple_scales.limit_cycles (bracketing on a grid of A), on a grid across the fold curve."""
    from shimmylib.maps import REGIONS, classify, region_map

    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    values = np.array([20.0, 50.0, 100.0, 160.0]) * LBFIN
    ratios = np.array([0.6, 0.95, 1.05, 1.3, 1.7, 1.9, 2.6])
    reg = region_map(m, "coulomb_friction", values, ratios)
    for i, c in enumerate(values):
        mc = with_parameter(m, "coulomb_friction", float(c))
        for j, r in enumerate(ratios):
            cyc = mp_limit_cycles(mc, r * V0)
            ref = classify(sum(x.stable for x in cyc), sum(not x.stable for x in cyc), r > 1)
            assert reg.codes[i, j] == ref, (c / LBFIN, r, REGIONS[reg.codes[i, j]], REGIONS[ref])
    assert reg.region(2, 3) == "bistable" and reg.region(2, 5) == "divergent" and reg.region(2, 0) == "bounded cycle"
    assert reg.region(0, 3) == "divergent"  # 20 lbf*in: below the fold end, nothing bounds growth above V0


def test_region_map_by_shooting_at_fig3(gear, V0):
    from shimmylib.maps import region_map

    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    reg = region_map(m, "coulomb_friction", [100 * LBFIN], [1.32, 1.75], method="shooting")
    assert [reg.region(0, j) for j in range(2)] == ["bistable", "divergent"]  # exact fold at 1.6867


def test_plot_stability_map_draws_every_curve(fold_in_friction, V0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shimmylib.maps import StabilityMap, plot_stability_map

    m, curves, ends = fold_in_friction
    smap = StabilityMap("coulomb_friction", V0, curves, ends)
    fig, ax = plt.subplots()
    plot_stability_map(ax, [smap], levels=[50 * LBFIN, 100 * LBFIN], scale=m.gear.torsional_stiffness * 1e-4)
    xs = [ln.get_xdata() for ln in ax.get_lines()]
    assert len(xs) == len(curves) + len(ends) + 2
    assert np.allclose(xs[0], [q.speed / V0 for q in curves[0].points])
    plt.close(fig)


def test_harmonic_balance_fold_curve_by_the_cli_and_the_similarity_law(capsys, monkeypatch):
    """``shimmy map --method harmonic-balance``: the fold curve in Ccf at theta_fp = 1e-4 rad,
    with the Fig. 4 levels as stations. Its point at 100 lbf*in is the harmonic-balance turning
    point of the one-parameter branch, and by the similarity law (friction and freeplay scaled
    together) the fold at (50 lbf*in, 1e-4 rad) equals the fold of the branch at
    (100 lbf*in, 2e-4 rad) in V/V0, with twice the amplitude."""
    import json

    import shimmylib.maps.assemble
    from shimmylib.harmonic_balance import harmonic_balance_branch
    from shimmylib.maps.harmonic import harmonic_balance_fold_curves

    # the CLI's path with a 4-value grid instead of its 24 (a branch per value: the test's cost)
    calls = []
    monkeypatch.setattr(shimmylib.maps.assemble, "harmonic_balance_fold_curves",
                        lambda *a, **k: calls.append(a) or harmonic_balance_fold_curves(*a, **{**k, "points": 4}))
    status, out, err = _run_cli(capsys, "map", "--vary", "coulomb_friction", "--from", "50 lbf*in", "--to",
                                "100 lbf*in", "--freeplay", "1e-4 rad", "--method", "harmonic-balance", "--json")
    assert status == 0, err
    assert len(calls) == 1
    data = json.loads(out)
    folds = [c for c in data["curves"] if c["kind"] == "fold"]
    assert folds and all(50 - 1e-9 <= p["value"] <= 100 + 1e-9 for c in folds for p in c["points"])
    cli_ends = {round(p["value"], 9): p["speed_ratio"] for c in folds for p in c["points"]}
    gear = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    v0 = linear_shimmy_speed(gear).speed
    curves, ends = harmonic_balance_fold_curves(gear, "coulomb_friction", 50 * LBFIN, 100 * LBFIN,
                                                stations=(50 * LBFIN, 100 * LBFIN), points=3)
    assert ends == []
    (at100,) = curves[0].at(100 * LBFIN)
    (direct,) = harmonic_balance_branch(gear, 0.2 * v0, 8 * v0).turning_points
    assert at100.speed == pytest.approx(direct.speed, rel=1e-12)
    (at50,) = curves[0].at(50 * LBFIN)
    scaled = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "2e-4 rad"))
    (law,) = harmonic_balance_branch(scaled, 0.2 * v0, 8 * v0).turning_points
    assert at50.speed / v0 == pytest.approx(law.speed / v0, abs=1e-6)
    assert law.amplitude == pytest.approx(2 * at50.amplitude, rel=1e-6)
    # the CLI's curve at its ends is the same curve
    assert cli_ends[50.0] == pytest.approx(at50.speed / v0, rel=1e-9)
    assert cli_ends[100.0] == pytest.approx(at100.speed / v0, rel=1e-9)
    # ours, as docs/harmonic_balance.md records it (HB 1.10952; exact 1.11483, perturbation 1.16567)
    assert at50.speed / v0 == pytest.approx(1.10952, abs=1e-5)


def test_cli_map_by_shooting_emits_the_exact_grazing_curve(capsys, V0):
    """``shimmy map --method shooting`` carries the grazing curve (issue 9's JSON contract, kind
    "grazing"): its point at the gear's own friction (100 lbf*in, where it is seeded) is the Fig. 3
    branch's grazing speed located on its own (1e-6), and the other points follow the similarity
    law (2 C_cf, 2 theta_fp: the same speed, to 1e-9)."""
    import json

    from shimmylib.exact.grazing import branch_end_event

    status, out, err = _run_cli(capsys, "map", "--vary", "coulomb_friction", "--from", "60 lbf*in", "--to",
                                "120 lbf*in", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--method",
                                "shooting", "--json")
    assert status == 0, err
    data = json.loads(out)
    (graze,) = [c for c in data["curves"] if c["kind"] == "grazing"]
    values = [p["value"] for p in graze["points"]]
    assert values == sorted(values) and 60 - 1e-9 <= values[0] and values[-1] <= 120 + 1e-9
    (at100,) = [p for p in graze["points"] if abs(p["value"] - 100) < 1e-9]
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    one = branch_end_event(m, continue_branch(m, 0.9 * V0, 0.3 * V0))
    assert at100["speed_ratio"] == pytest.approx(one.speed / V0, abs=1e-6)
    assert at100["speed_ratio"] == pytest.approx(0.7710445, abs=1e-6)  # ours
    p = graze["points"][len(graze["points"]) // 3]
    m2 = ShimmyModel(appendix_b(), nonlinearities_from(f"{2 * p['value']} lbf*in", "2e-4 rad"))
    two = branch_end_event(m2, continue_branch(m2, 0.9 * V0, 0.3 * V0))
    assert two.speed / V0 == pytest.approx(p["speed_ratio"], rel=1e-9)


def test_a_curve_running_out_of_critical_speed_says_so():
    """Where the damping removes the destabilizing critical speed (the two Hopf speeds merge),
    a fold curve's end is reported as "no destabilizing critical speed at torsional_damping = p*",
    p* bisected on linear_shimmy_speed; independently, the continued Hopf curve turns back there."""
    from shimmylib.maps.curves import critical_speed_end

    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    why = critical_speed_end(m, "torsional_damping", 600.0, 100.0)
    assert why.startswith("no destabilizing critical speed at torsional_damping = ")
    p_star = float(why.split("= ")[1].split()[0])
    top = max(q.value for c in hopf_curves(m, "torsional_damping", 600.0, 700.0) for q in c.points)
    assert top <= p_star and p_star == pytest.approx(top, rel=1e-4)
    assert p_star == pytest.approx(649.5655, abs=1e-3)  # ours, N*m*s/rad
    assert critical_speed_end(m, "torsional_damping", 256.0, 10.0) is None  # a V0 on both sides: another cause


def test_exact_region_map_from_the_continued_curves_equals_the_pointwise_one(gear, monkeypatch):
    """The exact region map classified once per interval between the continued curves (Hopf,
    fold, grazing) equals the map solved at every grid point, with a solve per interval only."""
    import shimmylib.orbits
    from shimmylib.maps import region_map, stability_map

    m = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    smap = stability_map(m, "coulomb_friction", 70 * LBFIN, 110 * LBFIN, "shooting", seeds=[100 * LBFIN])
    assert {c.kind for c in smap.curves} == {"hopf", "fold", "grazing"}
    speeds = np.array([0.7, 0.8, 1.1, 1.4, 1.75, 1.9])
    calls = []
    real = shimmylib.orbits.limit_cycles
    monkeypatch.setattr(shimmylib.orbits, "limit_cycles", lambda *a, **k: calls.append(a[1]) or real(*a, **k))
    fast = region_map(m, "coulomb_friction", [100 * LBFIN], speeds, "shooting", curves=smap.curves)
    n_fast = len(calls)
    full = region_map(m, "coulomb_friction", [100 * LBFIN], speeds, "shooting")
    assert len(calls) - n_fast == len(speeds) and n_fast <= 4  # intervals cut at the grazing, V0 and the fold
    assert fast.codes.tolist() == full.codes.tolist()
    assert [fast.region(0, j) for j in range(len(speeds))] == ["bounded cycle"] * 2 + ["bistable"] * 2 + ["divergent"] * 2
