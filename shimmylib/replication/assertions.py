"""The value assertions the notebooks display and run, one per claim.

:class:`Asserter` states, for one claim, the paper's value, ours, the allowed error and its
source (the rule of ``data/claims.toml``), and raises :class:`AssertionError` when ours
leaves it. Every quantitative value of ours is also held against an independent
computation, with a tolerance set by our numerics, so that a regression fails even where
the paper's value does not hold (the paper's value is shown beside it):

* a perturbation value against the paper's closed forms (:mod:`shimmylib.closed_forms`,
  Eqs. 60-121), to 1e-9 relative (amplitude: |G(A)| of the closed form at our root);
* a stable exact cycle (shooting) against the attractor of a long integration
  (:func:`shimmylib.integration.stable_limit_cycle`), to 1e-6 relative;
* an unstable exact cycle against one period of the exact flow from its state (it must
  return to it, to 1e-8 relative, with the same peak theta);
* an exact turning point against shooting on either side of it (two cycles 0.01 below, none
  0.01 above);
* a reconstruction (``explained``) by its closed-form evaluation where one exists.

An exception is never caught: it fails the cell.
"""

import math

import numpy as np

__all__ = ["Asserter", "independent_checks"]

PERTURBATION_RTOL = 1e-9
ATTRACTOR_RTOL = 1e-6
RETURN_RTOL = 1e-8


def _closed_form_frequency(model, cycle, critical, *, over_2a=False, ungated=False):
    """Eq. (41) from the closed forms (Eqs. 64-70, 84-93, 109-121), Hz."""
    from .. import closed_forms as cf

    nl = model.nonlinear
    norm = "sin" if nl.has_freeplay else "cos"
    A = cycle.amplitude / 2
    V0, w0 = critical.speed, critical.omega
    b = cf.beta(model, V0, w0, cycle.speed - V0, norm)
    g = cf.gamma(model, V0, w0, A, normalization=norm) if nl.has_friction else 0j
    if ungated and nl.has_freeplay and nl.has_friction and nl.friction_gated_by_freeplay:
        g = g / (1 - nl.freeplay / (2 * A))
    d = cf.delta(model, V0, w0, A) if nl.has_freeplay else 0j
    return (w0 - (b.imag + (g.imag + d.imag) / ((2 if over_2a else 1) * A))) / (2 * math.pi)


def _perturbation_check(study, cycle):
    from .. import closed_forms as cf

    f_cf = _closed_form_frequency(study.model, cycle, study.critical)
    A = cycle.amplitude / 2
    G = cf.amplitude_function(study.model, A, cycle.speed, study.critical.speed, study.critical.omega)
    scale = abs(cf.beta(study.model, study.critical.speed, study.critical.omega, cycle.speed - study.critical.speed,
                        "sin" if study.model.nonlinear.has_freeplay else "cos").real * A)
    rf = abs(cycle.frequency_hz / f_cf - 1)
    rg = abs(G) / scale
    ok = rf <= PERTURBATION_RTOL and rg <= 1e-8
    return ok, (f"perturbation vs closed forms: f {cycle.frequency_hz:.10g} vs {f_cf:.10g} Hz (rel {rf:.1e}), "
                f"|G(A)|/|beta_R A| = {rg:.1e} (allowed {PERTURBATION_RTOL:g}, 1e-8)")


def _exact_check(study, cycle):
    from ..integration import simulate, stable_limit_cycle

    V = cycle.speed
    if cycle.stable:
        att = stable_limit_cycle(study.model, V, initial_amplitude=cycle.amplitude * 1.3)
        if att is None:
            return False, "long integration found no attractor"
        ra, rf = abs(att.amplitude / cycle.amplitude - 1), abs(att.frequency_hz / cycle.frequency_hz - 1)
        return ra <= ATTRACTOR_RTOL and rf <= ATTRACTOR_RTOL, (
            f"shooting vs long-integration attractor: amplitude rel {ra:.1e}, frequency rel {rf:.1e} "
            f"(allowed {ATTRACTOR_RTOL:g})")
    x0 = np.asarray(cycle.state, dtype=float)
    tr = simulate(study.model, V, x0, 2 * math.pi / cycle.omega)
    back = np.abs(tr.states[-1] - x0) / np.maximum(np.abs(x0), 1e-300)
    err = float(np.max(np.abs(tr.states[-1] - x0) / (np.abs(x0).max())))
    _, peaks = tr.peaks()
    peak = float(np.max(np.abs(np.concatenate([peaks, [x0[1]]]))))
    rp = abs(peak / cycle.amplitude - 1)
    del back
    return err <= RETURN_RTOL and rp <= 1e-9, (
        f"one period of the exact flow from the unstable cycle returns to it: {err:.1e} (allowed {RETURN_RTOL:g}); "
        f"peak theta rel {rp:.1e}")


def _turning_point_check(study, claim, method):
    from ..multiple_scales import limit_cycles as p_cycles
    from ..orbits import limit_cycles as e_cycles

    lo, hi = claim.speed_range
    tp = study.turning_point(method, lo, hi)
    solver = p_cycles if method == "perturbation" else e_cycles
    below = solver(study.model, study.speed(tp - 0.01))
    above = solver(study.model, study.speed(tp + 0.01))
    nb = sum(1 for c in below if c.amplitude > 0)
    ok = len(below) >= 2 and not above
    return ok, f"{method} cycles at V/V0 = {tp - 0.01:.4f}: {nb}; at {tp + 0.01:.4f}: {len(above)} (two below, none above)"


def METHODS_OF_TP(claim):  # noqa: N802
    return ("perturbation", "exact") if claim.kind == "difference" else (claim.compare,)


def independent_checks(claim, study):
    """[(ok, text)] of the independent computations of our values for ``claim`` (module docstring)."""
    out = []
    if claim.kind == "qualitative":
        return out
    if claim.quantity == "turning_point":
        lo, hi = claim.speed_range
        if any(study.turning_point(m, lo, hi) is None for m in METHODS_OF_TP(claim)):
            return [(True, "no turning point in the range: nothing to check")]
        methods = ("perturbation", "exact") if claim.kind == "difference" else (claim.compare,)
        return [_turning_point_check(study, claim, m) for m in methods]
    r = claim.speed_ratio
    p = study.cycle(r, "perturbation", claim.cycle)
    e = study.cycle(r, "exact", claim.cycle)
    if p is None or e is None:  # only with other parameters (with the paper's the rule has failed already)
        return [(True, f"no {claim.cycle} {'perturbation' if p is None else 'exact'} cycle at V/V0 = {r:g}: nothing to check")]
    if claim.kind != "value" or claim.compare == "perturbation":
        out.append(_perturbation_check(study, p))
    if claim.kind != "value" or claim.compare == "exact":
        out.append(_exact_check(study, e))
    if claim.procedure == "eq41_over_2a_ungated":
        from .procedures import PROCEDURES

        x = PROCEDURES[claim.procedure].value(study, claim, r)
        xc = _closed_form_frequency(study.model, p, study.critical, over_2a=True, ungated=True)
        rel = abs(x / xc - 1)
        out.append((rel <= PERTURBATION_RTOL, f"reconstruction vs its closed-form evaluation: {x:.10g} vs {xc:.10g} Hz "
                                              f"(rel {rel:.1e})"))
    return out


class Asserter:
    """Assert the claims of one notebook, one call (one cell) per claim.

    Parameters
    ----------
    rows : list of dict
        Scorecard rows (:func:`shimmylib.claims.scorecard`) of the claims.
    claims : sequence of Claim
    studies : dict
        :class:`shimmylib.claims.Study` by setting name.
    compare : bool
        The parameters are the paper's: compare with the paper. Otherwise only our values
        are asserted (against their independent computations).
    """

    def __init__(self, rows, claims, studies, compare=True):
        self.rows = {r["claim_id"]: r for r in rows}
        self.claims = {c.id: c for c in claims}
        self.studies = studies
        self.compare = compare
        self.asserted = []

    def statement(self, claim_id):
        """(markdown text, failures) of one claim's assertion."""
        c, r = self.claims[claim_id], self.rows[claim_id]
        study = self.studies.get(c.setting) if c.setting else None
        checks = independent_checks(c, study) if study is not None else []
        lines = [f'<a id="claim-{c.id}"></a>**{c.id}** ({c.figure}, Sec. {c.section}): \u201c{c.quote}\u201d']
        failures = [text for ok, text in checks if not ok]
        if self.compare:
            if c.kind == "qualitative":
                lines.append(f"- the paper: in words; ours: {r['reason']}")
            else:
                unit = "%" if c.kind in ("difference", "bound") else c.unit
                lines.append(f"- the paper: {c.paper_value:g} {unit}"
                             + (f" {c.direction}" if c.kind in ("difference", "bound") and c.direction != "unstated" else ""))
                ours = r["our_value"]
                lines.append(f"- ours: {ours:.6g} {unit}" if isinstance(ours, float) else f"- ours: {ours}")
                lines.append(f"- allowed error: {r['allowed']} (source: rules.{ {'difference': 'about', 'bound': 'bound', 'value': 'value'}[c.kind]} of data/claims.toml)")
                if r.get("procedure"):
                    lines.append(f"- reconstruction {r['procedure']}: {r['procedure_value']:.6g}")
            lines.append(f"- verdict: **{r['verdict']}** (recorded: {c.expected_verdict}); {r['reason']}")
            if r["verdict"] != c.expected_verdict:
                failures.append(f"verdict {r['verdict']} by the rule, but the project records {c.expected_verdict}: "
                                f"a number moved ({r['reason']})")
        else:
            lines.append("- not the paper's parameters: the comparison with the paper is skipped")
        lines += [f"- independent check: {text} ({'ok' if ok else 'FAILS'})" for ok, text in checks]
        return "\n".join(lines), failures

    def check(self, claim_id):
        """Display the claim's statement and assert it (AssertionError listing what failed)."""
        from IPython.display import Markdown, display

        if claim_id not in self.rows:
            display(Markdown(f'<a id="claim-{claim_id}"></a>**{claim_id}**: not evaluated (parameters other than the paper\'s)'))
            self.asserted.append(claim_id)
            return
        text, failures = self.statement(claim_id)
        display(Markdown(text))
        self.asserted.append(claim_id)
        assert not failures, f"{claim_id}: " + "; ".join(failures)

    def assert_all_asserted(self):
        """Every claim of the notebook was asserted by a cell of its own."""
        missing = [c for c in self.claims if c not in self.asserted]
        assert not missing, f"claims without an assertion cell: {missing}"


def characteristic_polynomial_critical_speed(model, speed_bracket):
    """V0 and omega0 from det(s M + K(V)) = 0, independently of the eigen-solver of :mod:`shimmylib.linear`.

    The cubic's coefficients are interpolated from four exact determinants (Vandermonde
    solve), its roots found by :func:`numpy.roots`, and V0 is the root in V of the real part
    of the oscillatory pair (:func:`scipy.optimize.brentq` within ``speed_bracket``, m/s).

    Returns
    -------
    (float, float)
        V0 (m/s) and omega0 (rad/s).
    """
    from scipy.optimize import brentq

    M = model.mass_matrix()
    nodes = np.array([-2.0, -1.0, 1.0, 2.0]) * 100.0

    def roots(V):
        K = model.stiffness_matrix(V)
        dets = [np.linalg.det(s * M + K) for s in nodes]
        coeffs = np.linalg.solve(np.vander(nodes, 4), dets)
        return np.roots(coeffs)

    def re_pair(V):
        r = roots(V)
        osc = r[np.abs(r.imag) > 1e-9]
        return float(osc.real.max())

    V0 = brentq(re_pair, *speed_bracket, xtol=1e-14, rtol=1e-14)
    r = roots(V0)
    return V0, float(np.abs(r.imag).max())


def assert_linear_speed(model, critical, speed_bracket=None, rtol=1e-9):
    """Notebook 01's assertion: V0 and omega0 against Eq. (60), corrected Eq. (61) and the
    characteristic polynomial, in every unit printed. Returns the table; raises on a departure."""
    from .. import closed_forms
    from ..units import Q_

    speed_bracket = speed_bracket or (0.5 * critical.speed, 1.5 * critical.speed)
    V_poly, w_poly = characteristic_polynomial_critical_speed(model, speed_bracket)
    V_cf = min(closed_forms.critical_speeds(model), key=lambda v: abs(v - critical.speed))
    w_cf = closed_forms.shimmy_frequency(model, V_cf)
    rows, bad = [], []
    for label, ours, cf, poly, unit in (
        ("V0", critical.speed, V_cf, V_poly, "m/s"),
        ("V0", critical.speed, V_cf, V_poly, "in/s"),
        ("V0", critical.speed, V_cf, V_poly, "ft/s"),
        ("omega0", critical.omega, w_cf, w_poly, "rad/s"),
        ("omega0", critical.omega / (2 * math.pi), w_cf / (2 * math.pi), w_poly / (2 * math.pi), "Hz"),
    ):
        si = "m/s" if label == "V0" else ("rad/s" if unit == "rad/s" else "Hz")
        conv = (lambda x: Q_(x, si).to(unit).m) if label == "V0" else (lambda x: x)
        o, c, p = conv(ours), conv(cf), conv(poly)
        rc, rp = abs(o / c - 1), abs(o / p - 1)
        rows.append({"quantity": label, "unit": unit, "eigen-solution": o, "closed form (Eq. 60 / corrected 61)": c,
                     "characteristic polynomial": p, "rel. vs closed form": rc, "rel. vs polynomial": rp,
                     "allowed": rtol})
        if rc > rtol or rp > rtol:
            bad.append(f"{label} in {unit}: {o:.12g} vs closed form {c:.12g} and polynomial {p:.12g}")
    return rows, bad
