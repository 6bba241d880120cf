"""Animation of a network solution: the UAV flying over the map, slot by slot.

Each frame shows one slot ``n``: the users, the targets with their sensing discs,
the path flown so far and the UAV at ``q[n]``; a line to the served user, who is
ringed; in a sensing slot a beam toward the sensed target. Under the map the rate
per slot ``R[n]`` and its running average ``(1/(n+1)) sum_{i<=n} R[i]`` (the
objective of (J-12) at the end) grow with time. Frames are at most ``max_frames``
slots, evenly spaced, each moved onto a sensing slot of its window when there is
one (:func:`ipsac.plotting.animate.snap_to_events`), so no beam is skipped by
the sampling. Written by :func:`ipsac.plotting.animate.write_animation`.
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

from ipsac.network.plotting import draw_map, user_colors
from ipsac.network.solution import NetworkSolution
from ipsac.plotting.animate import (
    DEFAULT_DPI,
    DEFAULT_FPS,
    DEFAULT_MAX_FRAMES,
    beam_polygon,
    check_animation_options,
    check_animation_path,
    even_indices,
    snap_to_events,
    write_animation,
)
from ipsac.plotting.style import COLUMN_WIDTH, scheme_label, scheme_style, style

__all__ = [
    "FIGSIZE",
    "animation_slots",
    "running_average",
    "network_scene",
    "draw_network_frame",
    "animate_network_solution",
]

#: Figure size [in] of a network animation (times ``dpi`` gives the pixels).
FIGSIZE = (COLUMN_WIDTH, 4.6)

_BEAM = "#d62728"


def animation_slots(sol: NetworkSolution, max_frames: int = DEFAULT_MAX_FRAMES) -> NDArray[np.int_]:
    """The slot shown by each frame, shape ``(min(N, max_frames),)``, increasing.

    :func:`ipsac.plotting.animate.even_indices` of the ``N`` slots, each moved onto
    the first sensing slot of its window; the last frame is slot ``N - 1``.
    """
    base = even_indices(sol.scenario.num_slots, max_frames)
    return snap_to_events(base, sol.sensing_slots)


def running_average(sol: NetworkSolution) -> NDArray[np.float64]:
    """Running average rate ``(1/(n+1)) sum_{i<=n} R[i]`` [bit/s/Hz], shape (N,)."""
    return np.cumsum(sol.rate) / np.arange(1, sol.rate.size + 1)


@dataclass
class NetworkScene:
    """The figure of a network animation and the artists each frame moves."""

    sol: NetworkSolution
    fig: Figure
    t: NDArray[np.float64]
    average: NDArray[np.float64]
    artists: dict[str, Any]


def network_scene(sol: NetworkSolution, dpi: float = DEFAULT_DPI) -> NetworkScene:
    """Draw what stays (map, axes, limits) and create the artists the frames move."""
    if not isinstance(sol, NetworkSolution):
        raise TypeError(f"sol: expected a NetworkSolution, got {type(sol).__name__}")
    sc = sol.scenario
    st = scheme_style(sol.scheme)
    t = (np.arange(sc.num_slots) + 0.5) * sc.slot
    average = running_average(sol)
    with style():
        fig = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
        ax_q, ax_r = fig.subplots(2, 1, height_ratios=[1.6, 1.0])
        draw_map(ax_q, sc)
        ax_q.plot(sol.q[:, 0], sol.q[:, 1], color="0.8", linewidth=0.6, zorder=1)
        art: dict[str, Any] = {
            "trail": ax_q.plot([], [], color=st["color"], linewidth=1.0, zorder=2)[0],
            "link": ax_q.plot([], [], color="0.25", linewidth=0.7, zorder=3)[0],
            "ring": ax_q.plot(
                [], [], marker="o", markersize=9, markerfacecolor="none", markeredgewidth=1.2
            )[0],
            "beam": ax_q.add_patch(
                Polygon(np.zeros((3, 2)), closed=True, color=_BEAM, alpha=0.35, lw=0, zorder=2.5)
            ),
            "uav": ax_q.plot([], [], marker="o", color="k", markersize=5, zorder=6)[0],
        }
        _map_axes(ax_q)
        art["slot_rate"] = ax_r.plot([], [], color="0.6", linewidth=0.6, label="$R[n]$")[0]
        art["average"] = ax_r.plot(
            [], [], color=st["color"], linewidth=1.4, label="running average"
        )[0]
        top = float(np.max(sol.rate)) if sol.rate.size else 1.0
        ax_r.set_xlim(0.0, sc.duration)
        ax_r.set_ylim(0.0, 1.12 * top if top > 0 else 1.0)
        ax_r.set_xlabel("t [s]")
        ax_r.set_ylabel("R [bit/s/Hz]")
        ax_r.legend(loc="lower right", fontsize=6, frameon=False, ncol=2)
        ax_r.grid(True, linewidth=0.3)
        art["title"] = ax_q.set_title(" \n ")  # room for two lines
        fig.draw_without_rendering()  # lay out once: the frames must not jitter
        fig.set_layout_engine(None)  # no engine: savefig then draws once per frame
    return NetworkScene(sol, fig, t, average, art)


def _map_axes(ax: Any) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3)
    handles = [
        Line2D([], [], marker="o", color="k", linestyle="none", markersize=4, label="UAV"),
        Line2D([], [], color="0.25", linewidth=0.7, label="served user"),
        Line2D([], [], color=_BEAM, alpha=0.5, linewidth=4, label="sensing beam"),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=5.5, frameon=True, framealpha=0.8)


def draw_network_frame(scene: NetworkScene, n: int) -> list[Artist]:
    """Move the artists of ``scene`` to slot ``n`` (0-based); the artists changed."""
    sol, art = scene.sol, scene.artists
    sc = sol.scenario
    q = sol.q[n]
    art["trail"].set_data(sol.q[: n + 1, 0], sol.q[: n + 1, 1])
    art["uav"].set_data([q[0]], [q[1]])
    k = int(sol.user[n])
    if k >= 0:
        u = sc.user_xy[k]
        art["link"].set_data([q[0], u[0]], [q[1], u[1]])
        art["ring"].set_data([u[0]], [u[1]])
        art["ring"].set_markeredgecolor(user_colors(sc.num_users)[k])
    art["link"].set_visible(k >= 0)
    art["ring"].set_visible(k >= 0)
    j = int(sol.target[n])
    if j >= 0:
        art["beam"].set_xy(beam_polygon(q, sc.target_xy[j], 0.12))
    art["beam"].set_visible(j >= 0)
    art["slot_rate"].set_data(scene.t[: n + 1], sol.rate[: n + 1])
    art["average"].set_data(scene.t[: n + 1], scene.average[: n + 1])
    sensing = f", sensing target {j}" if j >= 0 else ""
    art["title"].set_text(
        f"{scheme_label(sol.scheme)}: slot {n + 1}/{sc.num_slots}, "
        f"t = {scene.t[n]:.4g} s{sensing}\nrunning average {scene.average[n]:.4g} bit/s/Hz"
    )
    return list(art.values())


def animate_network_solution(
    sol: NetworkSolution,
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
    sol : NetworkSolution
    path : path-like
    max_frames : int
        Frames at most (:func:`animation_slots`).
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
    scene = network_scene(sol, dpi)
    slots = animation_slots(sol, max_frames)
    with style():
        return write_animation(
            scene.fig,
            lambda i: draw_network_frame(scene, int(slots[i])),
            slots.size,
            path,
            moving=list(scene.artists.values()),
            fps=fps,
            dpi=dpi,
            what=what,
        )
