"""Figures of the stability maps (matplotlib): regions shaded, curves drawn, paper levels marked."""

from __future__ import annotations

import numpy as np

from .regions import REGIONS

__all__ = ["plot_stability_map", "REGION_COLORS"]

#: Shading of the regions of :data:`shimmylib.maps.regions.REGIONS`.
REGION_COLORS = ("#e8f4e8", "#cfe3f7", "#fde9c8", "#f6c9c9")
_CURVE_STYLE = {"hopf": ("k", "-"), "fold": ("C3", "-"), "grazing": ("C2", "--"), "sticking": ("C4", ":")}


def plot_stability_map(ax, maps=(), regions=None, *, scale=1.0, unit="", levels=(), level_label="paper levels",
                       ratio_max=None):
    """Draw a map on ``ax``: x = V/V0, y = parameter / ``scale``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    maps : sequence of StabilityMap
        Their curves are drawn (perturbation solid, shooting dashed where both are given).
    regions : RegionMap, optional
        Shaded underneath.
    scale : float
        The y axis is value / scale (e.g. k_theta theta_fp for C_cf / (k_theta theta_fp)).
    unit : str
        Label of the y axis.
    levels : sequence of float
        Parameter values (SI) drawn as horizontal lines (the Fig. 4 / Fig. 5 levels).
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    handles = []
    if regions is not None:
        r, v = regions.speed_ratios, regions.values / scale
        ax.pcolormesh(r, v, regions.codes, cmap=ListedColormap(REGION_COLORS), vmin=-0.5, vmax=3.5, shading="nearest")
        handles += [Patch(color=c, label=n) for c, n in zip(REGION_COLORS, REGIONS)]
    for smap in maps:
        for c in smap.curves:
            if not c.points:
                continue
            color, ls = _CURVE_STYLE.get(c.kind, ("C0", "-"))
            if c.method == "shooting":
                ls = "--"
            x = np.array([p.speed for p in c.points]) / smap.reference_speed
            y = np.array([p.value for p in c.points]) / scale
            (line,) = ax.plot(x, y, color=color, ls=ls, lw=1.6, label=f"{c.kind} ({c.method})")
            if f"{c.kind} ({c.method})" not in [h.get_label() for h in handles]:
                handles.append(line)
        for e in smap.fold_ends:
            ax.plot([e.speed / smap.reference_speed], [e.value / scale], "o", color="C3", ms=5)
    for k, lv in enumerate(levels):
        ln = ax.axhline(lv / scale, color="0.4", lw=0.8, ls=":", label=level_label if k == 0 else None)
        if k == 0:
            handles.append(ln)
    ax.set_xlabel("V / V0")
    ax.set_ylabel(unit)
    if ratio_max is not None:
        ax.set_xlim(right=ratio_max)
    ax.legend(handles=handles, fontsize=7, loc="best")
    return ax
