"""The qualitative checks a claim may name (``check = "..."`` in ``data/claims.toml``).

Each is ``f(claim, studies, method) -> (holds, detail)``. Split out of :mod:`shimmylib.claims`
(which re-exports everything).
"""

import math

from . import rules as _rules
from .rules import relative_difference

__all__ = ["CHECKS", "JOINT_CHECKS"]


def _default_rules():
    from .data import _default_rules as rules

    return rules()


def _quantity(cycle, quantity):
    if cycle is None:
        return None
    return cycle.amplitude if quantity == "amplitude" else cycle.frequency_hz


# ------------------------------------------------------------------------------------------
# Qualitative checks: f(claim, studies, method) -> (holds, detail)
# ------------------------------------------------------------------------------------------
def _fmt_cycles(cycles):
    if not cycles:
        return "none"
    return ", ".join(f"{'S' if c.stable else 'U'} {c.amplitude:.3g} rad" for c in cycles)


def _check_no_limit_cycle(claim, studies, method):
    study = studies[claim.setting]
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    bad = {r: cs for r, cs in found.items() if cs}
    detail = "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())
    return (not bad), detail


def _check_one_limit_cycle(claim, studies, method):
    study = studies[claim.setting]
    want = claim.cycle == "stable"
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    ok = all(len(cs) == 1 and bool(cs[0].stable) == want for cs in found.values())
    return ok, "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())


def _check_stable_and_unstable(claim, studies, method):
    study = studies[claim.setting]
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    ok = all(any(c.stable for c in cs) and any(not c.stable for c in cs) for cs in found.values())
    return ok, "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())


def _selected(claim, study, method, ratios=None):
    ratios = claim.speed_ratios if ratios is None else ratios
    return [(r, study.cycle(r, method, claim.cycle)) for r in ratios]


def _monotone(values, increasing):
    pairs = list(zip(values[:-1], values[1:]))
    return all((b > a) if increasing else (b < a) for a, b in pairs)


def _amplitude_trend(claim, studies, method, increasing):
    sel = _selected(claim, studies[claim.setting], method)
    detail = "; ".join(f"{r:g}: {c.amplitude:.4g} rad" if c else f"{r:g}: no {claim.cycle} cycle" for r, c in sel)
    if any(c is None for _, c in sel):
        return False, detail
    return _monotone([c.amplitude for _, c in sel], increasing), detail


def _check_amplitude_grows_toward_v0(claim, studies, method):
    return _amplitude_trend(claim, studies, method, increasing=True)


def _check_amplitude_increases_with_speed(claim, studies, method):
    return _amplitude_trend(claim, studies, method, increasing=True)


def _check_amplitude_decreases_with_speed(claim, studies, method):
    return _amplitude_trend(claim, studies, method, increasing=False)


def _check_frequency_approaches_omega0(claim, studies, method):
    study = studies[claim.setting]
    sel = _selected(claim, study, method)
    detail = f"f0 = {study.f0:.4g} Hz; " + "; ".join(
        f"{r:g}: {c.frequency_hz:.4g} Hz" if c else f"{r:g}: no {claim.cycle} cycle" for r, c in sel
    )
    if any(c is None for _, c in sel):
        return False, detail
    return _monotone([abs(c.frequency_hz - study.f0) for _, c in sel], increasing=False), detail


def _check_finite_cycle_at_v0(claim, studies, method):
    study = studies[claim.setting]
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    want = claim.cycle == "stable"
    ok = all(
        any(bool(c.stable) == want and math.isfinite(c.amplitude) and 0 < c.amplitude < 1.0 for c in cs)
        for cs in found.values()
    )
    return ok, "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())


def _check_stability_agrees(claim, studies, method):
    """Joint: at each speed ratio both methods find the same cycles, ordered by amplitude, of the same stability."""
    study = studies[claim.setting]
    parts, ok = [], True
    for r in claim.speed_ratios:
        p = [c.stable for c in study.cycles(r, "perturbation")]
        e = [c.stable for c in study.cycles(r, "exact")]
        ok &= p == e
        parts.append(f"{r:g}: P {_fmt_cycles(study.cycles(r, 'perturbation'))} / E {_fmt_cycles(study.cycles(r, 'exact'))}")
    return ok, "; ".join(parts)


def _check_frequency_disagreement_grows(claim, studies, method):
    """Joint: |f_P - f_E| / f_E grows strictly along the claim's speed ratios (speed falling)."""
    study = studies[claim.setting]
    diffs, parts = [], []
    for r in claim.speed_ratios:
        p, e = study.cycle(r, "perturbation", claim.cycle), study.cycle(r, "exact", claim.cycle)
        if p is None or e is None:
            return False, f"{r:g}: no {claim.cycle} cycle by {'perturbation' if p is None else 'exact numerics'}"
        d = abs(relative_difference(p.frequency_hz, e.frequency_hz))
        diffs.append(d)
        parts.append(f"{r:g}: {p.frequency_hz:.4g} vs {e.frequency_hz:.4g} Hz ({d:.3g} %)")
    return _monotone(diffs, increasing=True), "; ".join(parts)


def _check_stable_amplitude_decreases_across_settings(claim, studies, method):
    parts, ok = [], True
    for r in claim.speed_ratios:
        amps = []
        for name in claim.settings:
            c = studies[name].cycle(r, method, "stable")
            amps.append(c.amplitude if c else None)
        parts.append(f"{r:g}: " + ", ".join(f"{n} {a:.4g}" if a else f"{n} none" for n, a in zip(claim.settings, amps)))
        ok &= None not in amps and _monotone(amps, increasing=False)
    return ok, "; ".join(parts)


def _check_turning_point_rises_across_settings(claim, studies, method):
    lo, hi = claim.speed_range
    tps = [studies[name].turning_point(method, lo, hi) for name in claim.settings]
    detail = ", ".join(f"{n} {t:.4g}" if t else f"{n} none" for n, t in zip(claim.settings, tps))
    return (None not in tps and _monotone(tps, increasing=True)), detail



def _check_asymptotic_to_perturbation(claim, studies, method):
    """Exact cycles approach the perturbation solution's 1/epsilon law as V -> V0 (Eqs. 46-47).

    Along the claim's speed ratios (ordered toward V0), the relative gaps |A_E / A_P - 1|
    and |(f_E - f0) / (f_P - f0) - 1| both fall strictly: the exact amplitude and frequency
    shift share the perturbation solution's inverse and linear dependence on epsilon.
    """
    study = studies[claim.setting]
    gaps_a, gaps_f, parts = [], [], []
    for r in claim.speed_ratios:
        p, e = study.cycle(r, "perturbation", claim.cycle), study.cycle(r, "exact", claim.cycle)
        if p is None or e is None:
            return False, f"{r:g}: no {claim.cycle} cycle"
        ga = abs(e.amplitude / p.amplitude - 1)
        gf = abs((e.frequency_hz - study.f0) / (p.frequency_hz - study.f0) - 1)
        gaps_a.append(ga)
        gaps_f.append(gf)
        parts.append(f"{r:g}: |A_E/A_P - 1| = {ga:.3g}, frequency-shift gap {gf:.3g}")
    return _monotone(gaps_a, increasing=False) and _monotone(gaps_f, increasing=False), "; ".join(parts)


def _release(study, r, cycle, factor):
    """Peak |theta| ratio (last peak / cycle amplitude) of an exact run from ``factor`` x the cycle's state."""
    import numpy as np

    from ..integration import simulate
    from ..paper_procedure import trial_horizon

    V = study.speed(r)
    tr = simulate(study.model, V, factor * np.asarray(cycle.state, dtype=float), trial_horizon(study.model, V),
                  stop_on=("rest",))
    if tr.at_rest:
        return 0.0
    _, peaks = tr.peaks()
    return float(abs(peaks[-1]) / cycle.amplitude) if len(peaks) else 0.0


def _check_release_around_unstable_cycle(claim, studies, method):
    """Released from the unstable cycle's state scaled by 1.05 the run grows, by 0.95 it decays.

    Exact integration (:func:`shimmylib.integration.simulate`) for the trial horizon of
    :func:`shimmylib.paper_procedure.trial_horizon`: grows = the last peak exceeds twice the
    cycle's amplitude; decays = the gear comes to rest or the last peak is below half of it.
    """
    study = studies[claim.setting]
    ok, parts = True, []
    for r in claim.speed_ratios:
        c = study.cycle(r, "exact", "unstable")
        if c is None:
            return False, f"{r:g}: no unstable cycle"
        above, below = _release(study, r, c, 1.05), _release(study, r, c, 0.95)
        ok &= above > 2.0 and below < 0.5
        parts.append(f"{r:g}: from 1.05x last peak {above:.3g} A, from 0.95x {below:.3g} A")
    return ok, "; ".join(parts)


def _check_release_converges_to_stable_cycle(claim, studies, method):
    """Released below (0.5x) and above (2x) the stable cycle, long integration settles on it (1e-6 relative)."""
    from ..integration import stable_limit_cycle

    study = studies[claim.setting]
    ok, parts = True, []
    for r in claim.speed_ratios:
        c = study.cycle(r, "exact", "stable")
        if c is None:
            return False, f"{r:g}: no stable cycle"
        got = [stable_limit_cycle(study.model, study.speed(r), initial_amplitude=k * c.amplitude) for k in (0.5, 2.0)]
        rel = [abs(g.amplitude / c.amplitude - 1) if g is not None else float("inf") for g in got]
        ok &= all(x <= 1e-6 for x in rel)
        parts.append(f"{r:g}: from 0.5x and 2x: amplitude off by {rel[0]:.2g}, {rel[1]:.2g} (relative)")
    return ok, "; ".join(parts)


def _gap(study, r, stability, quantity="amplitude"):
    p, e = study.cycle(r, "perturbation", stability), study.cycle(r, "exact", stability)
    if p is None or e is None:
        return None
    return relative_difference(_quantity(p, quantity), _quantity(e, quantity))


def _check_gap_in_paper_range(claim, studies, method):
    """"About X %" over a range: every d along it has the stated sign and lies in the paper's own
    range of values (``paper_range``) widened by the about-band at each end."""
    study = studies[claim.setting]
    band = _default_rules().about_band
    lo, hi = claim.paper_range
    lo, hi = lo * (1 - band), hi * (1 + band)
    ds = [(r, _gap(study, r, claim.cycle)) for r in claim.speed_ratios]
    ok = all(d is not None and _rules.sign_ok(claim.direction, d) and lo <= abs(d) <= hi for _, d in ds)
    return ok, f"|d| must lie in [{lo:.3g}, {hi:.3g}] %; " + "; ".join(
        f"{r:g}: {d:+.3g} %" if d is not None else f"{r:g}: none" for r, d in ds)


def _check_unstable_agreement_better(claim, studies, method):
    """Joint: at each speed ratio the unstable cycles agree better (smaller |d|) than the stable ones."""
    study = studies[claim.setting]
    ok, parts = True, []
    for r in claim.speed_ratios:
        du, ds = _gap(study, r, "unstable"), _gap(study, r, "stable")
        if du is None or ds is None:
            return False, f"{r:g}: a cycle is missing"
        ok &= abs(du) < abs(ds)
        parts.append(f"{r:g}: unstable {du:+.3g} %, stable {ds:+.3g} %")
    return ok, "; ".join(parts)


def _check_agreement_within_stated(claim, studies, method):
    """Joint: at the paragraph's speed ratios every |d| (amplitude and frequency) is at most the
    largest difference the same paragraph prints (``paper_value``, per cent)."""
    study = studies[claim.setting]
    ok, parts = True, []
    for r in claim.speed_ratios:
        for q in ("amplitude", "frequency"):
            d = _gap(study, r, claim.cycle, q)
            if d is None:
                return False, f"{r:g}: no {claim.cycle} cycle"
            ok &= abs(d) <= claim.paper_value
            parts.append(f"{r:g} {q}: {d:+.3g} %")
    return ok, "; ".join(parts)


def _exact_branch_end(study, claim):
    lo, hi = claim.speed_range
    b = study.branch("exact", lo, hi)
    end = b.points[-1].speed / study.v0 if b.points else float("nan")
    return b, end


def _check_mode_change_near(claim, studies, method):
    """The exact branch continued from speed_range[0] toward speed_range[1] ends by grazing the
    freeplay band or by the onset of sticking (the change to a stick-slip, relaxation-type
    cycle) within half a unit of the printed "about" value (``paper_value``) of it."""
    from ..orbits import END_GRAZING, END_STICKING

    b, end = _exact_branch_end(studies[claim.setting], claim)
    kind_ok = b.end_reason.startswith((END_GRAZING, END_STICKING))
    tol = _rules.half_unit(claim.paper_value)
    return kind_ok and abs(end - claim.paper_value) <= tol + 1e-9, (
        f"branch ends at V/V0 = {end:.4g} ({b.end_reason}); about {claim.paper_value:g} +- {tol:g}")


def _check_no_mode_change_above(claim, studies, method):
    """The exact branch continued from speed_range[0] down to speed_range[1] (= the printed
    ratio) reaches it without grazing, sticking or failing: no mode change above it."""
    from ..orbits import END_RANGE

    b, end = _exact_branch_end(studies[claim.setting], claim)
    return b.end_reason.startswith(END_RANGE), f"branch ends at V/V0 = {end:.4g} ({b.end_reason})"


_MAP_FOLDS = {}


def _map_folds(claim, studies, method):
    """The turning points V_fold / V0 at each of ``claim.settings``, read off the two-parameter map.

    The settings differ in one nonlinear parameter (Fig. 4: the friction, Fig. 5: the freeplay);
    the fold curve of the map in (V, that parameter) over their range (:mod:`shimmylib.maps`:
    G = 0, dG/dA = 0 continued for the perturbation solution, the augmented shooting system for
    the exact gear), landed on each setting's value, not the one-parameter branches of the other
    claims. None where the map has no fold above V0 at that value.
    """
    from .. import maps

    key = (tuple(claim.settings), method)
    if key in _MAP_FOLDS:
        return _MAP_FOLDS[key]
    models = [studies[n].model for n in claim.settings]
    nls = [m.nonlinear for m in models]
    name = "coulomb_friction" if len({n.coulomb_friction for n in nls}) > 1 else "freeplay"
    values = [getattr(n, name) for n in nls]
    base = models[0]
    lo, hi = min(values), max(values)
    if method == "perturbation":
        curves, _ = maps.perturbation_fold_curves(base, name, lo, hi, stations=values)
    else:
        curves, _ = maps.exact_fold_curves(base, name, lo, hi, stations=values)
    v0 = studies[claim.settings[0]].v0
    out = []
    for v in values:
        speeds = [q.speed / v0 for c in curves for q in c.at(v) if q.speed / v0 > 1.0]
        out.append(min(speeds) if speeds else None)
    _MAP_FOLDS[key] = (name, out)
    return _MAP_FOLDS[key]


def _check_map_turning_point_rises_across_settings(claim, studies, method):
    """Sec. V.C read off the map: the map's turning point rises along ``claim.settings``."""
    name, tps = _map_folds(claim, studies, method)
    detail = f"map in {name}: " + ", ".join(f"{n} {t:.5g}" if t else f"{n} none" for n, t in zip(claim.settings, tps))
    return (None not in tps and _monotone(tps, increasing=True)), detail


def _check_map_no_turning_point_above_v0(claim, studies, method):
    """Sec. V.C read off the map: at the first of ``claim.settings`` (the map spans them all) the
    fold curve has no point above V0, so no cycle survives above V0 (unstable for V/V0 > 1)."""
    name, tps = _map_folds(claim, studies, method)
    detail = f"map in {name}: " + ", ".join(f"{n} {t:.5g}" if t else f"{n} none" for n, t in zip(claim.settings, tps))
    return tps[0] is None, detail


#: The qualitative checks a claim may name (``check = "..."``), each f(claim, studies, method).
CHECKS = {
    "map_turning_point_rises_across_settings": _check_map_turning_point_rises_across_settings,
    "map_no_turning_point_above_v0": _check_map_no_turning_point_above_v0,
    "no_limit_cycle": _check_no_limit_cycle,
    "one_limit_cycle": _check_one_limit_cycle,
    "stable_and_unstable": _check_stable_and_unstable,
    "amplitude_grows_toward_v0": _check_amplitude_grows_toward_v0,
    "amplitude_increases_with_speed": _check_amplitude_increases_with_speed,
    "amplitude_decreases_with_speed": _check_amplitude_decreases_with_speed,
    "frequency_approaches_omega0": _check_frequency_approaches_omega0,
    "asymptotic_to_perturbation": _check_asymptotic_to_perturbation,
    "release_around_unstable_cycle": _check_release_around_unstable_cycle,
    "release_converges_to_stable_cycle": _check_release_converges_to_stable_cycle,
    "gap_in_paper_range": _check_gap_in_paper_range,
    "unstable_agreement_better": _check_unstable_agreement_better,
    "agreement_within_stated": _check_agreement_within_stated,
    "mode_change_near": _check_mode_change_near,
    "no_mode_change_above": _check_no_mode_change_above,
    "finite_cycle_at_v0": _check_finite_cycle_at_v0,
    "stability_agrees": _check_stability_agrees,
    "frequency_disagreement_grows_as_speed_falls": _check_frequency_disagreement_grows,
    "stable_amplitude_decreases_across_settings": _check_stable_amplitude_decreases_across_settings,
    "turning_point_rises_across_settings": _check_turning_point_rises_across_settings,
}
#: Checks that compare the two methods with each other (evaluated once, for both).
_JOINT_CHECKS = {"stability_agrees", "frequency_disagreement_grows_as_speed_falls", "asymptotic_to_perturbation",
                 "gap_in_paper_range", "unstable_agreement_better", "agreement_within_stated"}


JOINT_CHECKS = _JOINT_CHECKS
