"""Animation of a letter solution: the UAV on the line between the user and the target.

Each frame shows one instant ``t``: the ground line with the user at ``x = 0`` and the
target at ``x = D``, the UAV at ``(x(t), H)`` with its link to the user, and during a
sensing interval a beam toward the target. Under it the rate ``R(t)`` and its running
average ``(1/t) int_0^t R`` (the objective of (P1) at ``t = T``) grow with time.
Frames are ``max_frames`` instants evenly spaced over ``[0, T]``, each moved onto the
middle of a sensing interval of its window when there is one
(:func:`ipsac.plotting.animate.snap_to_events`), so the sampling skips no sensing.
Written by :func:`ipsac.plotting.animate.write_animation`.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from numpy.typing import NDArray

from ipsac.letter.solution import Solution
from ipsac.plotting.animate import (
    DEFAULT_DPI,
    DEFAULT_FPS,
    DEFAULT_MAX_FRAMES,
    beam_polygon,
    check_animation_options,
    check_animation_path,
    snap_to_events,
    write_animation,
)
from ipsac.plotting.style import COLUMN_WIDTH, scheme_label, scheme_style, style

__all__ = [
    "FIGSIZE",
    "animation_times",
    "rate_trace",
    "letter_scene",
    "draw_letter_frame",
    "animate_solution",
]

#: Figure size [in] of a letter animation (times ``dpi`` gives the pixels).
FIGSIZE = (COLUMN_WIDTH, 3.6)

_BEAM = "#d62728"


def animation_times(sol: Solution, max_frames: int = DEFAULT_MAX_FRAMES) -> NDArray[np.float64]:
    """The instant [s] shown by each frame, shape ``(max_frames,)``, increasing.

    ``max_frames`` instants evenly spaced over ``[0, T]`` (only ``T`` for one frame),
    each moved onto the middle of the first sensing interval whose middle lies in
    its window; the last frame is ``T``.
    """
    T = sol.params.duration
    base = np.linspace(0.0, T, max_frames) if max_frames > 1 else np.array([T])
    mids = np.array([0.5 * (s.start + s.end) for s in sol.sensing], dtype=float)
    return snap_to_events(base, mids)


def rate_trace(
    sol: Solution, samples: int = 2000
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``R(t)`` on a grid that resolves the sensing edges, and its running average.

    Returns
    -------
    t, rate, average : ndarray, shape (S,)
        Instants [s], ``R(t)`` [bit/s/Hz], and ``(1/t) int_0^t R`` by the trapezoid
        rule on the grid (``R(0)`` at ``t = 0``), for display.
    """
    T = sol.params.duration
    edges = np.array([e for s in sol.sensing for e in (s.start, s.end)], dtype=float)
    t = np.concatenate([np.linspace(0.0, T, samples), sol.times, edges, edges - 1e-9 * T])
    t = np.unique(np.clip(t, 0.0, T))
    r = sol.rate(t)
    area = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(t))])
    average = np.divide(area, t, out=np.full_like(t, r[0]), where=t > 0)
    return t, r, average


@dataclass
class LetterScene:
    """The figure of a letter animation and the artists each frame moves."""

    sol: Solution
    fig: Figure
    trace: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
    artists: dict[str, Any]


def letter_scene(sol: Solution, dpi: float = DEFAULT_DPI) -> LetterScene:
    """Draw what stays (ground line, user, target, axes) and create the moving artists."""
    if not isinstance(sol, Solution):
        raise TypeError(f"sol: expected a Solution, got {type(sol).__name__}")
    p = sol.params
    st = scheme_style(sol.scheme)
    trace = rate_trace(sol)
    with style():
        fig = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
        ax_x, ax_r = fig.subplots(2, 1, height_ratios=[1.0, 1.0])
        art = _line_axes(ax_x, sol, st["color"])
        art["rate"] = ax_r.plot([], [], color="0.6", linewidth=0.6, label="$R(t)$")[0]
        art["average"] = ax_r.plot(
            [], [], color=st["color"], linewidth=1.4, label="running average"
        )[0]
        top = float(np.max(trace[1]))
        ax_r.set_xlim(0.0, p.duration)
        ax_r.set_ylim(0.0, 1.12 * top if top > 0 else 1.0)
        ax_r.set_xlabel("Time $t$ [s]")
        ax_r.set_ylabel("Rate [bit/s/Hz]")
        ax_r.legend(loc="lower right", fontsize=6, frameon=False, ncol=2)
        ax_r.grid(True, linewidth=0.3)
        art["title"] = ax_x.set_title(" \n ")  # room for two lines
        fig.draw_without_rendering()  # lay out once: the frames must not jitter
        fig.set_layout_engine(None)  # no engine: savefig then draws once per frame
    return LetterScene(sol, fig, trace, art)


def _line_axes(ax: Any, sol: Solution, color: Any) -> dict[str, Any]:
    """The side view: ground, user at 0, target at D, the span flown; the moving artists."""
    p = sol.params
    D, H = p.target_distance, p.altitude
    lo = min(0.0, float(sol.positions.min()))
    hi = max(D, float(sol.positions.max()))
    pad = 0.06 * max(hi - lo, H)
    ax.axhline(0.0, color="0.5", linewidth=0.8, zorder=1)
    ax.plot([lo, hi], [H, H], color="0.85", linewidth=0.6, zorder=1)
    ax.plot([0.0], [0.0], marker="o", color="#1f77b4", markersize=6, linestyle="none", zorder=4)
    ax.plot([D], [0.0], marker="x", color="k", markersize=7, mew=1.4, linestyle="none", zorder=4)
    ax.annotate("user", (0.0, 0.0), xytext=(0, -9), textcoords="offset points", ha="center")
    ax.annotate("target", (D, 0.0), xytext=(0, -9), textcoords="offset points", ha="center")
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_ylim(-0.35 * H, 1.8 * H)  # room for the legend above the UAV
    ax.set_xlabel("Position $x$ [m]")
    ax.set_ylabel("Altitude [m]")
    ax.grid(True, linewidth=0.3)
    handles = [
        Line2D([], [], marker="o", color="k", linestyle="none", markersize=4, label="UAV"),
        Line2D([], [], color="0.25", linewidth=0.7, label="link to user"),
        Line2D([], [], color=_BEAM, alpha=0.5, linewidth=4, label="sensing beam"),
    ]
    ax.legend(handles=handles, loc="upper center", fontsize=5.5, ncol=3, frameon=False)
    return {
        "trail": ax.plot([], [], color=color, linewidth=2.0, alpha=0.6, zorder=2)[0],
        "link": ax.plot([], [], color="0.25", linewidth=0.7, zorder=3)[0],
        "beam": ax.add_patch(
            Polygon(np.zeros((3, 2)), closed=True, color=_BEAM, alpha=0.35, lw=0, zorder=2.5)
        ),
        "uav": ax.plot([], [], marker="o", color="k", markersize=5, zorder=6)[0],
    }


def draw_letter_frame(scene: LetterScene, t: float) -> list[Artist]:
    """Move the artists of ``scene`` to the instant ``t`` [s]; the artists changed."""
    sol, art = scene.sol, scene.artists
    p = sol.params
    H = p.altitude
    x = float(sol.position(t))
    starts = sol.sensing_starts
    k = int(np.searchsorted(starts, t, side="right")) - 1
    interval = sol.sensing[k] if k >= 0 and t < sol.sensing[k].end else None
    grid, rate, average = scene.trace
    shown = grid <= t
    now = float(sol.rate(t))
    art["uav"].set_data([x], [H])
    art["trail"].set_data(sol.position(grid[shown]), np.full(int(shown.sum()), H))
    art["link"].set_data([x, 0.0], [H, 0.0])
    art["link"].set_visible(now > 0)
    if interval is not None:
        art["beam"].set_xy(beam_polygon((x, H), (p.target_distance, 0.0), 0.08))
    art["beam"].set_visible(interval is not None)
    art["rate"].set_data(grid[shown], rate[shown])
    art["average"].set_data(grid[shown], average[shown])
    sensing = f", sensing (frame {interval.frame})" if interval is not None else ""
    art["title"].set_text(
        f"{scheme_label(sol.scheme)}: t = {t:.4g} s of {p.duration:g} s{sensing}\n"
        f"x = {x:.4g} m, R = {now:.4g} bit/s/Hz"
    )
    return list(art.values())


def animate_solution(
    sol: Solution,
    path: str | PathLike[str],
    *,
    max_frames: int = DEFAULT_MAX_FRAMES,
    fps: int = DEFAULT_FPS,
    dpi: float = DEFAULT_DPI,
    what: str = "path",
) -> Path:
    """Write the animation of ``sol`` to ``path`` (``.gif``, or ``.mp4`` with ffmpeg).

    Parameters
    ----------
    sol : Solution
    path : path-like
    max_frames : int
        Frames (:func:`animation_times`).
    fps : int
        Frames per second.
    dpi : float
        Resolution (the frame is :data:`FIGSIZE` times ``dpi``
        pixels).
    what : str
        Named in errors (the CLI passes ``"--animate"``).

    Returns
    -------
    Path

    Raises
    ------
    ParameterError
        A bad suffix, ``.mp4`` without ffmpeg, an unwritable path or a bad option.
    """
    max_frames, fps, dpi = check_animation_options(max_frames, fps, dpi)
    check_animation_path(path, what)  # before the drawing
    scene = letter_scene(sol, dpi)
    times = animation_times(sol, max_frames)
    with style():
        return write_animation(
            scene.fig,
            lambda i: draw_letter_frame(scene, float(times[i])),
            times.size,
            path,
            moving=list(scene.artists.values()),
            fps=fps,
            dpi=dpi,
            what=what,
        )
