"""Evaluation of the claims and the scorecard (rows, CSV, HTML).

Split out of :mod:`shimmylib.claims` (which re-exports everything).
"""

import csv
import html
import math
from pathlib import Path

from ..parameters import appendix_b, load_gear, nonlinearities_from
from . import rules as _rules
from .checks import _JOINT_CHECKS, CHECKS, _quantity
from .data import NOT_COMPARED, SCORECARD_COLUMNS, VERDICTS, _default_rules, load_claims
from .procedures import PROCEDURES
from .rules import Verdict, relative_difference
from .table_b2 import half_units, is_paper_gear

__all__ = ["verdict", "value_tolerance", "evaluate", "scorecard", "paper_setting", "studies_for_figure",
           "write_scorecard", "read_scorecard", "summary", "expected_verdict_mismatches",
           "assert_expected_verdicts", "table_html", "harmonic_balance_columns", "HARMONIC_BALANCE"]


# ------------------------------------------------------------------------------------------
# The verdict rules (shimmylib.replication.rules), applied to a claim
# ------------------------------------------------------------------------------------------
def verdict(claim, perturbation_value, exact_value, *, tolerance=None, tolerance_parts="", rules=None):
    """The verdict of ``claim`` given our perturbation and exact values (rules of the data file).

    Parameters
    ----------
    claim : Claim
    perturbation_value, exact_value : float or bool
        Numbers in :attr:`Claim.value_unit` for quantitative claims; for a qualitative
        claim, whether its check holds for that method (``None`` if not required).
    tolerance : float
        ``value`` claims: the allowed error (see :func:`value_tolerance`).
    rules : shimmylib.replication.rules.Rules, optional
        Default: those of ``data/claims.toml``.

    Returns
    -------
    Verdict

    Raises
    ------
    ValueError
        A number the rule needs is missing (a failure, never a verdict).
    """
    rules = rules or _default_rules()
    kind, x = claim.kind, claim.paper_value
    if kind == "qualitative":
        failing = [m for m, v in (("perturbation", perturbation_value), ("exact", exact_value))
                   if m in claim.methods and v is not True]
        if failing:
            return Verdict("not_reproduced", "fails", "the check holds", f"does not hold for the {' and '.join(failing)} solution")
        return Verdict("reproduced", "holds", "the check holds", f"holds for the {' and '.join(claim.methods)} solution")
    if kind == "value":
        ours = perturbation_value if claim.compare == "perturbation" else exact_value
        if ours is None or tolerance is None:
            raise ValueError(f"claim {claim.id}: no {claim.compare} value or no tolerance to compare")
        return _rules.value_verdict(x, ours, claim.unit, tolerance, tolerance_parts)
    for m, v in (("perturbation", perturbation_value), ("exact", exact_value)):
        if v is None or not math.isfinite(v):
            raise ValueError(f"claim {claim.id}: no {m} value")
    d = relative_difference(perturbation_value, exact_value)
    if kind == "difference":
        return _rules.difference_verdict(rules, x, claim.direction, d)
    return _rules.bound_verdict(rules, x, claim.direction, d)


# ------------------------------------------------------------------------------------------
# Evaluation and the scorecard
# ------------------------------------------------------------------------------------------
def _point(study, claim, method, speed_ratio=None, procedure=None):
    """Our value of a quantitative claim by ``method`` (or by a reconstruction ``procedure``)."""
    if procedure is not None:
        return procedure.value(study, claim, claim.speed_ratio if speed_ratio is None else speed_ratio)
    if claim.quantity == "turning_point":
        lo, hi = claim.speed_range
        return study.turning_point(method, lo, hi)
    r = claim.speed_ratio if speed_ratio is None else speed_ratio
    return _quantity(study.cycle(r, method, claim.cycle), claim.quantity)


def value_tolerance(claim, study, rules, procedure=None):
    """The allowed error of a point-value claim, and its parts in words (rules.value of the data file).

    (i) half a unit of the paper's last printed digit; (ii) for a value at a printed speed
    ratio, the largest change of our value over ``r +- rules.ratio_half_unit``; (iii) the sum
    over the Table B2 parameters of the change of our value when each moves by half a unit
    of its last printed digit (one-sided). For turning points (iii) is computed with the
    perturbation branch for both methods (8 exact continuations would take minutes).
    Cached in ``study.extra`` (by claim and procedure).
    """
    key = ("value_tolerance", claim.id, procedure.name if procedure is not None else "")
    if key not in study.extra:
        study.extra[key] = _value_tolerance(claim, study, rules, procedure)
    return study.extra[key]


def _near_point(study, claim, method, speed_ratio=None, procedure=None, seed=None):
    """:func:`_point` at a neighbouring speed ratio or gear (parts (ii) and (iii) of the allowed
    error). An exact cycle there is the claim's own cycle ``seed`` continued by Newton shooting
    (:func:`shimmylib.cache.continued_cycle`: the section-map scans of a full
    :func:`~shimmylib.orbits.limit_cycles` would find the same cycle again, at 100 times the
    cost), where it converges to a cycle of the seed's stability; else, and for everything
    else, :func:`_point`."""
    if seed is not None:
        from .. import cache

        r = claim.speed_ratio if speed_ratio is None else speed_ratio
        cycle = cache.continued_cycle(study.model, study.speed(r), seed)
        if cycle is not None and cycle.stable == seed.stable:
            return _quantity(cycle, claim.quantity)
    return _point(study, claim, method, speed_ratio, procedure)


def _value_tolerance(claim, study, rules, procedure):
    method = claim.compare
    x0 = _point(study, claim, method, procedure=procedure)
    if x0 is None:
        raise ValueError(f"claim {claim.id}: no {method} value")
    seed = None  # the claim's exact cycle, continued to the neighbours (real gears only, not stand-in solvers)
    if (method == "exact" and procedure is None and claim.quantity != "turning_point" and study.model is not None
            and not study.solvers):
        seed = study.cycle(claim.speed_ratio, "exact", claim.cycle)
    printed = _rules.half_unit(claim.paper_value)
    speed = 0.0
    if claim.quantity != "turning_point":
        h = rules.ratio_half_unit
        speed = max(abs(_near_point(study, claim, method, claim.speed_ratio + s * h, procedure, seed) - x0)
                    for s in (-1, 1))
    b2_method = "perturbation" if claim.quantity == "turning_point" else method
    base = x0 if b2_method == method else _point(study, claim, b2_method)
    b2 = sum(abs(_near_point(study.variant(name, dh), claim, b2_method, procedure=procedure,
                             seed=seed if b2_method == method else None) - base)
             for name, dh in half_units().items())
    parts = f"printed {printed:.3g} + speed-ratio rounding {speed:.3g} + Table B2 rounding {b2:.3g}"
    return printed + speed + b2, parts


#: The third method of the scorecard (issue 11): first-harmonic balance at the true speed.
HARMONIC_BALANCE = "harmonic-balance"


def harmonic_balance_columns(claim, study, exact_value):
    """The scorecard's harmonic-balance columns of an amplitude, frequency or turning-point claim.

    ``harmonic_balance_value``: the claim's quantity by harmonic balance (the cycle of the
    claim's stability nearest the exact cycle, :meth:`Study.cycle`; the turning point of the
    branch over the claim's speed range); ``harmonic_balance_gap``: its relative gap to the
    exact value, (HB - exact) / exact. Empty where the claim has no such quantity, where
    harmonic balance or the exact numerics have no value, and for stand-in studies without a
    gear or a harmonic-balance solver. The verdict does not use these columns.
    """
    out = {"harmonic_balance_value": "", "harmonic_balance_gap": ""}
    if claim.quantity not in ("amplitude", "frequency", "turning_point"):
        return out
    if study.model is None and HARMONIC_BALANCE not in study.solvers and HARMONIC_BALANCE not in study.branchers:
        return out
    h = _point(study, claim, HARMONIC_BALANCE)
    if h is None:
        return out
    out["harmonic_balance_value"] = h
    if exact_value not in (None, "") and exact_value != 0:
        out["harmonic_balance_gap"] = (h - exact_value) / exact_value
    return out


def _quantitative(claim, study, rules):
    """(row values, Verdict) of a difference, bound or value claim."""
    p = _point(study, claim, "perturbation")
    e = _point(study, claim, "exact")
    out = {"perturbation_value": "" if p is None else p, "exact_value": "" if e is None else e}
    tol = parts = None
    if claim.kind == "value":
        tol, parts = value_tolerance(claim, study, rules)
    v = verdict(claim, p, e, tolerance=tol, tolerance_parts=parts, rules=rules)
    if v.verdict == "not_reproduced" and claim.procedure:
        proc = PROCEDURES[claim.procedure]
        x = _point(study, claim, None, procedure=proc)
        pp, ee = (p, x) if proc.replaces == "exact" else (x, e)
        if claim.kind == "value":
            tol, parts = value_tolerance(claim, study, rules, procedure=proc)
        w = verdict(claim, pp, ee, tolerance=tol, tolerance_parts=parts, rules=rules)
        out.update(procedure=claim.procedure, procedure_value=x)
        if w.holds:
            v = Verdict("explained", w.our_value, w.allowed,
                        f"{v.reason}; by the paper's procedure reconstructed ({proc.description}): {w.reason}")
        else:
            v = Verdict(v.verdict, v.our_value, v.allowed, f"{v.reason}; the reconstruction ({proc.name}) does not "
                        f"reproduce it either: {w.reason}")
    return out, v


def evaluate(claim, studies, compare=True):
    """One scorecard row for ``claim``.

    Parameters
    ----------
    claim : Claim
    studies : dict
        :class:`Study` by setting name (every setting the claim names).
    compare : bool
        False when the studies were not run with the paper's parameters: our values are
        computed, the comparison with the paper is skipped (verdict ``"not_compared"``).

    Returns
    -------
    dict
        Keys :data:`SCORECARD_COLUMNS`.

    Raises
    ------
    Exception
        Whatever a solver raises: an exception is a failure, never a verdict.
    """
    rules = _default_rules()
    row = {k: "" for k in SCORECARD_COLUMNS}
    row.update(
        claim_id=claim.id,
        figure=claim.figure,
        quantity=claim.quantity,
        speed_ratio=claim.speed_ratio if claim.speed_ratio is not None else "",
        paper_value=claim.paper_value if claim.paper_value is not None else claim.quote,
        unit=claim.unit,
        value_unit=claim.value_unit,
        kind=claim.kind,
        direction=claim.direction if claim.kind in ("difference", "bound") else "",
        expected_verdict=claim.expected_verdict,
        explanation=claim.explanation,
    )
    if claim.kind == "qualitative":
        fn = CHECKS[claim.check]
        if claim.check in _JOINT_CHECKS:
            holds, detail = fn(claim, studies, None)
            results = {m: (holds, detail) for m in claim.methods}
        else:
            results = {m: fn(claim, studies, m) for m in claim.methods}
        p = results.get("perturbation", (None, ""))
        e = results.get("exact", (None, ""))
        v = verdict(claim, p[0], e[0], rules=rules)
        row.update(perturbation_value="" if p[0] is None else ("holds" if p[0] else "fails"),
                   exact_value="" if e[0] is None else ("holds" if e[0] else "fails"))
        details = [f"{m}: {d}" for m, (_, d) in results.items() if d]
        if claim.check in _JOINT_CHECKS:
            details = details[:1]
        reason = v.reason + (" [" + " | ".join(details) + "]" if details else "")
    elif not compare:  # other parameters: our values only (a cycle may not exist there: that is an answer)
        st = studies[claim.setting]
        p, e = _point(st, claim, "perturbation"), _point(st, claim, "exact")
        row.update(perturbation_value="" if p is None else p, exact_value="" if e is None else e)
        row.update(harmonic_balance_columns(claim, st, e))
        v = Verdict(NOT_COMPARED, "", "", "")
        reason = ""
    else:
        values, v = _quantitative(claim, studies[claim.setting], rules)
        row.update(values)
        row.update(harmonic_balance_columns(claim, studies[claim.setting], values["exact_value"]))
        reason = v.reason
    row.update(verdict=v.verdict if compare else NOT_COMPARED, our_value="" if v.our_value is None else v.our_value,
               allowed=v.allowed)
    row["reason"] = reason if compare else "computed with parameters other than the paper's"
    return row


def scorecard(claims, studies, compare=True):
    """Scorecard rows (dicts with :data:`SCORECARD_COLUMNS`) for ``claims``, in order."""
    return [evaluate(c, studies, compare=compare) for c in claims]


def paper_setting(gear_file="", coulomb_friction="0 lbf*in", freeplay="0 rad", claims=None, figure=None, gear=None):
    """The name of the claims file's setting these parameters are, or None.

    The gear (``gear``, or loaded from ``gear_file``, "" for ``data/appendix_b.toml``) must
    be the paper's: every parameter equal to the printed Table B2 value
    (:func:`shimmylib.replication.table_b2.is_paper_gear`), whichever file it came from.
    With ``figure`` (``"Fig. 4"``), only that figure's settings are considered. Friction
    and freeplay are compared as SI values (to 1e-9 relative), so ``"11.298 N*m"`` is not
    ``"100 lbf*in"`` (11.2985 N*m) but ``"100.0 lbf*in"`` is.
    """
    claims = claims or load_claims()
    if gear is None:
        gear = load_gear(gear_file) if gear_file else appendix_b()
    nl = nonlinearities_from(coulomb_friction, freeplay)

    def close(a, b):
        return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300)

    for name, s in claims.settings.items():
        if figure is not None and s.figure != figure:
            continue
        snl = s.nonlinearities()
        same_gear = is_paper_gear(gear) if s.gear == "table_b2" else gear == s.gear_parameters()
        if same_gear and close(nl.coulomb_friction, snl.coulomb_friction) and close(nl.freeplay, snl.freeplay):
            return name
    return None


def studies_for_figure(figure, gear_file, nonlinear_terms, claims=None):
    """Studies of several friction/freeplay levels of one figure (Figs. 4, 5), named as the claims file does.

    Parameters
    ----------
    figure : str
        ``"Fig. 4"`` or ``"Fig. 5"``.
    gear_file : str
        A gear TOML file, "" for Appendix B.
    nonlinear_terms : sequence of (coulomb_friction, freeplay)
        Pint strings, one pair per level.

    Returns
    -------
    studies : dict
        :class:`Study` by setting name (the claims file's name where the level is the
        paper's, else ``"Ccf = .., theta_fp = .."``), in the order given.
    labels : dict
        A label for the figure legend, by the same names.
    paper_parameters : bool
        True if the levels are exactly the paper's levels of ``figure``.
    """
    claims = claims or load_claims()
    studies, labels = {}, {}
    for cf, fp in nonlinear_terms:
        name = paper_setting(gear_file, cf, fp, claims=claims, figure=figure) or f"Ccf = {cf}, theta_fp = {fp}"
        from .study import Study

        studies[name] = Study.from_parameters(gear_file, cf, fp)
        labels[name] = f"Ccf = {cf}, theta_fp = {fp}"
    wanted = {n for n, s in claims.settings.items() if s.figure == figure}
    return studies, labels, set(studies) == wanted


def write_scorecard(rows, path):
    """Write scorecard rows as CSV with :data:`SCORECARD_COLUMNS` (the header first)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=SCORECARD_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k, "")) for k in SCORECARD_COLUMNS})
    return path


def _csv_value(x):
    if isinstance(x, float):
        return repr(x)
    return x


def read_scorecard(path):
    """The rows of a scorecard CSV (values as strings)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def summary(rows):
    """Counts of each verdict among ``rows`` (every one of :data:`VERDICTS`, and others seen)."""
    counts = {v: 0 for v in VERDICTS}
    for r in rows:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    return counts


def expected_verdict_mismatches(rows):
    """Rows whose computed verdict differs from the claim's recorded ``expected_verdict``.

    Every claim records the verdict this project found (with an explanation unless
    reproduced or within bound); rows not compared with the paper are skipped. The
    notebooks assert values (:mod:`shimmylib.replication.assertions`); this is the
    scorecard's own consistency check.
    """
    bad = []
    for r in rows:
        if r["verdict"] == NOT_COMPARED:
            continue
        expected = r.get("expected_verdict") or ""
        if expected and r["verdict"] != expected:
            bad.append(r)
        elif not expected and r["verdict"] == "not_reproduced":
            bad.append(r)
    return bad


def assert_expected_verdicts(rows):
    """Raise AssertionError listing every row whose verdict is not the recorded one.

    This is how the notebooks assert the claims: a reproduced claim must stay reproduced,
    and a claim recorded ``not_reproduced`` must stay exactly that (the disagreement is
    asserted), so any change to a verdict is seen.
    """
    bad = expected_verdict_mismatches(rows)
    if bad:
        lines = [
            f"{r['claim_id']}: verdict {r['verdict']}, expected {r.get('expected_verdict') or 'not not_reproduced'} ({r['reason']})"
            for r in bad
        ]
        raise AssertionError(f"{len(bad)} claim(s) changed verdict:\n" + "\n".join(lines))


def _fmt(x):
    if isinstance(x, float):
        return f"{x:.5g}"
    if isinstance(x, str):
        try:
            return f"{float(x):.5g}" if x.strip() and x.strip()[0] in "+-.0123456789" else x
        except ValueError:
            return x
    return str(x)


def table_html(rows, columns=SCORECARD_COLUMNS[:10] + ("reason",)):
    """An HTML table of scorecard rows (numbers to 5 significant digits), verdicts coloured."""
    colours = {"reproduced": "#d4f4d4", "explained": "#d8e8ff", "within_bound": "#fff2c2", "not_reproduced": "#f8d0d0"}
    out = ['<table class="scorecard">', "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "</tr>"]
    for r in rows:
        style = colours.get(r.get("verdict"), "")
        cells = []
        for c in columns:
            v = html.escape(_fmt(r.get(c, "")))
            cells.append(f'<td style="background:{style}">{v}</td>' if c == "verdict" and style else f"<td>{v}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)
