"""Plots of solutions and sweeps, sized for an IEEE column (3.5 in wide).

This is the only module of ipsac that imports matplotlib; the numerical core never
imports it. Every function draws into ``ax`` if given (creating a figure with
constrained layout otherwise), returns the Axes (or the Figure for multi-panel
plots), and rejects keyword arguments it does not know.

Schemes keep one color and marker across all figures (:data:`SCHEME_STYLES`), and
are labelled with the paper's names ("Upper bound", "Proposed", "Optimal precoder
only", "Time division") plus ipsac's certified optimum, "Optimal (DP)".
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from os import PathLike
from typing import Any

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .solution import Solution

__all__ = [
    "SCHEME_STYLES",
    "FIELD_LABELS",
    "COLUMN_WIDTH",
    "scheme_label",
    "format_number",
    "style",
    "plot_trajectory",
    "plot_solution",
    "window_average",
    "DEFAULT_FRAMES",
    "plot_sweep",
    "stamp",
]

#: IEEE single-column width [in].
COLUMN_WIDTH = 3.5

#: Display name, color and marker of each scheme, the same in every figure. Markers
#: are hollow so that near-coincident curves (upper bound, optimum, proposed) stay
#: distinguishable; unknown schemes get a gray style.
SCHEME_STYLES: dict[str, dict[str, Any]] = {
    "upper-bound": {"label": "Upper bound", "color": "black", "marker": "",
                    "linestyle": (0, (4, 1.5)), "linewidth": 1.0, "zorder": 2.6},
    # Thin over a thick "Proposed": the two nearly coincide and both stay visible.
    "optimal": {"label": "Optimal (DP)", "color": "#2ca02c", "marker": "x", "linewidth": 0.8,
                "zorder": 2.5},
    "proposed": {"label": "Proposed", "color": "#d62728", "marker": "o", "linewidth": 1.8,
                 "zorder": 2.4},
    "precoder-only": {"label": "Optimal precoder only", "color": "#1f77b4", "marker": "s",
                      "linewidth": 1.1, "zorder": 2.3},
    "time-division": {"label": "Time division", "color": "#9467bd", "marker": "^",
                      "linewidth": 1.1, "zorder": 2.2},
}
# The network model's schemes (ipsac.network.SCHEMES).
SCHEME_STYLES.update({
    "penalty-sca": {"label": "Algorithm 1 (penalty SCA)", "color": "#d62728", "marker": "o",
                    "linewidth": 1.8, "zorder": 2.4},
    "low-complexity": {"label": "Low-complexity", "color": "#ff7f0e", "marker": "D", "linewidth": 1.1,
                       "zorder": 2.35},
    "fly-hover-fly": {"label": "FHF", "color": "#1f77b4", "marker": "s", "linewidth": 1.1, "zorder": 2.3},
    "straight-flight": {"label": "SF", "color": "#9467bd", "marker": "^", "linewidth": 1.1, "zorder": 2.2},
})
_PLOT_ORDER = ("upper-bound", "optimal", "proposed", "precoder-only", "time-division",
               "penalty-sca", "low-complexity", "fly-hover-fly", "straight-flight")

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

#: rcParams for IEEE-column figures: 8 pt text, thin lines, small markers.
_RC: dict[str, Any] = {
    "font.size": 8,
    "axes.labelsize": 8,
    "axes.titlesize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "lines.linewidth": 1.1,
    "lines.markersize": 3.5,
    "axes.linewidth": 0.6,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
    "legend.frameon": True,
    "legend.framealpha": 0.85,
    "legend.handlelength": 2.6,
    "legend.borderpad": 0.3,
    "legend.labelspacing": 0.25,
    "savefig.dpi": 300,
    "savefig.bbox": "standard",
    "pdf.fonttype": 42,
    "mathtext.fontset": "dejavusans",
}


@contextlib.contextmanager
def style() -> Iterator[None]:
    """Context manager applying ipsac's IEEE-column rcParams (8 pt fonts).

    The plot functions apply it themselves while drawing; wrap ``savefig`` in it
    too if you save the figures yourself.
    """
    with mpl.rc_context(_RC):
        yield


def scheme_label(scheme: str) -> str:
    """Display name of a scheme (the paper's names; "Optimal (DP)" for ipsac's optimum)."""
    return _scheme_style(scheme)["label"]


def _scheme_style(scheme: str) -> dict[str, Any]:
    return SCHEME_STYLES.get(scheme, {"label": str(scheme), "color": "0.4", "marker": "v", "zorder": 2.0})


def _new_axes(ax: Axes | None, height: float = 2.4) -> Axes:
    if ax is not None:
        if not isinstance(ax, Axes):
            raise TypeError(f"ax: expected a matplotlib Axes, got {type(ax).__name__}")
        return ax
    fig = plt.figure(figsize=(COLUMN_WIDTH, height), layout="constrained")
    return fig.add_subplot()


def _below_axes(ax: Axes) -> Any:
    """Axes coordinates shifted down past the tick labels and the x label (fixed in
    points, so a legend anchored there never covers the label, whatever the axes height)."""
    from matplotlib.transforms import offset_copy

    return offset_copy(ax.transAxes, fig=ax.figure, y=-31, units="points")


def _finish_axes(ax: Axes) -> None:
    ax.tick_params(labelsize=_RC["xtick.labelsize"], width=0.6, length=3)
    ax.grid(True, which="major")


def stamp(fig: Figure, text: str) -> Any:
    """Write ``text`` across the top of ``fig`` in red (e.g. "QUICK RUN ..."); return the Text.

    The figure's constrained layout makes room for it, so nothing is covered.
    """
    if not isinstance(fig, Figure):
        raise TypeError(f"fig: expected a matplotlib Figure, got {type(fig).__name__}")
    with style():
        return fig.suptitle(text, color="#c00000", fontsize=7, fontweight="bold")


# ------------------------------------------------------------------ trajectories
def _as_solutions(solution_or_list: Solution | Iterable[Solution]) -> list[Solution]:
    sols = [solution_or_list] if isinstance(solution_or_list, Solution) else list(solution_or_list)
    if not sols or not all(isinstance(s, Solution) for s in sols):
        raise TypeError("expected a Solution or a non-empty sequence of Solutions")
    return sols


def _window(sol: Solution, frames: tuple[int, int] | None) -> tuple[float, float]:
    p = sol.params
    if frames is None:
        return 0.0, p.duration
    try:
        first, last = (int(v) for v in frames)
    except (TypeError, ValueError):
        raise ValueError(f"frames: expected (first, last) frame numbers, got {frames!r}") from None
    if not 1 <= first <= last:
        raise ValueError(f"frames: got {frames!r}; need 1 <= first <= last")
    last = min(last, p.frames)
    first = min(first, last)
    return (first - 1) * p.frame_length, last * p.frame_length


#: Trajectory panels: schemes whose paths coincide (Optimal under Proposed, Time
#: division on the path of Optimal precoder only) are drawn thin and dashed over a
#: thick line, with smaller markers, so that both stay visible.
_TRAJECTORY_STYLES: dict[str, dict[str, Any]] = {
    "upper-bound": {"linestyle": (0, (4, 1.5)), "linewidth": 1.0, "markersize": 5.5, "zorder": 2.6},
    "proposed": {"linestyle": "-", "linewidth": 2.6, "markersize": 7.5, "zorder": 2.3},
    "optimal": {"linestyle": (0, (2.5, 1.5)), "linewidth": 1.0, "markersize": 4.5, "zorder": 2.7},
    "precoder-only": {"linestyle": "-", "linewidth": 2.6, "markersize": 7.5, "zorder": 2.2},
    "time-division": {"linestyle": (0, (2.5, 1.5)), "linewidth": 1.0, "markersize": 4.5, "zorder": 2.5},
}


def _trajectory_style(scheme: str, alone: bool = False) -> dict[str, Any]:
    st = dict(_scheme_style(scheme))
    if alone:  # nothing to tell apart: the scheme's own line, a solid one
        st.update({"linestyle": "-", "linewidth": 1.3, "markersize": 6.0, "zorder": 2.5})
    else:
        st.update(_TRAJECTORY_STYLES.get(scheme, {"linewidth": 1.2, "markersize": 5.0}))
    st["marker"] = st.get("marker") or "D"
    return st


def _same_path(a: Solution, b: Solution, t0: float, t1: float) -> bool:
    """Whether two solutions fly the same path and sense at the same places in [t0, t1]."""
    t = np.unique(np.concatenate([[t0, t1], a.times, b.times]))
    t = t[(t >= t0) & (t <= t1)]
    scale = 1e-9 * max(a.params.target_distance, a.params.altitude)
    if np.max(np.abs(a.position(t) - b.position(t))) > scale:
        return False
    sa = [(s.start, s.position) for s in a.sensing if s.end > t0 and s.start < t1]
    sb = [(s.start, s.position) for s in b.sensing if s.end > t0 and s.start < t1]
    return len(sa) == len(sb) and bool(np.allclose(sa, sb, rtol=0.0, atol=scale)) if sa else not sb


def _draw_trajectory(ax: Axes, sols: Sequence[Solution], frames: tuple[int, int] | None,
                     legend: bool | str = True) -> None:
    t0, t1 = _window(sols[0], frames)
    p = sols[0].params
    labels, lows, highs = [], [0.0, p.target_distance], [0.0, p.target_distance]
    for k, sol in enumerate(sols):
        st = _trajectory_style(sol.scheme, alone=len(sols) == 1)
        inside = (sol.times > t0) & (sol.times < t1)
        t = np.concatenate([[t0], sol.times[inside], [t1]])
        x = sol.position(t)
        lows.append(float(x.min()))
        highs.append(float(x.max()))
        label = st["label"]
        twin = next((o for o in sols[:k] if _same_path(o, sol, t0, t1)), None)
        if twin is not None:
            label += f" (= path of {_scheme_style(twin.scheme)['label']})"
        if sol.free_endpoints:
            label += r" ($x(0)$, $x(T)$ free)"
        labels.append(label)
        ax.plot(t, x, color=st["color"], linestyle=st["linestyle"], linewidth=st["linewidth"],
                zorder=st["zorder"], label=label, solid_capstyle="butt", dash_capstyle="butt")
        hov = [s for s in sol.sensing if s.end > t0 and s.start < t1]
        if hov:
            mid = np.clip([0.5 * (s.start + s.end) for s in hov], t0, t1)
            pos = np.array([s.position for s in hov])
            # A thick tick shows the hover itself; the marker makes it visible at any zoom.
            ax.hlines(pos, [max(s.start, t0) for s in hov], [min(s.end, t1) for s in hov],
                      colors=st["color"], linewidth=3.0, zorder=3)
            ax.plot(mid, pos, linestyle="none", marker=st["marker"], markerfacecolor="none",
                    markeredgecolor=st["color"],
                    markersize=st["markersize"] if len(hov) <= 20 else 3,
                    markeredgewidth=0.9, zorder=3.5 + 0.1 * st["zorder"], clip_on=False)
        if sol.free_endpoints:
            for te, ha, dx in ((0.0, "left", 6), (p.duration, "right", -6)):
                if t0 <= te <= t1:
                    ax.annotate("free\nendpoint", xy=(te, float(sol.position(te))),
                                xytext=(dx, -14), textcoords="offset points", ha=ha, va="top",
                                fontsize=6, color=st["color"],
                                arrowprops={"arrowstyle": "-", "color": st["color"], "linewidth": 0.5})
    ax.axhline(0.0, color="0.35", linestyle="--", linewidth=0.7, zorder=1)
    ax.axhline(p.target_distance, color="0.35", linestyle="--", linewidth=0.7, zorder=1)
    lo, hi = min(lows), max(highs)
    pad = 0.09 * max(hi - lo, p.altitude)
    ax.set_ylim(lo - pad, hi + pad)  # room for the labels and the markers on the lines
    trans = ax.get_yaxis_transform()
    ax.text(0.995, 0.0, "user", transform=trans, ha="right", va="bottom", fontsize=6.5, color="0.3")
    ax.text(0.995, p.target_distance, "target", transform=trans, ha="right", va="bottom",
            fontsize=6.5, color="0.3")
    if frames is not None:
        for l in range(int(round(t0 / p.frame_length)), int(round(t1 / p.frame_length)) + 1):
            ax.axvline(l * p.frame_length, color="0.8", linewidth=0.5, zorder=0.5)
    ax.set_xlim(t0, t1)
    ax.set_xlabel("Time $t$ [s]")
    ax.set_ylabel("UAV position $x$ [m]")
    if legend:
        handles = []
        for sol, label in zip(sols, labels):
            st = _trajectory_style(sol.scheme, alone=len(sols) == 1)
            handles.append(Line2D([], [], color=st["color"], linestyle=st["linestyle"],
                                  linewidth=st["linewidth"], marker=st["marker"],
                                  markersize=st["markersize"], markerfacecolor="none", label=label))
        handles.append(Line2D([], [], color="0.3", linestyle="none", marker="o", markersize=5,
                              markerfacecolor="none", label=r"marker: sensing ($\tau_0$ hover)"))
        if legend == "below":
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=_below_axes(ax),
                      ncols=1 if any(len(h.get_label()) > 30 for h in handles) else 2,
                      borderaxespad=0.0)
        else:
            ax.legend(handles=handles, loc="best", ncols=1 if len(handles) <= 3 else 2)


def plot_trajectory(solution_or_list: Solution | Iterable[Solution], ax: Axes | None = None,
                    frames: tuple[int, int] | None = None, *, title: str | None = None) -> Axes:
    """Plot the UAV position ``x(t)`` of one or more solutions, sensing marked.

    Parameters
    ----------
    solution_or_list : Solution or sequence of Solution
        All on the same scenario (the first one's parameters set the window and the
        user/target lines).
    ax : matplotlib Axes, optional
    frames : (first, last), optional
        Show only frames ``first..last`` (1-based, inclusive), with frame boundaries
        as thin vertical lines.
    title : str, optional

    Returns
    -------
    Axes
        Each sensing interval is a thick tick at its hover position with the scheme's
        marker; dashed lines mark the user (``x = 0``) and target (``x = D``).
    """
    sols = _as_solutions(solution_or_list)
    with style():
        created = ax is None
        ax = _new_axes(ax, height=3.2 if len(sols) > 2 else 2.5)
        _draw_trajectory(ax, sols, frames, legend="below" if created and len(sols) > 2 else True)
        if title:
            ax.set_title(title)
        _finish_axes(ax)
    return ax


def _rate_samples(sol: Solution, t0: float, t1: float, n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``R(t)`` on ``[t0, t1]``, resolving the jumps at the sensing edges."""
    p = sol.params
    eps = 1e-9 * p.duration
    edges = np.array([e for s in sol.sensing for e in (s.start, s.end)])
    t = np.concatenate([np.linspace(t0, t1, n), sol.times, edges, edges - eps])
    t = np.unique(np.clip(t, t0, t1))
    return t, sol.rate(t)


#: Frames :func:`plot_solution` shows when none are given: a hundred frames of
#: hover-fly-hover are an unreadable sawtooth, three show the pattern.
DEFAULT_FRAMES = (1, 3)


def window_average(solution: Solution, t0: float, t1: float) -> float:
    """Exact average rate [bit/s/Hz] of ``solution`` over ``[t0, t1]``.

    The same route as the solution's own throughput (exact flight integrals, each
    sensing interval's MRT rate replaced by its precoder's), restricted to the
    window; sensing intervals count for the part inside it.
    """
    from .flight import segment_throughput
    from .model import communication_rate

    p = solution.params
    if not 0.0 <= t0 < t1 <= p.duration:
        raise ValueError(f"window: need 0 <= t0 < t1 <= T = {p.duration:g} s, got [{t0:g}, {t1:g}]")
    inside = (solution.times > t0) & (solution.times < t1)
    t = np.concatenate([[t0], solution.times[inside], [t1]])
    x = solution.position(t)
    total = float(segment_throughput(p, x[:-1], x[1:], np.diff(t)).sum())
    for s in solution.sensing:
        overlap = min(s.end, t1) - max(s.start, t0)
        if overlap > 0:
            total += overlap * (s.rate - float(communication_rate(p, s.position)))
    return total / (t1 - t0)


def plot_solution(solution: Solution, path: str | PathLike[str] | None = None, *,
                  frames: tuple[int, int] | str | None = None) -> Figure:
    """Two stacked panels: ``x(t)`` with sensing marked, and the rate ``R(t)``.

    The sensing hovers carry the scheme's marker in the upper panel and show as
    dips (or drops to zero for time division) of ``R(t)`` in the lower one. The
    dashed line is the average rate over the frames shown (its label says which);
    the title gives the average over the whole flight.

    Parameters
    ----------
    solution : Solution
    path : path-like, optional
        If given, the figure is saved there (format from the suffix).
    frames : (first, last) or "all", optional
        Frames to show (1-based, inclusive). Default :data:`DEFAULT_FRAMES` (the
        first three, or all if there are fewer); ``"all"`` for the whole flight.

    Returns
    -------
    Figure
    """
    if not isinstance(solution, Solution):
        raise TypeError(f"solution: expected a Solution, got {type(solution).__name__}")
    p = solution.params
    if frames is None:
        frames = (DEFAULT_FRAMES[0], min(DEFAULT_FRAMES[1], p.frames))
    elif isinstance(frames, str):
        if frames != "all":
            raise ValueError(f"frames: expected (first, last) or 'all', got {frames!r}")
        frames = (1, p.frames)
    with style():
        fig = plt.figure(figsize=(COLUMN_WIDTH, 4.2), layout="constrained")
        ax_x, ax_r = fig.subplots(2, 1, sharex=True)
        _draw_trajectory(ax_x, [solution], frames, legend=False)
        ax_x.set_xlabel("")
        t0, t1 = _window(solution, frames)
        first, last = int(round(t0 / p.frame_length)) + 1, int(round(t1 / p.frame_length))
        t, r = _rate_samples(solution, t0, t1)
        st = _scheme_style(solution.scheme)
        ax_r.plot(t, r, color=st["color"], linewidth=0.9)
        whole = first == 1 and last == p.frames
        shown = "whole flight" if whole else (f"frame {first}" if first == last else f"frames {first}-{last}")
        avg = solution.average_rate if whole else window_average(solution, t0, t1)
        ax_r.axhline(avg, color="0.3", linestyle="--", linewidth=0.7,
                     label=f"average over {shown}: {avg:.4f}")
        lo, hi = float(np.min(r)), float(np.max(r))
        pad = 0.08 * max(hi - lo, 1e-3 * max(abs(hi), 1.0))
        ax_r.set_ylim(lo - pad, hi + 3.5 * pad)  # room for the legend above the curve
        ax_r.set_xlim(t0, t1)
        ax_r.set_xlabel("Time $t$ [s]")
        ax_r.set_ylabel("Rate $R(t)$ [bit/s/Hz]")
        ax_r.legend(loc="upper right")
        for ax in (ax_x, ax_r):
            _finish_axes(ax)
        frames_note = "" if whole else f"\n({shown} of {p.frames} shown)"
        ax_x.set_title(f"{st['label']}: {solution.average_rate:.4f} bit/s/Hz over "
                       f"T = {p.duration:g} s{frames_note}")
        if path is not None:
            fig.savefig(path)
    return fig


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
    return status is None or str(status).lower() in ("ok", "cached", "")


def plot_sweep(result: Any, x: str, *, group: str | None = None, schemes: Sequence[str] | None = None,
               ax: Axes | None = None, xscale: str = "linear", yscale: str = "linear",
               transform: Callable[[np.ndarray], np.ndarray] | None = None,
               xlabel: str | None = None, ylabel: str = _RATE_LABEL,
               group_format: Callable[[Any], str] | None = None,
               title: str | None = None, legend: bool | str = True,
               highlight: Mapping[str, Any] | None = None,
               vlines: Sequence[tuple[float, str]] = ()) -> Axes:
    """Average rate versus a varied field: one line per scheme and group value.

    A scheme whose curves coincide for every group value (e.g. "Time division",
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

    Returns
    -------
    Axes
        Colors and markers identify schemes (the same in every figure), linestyles
        the groups; the legend lists the two separately.
    """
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
        chosen = [s for s in _PLOT_ORDER if s in present] + [s for s in present if s not in _PLOT_ORDER]
    else:
        chosen = list(schemes)
        unknown = [s for s in chosen if s not in present]
        if unknown:
            raise ValueError(f"schemes: {', '.join(unknown)} not in the sweep result "
                             f"(it holds {', '.join(present)})")
    group_values = sorted(set(groups_col.tolist()), key=lambda v: (v is None, v))
    fmt = group_format or (_default_group_format(group) if group is not None else str)
    with style():
        created = ax is None
        ax = _new_axes(ax, height=3.3 if legend is True else 2.4)
        merged: set[str] = set()
        near: dict[str, float] = {}  # scheme -> largest relative spread of its nearly equal curves
        stars: list[tuple[float, float]] = []
        marked = {name: _column(result, name) for name in (highlight or {})}
        for scheme in chosen:
            st = _scheme_style(scheme)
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
                        "varies too, pass it as group= (or filter the result first)")
                order = np.argsort(xv)
                rows = np.nonzero(sel)[0][order]
                curves.append((g_idx, gv, xv[order], rate[sel][order], rows))
            same = len(curves) > 1 and all(
                np.array_equal(c[2], curves[0][2])
                and np.allclose(c[3], curves[0][3], rtol=1e-9, atol=0.0) for c in curves[1:])
            if same:
                merged.add(scheme)
                curves = curves[:1]
            elif len(curves) > 1 and all(np.array_equal(c[2], curves[0][2]) for c in curves[1:]):
                ys = np.array([c[3] for c in curves])
                spread = float(np.max((ys.max(axis=0) - ys.min(axis=0)) / np.abs(ys).max(axis=0)))
                if spread < _NEAR:
                    near[scheme] = spread
            for g_idx, gv, xv, yv, rows in curves:
                linestyle = (_GROUP_LINESTYLES[g_idx % len(_GROUP_LINESTYLES)]
                             if group is not None and not same else st.get("linestyle", "-"))
                ax.plot(xv, yv, color=st["color"], marker=st["marker"],
                        markerfacecolor="none", markeredgewidth=0.8, linestyle=linestyle,
                        linewidth=st.get("linewidth"), zorder=st.get("zorder", 2))
                if highlight:
                    for k, row in enumerate(rows):
                        if all(_matches(marked[name][row], value)
                               for name, value in highlight.items() if not (same and name == group)):
                            stars.append((xv[k], yv[k]))
        if stars:
            pts = np.array(stars)
            ax.plot(pts[:, 0], pts[:, 1], linestyle="none", marker="*", markersize=8,
                    markerfacecolor="gold", markeredgecolor="black", markeredgewidth=0.5,
                    zorder=4, clip_on=False)
        for xv_line, text in vlines:
            xl = float(np.asarray(transform(np.array([xv_line], dtype=float)))[0]) if transform else float(xv_line)
            ax.axvline(xl, label=text, zorder=0.8, **_VLINE_STYLE)
        ax.set_xscale(xscale)
        ax.set_yscale(yscale)
        ax.set_xlabel(xlabel if xlabel is not None else FIELD_LABELS.get(x, x))
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        if legend:
            every = _FIELD_SYMBOLS.get(group, (group, ""))[0] if group is not None else ""
            handles = [Line2D([], [], color=_scheme_style(s)["color"], marker=_scheme_style(s)["marker"],
                              markerfacecolor="none", linewidth=_scheme_style(s).get("linewidth"),
                              linestyle=(_scheme_style(s).get("linestyle", "-")
                                         if group is None or s in merged else "-"),
                              label=_scheme_style(s)["label"]
                              # on a second line: the legend keeps two narrow columns
                              + (f"\n(one curve: same for all {every})" if s in merged else "")
                              + (f"\n({every} curves within {_percent(near[s])})" if s in near else ""))
                       for s in chosen]
            handles += [Line2D([], [], label=text, **_VLINE_STYLE) for _, text in vlines]
            if stars:
                handles.append(Line2D([], [], linestyle="none", marker="*", markersize=8,
                                      markerfacecolor="gold", markeredgecolor="black",
                                      markeredgewidth=0.5, label="default point"))
            if group is not None and len(group_values) > 1:
                handles += [Line2D([], [], color="0.3",
                                   linestyle=_GROUP_LINESTYLES[i % len(_GROUP_LINESTYLES)],
                                   label=fmt(gv)) for i, gv in enumerate(group_values)]
            if legend == "below" or (legend is True and created):
                # Outside the axes, under the x label: never hides a curve.
                ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=_below_axes(ax),
                          ncols=2, borderaxespad=0.0)
            else:
                ax.legend(handles=handles, loc="best" if legend is True else legend,
                          ncols=2 if len(handles) > 5 else 1)
        if xscale == "log":
            _log_ticks(ax.xaxis)
        if yscale == "log":
            _log_ticks(ax.yaxis)
        _finish_axes(ax)
    return ax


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
