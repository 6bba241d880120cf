"""The legend of a sweep plot (:func:`ipsac.plotting.sweep.plot_sweep`): one entry per
scheme, then the confidence band, reference lines, the highlighted point and the
groups' linestyles; and the styles those marks share with the plot."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from matplotlib.artist import Artist
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ipsac.plotting.seeds import SeedMeans
from ipsac.plotting.style import scheme_style

__all__ = ["FIELD_SYMBOLS", "GROUP_LINESTYLES", "VLINE_STYLE", "STAR", "percent", "legend_handles"]

#: Symbols and units of the fields, for legend entries of groups ("$T_f$ = 5 s").
FIELD_SYMBOLS: dict[str, tuple[str, str]] = {
    "antennas": ("$M$", ""),
    "altitude": ("$H$", " m"),
    "target_distance": ("$D$", " m"),
    "max_power": (r"$P_{\max}$", " W"),
    "gain_threshold": (r"$\tilde{\Gamma}$", ""),
    "duration": ("$T$", " s"),
    "frame_length": ("$T_f$", " s"),
    "sensing_time": (r"$\tau_0$", " s"),
    "max_speed": (r"$V_{\max}$", " m/s"),
}

#: Linestyles of the group values, in order (repeated past the fifth).
GROUP_LINESTYLES: tuple[Any, ...] = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))

#: Reference lines: a wide light band, unlike any curve's or group's line.
VLINE_STYLE: dict[str, Any] = {"color": "0.55", "linestyle": "-", "linewidth": 2.2, "alpha": 0.45}

#: The star marking a highlighted point.
STAR: dict[str, Any] = {
    "marker": "*",
    "markersize": 8,
    "markerfacecolor": "gold",
    "markeredgecolor": "black",
    "markeredgewidth": 0.5,
}


def percent(fraction: float) -> str:
    """A small relative spread as a short percentage, rounded up: 0.0031 -> '0.4%'."""
    pct = 100 * fraction
    step = 0.1 if pct >= 0.1 else 0.01
    return f"{math.ceil(pct / step - 1e-9) * step:.{1 if step == 0.1 else 2}f}%"


def _scheme_handle(
    s: str,
    group: str | None,
    merged: set[str],
    near: Mapping[str, float],
    seeds: SeedMeans | None,
    labels: Mapping[str, str] | None,
) -> Line2D:
    """A scheme's entry: its style; a note if its curves were merged or nearly equal."""
    every = FIELD_SYMBOLS.get(group, (group, ""))[0] if group is not None else ""
    st = scheme_style(s)
    return Line2D(
        [],
        [],
        color=st["color"],
        marker=st["marker"],
        markerfacecolor="none",
        linewidth=st.get("linewidth"),
        linestyle=(st.get("linestyle", "-") if group is None or s in merged else "-"),
        label=(labels or {}).get(s, st["label"])
        # on a second line: the legend keeps two narrow columns
        + (f"\n(one curve: same for all {every})" if s in merged else "")
        + (f"\n({every} curves within {percent(near[s])})" if s in near else "")
        + (seeds.missing_note(s) if seeds is not None else ""),
    )


def legend_handles(
    chosen: Sequence[str],
    merged: set[str],
    near: Mapping[str, float],
    seeds: SeedMeans | None,
    group: str | None,
    group_values: Sequence[Any],
    vlines: Sequence[tuple[float, str]],
    labels: Mapping[str, str] | None,
    fmt: Callable[[Any], str],
    star: bool,
) -> list[Artist]:
    """The legend entries of a sweep plot, in order (see the module docstring)."""
    handles: list[Artist] = [_scheme_handle(s, group, merged, near, seeds, labels) for s in chosen]
    if seeds is not None:
        handles.append(
            Patch(
                facecolor="0.5",
                alpha=0.3,
                edgecolor="none",
                label=f"mean, 95% CI (Student t)\nover {seeds.seeds} placements",
            )
        )
    handles += [Line2D([], [], label=text, **VLINE_STYLE) for _, text in vlines]
    if star:
        handles.append(Line2D([], [], linestyle="none", label="default point", **STAR))
    if group is not None and len(group_values) > 1:
        handles += [
            Line2D(
                [],
                [],
                color="0.3",
                linestyle=GROUP_LINESTYLES[i % len(GROUP_LINESTYLES)],
                label=fmt(gv),
            )
            for i, gv in enumerate(group_values)
        ]
    return handles
