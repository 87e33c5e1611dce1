"""The figures: stable solid, unstable dashed, both methods, PNG and SVG, CSV of the curves."""

import csv

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from shimmylib import figures  # noqa: E402
from shimmylib.cycles import Branch, LimitCycle, TurningPoint  # noqa: E402
from shimmylib.errors import ShimmyInputError  # noqa: E402

V0 = 5.0


def _c(ratio, amplitude, stable, method="perturbation", hz=10.0):
    return LimitCycle(ratio * V0, amplitude, 2 * 3.141592653589793 * hz, stable, method)


@pytest.fixture
def fold():
    """A branch that folds: stable going up in speed, unstable coming back."""
    up = [_c(r, 1e-4 * (1 + r), True) for r in (0.5, 1.0, 1.5)]
    down = [_c(r, 1e-3 / r, False) for r in (1.6, 1.3, 1.05)]
    return Branch(up + down, [TurningPoint(1.6 * V0, 3e-4)], "range", V0)


def test_branch_segments_join_at_the_change_of_stability(fold):
    segs = figures.stability_segments(fold)
    assert [s for s, _ in segs] == [True, False]
    assert segs[0][1][-1] is segs[1][1][0]  # continuous through the fold
    assert len(segs[0][1]) == 4 and len(segs[1][1]) == 3


def test_lists_are_grouped_by_stability_and_sorted_by_speed():
    cs = [_c(1.3, 1e-3, False), _c(0.5, 1e-4, True), _c(1.1, 2e-3, False), _c(0.2, 1e-4, True)]
    segs = figures.stability_segments(cs)
    assert [s for s, _ in segs] == [True, False]
    assert [p.speed for p in segs[1][1]] == sorted(p.speed for p in segs[1][1])


def test_limit_cycle_figure_styles_and_files(tmp_path, fold):
    exact = [_c(r, 1.2e-4 * (1 + r), True, "shooting") for r in (0.5, 1.0)] + [_c(1.3, 9e-4, False, "shooting")]
    fig = figures.limit_cycle_figure(fold, exact, V0, title="t", f0=17.0, marks=(0.92,))
    ax_a, ax_f = fig.axes
    styles = {(line.get_color(), line.get_linestyle()) for line in ax_a.lines if len(line.get_xdata()) > 1}
    pert, ex = figures.METHOD_STYLE["perturbation"]["color"], figures.METHOD_STYLE["exact"]["color"]
    assert {(pert, "-"), (pert, "--"), (ex, "-")} <= styles
    assert ax_a.get_yscale() == "log"
    assert "V/V_0" in ax_f.get_xlabel() and "Hz" in ax_f.get_ylabel()
    written = figures.save_figure(fig, tmp_path / "fig3")
    assert [p.suffix for p in written] == [".png", ".svg"]
    assert all(p.stat().st_size > 1000 for p in written)
    assert (tmp_path / "fig3.svg").read_text().lstrip().startswith("<?xml")


def test_variation_figure_and_empty_curves(tmp_path, fold):
    fig = figures.variation_figure([("a", fold, None), ("b", [], [_c(0.5, 1e-4, True)])], V0, frequency_panel=False)
    assert len(fig.axes) == 1
    figures.save_figure(fig, tmp_path / "v.png")
    assert (tmp_path / "v.png").exists() and (tmp_path / "v.svg").exists()


def test_curves_csv(tmp_path, fold):
    path = figures.write_curves_csv(tmp_path / "d.csv", [("fig", "perturbation", fold), ("x", "exact", None)], V0)
    rows = list(csv.DictReader(path.open()))
    assert tuple(rows[0]) == figures.CURVE_COLUMNS
    assert len(rows) == len(fold.points)
    assert float(rows[0]["speed_ratio"]) == pytest.approx(0.5)


# ---- issue 12: the model's range, another gear, a gear without V0 ----------------------
def _bands(ax):
    return [p for p in ax.patches if p.get_gid() == figures.MODEL_RANGE_GID]


def test_amplitudes_past_ten_degrees_are_shaded_outside_the_model(fold):
    from shimmylib.api import MODEL_ANGLE_LIMIT

    big = Branch([_c(r, a, False) for r, a in ((1.001, 0.6), (1.01, 0.06), (1.1, 6e-3))], [], "range", V0)
    fig = figures.limit_cycle_figure(big, None, V0)
    (band,) = _bands(fig.axes[0])
    y = band.get_path().transformed(band.get_patch_transform()).vertices[:, 1]
    assert min(y) == pytest.approx(MODEL_ANGLE_LIMIT) and max(y) > 0.6
    assert any("outside the model's range" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert _bands(figures.limit_cycle_figure(fold, None, V0).axes[0]) == []  # all within 10 degrees: no band
    assert _bands(figures.limit_cycle_figure(fold, None, V0, marks=(0.92,)).axes[0]) == []  # a mark is no curve
    assert _bands(figures.variation_figure([("a", big, None)], V0).axes[0])


def test_another_gear_gets_no_paper_names_or_marks(fold):
    fig = figures.limit_cycle_figure(fold, None, V0, marks=(0.92, 1.32), paper_gear=True, frequency_panel=False)
    assert sum(1 for line in fig.axes[0].lines if list(line.get_xdata()) == [0.92, 0.92]) == 1
    fig = figures.limit_cycle_figure(fold, None, V0, marks=(0.92, 1.32), paper_gear=False, frequency_panel=False,
                                     title=figures.figure_title("amplitude vs speed", paper_figure="Fig. 3",
                                                                paper_gear=False, gear_name="nose_gear.toml"))
    assert not any(list(line.get_xdata()) == [0.92, 0.92] for line in fig.axes[0].lines)
    assert fig.axes[0].get_title() == "nose_gear.toml (not the paper's gear): amplitude vs speed"
    assert figures.figure_title("amplitude vs speed", paper_figure="Fig. 3") == "Fig. 3: amplitude vs speed"
    with pytest.raises(ShimmyInputError, match="names a figure of the paper"):
        figures.limit_cycle_figure(fold, None, V0, title="Fig. 3: limit-cycle amplitude", paper_gear=False)
    with pytest.raises(ShimmyInputError, match="names a figure of the paper"):
        figures.variation_figure([("a", fold, None)], V0, title="Figure 4", paper_gear=False)


def test_a_gear_without_v0_is_drawn_at_absolute_speeds(tmp_path, fold):
    fig = figures.limit_cycle_figure(fold, None, None)
    ax_a, ax_f = fig.axes
    assert "m/s" in ax_f.get_xlabel() and "V_0" not in ax_f.get_xlabel()
    xs = [x for line in ax_a.lines for x in line.get_xdata()]
    assert max(xs) == pytest.approx(1.6 * V0)  # speeds, not ratios
    assert not any(list(line.get_xdata()) == [1.0, 1.0] for line in ax_a.lines)  # no V/V0 = 1 line
    path = figures.write_curves_csv(tmp_path / "d.csv", [("b", "exact", fold)], None)
    rows = list(csv.DictReader(path.open()))
    assert rows[0]["speed_ratio"] == "" and float(rows[0]["speed_m_s"]) == pytest.approx(0.5 * V0)
    assert rows[0]["in_model_range"] == "True"


def test_limit_cycle_figure_draws_an_optional_harmonic_balance_line(fold):
    """A third method: the harmonic-balance branch in its own colour, stable solid and unstable dashed,
    labelled; without it the figure has no line of that colour."""
    hb = Branch([_c(r, 1.1e-4 * (1 + r), True, "harmonic-balance") for r in (0.5, 1.0, 1.5)]
                + [_c(r, 1.1e-3 / r, False, "harmonic-balance") for r in (1.55, 1.2)],
                [TurningPoint(1.55 * V0, 3e-4)], "range", V0)
    color = figures.METHOD_STYLE["harmonic-balance"]["color"]
    assert color not in {figures.METHOD_STYLE[m]["color"] for m in ("perturbation", "exact")}
    fig = figures.limit_cycle_figure(fold, None, V0, harmonic_balance=hb)
    ax_a, ax_f = fig.axes
    ours = [line for line in ax_a.lines if line.get_color() == color]
    assert {line.get_linestyle() for line in ours} == {"-", "--"}
    xs = sorted(x for line in ours for x in line.get_xdata())
    assert xs[0] == pytest.approx(0.5) and xs[-1] == pytest.approx(1.55)
    assert any(line.get_color() == color for line in ax_f.lines)  # the frequency panel too
    assert any("harmonic balance" in t.get_text() for t in ax_a.get_legend().get_texts())
    plain = figures.limit_cycle_figure(fold, None, V0)
    assert not any(line.get_color() == color for line in plain.axes[0].lines)


def test_variation_figure_draws_every_branch_of_a_tuple():
    """An exact solution given as several branches (api.exact_branches) is drawn branch by branch,
    in the setting's colour, labelled once."""
    import matplotlib

    matplotlib.use("Agg")
    from shimmylib.cycles import Branch, LimitCycle

    def branch(speeds, amp):
        return Branch(points=[LimitCycle(speed=v, amplitude=amp, omega=60.0, stable=True, method="shooting")
                              for v in speeds], reference_speed=5.0)

    two = (branch([4.0, 5.0], 1e-3), branch([6.0, 7.0], 2e-3))
    fig = figures.variation_figure([("level", None, two)], 5.0, frequency_panel=False)
    lines = [ln for ln in fig.axes[0].get_lines()  # the curves (not the vertical V = V0 mark)
             if len(ln.get_xdata()) == 2 and ln.get_xdata()[0] != ln.get_xdata()[1]]
    assert sorted(tuple(ln.get_xdata()) for ln in lines) == [(0.8, 1.0), (1.2, 1.4)]
    assert len({ln.get_color() for ln in lines}) == 1
    labels = [ln.get_label() for ln in lines if not ln.get_label().startswith("_")]
    assert labels == ["level, exact"]


def test_design_figure_draws_the_folds_and_the_answers():
    import math

    values = {"perturbation": [10.0, 100.0, 1000.0], "shooting": [10.0, 1000.0]}
    folds = {"perturbation": [[1.80, 1.06], [1.81, 1.1], []], "shooting": [[1.69, 1.06], []]}
    amps = {"perturbation": [0.3, 0.1, 3e-4], "shooting": [0.33, math.nan]}
    fig = figures.design_figure(values, folds, amps, {"perturbation": 500.0, "shooting": 400.0}, 2.0, title="t")
    ax_v, ax_a = fig.axes
    assert ax_v.get_xscale() == "log" and ax_a.get_yscale() == "log" and ax_v.get_title() == "t"
    xs = sorted(x for line in ax_v.get_lines() for x in line.get_xdata() if line.get_marker() in (".", "o"))
    assert xs == [10.0, 10.0, 10.0, 10.0, 100.0, 100.0]  # two folds at each value that has them
    assert {line.get_xdata()[0] for line in ax_v.get_lines() if line.get_linestyle() == "--"} == {500.0, 400.0}
