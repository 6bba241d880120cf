"""Sweep plots: the average rate of every scheme against a swept parameter.

:func:`plot_sweep` (the paper's Figs. 2-3, and the mean with its 95% confidence
interval of a sweep with a ``seed`` axis), :func:`format_number`, the axis labels of
the parameter fields :data:`FIELD_LABELS` and the drawing order of the schemes
:data:`PLOT_ORDER`, with their private helpers. Styles come
from :mod:`ipsac.plotting.style`; import the public names from :mod:`ipsac.letter.plotting`,
which re-exports them. Imports matplotlib (only the plotting modules do).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ipsac.plotting.legend import (
    FIELD_SYMBOLS,
    GROUP_LINESTYLES,
    STAR,
    VLINE_STYLE,
    legend_handles,
)
from ipsac.plotting.seeds import SeedMeans, draw_ci, seed_means
from ipsac.plotting.style import below_axes, finish_axes, new_axes, scheme_style, style

#: Order in which the schemes are drawn and listed in legends (others follow).
PLOT_ORDER = (
    "upper-bound",
    "optimal",
    "proposed",
    "precoder-only",
    "time-division",
    "penalty-sca",
    "low-complexity",
    "fly-hover-fly",
    "straight-flight",
)

#: Axis labels (with units) of the SystemParams fields, for sweeps.
FIELD_LABELS: dict[str, str] = {
    "antennas": "Number of antennas $M$",
    "altitude": "Altitude $H$ [m]",
    "target_distance": "Target distance $D$ [m]",
    "max_power": r"Transmit power $P_{\max}$ [W]",
    "beta0_db": r"Reference gain $\beta_0$ [dB]",
    "noise_db": r"Noise power $\sigma^2$ [dB]",
    "gain_threshold": r"Beam pattern gain threshold $\tilde{\Gamma}$",
    "duration": "Flight duration $T$ [s]",
    "frame_length": "Frame length $T_f$ [s]",
    "sensing_time": r"Sensing period $\tau_0$ [s]",
    "max_speed": r"Maximum speed $V_{\max}$ [m/s]",
    "start": "Initial position $x_I$ [m]",
    "end": "Final position $x_F$ [m]",
}

#: Curves of one scheme closer than this (relative) hide each other: the legend says so.
_NEAR = 0.01
_RATE_LABEL = "Average rate [bit/s/Hz]"


# ------------------------------------------------------------------------ sweeps
def _column(result: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(result.column(name), dtype=object)
    except (KeyError, ValueError) as exc:
        raise ValueError(f"sweep result has no column {name!r}") from exc


def _default_group_format(field: str) -> Callable[[Any], str]:
    sym, unit = FIELD_SYMBOLS.get(field, (field, ""))

    def fmt(value: Any) -> str:
        if isinstance(value, float):
            return f"{sym} = ${format_number(value)}${unit}"
        return f"{sym} = {value}{unit}"

    return fmt


def format_number(value: float) -> str:
    """Mathtext for a number: ``6e-05`` -> ``6\\times 10^{-5}``; ``0.2`` -> ``0.2``."""
    value = float(value)
    if value != 0 and math.isfinite(value) and not 1e-3 <= abs(value) < 1e4:
        mant, exp = f"{value:.3e}".split("e")
        mant = mant.rstrip("0").rstrip(".")
        return rf"{mant}\times 10^{{{int(exp)}}}"
    return f"{value:g}"


def _is_ok(status: Any) -> bool:
    # "gap": a feasible, validated network solution whose scheduling was not proved optimal
    return status is None or str(status).lower() in ("ok", "gap", "cached", "")


def plot_sweep(
    result: Any,
    x: str,
    *,
    group: str | None = None,
    schemes: Sequence[str] | None = None,
    ax: Axes | None = None,
    xscale: str = "linear",
    yscale: str = "linear",
    transform: Callable[[np.ndarray], np.ndarray] | None = None,
    xlabel: str | None = None,
    ylabel: str = _RATE_LABEL,
    group_format: Callable[[Any], str] | None = None,
    title: str | None = None,
    legend: bool | str = True,
    highlight: Mapping[str, Any] | None = None,
    vlines: Sequence[tuple[float, str]] = (),
    labels: Mapping[str, str] | None = None,
) -> Axes:
    """Average rate versus a varied field: one line per scheme and group value.

    A sweep with a ``seed`` axis (random placements) is drawn as the mean over the
    seeds with its Student-t 95% confidence interval (a band with error bars;
    :func:`ipsac.engine.run.seed_summary`); seeds without a feasible row are left out of
    the mean and counted in the legend. A scheme whose curves coincide for every group value (e.g. "Time division",
    which does not depend on Γ̃) is drawn once, and its legend entry says so; if
    they differ by less than 1% its entry gives the largest spread.

    Parameters
    ----------
    result : SweepResult
        Anything with ``column(name)`` returning the column's values row by row
        (columns ``scheme``, ``average_rate``, the varied fields and, optionally,
        ``status``: rows whose status is not ``"ok"`` or whose rate is not finite
        are left out).
    x : str
        Column on the horizontal axis (a SystemParams field).
    group : str, optional
        Column whose values split each scheme into several lines (linestyle per
        value, e.g. ``"gain_threshold"``).
    schemes : sequence of str, optional
        Schemes to draw (default: all in the result), drawn in a fixed order.
    ax : matplotlib Axes, optional
    xscale, yscale : str
        Axis scales ("linear", "log").
    transform : callable, optional
        Applied to the ``x`` values before plotting (e.g. ``lambda tf: 1 / tf`` for
        the sensing frequency).
    xlabel, ylabel : str, optional
        Axis labels; the default x label is the field's name and unit.
    group_format : callable, optional
        Legend text of a group value (default e.g. ``"$T_f$ = 5 s"``).
    title : str, optional
    legend : bool or str
        False for none; True: below the axes if this function creates the figure,
        else at the best location inside; ``"below"``; or a matplotlib location.
    highlight : mapping, optional
        Column values of one point, e.g. the default scenario
        ``{"frame_length": 5.0, "gain_threshold": 6e-5}`` (``x`` and, if given, the
        group): its points are marked with a star on every scheme's curve, and a
        legend entry "default point" explains the star.
    vlines : sequence of (float, str)
        Vertical reference lines at these ``x`` values (before ``transform``), each
        explained by its text in the legend (e.g. the largest feasible Γ̃).
    labels : mapping, optional
        Legend text of some schemes instead of their display names
        (:func:`ipsac.letter.plotting.scheme_label`).

    Returns
    -------
    Axes
        Colors and markers identify schemes (the same in every figure), linestyles
        the groups; the legend lists the two separately.
    """
    seeds = seed_means(result, x, group)
    table = _sweep_table(result if seeds is None else seeds, x, group, schemes)
    fmt = group_format or (_default_group_format(group) if group is not None else str)
    with style():
        created = ax is None
        ax = new_axes(ax, height=3.3 if legend is True else 2.4)
        drawn = _Drawn(set(), {}, [])
        marked = {name: _column(table.source, name) for name in (highlight or {})}
        for scheme in table.chosen:
            curves, same = _scheme_curves(table, scheme, x, transform, drawn)
            _draw_curves(ax, curves, scheme, same, group is not None, seeds)
            if highlight:
                drawn.stars += _highlighted(curves, marked, highlight, group if same else None)
        _draw_marks(ax, drawn.stars, vlines, transform)
        ax.set_xscale(xscale)
        ax.set_yscale(yscale)
        ax.set_xlabel(xlabel if xlabel is not None else FIELD_LABELS.get(x, x))
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        if legend:
            handles = legend_handles(
                table.chosen,
                drawn.merged,
                drawn.near,
                seeds,
                group,
                table.group_values,
                vlines,
                labels,
                fmt,
                bool(drawn.stars),
            )
            _place_legend(ax, handles, legend, created)
        if xscale == "log":
            _log_ticks(ax.xaxis)
        if yscale == "log":
            _log_ticks(ax.yaxis)
        finish_axes(ax)
    return ax


# ------------------------------------------------------------- the steps of a plot
@dataclass
class _Table:
    """The rows a sweep plot draws: columns as arrays, the schemes and group values."""

    source: Any  # the result (or its seed means), for the highlighted columns
    xs: np.ndarray
    rate: np.ndarray
    scheme: np.ndarray
    group: np.ndarray
    keep: np.ndarray  # rows with a finite rate and an ok status
    chosen: list[str]
    group_values: list[Any]


@dataclass
class _Drawn:
    """What the legend must explain: merged schemes, nearly equal curves, stars."""

    merged: set[str]
    near: dict[str, float]  # scheme -> largest relative spread of its nearly equal curves
    stars: list[tuple[float, float]]


#: A curve: group index, group value, x, y, row indices (sorted by x).
_Curve = tuple[int, Any, np.ndarray, np.ndarray, np.ndarray]


def _sweep_table(result: Any, x: str, group: str | None, schemes: Sequence[str] | None) -> _Table:
    """Step 1: read the columns and choose the schemes (ValueError for unknown ones)."""
    xs = _column(result, x)
    rate = np.asarray(_column(result, "average_rate"), dtype=float)
    scheme_col = _column(result, "scheme").astype(str)
    try:
        status = _column(result, "status")
    except ValueError:
        status = np.full(rate.shape, "ok", dtype=object)
    keep = np.isfinite(rate) & np.array([_is_ok(s) for s in status], dtype=bool)
    groups_col = _column(result, group) if group is not None else np.zeros(rate.shape, dtype=object)
    present = list(dict.fromkeys(scheme_col))
    if schemes is None:
        chosen = [s for s in PLOT_ORDER if s in present] + [
            s for s in present if s not in PLOT_ORDER
        ]
    else:
        chosen = list(schemes)
        unknown = [s for s in chosen if s not in present]
        if unknown:
            raise ValueError(
                f"schemes: {', '.join(unknown)} not in the sweep result "
                f"(it holds {', '.join(present)})"
            )
    group_values = sorted(set(groups_col.tolist()), key=lambda v: (v is None, v))
    return _Table(result, xs, rate, scheme_col, groups_col, keep, chosen, group_values)


def _scheme_curves(
    table: _Table,
    scheme: str,
    x: str,
    transform: Callable[[np.ndarray], np.ndarray] | None,
    drawn: _Drawn,
) -> tuple[list[_Curve], bool]:
    """Step 2: a scheme's curves, one per group value; one only if they coincide
    (recorded in ``drawn``, as are curves within :data:`_NEAR` of each other)."""
    curves: list[_Curve] = []
    for g_idx, gv in enumerate(table.group_values):
        sel = table.keep & (table.scheme == scheme) & (table.group == gv)
        if not np.any(sel):
            continue
        xv = np.asarray(table.xs[sel], dtype=float)
        if transform is not None:
            xv = np.asarray(transform(xv), dtype=float)
        if np.unique(xv).size != xv.size:
            raise ValueError(
                f"scheme {scheme!r}: several rows share a value of {x!r}; another field "
                "varies too, pass it as group= (or filter the result first)"
            )
        order = np.argsort(xv)
        rows = np.nonzero(sel)[0][order]
        curves.append((g_idx, gv, xv[order], table.rate[sel][order], rows))
    same = len(curves) > 1 and all(
        np.array_equal(c[2], curves[0][2]) and np.allclose(c[3], curves[0][3], rtol=1e-9, atol=0.0)
        for c in curves[1:]
    )
    if same:
        drawn.merged.add(scheme)
        curves = curves[:1]
    elif len(curves) > 1 and all(np.array_equal(c[2], curves[0][2]) for c in curves[1:]):
        ys = np.array([c[3] for c in curves])
        spread = float(np.max((ys.max(axis=0) - ys.min(axis=0)) / np.abs(ys).max(axis=0)))
        if spread < _NEAR:
            drawn.near[scheme] = spread
    return curves, same


def _draw_curves(
    ax: Axes,
    curves: list[_Curve],
    scheme: str,
    same: bool,
    grouped: bool,
    seeds: SeedMeans | None,
) -> None:
    """Step 3: draw a scheme's curves (linestyle per group unless all the same), with their
    confidence intervals for a seed axis."""
    st = scheme_style(scheme)
    for g_idx, _, xv, yv, rows in curves:
        linestyle = (
            GROUP_LINESTYLES[g_idx % len(GROUP_LINESTYLES)]
            if grouped and not same
            else st.get("linestyle", "-")
        )
        ax.plot(
            xv,
            yv,
            color=st["color"],
            marker=st["marker"],
            markerfacecolor="none",
            markeredgewidth=0.8,
            linestyle=linestyle,
            linewidth=st.get("linewidth"),
            zorder=st.get("zorder", 2),
        )
        if seeds is not None:
            draw_ci(ax, xv, seeds, rows, st["color"])


def _highlighted(
    curves: list[_Curve],
    marked: Mapping[str, np.ndarray],
    highlight: Mapping[str, Any],
    merged_group: str | None,
) -> list[tuple[float, float]]:
    """The points of ``curves`` at the highlighted column values (a merged curve
    ignores its group's value)."""
    stars = []
    for _, _, xv, yv, rows in curves:
        for k, row in enumerate(rows):
            if all(
                _matches(marked[name][row], value)
                for name, value in highlight.items()
                if name != merged_group
            ):
                stars.append((xv[k], yv[k]))
    return stars


def _draw_marks(
    ax: Axes,
    stars: list[tuple[float, float]],
    vlines: Sequence[tuple[float, str]],
    transform: Callable[[np.ndarray], np.ndarray] | None,
) -> None:
    """Step 4: the stars of the highlighted point and the vertical reference lines."""
    if stars:
        pts = np.array(stars)
        ax.plot(pts[:, 0], pts[:, 1], linestyle="none", zorder=4, clip_on=False, **STAR)
    for xv_line, text in vlines:
        xl = (
            float(np.asarray(transform(np.array([xv_line], dtype=float)))[0])
            if transform
            else float(xv_line)
        )
        ax.axvline(xl, label=text, zorder=0.8, **VLINE_STYLE)


def _place_legend(ax: Axes, handles: list[Artist], legend: bool | str, created: bool) -> None:
    """Step 5: below the axes (a figure of our own, or ``"below"``) or inside."""
    if legend == "below" or (legend is True and created):
        # Outside the axes, under the x label: never hides a curve.
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 0.0),
            bbox_transform=below_axes(ax),
            ncols=2,
            borderaxespad=0.0,
        )
    else:
        ax.legend(
            handles=handles,
            loc="best" if legend is True else legend,  # type: ignore[arg-type]
            ncols=2 if len(handles) > 5 else 1,
        )


def _matches(a: Any, b: Any) -> bool:
    try:
        return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=0.0))
    except (TypeError, ValueError):
        return a == b


def _log_ticks(axis: Any) -> None:
    """Log-axis ticks at 1, 2, 5 times powers of ten, labelled as plain numbers."""
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())
