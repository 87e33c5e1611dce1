"""The paper's figures: limit-cycle amplitude theta against V/V0, with a frequency panel.

Figs. 1-5 of Gordon (2002) plot the limit-cycle amplitude (peak torsional angle theta,
rad) against the ground-speed ratio V/V0. Here each figure shows the perturbation
solution and the exact numerics together, stable cycles solid and unstable ones dashed,
and a second panel with the frequency (Hz) of the same cycles, which the paper gives in
its text. The amplitude axis is logarithmic by default, because the amplitudes of one
figure span several decades (Fig. 3: 1e-4 rad stable, 1e-2 rad unstable near V0).

Any gear (issue 12): with ``v0=None`` (a gear without a destabilizing critical speed) the
speed axis is the ground speed in m/s; with ``paper_gear=False`` the paper's figure names and
marks are refused or left out (:func:`figure_title`); amplitudes past
:data:`shimmylib.api.MODEL_ANGLE_LIMIT` lie in a shaded band marked outside the model's range.

Matplotlib runs with the Agg backend (no display needed); figures are saved as PNG and
SVG by :func:`save_figure`.
"""

import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib

if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .api import MODEL_ANGLE_LIMIT, in_model_range  # noqa: E402
from .cycles import Branch  # noqa: E402
from .errors import ShimmyInputError  # noqa: E402

__all__ = [
    "Curve",
    "stability_segments",
    "plot_curve",
    "limit_cycle_figure",
    "variation_figure",
    "design_figure",
    "save_figure",
    "METHOD_STYLE",
    "CURVE_COLUMNS",
    "write_curves_csv",
    "figure_title",
    "MODEL_RANGE_GID",
]

#: ``gid`` of the shaded band of amplitudes outside the model's range (for tests and SVG readers).
MODEL_RANGE_GID = "outside-model-range"

_PAPER_NAME = re.compile(r"^\s*(Fig(ure)?\.?\s*\d)", re.IGNORECASE)


def figure_title(description, *, paper_figure=None, paper_gear=True, gear_name=None):
    """A figure title that names the paper's figure only for the paper's gear.

    Parameters
    ----------
    description : str
        What the figure shows, e.g. ``"limit-cycle amplitude vs taxi speed, Ccf = 10 N*m"``.
    paper_figure : str, optional
        The paper's figure it reproduces (``"Fig. 3"``), named only when ``paper_gear``.
    paper_gear : bool
        Whether the gear is the paper's (Appendix B).
    gear_name : str, optional
        How to name another gear (e.g. its file name); default ``"this gear"``.
    """
    if paper_gear:
        return f"{paper_figure}: {description}" if paper_figure else description
    return f"{gear_name or 'this gear'} (not the paper's gear): {description}"


def _check_title(title, paper_gear):
    if not paper_gear and title and _PAPER_NAME.match(title):
        raise ShimmyInputError(
            f"title: got {title!r}, which names a figure of the paper, but the gear is not the paper's; use figure_title"
        )

#: Colour and marker of each method: the perturbation solution and the exact numerics.
METHOD_STYLE = {
    "perturbation": {"color": "tab:blue", "marker": None, "linewidth": 1.8},
    "exact": {"color": "tab:red", "marker": ".", "linewidth": 1.0},
    "harmonic-balance": {"color": "tab:green", "marker": None, "linewidth": 1.2},
}


@dataclass
class Curve:
    """Limit cycles to draw as one curve.

    Attributes
    ----------
    cycles : Branch or list of LimitCycle
        A :class:`~shimmylib.cycles.Branch` is drawn in its own order (through its turning
        points); a plain list is grouped by stability and each group sorted by speed.
    label : str
    color : str
    marker : str or None
    linewidth : float
    connect : bool
        Join the points with a line (a branch); False draws isolated cycles as markers only
        (filled stable, open unstable), e.g. cycles found by shooting at speeds that
        continuation does not reach, which need not lie on one branch.
    """

    cycles: object
    label: str
    color: str = "tab:blue"
    marker: str = None
    linewidth: float = 1.5
    connect: bool = True


def stability_segments(cycles):
    """Split limit cycles into runs of equal stability, for solid and dashed lines.

    Parameters
    ----------
    cycles : Branch or list of LimitCycle
        A Branch keeps its order, and adjacent runs share their end point so that the
        curve is continuous through a change of stability (a turning point). A list is
        grouped into its stable and its unstable cycles, each sorted by speed.

    Returns
    -------
    list of (bool, list of LimitCycle)
        ``(stable, points)`` for each run.
    """
    if isinstance(cycles, Branch):
        points = list(cycles.points)
        segments = []
        for p in points:
            if segments and bool(segments[-1][0]) == bool(p.stable):
                segments[-1][1].append(p)
            else:
                if segments:
                    segments[-1][1].append(p)  # join the runs at the change of stability
                segments.append((bool(p.stable), [p]))
        return segments
    points = list(cycles)
    out = []
    for stable in (True, False):
        group = sorted((p for p in points if bool(p.stable) == stable), key=lambda p: p.speed)
        if group:
            out.append((stable, group))
    return out


def _x(speeds, v0):
    """The horizontal coordinate: V/V0, or V in m/s for a gear without V0 (``v0=None``)."""
    speeds = np.asarray(speeds, dtype=float)
    return speeds if v0 is None else speeds / v0


def plot_curve(curve, v0, ax_amplitude, ax_frequency=None):
    """Draw one :class:`Curve` on the amplitude (and frequency) axes; stable solid, unstable dashed.

    ``v0=None``: the horizontal axis is the ground speed in m/s.
    """
    labelled = False
    for stable, pts in stability_segments(curve.cycles):
        if not pts:
            continue
        r = _x([p.speed for p in pts], v0)
        a = np.array([p.amplitude for p in pts])
        f = np.array([p.frequency_hz for p in pts])
        style = dict(
            color=curve.color,
            linestyle=("-" if stable else "--") if curve.connect else "none",
            marker=curve.marker if curve.connect else "o",
            markersize=3 if curve.connect else 4,
            fillstyle="full" if (stable or curve.connect) else "none",
            linewidth=curve.linewidth,
        )
        label = None if (labelled or not curve.label) else curve.label
        labelled = True
        ax_amplitude.plot(r, a, label=label, **style)
        if ax_frequency is not None:
            ax_frequency.plot(r, f, **style)


def _mark_model_range(ax_a, ax_f=None):
    """Shade the amplitudes past MODEL_ANGLE_LIMIT when a curve reaches them (outside the model's range)."""
    curves = [line for line in ax_a.lines if line.get_transform() == ax_a.transData and len(line.get_ydata())]
    top = max((np.nanmax(np.asarray(line.get_ydata(), float)) for line in curves), default=0.0)
    if in_model_range(top):
        return None
    band = ax_a.axhspan(MODEL_ANGLE_LIMIT, top * 1.5, color="0.88", zorder=0, gid=MODEL_RANGE_GID,
                        label=f"outside the model's range (> {np.degrees(MODEL_ANGLE_LIMIT):g} deg; small angles, App. A)")
    if ax_f is not None:  # the frequency of those cycles: hatched where the amplitude is past the limit
        for line in curves:
            x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
            if np.any(y > MODEL_ANGLE_LIMIT):
                lo, hi = np.min(x[y > MODEL_ANGLE_LIMIT]), np.max(x[y > MODEL_ANGLE_LIMIT])
                ax_f.axvspan(lo, hi, color="0.92", zorder=0)
    return band


def _decorate(fig, ax_a, ax_f, title, log_amplitude, f0, speed_range, legend_below=False, absolute=False):
    _mark_model_range(ax_a, ax_f)
    if not absolute:
        ax_a.axvline(1.0, color="0.6", linewidth=0.8, linestyle=":")
    ax_a.set_ylabel(r"limit-cycle amplitude $\theta$ (rad)")
    if log_amplitude:
        ax_a.set_yscale("log")
    ax_a.grid(True, which="both", alpha=0.3)
    handles, labels = ax_a.get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles += [Line2D([], [], color="k", linestyle="-"), Line2D([], [], color="k", linestyle="--")]
    labels += ["stable", "unstable"]
    if legend_below:  # many curves: a legend inside would hide them
        fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=2, frameon=False)
    else:  # above the amplitude panel, outside the axes: inside it covered the stable branches (Fig. 3)
        ax_a.legend(handles, labels, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3,
                    frameon=False)
    if title:
        rows_above = 0 if legend_below else (len(labels) + 2) // 3
        ax_a.set_title(title, fontsize=10, pad=6 + 11 * rows_above)
    xlabel = r"ground speed $V$ (m/s)" if absolute else r"ground-speed ratio $V/V_0$"
    if ax_f is not None:
        if not absolute:
            ax_f.axvline(1.0, color="0.6", linewidth=0.8, linestyle=":")
        if f0 is not None:
            ax_f.axhline(f0, color="0.6", linewidth=0.8, linestyle=":")
            ax_f.annotate(r"$\omega_0/2\pi$", (ax_f.get_xlim()[0], f0), fontsize=8, va="bottom", color="0.4")
        ax_f.set_ylabel("frequency (Hz)")
        ax_f.grid(True, alpha=0.3)
        ax_f.set_xlabel(xlabel)
    else:
        ax_a.set_xlabel(xlabel)
    if speed_range is not None:
        ax_a.set_xlim(*speed_range)
    rows = (len(labels) + 1) // 2
    fig.tight_layout(rect=(0, 0.022 * rows + 0.01 if legend_below else 0, 1, 1))


def _axes(frequency_panel):
    if frequency_panel:
        fig, (ax_a, ax_f) = plt.subplots(
            2, 1, figsize=(7, 7), sharex=True, gridspec_kw={"height_ratios": [3, 2]}
        )
        return fig, ax_a, ax_f
    fig, ax_a = plt.subplots(figsize=(7, 4.5))
    return fig, ax_a, None


def limit_cycle_figure(
    perturbation,
    exact,
    v0,
    *,
    title="",
    f0=None,
    frequency_panel=True,
    log_amplitude=True,
    speed_range=None,
    marks=(),
    paper_gear=True,
    harmonic_balance=None,
):
    """One of Figs. 1-3: amplitude theta against V/V0 by both methods, and a frequency panel.

    Parameters
    ----------
    perturbation, exact : Branch, list of LimitCycle, tuple of them, or None
        The perturbation solution and the exact numerics (either may be None or empty);
        a tuple is drawn as several curves in the method's style (e.g. a continued branch
        and cycles found by shooting where continuation does not reach).
    v0 : float or None
        The linear shimmy speed V0 (m/s) the speed ratios refer to; None for a gear without
        one (the axis is then the ground speed in m/s).
    title : str
        For another gear than the paper's it may not name a figure of the paper
        (:func:`figure_title`).
    f0 : float, optional
        The linear shimmy frequency omega0/2pi (Hz), drawn in the frequency panel.
    frequency_panel : bool
    log_amplitude : bool
    speed_range : (float, float), optional
        V/V0 limits of the horizontal axis.
    marks : sequence of float
        Speed ratios at which the paper states a value, marked on the axis (only for the
        paper's gear).
    paper_gear : bool
        Whether the gear is the paper's; False leaves the paper's marks out.
    harmonic_balance : Branch, list of LimitCycle, tuple of them, or None
        Optional third line: the harmonic-balance cycles at the true speed
        (:func:`shimmylib.harmonic_balance.harmonic_balance_branch`), drawn in
        ``METHOD_STYLE["harmonic-balance"]``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    _check_title(title, paper_gear)
    fig, ax_a, ax_f = _axes(frequency_panel)
    for cycles, method, label in (
        (perturbation, "perturbation", "perturbation (multiple scales)"),
        (harmonic_balance, "harmonic-balance", "harmonic balance (first harmonic, true speed)"),
        (exact, "exact", "exact numerics (shooting)"),
    ):
        if cycles is None:
            continue
        parts = cycles if isinstance(cycles, tuple) else (cycles,)
        for i, part in enumerate(parts):
            if part is not None:
                plot_curve(
                    Curve(part, label if i == 0 else "", **METHOD_STYLE[method], connect=i == 0 or isinstance(part, Branch)),
                    v0, ax_a, ax_f,
                )
    for r in marks if paper_gear else ():
        ax_a.axvline(r, color="0.85", linewidth=0.6, zorder=0)
        if ax_f is not None:
            ax_f.axvline(r, color="0.85", linewidth=0.6, zorder=0)
    _decorate(fig, ax_a, ax_f, title, log_amplitude, f0, speed_range, absolute=v0 is None)
    return fig


def variation_figure(
    settings,
    v0,
    *,
    title="",
    f0=None,
    frequency_panel=True,
    log_amplitude=True,
    speed_range=None,
    paper_gear=True,
):
    """Figs. 4-5: limit cycles of several settings (friction or freeplay levels) together.

    Parameters
    ----------
    settings : sequence of (label, perturbation, exact)
        For each setting a label (``"Ccf = 25 lbf*in"``) and its two solutions (Branch,
        list of LimitCycle, or None; the exact one may also be a tuple of Branches, e.g. every
        branch of :func:`shimmylib.api.exact_branches`). The perturbation solution is drawn as
        a line, the exact numerics as thin lines with dots, in the setting's colour.
    v0 : float or None
        V0 (m/s); the settings share the gear, hence V0 (None: the axis is V in m/s).
    paper_gear : bool
        Whether the gear is the paper's (the title may name a figure of the paper only then).

    Returns
    -------
    matplotlib.figure.Figure
    """
    _check_title(title, paper_gear)
    fig, ax_a, ax_f = _axes(frequency_panel)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, pert, exact) in enumerate(settings):
        colour = colours[i % len(colours)]
        if pert is not None:
            plot_curve(Curve(pert, f"{label}, perturbation", colour, None, 1.8), v0, ax_a, ax_f)
        for k, part in enumerate(exact if isinstance(exact, tuple) else (exact,)):
            if part is not None:
                plot_curve(Curve(part, f"{label}, exact" if k == 0 else "", colour, ".", 0.8), v0, ax_a, ax_f)
    fig.set_size_inches(7, 8.5)
    _decorate(fig, ax_a, ax_f, title, log_amplitude, f0, speed_range, legend_below=True, absolute=v0 is None)
    return fig


def design_figure(values, folds, amplitudes, answers, max_speed_ratio, *, parameter="damper coefficient",
                  unit="lbf*in*s**2/rad**2", title=None):
    """A design limit in one parameter: the fold speeds of the branch against the parameter
    (above), and the peak of the cycle the gear settles on at the maximum speed (below).

    Parameters
    ----------
    values : dict
        method -> the parameter values (in ``unit``) of its points.
    folds : dict
        method -> list, per value, of the fold speeds V/V0 of the branch (empty: no fold).
    amplitudes : dict
        method -> peak theta (rad) per value of the stable cycle at the maximum speed that the
        branch from V0 reaches (the damper-limited one past the fold); nan where none.
    answers : dict
        method -> the design limit (in ``unit``), drawn as a vertical line.
    max_speed_ratio : float
    """
    colors = {"perturbation": "tab:blue", "shooting": "tab:red"}
    labels = {"perturbation": "perturbation", "shooting": "exact (shooting)"}
    fig, (ax_v, ax_a) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True, height_ratios=(1.2, 1))
    for m, vs in values.items():
        c = colors.get(m, "k")
        style = dict(color=c, linestyle="none", marker="." if m == "perturbation" else "o",
                     markersize=3 if m == "perturbation" else 4)
        xs = [v for v, f in zip(vs, folds[m]) for _ in f]
        ys = [s for f in folds[m] for s in f]
        ax_v.plot(xs, ys, label=f"folds of the branch, {labels.get(m, m)}", **style)
        ax_a.plot(vs, amplitudes[m], label=labels.get(m, m), **style)
        if m in answers:
            for ax in (ax_v, ax_a):
                ax.axvline(answers[m], color=c, linewidth=1.0, linestyle="--")
            ax_v.annotate(f"{answers[m]:.4g}", (answers[m], max_speed_ratio), textcoords="offset points",
                          xytext=(3, 4 if m == "perturbation" else -12), fontsize=7, color=c)
    ax_v.axhline(max_speed_ratio, color="0.4", linewidth=0.8, linestyle=":")
    ax_v.set_xscale("log")
    ax_v.set_ylabel(r"fold speed $V/V_0$")
    ax_v.grid(True, which="both", alpha=0.3)
    ax_v.legend(fontsize=7, loc="upper left")
    ax_a.set_yscale("log")
    ax_a.axhspan(MODEL_ANGLE_LIMIT, max(MODEL_ANGLE_LIMIT * 3, np.nanmax([np.nanmax(a) for a in amplitudes.values()])),
                 color="0.85", zorder=0, label="outside the model's range (> 10 deg)")
    ax_a.set_ylabel(rf"peak $\theta$ at $V/V_0$ = {max_speed_ratio:g} (rad)")
    ax_a.set_xlabel(f"{parameter} ({unit})")
    ax_a.grid(True, which="both", alpha=0.3)
    ax_a.legend(fontsize=7, loc="upper right")
    if title:
        ax_v.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def save_figure(fig, path, formats=("png", "svg"), dpi=150):
    """Save ``fig`` as ``path.png`` and ``path.svg`` (any suffix of ``path`` is replaced).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        target = path.with_suffix("." + fmt)
        fig.savefig(target, dpi=dpi, format=fmt, bbox_inches="tight")
        written.append(target)
    return written


#: Columns of the CSV table of a figure's curves (:func:`write_curves_csv`).
CURVE_COLUMNS = ("curve", "method", "speed_ratio", "amplitude_rad", "frequency_hz", "stable", "speed_m_s",
                 "in_model_range")


def write_curves_csv(path, curves, v0):
    """Write the data of a figure as CSV: one row per limit cycle of each curve.

    Parameters
    ----------
    path : str or pathlib.Path
    curves : sequence of (name, method, cycles)
        ``cycles`` a Branch or a list of LimitCycle (None or empty: no rows).
    v0 : float or None
        V0 (m/s) for the speed ratios (None: the speed_ratio column is left empty).

    Returns
    -------
    pathlib.Path
    """
    import csv

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(CURVE_COLUMNS)
        for name, method, cycles in curves:
            if cycles is None:
                continue
            parts = cycles if isinstance(cycles, tuple) else (cycles,)
            points = [p for part in parts if part is not None
                      for p in (part.points if isinstance(part, Branch) else part)]
            for p in points:
                ratio = "" if v0 is None else repr(p.speed / v0)
                w.writerow([name, method, ratio, repr(p.amplitude), repr(p.frequency_hz), bool(p.stable),
                            repr(p.speed), in_model_range(p.amplitude)])
    return path
