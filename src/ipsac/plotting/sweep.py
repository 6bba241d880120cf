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
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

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

#: Symbols of the fields, for legend entries of groups ("$T_f$ = 5 s").
_FIELD_SYMBOLS: dict[str, tuple[str, str]] = {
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

# Reference lines: a wide light band, unlike any curve's or group's line.
_VLINE_STYLE: dict[str, Any] = {"color": "0.55", "linestyle": "-", "linewidth": 2.2, "alpha": 0.45}
# Curves of one scheme closer than this (relative) hide each other: the legend says so.
_NEAR = 0.01
_GROUP_LINESTYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))
_RATE_LABEL = "Average rate [bit/s/Hz]"


# ------------------------------------------------------------------------ sweeps
def _column(result: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(result.column(name), dtype=object)
    except (KeyError, ValueError) as exc:
        raise ValueError(f"sweep result has no column {name!r}") from exc


def _default_group_format(field: str) -> Callable[[Any], str]:
    sym, unit = _FIELD_SYMBOLS.get(field, (field, ""))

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
    seeds = _seed_means(result, x, group)
    if seeds is not None:
        result = seeds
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
    fmt = group_format or (_default_group_format(group) if group is not None else str)
    with style():
        created = ax is None
        ax = new_axes(ax, height=3.3 if legend is True else 2.4)
        merged: set[str] = set()
        near: dict[str, float] = {}  # scheme -> largest relative spread of its nearly equal curves
        stars: list[tuple[float, float]] = []
        marked = {name: _column(result, name) for name in (highlight or {})}
        for scheme in chosen:
            st = scheme_style(scheme)
            curves = []
            for g_idx, gv in enumerate(group_values):
                sel = keep & (scheme_col == scheme) & (groups_col == gv)
                if not np.any(sel):
                    continue
                xv = np.asarray(xs[sel], dtype=float)
                if transform is not None:
                    xv = np.asarray(transform(xv), dtype=float)
                if np.unique(xv).size != xv.size:
                    raise ValueError(
                        f"scheme {scheme!r}: several rows share a value of {x!r}; another field "
                        "varies too, pass it as group= (or filter the result first)"
                    )
                order = np.argsort(xv)
                rows = np.nonzero(sel)[0][order]
                curves.append((g_idx, gv, xv[order], rate[sel][order], rows))
            same = len(curves) > 1 and all(
                np.array_equal(c[2], curves[0][2])
                and np.allclose(c[3], curves[0][3], rtol=1e-9, atol=0.0)
                for c in curves[1:]
            )
            if same:
                merged.add(scheme)
                curves = curves[:1]
            elif len(curves) > 1 and all(np.array_equal(c[2], curves[0][2]) for c in curves[1:]):
                ys = np.array([c[3] for c in curves])
                spread = float(np.max((ys.max(axis=0) - ys.min(axis=0)) / np.abs(ys).max(axis=0)))
                if spread < _NEAR:
                    near[scheme] = spread
            for g_idx, gv, xv, yv, rows in curves:
                linestyle = (
                    _GROUP_LINESTYLES[g_idx % len(_GROUP_LINESTYLES)]
                    if group is not None and not same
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
                    _draw_ci(ax, xv, seeds, rows, st["color"])
                if highlight:
                    for k, row in enumerate(rows):
                        if all(
                            _matches(marked[name][row], value)
                            for name, value in highlight.items()
                            if not (same and name == group)
                        ):
                            stars.append((xv[k], yv[k]))
        if stars:
            pts = np.array(stars)
            ax.plot(
                pts[:, 0],
                pts[:, 1],
                linestyle="none",
                marker="*",
                markersize=8,
                markerfacecolor="gold",
                markeredgecolor="black",
                markeredgewidth=0.5,
                zorder=4,
                clip_on=False,
            )
        for xv_line, text in vlines:
            xl = (
                float(np.asarray(transform(np.array([xv_line], dtype=float)))[0])
                if transform
                else float(xv_line)
            )
            ax.axvline(xl, label=text, zorder=0.8, **_VLINE_STYLE)
        ax.set_xscale(xscale)
        ax.set_yscale(yscale)
        ax.set_xlabel(xlabel if xlabel is not None else FIELD_LABELS.get(x, x))
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        if legend:
            every = _FIELD_SYMBOLS.get(group, (group, ""))[0] if group is not None else ""
            handles = [
                Line2D(
                    [],
                    [],
                    color=scheme_style(s)["color"],
                    marker=scheme_style(s)["marker"],
                    markerfacecolor="none",
                    linewidth=scheme_style(s).get("linewidth"),
                    linestyle=(
                        scheme_style(s).get("linestyle", "-")
                        if group is None or s in merged
                        else "-"
                    ),
                    label=(labels or {}).get(s, scheme_style(s)["label"])
                    # on a second line: the legend keeps two narrow columns
                    + (f"\n(one curve: same for all {every})" if s in merged else "")
                    + (f"\n({every} curves within {_percent(near[s])})" if s in near else "")
                    + (seeds.missing_note(s) if seeds is not None else ""),
                )
                for s in chosen
            ]
            if seeds is not None:
                handles.append(
                    Patch(
                        facecolor="0.5",
                        alpha=0.3,
                        edgecolor="none",
                        label=f"mean, 95% CI (Student t)\nover {seeds.seeds} placements",
                    )
                )
            handles += [Line2D([], [], label=text, **_VLINE_STYLE) for _, text in vlines]
            if stars:
                handles.append(
                    Line2D(
                        [],
                        [],
                        linestyle="none",
                        marker="*",
                        markersize=8,
                        markerfacecolor="gold",
                        markeredgecolor="black",
                        markeredgewidth=0.5,
                        label="default point",
                    )
                )
            if group is not None and len(group_values) > 1:
                handles += [
                    Line2D(
                        [],
                        [],
                        color="0.3",
                        linestyle=_GROUP_LINESTYLES[i % len(_GROUP_LINESTYLES)],
                        label=fmt(gv),
                    )
                    for i, gv in enumerate(group_values)
                ]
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
                    loc="best" if legend is True else legend,
                    ncols=2 if len(handles) > 5 else 1,
                )
        if xscale == "log":
            _log_ticks(ax.xaxis)
        if yscale == "log":
            _log_ticks(ax.yaxis)
        finish_axes(ax)
    return ax


class _SeedMeans:
    """A sweep with a seed axis as one row per point and scheme: the mean over the seeds
    (``average_rate``), ``ci_low``, ``ci_high``, ``n`` and ``n_missing``."""

    def __init__(self, rows: list[dict[str, Any]], seeds: int) -> None:
        self.rows, self.seeds = rows, seeds

    def column(self, name: str) -> np.ndarray:
        if not self.rows or name not in self.rows[0]:
            raise KeyError(name)
        return np.array([r[name] for r in self.rows], dtype=object)

    def missing_note(self, scheme: str) -> str:
        missing = sum(int(r["n_missing"]) for r in self.rows if r["scheme"] == scheme)
        return f"\n({missing} infeasible rows left out)" if missing else ""


def _seed_means(result: Any, x: str, group: str | None) -> _SeedMeans | None:
    """``result`` reduced over its ``seed`` axis, or None if it has none (or plots it)."""
    if "seed" not in getattr(result, "columns", ()) or "seed" in (x, group):
        return None
    from ipsac.engine.result import seed_summary

    rows = [
        {**r, "average_rate": r["mean"], "status": "ok" if r["n"] else "no feasible seed"}
        for r in seed_summary(result)
    ]
    return _SeedMeans(rows, len(set(result.column("seed").tolist())))


def _draw_ci(ax: Axes, xv: np.ndarray, seeds: _SeedMeans, rows: np.ndarray, color: Any) -> None:
    """The 95% confidence interval of a curve of means: a light band with error bars."""
    mean = np.asarray(seeds.column("average_rate")[rows], dtype=float)
    low = np.asarray(seeds.column("ci_low")[rows], dtype=float)
    high = np.asarray(seeds.column("ci_high")[rows], dtype=float)
    ax.fill_between(xv, low, high, color=color, alpha=0.15, linewidth=0, zorder=1)
    ax.errorbar(
        xv,
        mean,
        yerr=[mean - low, high - mean],
        fmt="none",
        ecolor=color,
        elinewidth=0.6,
        capsize=2,
        zorder=1.5,
    )


def _percent(fraction: float) -> str:
    """A small relative spread as a short percentage, rounded up: 0.0031 -> '0.4%'."""
    pct = 100 * fraction
    step = 0.1 if pct >= 0.1 else 0.01
    return f"{math.ceil(pct / step - 1e-9) * step:.{1 if step == 0.1 else 2}f}%"


def _matches(a: Any, b: Any) -> bool:
    try:
        return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=0.0))
    except (TypeError, ValueError):
        return a == b


def _log_ticks(axis: Any) -> None:
    """Log-axis ticks at 1, 2, 5 times powers of ten, labelled as plain numbers."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())
