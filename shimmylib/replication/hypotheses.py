"""Hypotheses for the discrepancies the rules leave unexplained, each computed and tabulated.

Two of the paper's numbers are far from ours (the Fig. 3 perturbation frequencies, 13.91 /
13.19 / 12.5 Hz at V/V0 = 1.63 / 1.32 / 0.92 against our 10.75 / 9.50 / 8.48 Hz; the Fig. 2
integration frequency at V/V0 = 0.2, 5.8 Hz against our 7.298 Hz). Each hypothesis here is a
way the paper might have computed its number, with no free parameter; :func:`hypotheses_table`
evaluates every one at every such claim. A search over many variants can fit by chance:
:func:`hypotheses_table` reports how many were tried (:data:`VARIANT_COUNT`).
"""

import math

import numpy as np

from ..units import Q_

__all__ = [
    "frequency_variant",
    "round_speed_ratio",
    "transient_frequency",
    "whole_torque_dead_band_frequency",
    "HYPOTHESES",
    "HYPOTHESIS_CLAIMS",
    "whole_torque_dead_band_integration_frequency",
    "hypotheses_for_figure",
    "round_speed_table",
    "VARIANT_COUNT",
    "hypotheses_table",
]


def frequency_variant(model, amplitude, speed, *, over_2a=False, ungated_friction=False, printed_omega0=False,
                      critical=None):
    """Eq. (41) evaluated as the paper might have, Hz.

    ``omega = omega0 - [beta_I + (gamma_I + delta_I) / A]`` (epsilon = 1, V1 = V - V0), with
    ``A`` half the peak ``amplitude`` (rad), and optionally:

    over_2a
        the amplitude-dependent terms divided by 2A (the peak) instead of A;
    ungated_friction
        gamma_I without the gating factor [1 - theta_fp / (2A)] of Eq. (115);
    printed_omega0
        omega0 from Eq. (61) as printed (k_theta for k1, erratum E1) as the baseline.
    """
    from .. import closed_forms
    from ..multiple_scales import multiple_scales

    ms = multiple_scales(model, critical=critical)
    A = amplitude / 2.0
    g = ms.gamma(A) if model.nonlinear.has_friction else 0j
    if ungated_friction and model.nonlinear.has_freeplay and model.nonlinear.friction_gated_by_freeplay:
        g = g / (1.0 - model.nonlinear.freeplay / (2.0 * A))
    d = ms.delta(A) if model.nonlinear.has_freeplay else 0j
    w0 = closed_forms.shimmy_frequency(model, ms.V0, printed=True) if printed_omega0 else ms.omega0
    w = w0 - (ms.beta(speed).imag + (g.imag + d.imag) / ((2.0 if over_2a else 1.0) * A))
    return w / (2 * math.pi)


def round_speed_ratio(speed_ratio, v0, step_in_s=10.0):
    """Lead (a): the speed ratio of the round speed (a multiple of ``step_in_s`` in/s) nearest ``speed_ratio``.

    Every speed ratio the paper prints is, to two decimals, V/V0 of such a speed.
    """
    v_in = Q_(speed_ratio * v0, "m/s").to("in/s").m
    v_round = step_in_s * round(v_in / step_in_s)
    return Q_(v_round, "in/s").to("m/s").m / v0, v_round


def transient_frequency(model, speed, amplitude, periods=(1, 4), dt=None):
    """Frequency (Hz) of the first ``periods`` cycles of a paper-style RK4 run released from rest.

    The gear is released at theta = ``amplitude`` with theta_dot = y = 0 and integrated by the
    paper-style fixed-step RK4 (:func:`shimmylib.integration.simulate`, ``method="paper"``);
    the frequency is 1 / the mean time between upward zero crossings of theta number
    ``periods[0]`` to ``periods[1]`` (a transient, not the settled cycle).
    """
    from ..integration import PAPER_TIME_STEP, simulate

    dt = PAPER_TIME_STEP if dt is None else dt
    horizon = 2.0
    tr = simulate(model, speed, np.array([0.0, float(amplitude), 0.0]), horizon, method="paper", dt=dt)
    t, th = np.asarray(tr.times), np.asarray(tr.states)[:, 1]
    i = np.where((th[:-1] < 0) & (th[1:] >= 0))[0]
    tc = t[i] - th[i] * (t[i + 1] - t[i]) / (th[i + 1] - th[i])
    a, b = periods
    if len(tc) <= b:
        return float("nan")
    return float(1.0 / np.diff(tc[a : b + 1]).mean())


def whole_torque_dead_band_frequency(model, speed, amplitude):
    """Perturbation frequency (Hz) with the dead band on the whole pivot torque, not on the spring only.

    Inside |theta| < theta_fp the damper torque C_theta theta_dot is switched off too (a free
    pivot), i.e. an extra nonlinear torque +C_theta theta_dot inside the band, whose first
    harmonic enters Eq. (41) beside delta. Computed with the general first-harmonic
    quadrature of :func:`shimmylib.multiple_scales.fourier_coefficient`.
    """
    from ..model import ANGLE, RATE
    from ..multiple_scales import fourier_coefficient, multiple_scales

    ms = multiple_scales(model)
    A = amplitude / 2.0
    fp = model.nonlinear.freeplay
    C = model.gear.torsional_damping
    u, v = ms.eigenvectors

    def force(q):  # q: (n, 3) states on the first-order solution
        inside = np.abs(q[:, ANGLE]) < fp
        f = np.zeros_like(q)
        f[:, 0] = np.where(inside, C * q[:, RATE], 0.0)  # cancels the damper in the band (torque row)
        return f

    surfaces = ((np.eye(3)[ANGLE], fp), (np.eye(3)[ANGLE], -fp))
    extra = -complex(v @ fourier_coefficient(force, u, A, surfaces)) / ms.alpha
    total = ms.nonlinear_coefficient(A) + extra
    w = ms.omega0 - (ms.beta(speed).imag + total.imag / A)
    return w / (2 * math.pi)


def whole_torque_dead_band_integration_frequency(model, speed, amplitude, duration=3.0):
    """Settled frequency (Hz) of a generic integration with the dead band on the whole pivot torque.

    Freeplay only: inside |theta| < theta_fp both the spring and the damper torque are off.
    Integrated by :func:`scipy.integrate.solve_ivp` (RK45, rtol 1e-9, max step 1e-4 s) from
    rest at theta = ``amplitude`` for ``duration`` s; the frequency is from the upward zero
    crossings of theta over the last third (linear interpolation).
    """
    from scipy.integrate import solve_ivp

    from ..model import ANGLE, RATE

    M = model.mass_matrix()
    K = model.stiffness_matrix(speed)
    Minv = np.linalg.inv(M)
    fp = model.nonlinear.freeplay
    C = model.gear.torsional_damping

    def rhs(t, q):
        f = model.nonlinear_force(q)
        if abs(q[ANGLE]) < fp:
            f = f.copy()
            f[0] += C * q[RATE]  # cancels the damper torque inside the band (torque row of M q' + K q = F)
        return Minv @ (f - K @ q)

    sol = solve_ivp(rhs, (0.0, duration), [0.0, float(amplitude), 0.0], method="RK45", rtol=1e-9, atol=1e-14,
                    max_step=1e-4, dense_output=False)
    t, th = sol.t, sol.y[ANGLE]
    i = np.where((th[:-1] < 0) & (th[1:] >= 0))[0]
    tc = t[i] - th[i] * (t[i + 1] - t[i]) / (th[i + 1] - th[i])
    tc = tc[tc > duration * 2 / 3]
    return float(1.0 / np.diff(tc).mean()) if len(tc) > 2 else float("nan")


#: (key, description, applies to) of each hypothesis; "applies to" is "perturbation" (the
#: Fig. 3 perturbation frequencies) or "integration" (the Fig. 2 integration frequency).
HYPOTHESES = (
    ("baseline", "ours: Eq. (41), epsilon = 1, V1 = V - V0, amplitude terms over A", "both"),
    ("over_2a", "amplitude terms of Eq. (41) over 2A (the peak) instead of A", "perturbation"),
    ("over_2a_ungated", "lead (b): over 2A, and gamma_I without the gating factor (1 - theta_fp/2A)", "perturbation"),
    ("ungated", "gamma_I without the gating factor, over A", "perturbation"),
    ("at_integration_amplitude", "Eq. (41) evaluated at the exact (integration) cycle's amplitude", "perturbation"),
    ("printed_omega0", "omega0 of Eq. (61) as printed (k_theta) as the baseline of Eq. (41)", "perturbation"),
    ("epsilon_in_per_s", "epsilon = |V - V0| in in/s with V1 = +-1 in/s (the paper's first convention)", "perturbation"),
    ("whole_torque_dead_band", "dead band on the whole pivot torque (spring and damper), not the spring only", "perturbation"),
    ("round_speed", "lead (a): the claim evaluated at the round speed in in/s its V/V0 rounds from", "both"),
    ("transient_from_rest", "a transient (periods 1-4) of a paper-style RK4 run released from rest at the perturbation amplitude", "integration"),
    ("transient_from_rest_2x", "the same, released at twice the perturbation amplitude", "integration"),
    ("paper_rk4_settled", "the settled cycle of a paper-style RK4 run (dt = 1e-5 s) from the exact cycle", "integration"),
    ("whole_torque_dead_band_integration", "dead band on the whole pivot torque, integrated (solve_ivp RK45, 3 s from rest)", "integration"),
)

#: The claims the hypotheses are tried on, by figure: the two unexplained discrepancies and,
#: to see what each hypothesis does to a reproduced value, the Fig. 2 perturbation frequency.
HYPOTHESIS_CLAIMS = {
    "Fig. 2": ("fig2-frequency-integration-0.2", "fig2-frequency-perturbation-0.2"),
    "Fig. 3": ("fig3-frequency-perturbation-1.63", "fig3-frequency-perturbation-1.32", "fig3-frequency-perturbation-0.92"),
}
#: How many variants were tried in all (each hypothesis once per claim it applies to).
VARIANT_COUNT = len(HYPOTHESES)


def _epsilon_in_per_s_frequency(model, speed, amplitude):
    """Eq. (41) with epsilon = |V - V0| in in/s and V1 = +-1 in/s; the amplitude from G(A) = 0 in the same convention."""
    from ..multiple_scales import multiple_scales

    ms = multiple_scales(model)
    v1 = math.copysign(Q_(1.0, "in/s").to("m/s").m, speed - ms.V0)
    eps = abs(Q_(speed - ms.V0, "m/s").to("in/s").m)
    beta1 = v1 * ms.beta_per_speed  # beta with K^(1) evaluated at V1 = +-1 in/s
    A = amplitude / 2.0
    nl = ms.nonlinear_coefficient(A) / eps  # gamma and delta carry 1/epsilon (Eqs. 69-70, 92-93)
    w = ms.omega0 - eps * (beta1.imag + nl.imag / A)
    return w / (2 * math.pi)


def _perturbation_row(study, claim, key):
    r = claim.speed_ratio
    p = study.cycle(r, "perturbation", claim.cycle)
    e = study.cycle(r, "exact", claim.cycle)
    V = study.speed(r)
    if key == "baseline":
        return p.frequency_hz, ""
    if key == "over_2a":
        return frequency_variant(study.model, p.amplitude, V, over_2a=True), ""
    if key == "over_2a_ungated":
        return frequency_variant(study.model, p.amplitude, V, over_2a=True, ungated_friction=True), ""
    if key == "ungated":
        return frequency_variant(study.model, p.amplitude, V, ungated_friction=True), ""
    if key == "at_integration_amplitude":
        return frequency_variant(study.model, e.amplitude, V), f"at 2A = {e.amplitude:.4g} rad"
    if key == "printed_omega0":
        return frequency_variant(study.model, p.amplitude, V, printed_omega0=True), ""
    if key == "epsilon_in_per_s":
        return _epsilon_in_per_s_frequency(study.model, V, p.amplitude), ""
    if key == "whole_torque_dead_band":
        return whole_torque_dead_band_frequency(study.model, V, p.amplitude), ""
    if key == "round_speed":
        rr, vin = round_speed_ratio(r, study.v0)
        c = study.cycle(rr, "perturbation", claim.cycle)
        return c.frequency_hz, f"V = {vin:g} in/s, V/V0 = {rr:.5f}"
    return None, ""


def _integration_row(study, claim, key):
    from ..claims import paper_procedure_frequency

    r = claim.speed_ratio
    e = study.cycle(r, "exact", claim.cycle)
    p = study.cycle(r, "perturbation", claim.cycle)
    V = study.speed(r)
    if key == "baseline":
        return e.frequency_hz, ""
    if key == "round_speed":
        rr, vin = round_speed_ratio(r, study.v0)
        c = study.cycle(rr, "exact", claim.cycle)
        return c.frequency_hz, f"V = {vin:g} in/s, V/V0 = {rr:.5f}"
    if key == "transient_from_rest":
        return transient_frequency(study.model, V, p.amplitude), f"released at {p.amplitude:.4g} rad"
    if key == "transient_from_rest_2x":
        return transient_frequency(study.model, V, 2 * p.amplitude), f"released at {2 * p.amplitude:.4g} rad"
    if key == "paper_rk4_settled":
        return paper_procedure_frequency(study.model, V, e.state), "2 s from the exact cycle"
    if key == "whole_torque_dead_band_integration":
        if study.model.nonlinear.has_friction:
            return None, "freeplay only"
        return whole_torque_dead_band_integration_frequency(study.model, V, e.amplitude), f"from rest at {e.amplitude:.4g} rad"
    return None, ""


def hypotheses_table(claims_and_studies, tolerance_of=None):
    """Every hypothesis at every claim it applies to.

    Parameters
    ----------
    claims_and_studies : sequence of (Claim, Study)
        Point-value frequency claims (``compare`` = "perturbation" or "exact").
    tolerance_of : callable, optional
        ``tolerance_of(claim) -> float``: the claim's allowed error (Hz) by the value rule;
        default: half a unit of the printed digit.

    Returns
    -------
    list of dict
        Keys: claim_id, hypothesis, description, paper_value, value, difference, allowed,
        reproduces ("yes"/"no"), note.
    """
    from .rules import half_unit

    rows = []
    for claim, study in claims_and_studies:
        side = "perturbation" if claim.compare == "perturbation" else "integration"
        tol = tolerance_of(claim) if tolerance_of else half_unit(claim.paper_value)
        for key, desc, applies in HYPOTHESES:
            if applies not in (side, "both"):
                continue
            fn = _perturbation_row if side == "perturbation" else _integration_row
            value, note = fn(study, claim, key)
            if value is None:
                continue
            diff = value - claim.paper_value
            rows.append({
                "claim_id": claim.id, "hypothesis": key, "description": desc, "paper_value": claim.paper_value,
                "value": value, "difference": diff, "allowed": tol,
                "reproduces": "yes" if abs(diff) <= tol + 1e-9 else "no", "note": note,
            })
    return rows


def hypotheses_for_figure(claims, study, figure):
    """The hypotheses table of one figure's claims (:data:`HYPOTHESIS_CLAIMS`), each against the
    claim's allowed error by the value rule (:func:`shimmylib.claims.value_tolerance`)."""
    from ..claims import value_tolerance

    picked = [claims.by_id(i) for i in HYPOTHESIS_CLAIMS.get(figure, ())]
    tol = {c.id: value_tolerance(c, study, claims.rules)[0] for c in picked}
    return hypotheses_table([(c, study) for c in picked], tolerance_of=lambda c: tol[c.id])


def round_speed_table(claims, study, figure):
    """Lead (a) for every quantitative claim of ``figure`` at a speed ratio: ours at the printed
    V/V0 and at the round speed (in/s) it rounds from, each judged by the same rule.

    For a point value the allowed error is the claim's (:func:`shimmylib.claims.value_tolerance`
    at the printed ratio); for a per-cent claim the about-band or the bound.

    Returns
    -------
    list of dict
        claim_id, kind, paper_value, printed V/V0, round speed (in/s), its V/V0, ours at the
        printed ratio, ours at the round speed, and the rule's verdict at each.
    """
    from ..claims import relative_difference, value_tolerance
    from . import rules as R
    from .scorecard import _point

    rows = []
    for c in claims.for_figure(figure):
        if c.kind == "qualitative" or c.speed_ratio is None or c.quantity == "turning_point":
            continue
        rr, vin = round_speed_ratio(c.speed_ratio, study.v0)
        out = {"claim_id": c.id, "kind": c.kind, "paper_value": c.paper_value, "printed V/V0": c.speed_ratio,
               "round speed (in/s)": vin, "its V/V0": rr}
        for label, r in (("printed", c.speed_ratio), ("round", rr)):
            p = _point(study, c, "perturbation", r)
            e = _point(study, c, "exact", r)
            if p is None or e is None:
                out[f"ours at {label}"], out[f"verdict at {label}"] = float("nan"), "no cycle"
                continue
            if c.kind == "value":
                tol, _ = value_tolerance(c, study, claims.rules)
                ours = p if c.compare == "perturbation" else e
                v = R.value_verdict(c.paper_value, ours, c.unit, tol)
            else:
                ours = relative_difference(p, e)
                v = (R.difference_verdict if c.kind == "difference" else R.bound_verdict)(
                    claims.rules, c.paper_value, c.direction, ours)
            out[f"ours at {label}"], out[f"verdict at {label}"] = ours, v.verdict
        rows.append(out)
    return rows
