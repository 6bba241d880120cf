"""Plots of solutions and sweeps, sized for an IEEE column (3.5 in wide).

Only the plotting modules (this one and the two named below) import matplotlib; the
numerical core never imports it. Every function draws into ``ax`` if given (creating a figure with
constrained layout otherwise), returns the Axes (or the Figure for multi-panel
plots), and rejects keyword arguments it does not know.

Schemes keep one color and marker across all figures (:data:`SCHEME_STYLES`), and
are labelled with the paper's names ("Upper bound", "Proposed", "Optimal precoder
only", "Time division") plus ipsac's certified optimum, "Optimal (DP)".

Layout: this module holds the trajectory and solution plots; the shared styles and
axes helpers are in :mod:`ipsac.plotting.style`, the sweep plots in
:mod:`ipsac.plotting.sweep`; every public name of both is re-exported here.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from os import PathLike
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ipsac.core.files import save_figure
from ipsac.letter.flight import segment_throughput
from ipsac.letter.model import communication_rate
from ipsac.letter.solution import Solution
from ipsac.plotting.style import (
    COLUMN_WIDTH,
    SCHEME_STYLES,
    below_axes,
    finish_axes,
    new_axes,
    scheme_label,
    scheme_style,
    stamp,
    style,
)
from ipsac.plotting.sweep import FIELD_LABELS, PLOT_ORDER, format_number, plot_sweep

__all__ = [
    "SCHEME_STYLES",
    "FIELD_LABELS",
    "PLOT_ORDER",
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
    "time-division": {
        "linestyle": (0, (2.5, 1.5)),
        "linewidth": 1.0,
        "markersize": 4.5,
        "zorder": 2.5,
    },
}


def _trajectory_style(scheme: str, alone: bool = False) -> dict[str, Any]:
    st = dict(scheme_style(scheme))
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


def _draw_trajectory(
    ax: Axes, sols: Sequence[Solution], frames: tuple[int, int] | None, legend: bool | str = True
) -> None:
    """Draw every solution's ``x(t)`` over the window of ``frames``, with its hovers."""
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
            label += f" (= path of {scheme_style(twin.scheme)['label']})"
        if sol.free_endpoints:
            label += r" ($x(0)$, $x(T)$ free)"
        labels.append(label)
        ax.plot(
            t,
            x,
            color=st["color"],
            linestyle=st["linestyle"],
            linewidth=st["linewidth"],
            zorder=st["zorder"],
            label=label,
            solid_capstyle="butt",
            dash_capstyle="butt",
        )
        _draw_hovers(ax, sol, st, t0, t1)
        if sol.free_endpoints:
            _mark_free_endpoints(ax, sol, st, t0, t1)
    _draw_frame(ax, p, t0, t1, frames, min(lows), max(highs))
    if legend:
        _trajectory_legend(ax, sols, labels, legend)


def _draw_hovers(ax: Axes, sol: Solution, st: dict[str, Any], t0: float, t1: float) -> None:
    """A thick tick for each sensing hover inside ``[t0, t1]`` and a marker at its middle."""
    hov = [s for s in sol.sensing if s.end > t0 and s.start < t1]
    if not hov:
        return
    mid = np.clip([0.5 * (s.start + s.end) for s in hov], t0, t1)
    pos = np.array([s.position for s in hov])
    # A thick tick shows the hover itself; the marker makes it visible at any zoom.
    ax.hlines(
        pos,
        [max(s.start, t0) for s in hov],
        [min(s.end, t1) for s in hov],
        colors=st["color"],
        linewidth=3.0,
        zorder=3,
    )
    ax.plot(
        mid,
        pos,
        linestyle="none",
        marker=st["marker"],
        markerfacecolor="none",
        markeredgecolor=st["color"],
        markersize=st["markersize"] if len(hov) <= 20 else 3,
        markeredgewidth=0.9,
        zorder=3.5 + 0.1 * st["zorder"],
        clip_on=False,
    )


def _mark_free_endpoints(ax: Axes, sol: Solution, st: dict[str, Any], t0: float, t1: float) -> None:
    """Annotate ``x(0)`` and ``x(T)`` of a free-endpoint solution where they are in view."""
    for te, ha, dx in ((0.0, "left", 6), (sol.params.duration, "right", -6)):
        if t0 <= te <= t1:
            ax.annotate(
                "free\nendpoint",
                xy=(te, float(sol.position(te))),
                xytext=(dx, -14),
                textcoords="offset points",
                ha=ha,
                va="top",
                fontsize=6,
                color=st["color"],
                arrowprops={"arrowstyle": "-", "color": st["color"], "linewidth": 0.5},
            )


def _draw_frame(
    ax: Axes,
    p: Any,
    t0: float,
    t1: float,
    frames: tuple[int, int] | None,
    lo: float,
    hi: float,
) -> None:
    """User and target lines, limits ``[lo, hi]`` padded, frame boundaries and axis labels."""
    ax.axhline(0.0, color="0.35", linestyle="--", linewidth=0.7, zorder=1)
    ax.axhline(p.target_distance, color="0.35", linestyle="--", linewidth=0.7, zorder=1)
    pad = 0.09 * max(hi - lo, p.altitude)
    ax.set_ylim(lo - pad, hi + pad)  # room for the labels and the markers on the lines
    trans = ax.get_yaxis_transform()
    ax.text(0.995, 0.0, "user", transform=trans, ha="right", va="bottom", fontsize=6.5, color="0.3")
    ax.text(
        0.995,
        p.target_distance,
        "target",
        transform=trans,
        ha="right",
        va="bottom",
        fontsize=6.5,
        color="0.3",
    )
    if frames is not None:
        for l in range(int(round(t0 / p.frame_length)), int(round(t1 / p.frame_length)) + 1):
            ax.axvline(l * p.frame_length, color="0.8", linewidth=0.5, zorder=0.5)
    ax.set_xlim(t0, t1)
    ax.set_xlabel("Time $t$ [s]")
    ax.set_ylabel("UAV position $x$ [m]")


def _trajectory_legend(
    ax: Axes, sols: Sequence[Solution], labels: Sequence[str], legend: bool | str
) -> None:
    """One legend entry per scheme plus the sensing marker (``"below"``: under the axes)."""
    handles = []
    for sol, label in zip(sols, labels):
        st = _trajectory_style(sol.scheme, alone=len(sols) == 1)
        handles.append(
            Line2D(
                [],
                [],
                color=st["color"],
                linestyle=st["linestyle"],
                linewidth=st["linewidth"],
                marker=st["marker"],
                markersize=st["markersize"],
                markerfacecolor="none",
                label=label,
            )
        )
    handles.append(
        Line2D(
            [],
            [],
            color="0.3",
            linestyle="none",
            marker="o",
            markersize=5,
            markerfacecolor="none",
            label=r"marker: sensing ($\tau_0$ hover)",
        )
    )
    if legend == "below":
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 0.0),
            bbox_transform=below_axes(ax),
            ncols=1 if any(len(str(h.get_label())) > 30 for h in handles) else 2,
            borderaxespad=0.0,
        )
    else:
        ax.legend(handles=handles, loc="best", ncols=1 if len(handles) <= 3 else 2)


def plot_trajectory(
    solution_or_list: Solution | Iterable[Solution],
    ax: Axes | None = None,
    frames: tuple[int, int] | None = None,
    *,
    title: str | None = None,
) -> Axes:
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
        ax = new_axes(ax, height=3.2 if len(sols) > 2 else 2.5)
        _draw_trajectory(ax, sols, frames, legend="below" if created and len(sols) > 2 else True)
        if title:
            ax.set_title(title)
        finish_axes(ax)
    return ax


def _rate_samples(
    sol: Solution, t0: float, t1: float, n: int = 2000
) -> tuple[np.ndarray, np.ndarray]:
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


def plot_solution(
    solution: Solution,
    path: str | PathLike[str] | None = None,
    *,
    frames: tuple[int, int] | str | None = None,
) -> Figure:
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
        st = scheme_style(solution.scheme)
        ax_r.plot(t, r, color=st["color"], linewidth=0.9)
        whole = first == 1 and last == p.frames
        shown = (
            "whole flight"
            if whole
            else (f"frame {first}" if first == last else f"frames {first}-{last}")
        )
        avg = solution.average_rate if whole else window_average(solution, t0, t1)
        ax_r.axhline(
            avg,
            color="0.3",
            linestyle="--",
            linewidth=0.7,
            label=f"average over {shown}: {avg:.4f}",
        )
        lo, hi = float(np.min(r)), float(np.max(r))
        pad = 0.08 * max(hi - lo, 1e-3 * max(abs(hi), 1.0))
        ax_r.set_ylim(lo - pad, hi + 3.5 * pad)  # room for the legend above the curve
        ax_r.set_xlim(t0, t1)
        ax_r.set_xlabel("Time $t$ [s]")
        ax_r.set_ylabel("Rate $R(t)$ [bit/s/Hz]")
        ax_r.legend(loc="upper right")
        for ax in (ax_x, ax_r):
            finish_axes(ax)
        frames_note = "" if whole else f"\n({shown} of {p.frames} shown)"
        ax_x.set_title(
            f"{st['label']}: {solution.average_rate:.4f} bit/s/Hz over "
            f"T = {p.duration:g} s{frames_note}"
        )
        if path is not None:
            save_figure(fig, path, formats=None)  # atomic; never over a device or FIFO
    return fig
