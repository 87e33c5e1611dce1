"""The claims file (schema, completeness) and the verdict rules of shimmylib.claims.

Numbers of the paper are never written here: the tests read them from data/claims.toml,
and the completeness test reads them from the paper's own text when it is available.
"""

import dataclasses
import math
import re
from pathlib import Path

import pytest

from shimmylib import claims
from shimmylib.cycles import Branch, LimitCycle, TurningPoint

PAPER = Path(__file__).resolve().parents[2] / "shared" / "paper" / "gordon-perturbation-analysis-of-nonlinear-wheel-shimmy.md"


@pytest.fixture(scope="module")
def C():
    return claims.load_claims()


# ---------------------------------------------------------------------------------------
# schema
# ---------------------------------------------------------------------------------------
def test_file_loads_and_ids_are_unique(C):
    ids = [c.id for c in C]
    assert len(ids) == len(set(ids))
    assert len(C) >= 40


def test_every_claim_has_its_fields(C):
    for c in C:
        assert c.figure in {"Fig. 1", "Fig. 2", "Fig. 3", "Fig. 4", "Fig. 5"}, c.id
        assert c.quote and c.section, c.id
        for name in c.setting_names:
            assert C.settings[name].figure == c.figure, c.id
        if c.kind != "qualitative":
            assert isinstance(c.paper_value, (int, float)), c.id
            if c.quantity == "turning_point":
                assert len(c.speed_range) == 2, c.id
            else:
                assert c.speed_ratio is not None and f"{c.speed_ratio:g}" in c.id, c.id
        else:
            assert c.check in claims.CHECKS and c.methods, c.id
        if c.kind in ("difference", "bound"):
            assert c.unit == "%" and c.direction in ("lower", "higher", "unstated"), c.id
        if c.expected_verdict in ("not_reproduced", "explained"):
            assert c.explanation, c.id


def test_rules_are_stated_once_with_reasons(C):
    """The rules live in the data file with their reasons; the about-band is proportional, no floor."""
    r = C.rules
    assert 0 < r.about_band < 1 and r.ratio_half_unit == 0.005
    for reason in (r.about_reason, r.bound_reason, r.value_reason, r.explained_reason):
        assert len(reason) > 80
    text = claims.CLAIMS_FILE.read_text()
    assert "tolerance" not in [line.split("=")[0].strip() for line in text.splitlines()]  # no per-claim tolerance


def test_within_bound_only_for_bounds_and_explained_names_its_procedure(C):
    for c in C:
        if c.expected_verdict == "within_bound":
            assert c.kind == "bound", c.id
        if c.expected_verdict == "explained":
            assert c.procedure in claims.PROCEDURES and c.explanation, c.id


def test_no_invented_paper_values(C):
    """A qualitative claim carries a paper_value only where its sentence (or paragraph) prints that number."""
    for c in C:
        if c.kind == "qualitative" and c.paper_value is not None:
            assert f"{c.paper_value:g}" in c.quote or c.check == "agreement_within_stated", c.id
    assert not [c for c in C if c.id.startswith("fig3-unstable-amplitude-1")]
    assert "fig1-amplitude-inverse-epsilon" not in {c.id for c in C}


def _write(tmp_path, text):
    p = tmp_path / "claims.toml"
    p.write_text(text)
    return p


_SETTING = """schema_version = 2
[rules.about]
band = 0.1
reason = "r"
[rules.bound]
reason = "r"
[rules.value]
ratio_half_unit = 0.005
reason = "r"
[rules.explained]
reason = "r"
[settings.s]
figure = "Fig. 1"
gear = "appendix_b"
coulomb_friction = "1 lbf*in"
freeplay = "0 rad"
"""
_GOOD = """[[claim]]
id = "a"
figure = "Fig. 1"
section = "V.A"
setting = "s"
quantity = "amplitude"
cycle = "unstable"
speed_ratio = 1.5
kind = "difference"
paper_value = 10.0
unit = "%"
direction = "lower"
quote = "q"
expected_verdict = "reproduced"
"""


def test_a_valid_minimal_file(tmp_path):
    c = claims.load_claims(_write(tmp_path, _SETTING + _GOOD))
    assert c.by_id("a").paper_value == 10.0


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace('kind = "difference"', 'kind = "guess"'), "kind"),
        (lambda s: s + 'tolerance = 1.0\n', "unknown field"),
        (lambda s: s.replace('"reproduced"', '"within_bound"'), "within_bound is only"),
        (lambda s: s.replace('"reproduced"', '"explained"'), "procedure"),
        (lambda s: s + 'procedure = "guess"\n', "unknown procedure"),
        (lambda s: s.replace('setting = "s"', 'setting = "nowhere"'), "unknown setting"),
        (lambda s: s.replace('direction = "lower"', 'direction = "down"'), "direction"),
        (lambda s: s.replace('quote = "q"\n', ''), "quote"),
        (lambda s: s + 'colour = "red"\n', "unknown field"),
        (lambda s: s.replace('"reproduced"', '"not_reproduced"'), "explanation"),
        (lambda s: s.replace('"reproduced"', '"maybe"'), "expected_verdict"),
        (lambda s: s + s, "duplicate"),
    ],
)
def test_schema_violations_are_named(tmp_path, edit, message):
    with pytest.raises(claims.ClaimsFileError, match=message):
        claims.load_claims(_write(tmp_path, _SETTING + edit(_GOOD)))


def test_a_band_outside_0_1_is_refused(tmp_path):
    with pytest.raises(claims.ClaimsFileError, match="band"):
        claims.load_claims(_write(tmp_path, _SETTING.replace("band = 0.1", "band = 0") + _GOOD))


needs_paper = pytest.mark.skipif(not PAPER.is_file(), reason="the paper's text is not beside the repository (CI has it)")


@needs_paper
def test_every_sentence_of_sections_iv_v_is_a_claim_or_says_why_not(C):
    """Completeness, qualitative sentences included: each sentence of Secs. IV-V contains a claim's
    quote (a fragment of at least 15 characters) or starts as a [[not_a_claim]] entry does."""
    from shimmylib.replication import quotes

    sentences = quotes.sentences(PAPER.read_text(), "## IV. Nonlinear Stability Analysis", "## VI. Summary")
    assert len(sentences) > 80
    frags = [quotes.normalise(f) for c in C for f in re.split(r"\.\.\.|\u2026", c.quote)]
    frags = [f for f in frags if len(f) >= 15]
    def starts_as(sentence, entry):
        first = quotes.normalise(re.split(r"\.\.\.", entry.starts)[0])
        return sentence.startswith(first) and quotes.is_verbatim(entry.starts, sentence)

    missing = [s for s in sentences
               if not any(f in quotes.normalise(s) or quotes.normalise(s) in f for f in frags)
               and not any(starts_as(quotes.normalise(s), n) for n in C.not_claims)]
    assert not missing, missing


@needs_paper
def test_quotes_of_claims_and_not_claims_are_verbatim(C):
    from shimmylib.replication import quotes

    paper = quotes.normalise(PAPER.read_text())
    bad = [c.id for c in C if not quotes.is_verbatim(c.quote, paper)]
    bad += [n.starts for n in C.not_claims if not quotes.is_verbatim(n.starts, paper)]
    assert not bad, bad


_ROOT = Path(__file__).resolve().parents[1]


def _attributed_text():
    """README, docstrings and comments of the package, notebooks, data files: where quotes of the paper live."""
    files = [_ROOT / "README.md", *(_ROOT / "shimmylib").rglob("*.py"), *(_ROOT / "notebooks").glob("*.ipynb"),
             *(_ROOT / "data").glob("*.toml")]
    return {p.relative_to(_ROOT).as_posix(): p.read_text(encoding="utf-8") for p in files}


@needs_paper
def test_every_curly_quote_is_verbatim():
    """Text in curly double quotes is the project's mark for the paper's words: each such span is verbatim."""
    import json

    from shimmylib.replication import quotes

    paper = quotes.normalise(PAPER.read_text())
    bad = []
    for name, text in _attributed_text().items():
        if name.endswith(".ipynb"):
            text = "\n".join("".join(c["source"]) for c in json.loads(text)["cells"])
        bad += [(name, q) for q in quotes.curly_quotes(text) if not quotes.is_verbatim(q, paper)]
    assert not bad, bad


def test_the_non_quotes_are_gone():
    """Phrases once attributed to the paper that it does not contain."""
    for name, text in _attributed_text().items():
        for phrase in ("by trial", "only settles on stable cycles"):
            assert phrase not in text, (name, phrase)


def test_the_non_quotes_are_not_in_the_paper():
    from shimmylib.replication import quotes

    if not PAPER.is_file():
        pytest.skip("the paper's text is not beside the repository")
    paper = quotes.normalise(PAPER.read_text())
    assert not quotes.is_verbatim("by trial", paper) and not quotes.is_verbatim("only settles on stable cycles", paper)
    assert quotes.is_verbatim("a variable-step Runge-Kutta algorithm and a time step Δt = 1.0 × 10^-5 s", paper)


@needs_paper
def test_every_number_of_section_v_is_a_claim(C):
    """Completeness: each per cent and Hz figure in the prose of Sec. V is some claim's paper value."""
    text = PAPER.read_text()
    sec5 = text[text.index("V. Numerical Examples") : text.index("VI. Summary")]
    prose = "\n".join(line for line in sec5.splitlines() if "$$" not in line)
    numbers = {float(x) for x in re.findall(r"(\d+(?:\.\d+)?)\s*(?:\\?%|\\,?\s*\\mathrm\{Hz\}|\s*Hz)", prose)}
    values = {float(c.paper_value) for c in C if c.paper_value is not None}
    assert numbers, "no numbers found in Sec. V"
    assert numbers <= values, sorted(numbers - values)
    ratios = {float(x) for x in re.findall(r"V/V_0\s*=\s*(\d\.\d+)", prose)}
    stated = {c.speed_ratio for c in C if c.speed_ratio is not None} | {
        float(c.paper_value) for c in C if c.quantity == "turning_point" and c.unit == "V/V0"
    }
    # "about V/V0 = 0.8 / 1.8" and the range "0.9-1.8" are approximate descriptions, not stated points
    approximate = {r for r in ratios if re.search(rf"about\s*\$?\s*V/V_0\s*=\s*{r}", prose)}
    approximate |= {float(x) for x in re.findall(r"range\s*\$?V/V_0\s*=\s*(\d\.\d+)-", prose)}
    assert ratios - approximate <= stated, sorted(ratios - approximate - stated)


def test_settings_of_figures(C):
    """Each figure's settings exist and the Fig. 4 and Fig. 5 sets have 3 and 4 levels."""
    by_fig = {}
    for s in C.settings.values():
        by_fig.setdefault(s.figure, []).append(s)
    assert {f: len(v) for f, v in by_fig.items()} == {"Fig. 1": 1, "Fig. 2": 1, "Fig. 3": 1, "Fig. 4": 3, "Fig. 5": 4}
    assert claims.paper_setting("", C.settings["fig3"].coulomb_friction, C.settings["fig3"].freeplay) == "fig3"
    s = C.settings["fig4_cf50"]
    assert claims.paper_setting("", s.coulomb_friction, s.freeplay, figure="Fig. 4") == "fig4_cf50"
    assert claims.paper_setting("", "1 lbf*in", "0.3 rad") is None


# ---------------------------------------------------------------------------------------
# verdict rules
# ---------------------------------------------------------------------------------------
def _claim(**kw):
    base = dict(id="t", figure="Fig. 1", section="V", quantity="amplitude", kind="difference", quote="q",
                setting="s", cycle="stable", speed_ratio=1.0, paper_value=10.0, unit="%", direction="lower")
    base.update(kw)
    return claims.Claim(**base)


def _p_for(d, e=2.0):
    """A perturbation value P with 100 (P - E)/E = d."""
    return e * (1 + d / 100)


def test_relative_difference_sign():
    assert claims.relative_difference(0.9, 1.0) == pytest.approx(-10.0)
    assert claims.relative_difference(1.1, 1.0) == pytest.approx(10.0)


@pytest.mark.parametrize(
    "x, direction, d, expected",
    [
        (10.0, "lower", -10.0, "reproduced"),
        (10.0, "lower", -10.99, "reproduced"),   # within 0.1 X
        (10.0, "lower", -9.01, "reproduced"),
        (10.0, "lower", -8.9, "not_reproduced"),  # closer than the paper says: no longer a pass
        (10.0, "lower", -5.0, "not_reproduced"),
        (10.0, "lower", +10.0, "not_reproduced"),  # the stated magnitude, the other sign
        (10.0, "higher", +10.5, "reproduced"),
        (10.0, "unstated", -10.5, "reproduced"),
        (1.1, "unstated", 0.12, "not_reproduced"),  # fig2-amplitude-0.92: no 1-point floor
        (1.1, "unstated", 1.0, "reproduced"),
        (2.2, "higher", -0.64, "not_reproduced"),   # fig2-amplitude-0.2: the sign counts
        (35.0, "lower", -31.6, "reproduced"),
        (35.0, "lower", -31.4, "not_reproduced"),
    ],
)
def test_difference_rules(C, x, direction, d, expected):
    v = claims.verdict(_claim(paper_value=x, direction=direction), _p_for(d), 2.0, rules=C.rules)
    assert v.verdict == expected, v.reason
    assert v.our_value == pytest.approx(d)


@pytest.mark.parametrize(
    "direction, d, expected",
    [
        ("lower", -2.0, "within_bound"),
        ("lower", 2.0, "not_reproduced"),   # the bound's magnitude, the other sign
        ("lower", -2.7, "not_reproduced"),
        ("unstated", 2.0, "within_bound"),
        ("unstated", -2.6001, "not_reproduced"),
        ("higher", 0.1, "within_bound"),
    ],
)
def test_bound_rules(C, direction, d, expected):
    c = _claim(kind="bound", paper_value=2.6, direction=direction)
    assert claims.verdict(c, _p_for(d), 2.0, rules=C.rules).verdict == expected


def test_half_unit_of_the_printed_digit():
    from shimmylib.replication.rules import half_unit

    assert half_unit(12.5) == pytest.approx(0.05)
    assert half_unit(13.91) == pytest.approx(0.005)
    assert half_unit(5.8) == pytest.approx(0.05)
    assert half_unit(1.81) == pytest.approx(0.005)
    assert half_unit(35.0) == pytest.approx(0.5)


def test_value_rules(C):
    c = _claim(kind="value", quantity="frequency", unit="Hz", compare="exact", paper_value=12.0, direction="unstated")
    assert claims.verdict(c, 99.0, 12.05, tolerance=0.06, rules=C.rules).verdict == "reproduced"
    assert claims.verdict(c, 12.0, 12.2, tolerance=0.06, rules=C.rules).verdict == "not_reproduced"
    with pytest.raises(ValueError):
        claims.verdict(c, 12.0, None, tolerance=0.06, rules=C.rules)  # a missing number is a failure
    c = dataclasses.replace(c, compare="perturbation")
    assert claims.verdict(c, 11.95, 0.0, tolerance=0.06, rules=C.rules).verdict == "reproduced"
    assert claims.verdict(c, 11.85, 12.0, tolerance=0.06, rules=C.rules).verdict == "not_reproduced"


def test_qualitative_rules(C):
    c = _claim(kind="qualitative", check="no_limit_cycle", methods=("perturbation", "exact"))
    assert claims.verdict(c, True, True, rules=C.rules).verdict == "reproduced"
    assert claims.verdict(c, True, False, rules=C.rules).verdict == "not_reproduced"
    assert "exact" in claims.verdict(c, True, False, rules=C.rules).reason
    c = dataclasses.replace(c, methods=("perturbation",))
    assert claims.verdict(c, True, None, rules=C.rules).verdict == "reproduced"


def test_missing_values_raise(C):
    with pytest.raises(ValueError):
        claims.verdict(_claim(), None, 1.0, rules=C.rules)
    with pytest.raises(ValueError):
        claims.verdict(_claim(kind="bound", paper_value=2.6), 1.0, None, rules=C.rules)


# ---------------------------------------------------------------------------------------
# evaluation with stand-in solvers (the real ones are exercised by the notebooks)
# ---------------------------------------------------------------------------------------
class _Critical:
    speed = 2.0
    omega = 100.0
    frequency_hz = 100.0 / (2 * math.pi)


def _cycle(ratio, amplitude, stable, method, omega=90.0):
    return LimitCycle(ratio * _Critical.speed, amplitude, omega, stable, method)


def _standin_study(perturbation, exact, branches=None):
    """A Study whose solvers return the given functions' cycles of the speed ratio."""

    def solver(fn):
        return lambda model, speed: fn(speed / _Critical.speed)

    branchers = {}
    for m, tp in (branches or {}).items():
        branchers[m] = lambda model, a, b, tp=tp: Branch([], [TurningPoint(tp * _Critical.speed, 1e-3)], "", _Critical.speed)
    return claims.Study(model=None, critical=_Critical(),
                        solvers={"perturbation": solver(perturbation), "exact": solver(exact)}, branchers=branchers)


def test_evaluate_a_difference_claim(C):
    c = next(c for c in C if c.kind == "difference" and c.direction == "lower" and c.quantity == "amplitude"
             and not c.procedure)
    d = -c.paper_value
    study = _standin_study(lambda r: [_cycle(r, _p_for(d, 1e-3), c.cycle == "stable", "perturbation")],
                           lambda r: [_cycle(r, 1e-3, c.cycle == "stable", "shooting")])
    row = claims.evaluate(c, {c.setting: study})
    assert tuple(row)[: len(claims.SCORECARD_COLUMNS)] == claims.SCORECARD_COLUMNS
    assert row["verdict"] == "reproduced"
    assert row["our_value"] == pytest.approx(d)
    assert row["perturbation_value"] == pytest.approx(_p_for(d, 1e-3))
    row = claims.evaluate(c, {c.setting: study}, compare=False)
    assert row["verdict"] == claims.NOT_COMPARED


def test_evaluate_raises_on_a_missing_cycle_and_a_solver_failure(C):
    c = next(c for c in C if c.kind == "difference" and c.cycle == "stable")
    study = _standin_study(lambda r: [_cycle(r, 1e-3, True, "perturbation")], lambda r: [])
    with pytest.raises(ValueError, match="no exact value"):
        claims.evaluate(c, {c.setting: study})  # a missing cycle is a failure, not a verdict

    def boom(r):
        raise RuntimeError("shooting did not converge")

    with pytest.raises(RuntimeError, match="did not converge"):
        claims.evaluate(c, {c.setting: _standin_study(boom, boom)})  # an exception propagates


def test_evaluate_turning_points(C):
    c = next(c for c in C if c.quantity == "turning_point" and c.kind == "value" and c.compare == "exact")
    study = _standin_study(lambda r: [], lambda r: [], branches={"perturbation": 9.0, "exact": c.paper_value})
    row = claims.evaluate(c, {c.setting: study})
    assert row["verdict"] == "reproduced" and row["exact_value"] == pytest.approx(c.paper_value)


def test_qualitative_checks_with_standins(C):
    friction_like = _standin_study(
        lambda r: [] if r < 1 else [_cycle(r, 1e-3 / (r - 1), False, "perturbation", 100 + (r - 1))],
        lambda r: [] if r < 1 else [_cycle(r, 1.1e-3 / (r - 1), False, "shooting", 100 + 2 * (r - 1))],
    )
    for cid in ("fig1-stable-below-v0", "fig1-unstable-cycle-above-v0", "fig1-amplitude-grows-toward-v0",
                "fig1-frequency-toward-omega0"):
        row = claims.evaluate(C.by_id(cid), {"fig1": friction_like})
        assert row["verdict"] == "reproduced", (cid, row["reason"])
    # a gear with a cycle below V0 fails the "stable below V0" claim
    wrong = _standin_study(lambda r: [_cycle(r, 1e-3, False, "perturbation")], lambda r: [])
    row = claims.evaluate(C.by_id("fig1-stable-below-v0"), {"fig1": wrong})
    assert row["verdict"] == "not_reproduced" and "perturbation" in row["reason"]


def test_select_cycle_pairs_by_amplitude():
    cs = [_cycle(1, 1e-4, True, "x"), _cycle(1, 1e-2, True, "x"), _cycle(1, 1e-3, False, "x")]
    assert claims.select_cycle(cs, "unstable").amplitude == 1e-3
    assert claims.select_cycle(cs, "stable").amplitude == 1e-2
    assert claims.select_cycle(cs, "stable", partner=_cycle(1, 2e-4, True, "p")).amplitude == 1e-4
    assert claims.select_cycle([], "stable") is None


# ---------------------------------------------------------------------------------------
# scorecard file, expected verdicts
# ---------------------------------------------------------------------------------------
def test_scorecard_csv_round_trip(tmp_path, C):
    c = C.claims[0]
    row = {k: "" for k in claims.SCORECARD_COLUMNS}
    row.update(claim_id=c.id, figure=c.figure, verdict="reproduced", our_value=-1.25)
    path = claims.write_scorecard([row], tmp_path / "s.csv")
    assert path.read_text().splitlines()[0] == ",".join(claims.SCORECARD_COLUMNS)
    back = claims.read_scorecard(path)
    assert back[0]["claim_id"] == c.id and float(back[0]["our_value"]) == -1.25
    assert claims.summary(back) == {"reproduced": 1, "explained": 0, "within_bound": 0, "not_reproduced": 0}


def test_expected_verdicts_are_asserted_both_ways():
    rows = [
        {"claim_id": "a", "verdict": "reproduced", "expected_verdict": "reproduced", "reason": ""},
        {"claim_id": "b", "verdict": "not_reproduced", "expected_verdict": "not_reproduced", "reason": ""},
        {"claim_id": "c", "verdict": claims.NOT_COMPARED, "expected_verdict": "reproduced", "reason": ""},
    ]
    claims.assert_expected_verdicts(rows)
    # a recorded disagreement that disappears is a change, and is seen
    rows[1]["verdict"] = "reproduced"
    with pytest.raises(AssertionError, match="b: verdict reproduced, expected not_reproduced"):
        claims.assert_expected_verdicts(rows)
    # a claim without a recorded verdict may not silently become not_reproduced
    with pytest.raises(AssertionError):
        claims.assert_expected_verdicts([{"claim_id": "d", "verdict": "not_reproduced", "expected_verdict": "", "reason": ""}])


def test_table_html_escapes_and_colours():
    html = claims.table_html([{"claim_id": "<x>", "verdict": "reproduced"}])
    assert "&lt;x&gt;" in html and "background" in html


# ---------------------------------------------------------------------------------------
# Table B2: is this the paper's gear? (decided by the printed values, never by the file)
# ---------------------------------------------------------------------------------------
from shimmylib.parameters import APPENDIX_B_FILE, load_gear  # noqa: E402
from shimmylib.replication import table_b2  # noqa: E402


def assert_gear_file_is_table_b2(path):
    """Every parameter of the gear file equals the paper's printed Table B2 to 1e-9 relative."""
    dev = table_b2.deviations(load_gear(path))
    assert set(dev) == set(table_b2.table_b2()), "Table B2 has eight parameters"
    bad = {k: v for k, v in dev.items() if abs(v) > 1e-9}
    assert not bad, f"{path} departs from Table B2: {bad}"


def test_appendix_b_file_is_table_b2():
    assert_gear_file_is_table_b2(APPENDIX_B_FILE)
    assert table_b2.is_paper_gear(load_gear(APPENDIX_B_FILE))


@pytest.mark.parametrize("name", sorted(table_b2.table_b2()))
def test_mutation_a_2_percent_change_fails_the_table_b2_test(tmp_path, name):
    """Mutation: any Table B2 parameter of appendix_b.toml changed by 2 % fails the test above."""
    text = APPENDIX_B_FILE.read_text()
    import tomllib

    value = tomllib.loads(text)["gear"][name]
    number, unit = value.split(" ", 1)
    mutated = text.replace(f'{name} = "{value}"'.replace(" = ", " " * (20 - len(name)) + "= "),
                           f'{name} = "{float(number) * 1.02!r} {unit}"'.replace(" = ", " " * (20 - len(name)) + "= "), 1)
    assert mutated != text
    path = tmp_path / "appendix_b.toml"
    path.write_text(mutated)
    with pytest.raises(AssertionError, match=name):
        assert_gear_file_is_table_b2(path)
    assert not table_b2.is_paper_gear(load_gear(path))
    s = claims.load_claims().settings["fig3"]
    assert claims.paper_setting(str(path), s.coulomb_friction, s.freeplay) is None  # comparisons skipped


def test_the_paper_gear_in_si_units_is_the_paper_gear(si_gear_file):
    assert table_b2.is_paper_gear(load_gear(si_gear_file))
    s = claims.load_claims().settings["fig3"]
    assert claims.paper_setting(str(si_gear_file), s.coulomb_friction, s.freeplay) == "fig3"


def test_other_parameters_compute_ours_and_skip_the_comparison(C):
    """compare=False: a missing cycle is an answer (no raise), the verdict is not_compared."""
    c = next(c for c in C if c.kind == "difference" and c.cycle == "stable")
    study = _standin_study(lambda r: [_cycle(r, 1e-3, True, "perturbation")], lambda r: [])
    row = claims.evaluate(c, {c.setting: study}, compare=False)
    assert row["verdict"] == claims.NOT_COMPARED and row["exact_value"] == ""
    assert row["perturbation_value"] == pytest.approx(1e-3)


# ---------------------------------------------------------------------------------------
# hypotheses (shimmylib.replication.hypotheses)
# ---------------------------------------------------------------------------------------
def test_lead_a_every_printed_ratio_is_a_round_speed(C, V0):
    """Lead (a): each speed ratio of the claims is, to two decimals, V/V0 of a multiple of 10 in/s."""
    from shimmylib.replication.hypotheses import round_speed_ratio

    ratios = {c.speed_ratio for c in C if c.speed_ratio is not None}
    assert len(ratios) >= 10
    for r in ratios:
        rr, vin = round_speed_ratio(r, V0)
        assert round(rr, 2) == pytest.approx(r) and vin % 10 == 0, (r, rr, vin)


def test_frequency_variant_baseline_is_eq41(case_model, V0):
    from shimmylib.multiple_scales import limit_cycles
    from shimmylib.replication.hypotheses import frequency_variant

    m = case_model("both")
    for c in limit_cycles(m, 1.32 * V0):
        assert frequency_variant(m, c.amplitude, c.speed) == pytest.approx(c.frequency_hz, rel=1e-12)
        f2 = frequency_variant(m, c.amplitude, c.speed, over_2a=True)
        assert f2 != pytest.approx(c.frequency_hz, rel=1e-3)  # the variant is a different number


def test_epsilon_in_inches_is_the_same_as_epsilon_one(case_model, V0):
    """The paper's first convention (epsilon = |V - V0| in in/s, V1 = +-1 in/s) gives our frequency: a finding."""
    from shimmylib.multiple_scales import limit_cycles
    from shimmylib.replication.hypotheses import _epsilon_in_per_s_frequency

    m = case_model("both")
    c = limit_cycles(m, 0.92 * V0)[0]
    assert _epsilon_in_per_s_frequency(m, c.speed, c.amplitude) == pytest.approx(c.frequency_hz, rel=1e-12)
