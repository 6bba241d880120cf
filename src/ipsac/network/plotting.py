"""Plots of network solutions (the only matplotlib importer of :mod:`ipsac.network`).

:func:`plot_network_solution` draws the 2-D trajectory with the users, the targets
(and their sensing discs), the start and end and the sensing slots marked, and the
rate per slot coloured by the served user. It uses the shared IEEE-column style
(:func:`ipsac.plotting.style.style`).
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import Any, cast

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ipsac.core.errors import ParameterError
from ipsac.core.files import save_figure
from ipsac.network.scenario import Scenario
from ipsac.network.solution import NetworkSolution
from ipsac.plotting.style import COLUMN_WIDTH, style
from ipsac.plotting.sweep import plot_sweep

__all__ = ["plot_network_trajectory", "plot_network_solution", "user_colors", "draw_map"]


def user_colors(k: int) -> list[Any]:
    """One colour per user (matplotlib's ``tab10``, cycled), ``k`` of them."""
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(k)]


def plot_network_trajectory(
    sol: NetworkSolution, ax: Axes | None = None, *, discs: bool = True
) -> Axes:
    """Draw the trajectory of ``sol`` in the horizontal plane.

    Users are filled circles, targets crosses (with their sensing discs if
    ``discs``), ``q_I`` and ``q_F`` a square and a triangle; each sensing slot is a
    dot on the trajectory joined to its target by a thin line.

    Parameters
    ----------
    sol : NetworkSolution
    ax : Axes, optional
        Axes to draw into (a new figure otherwise).
    discs : bool
        Draw each target's sensing-feasible disc.

    Returns
    -------
    Axes
    """
    if not isinstance(sol, NetworkSolution):
        raise TypeError(f"sol: expected a NetworkSolution, got {type(sol).__name__}")
    sc = sol.scenario
    with style():
        if ax is None:
            fig = plt.figure(figsize=(COLUMN_WIDTH, COLUMN_WIDTH), layout="constrained")
            ax = fig.add_subplot()
        if discs:
            _draw_discs(ax, sc)
        ax.plot(sol.q[:, 0], sol.q[:, 1], color="0.2", linewidth=1.0, zorder=2, label="trajectory")
        _draw_sensing(ax, sol)
        _draw_nodes(ax, sc)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{sol.scheme}: {sol.average_rate:.4g} bit/s/Hz")
        ax.legend(loc="best", fontsize=6, frameon=False)
        ax.grid(True, linewidth=0.3)
    return ax


def draw_map(ax: Axes, sc: Scenario) -> None:
    """Users, targets with their sensing discs, q_I and q_F: the map of the figures and animations."""
    for (x, y), r in zip(sc.targets, sc.sensing_radius):
        if np.isfinite(r) and r > 0:
            ax.add_patch(
                Circle((x, y), r, facecolor="0.92", edgecolor="0.7", linewidth=0.4, zorder=0)
            )
    ax.scatter(
        sc.user_xy[:, 0],
        sc.user_xy[:, 1],
        s=18,
        c=user_colors(sc.num_users),
        edgecolors="k",
        linewidths=0.4,
        zorder=4,
    )
    ax.scatter(
        sc.target_xy[:, 0],
        sc.target_xy[:, 1],
        s=22,
        marker="x",
        color="k",
        linewidths=0.8,
        zorder=4,
    )
    for (x, y), marker in ((sc.start, "s"), (sc.end, "^")):
        ax.scatter(x, y, marker=marker, s=18, facecolor="none", edgecolor="k", zorder=5)


def _draw_discs(ax: Axes, sc: Scenario) -> None:
    """Each target's sensing-feasible disc (Lemma 1's radius)."""
    for (x, y), r in zip(sc.targets, sc.sensing_radius):
        if np.isfinite(r):
            ax.add_patch(
                Circle(
                    (x, y), r, facecolor="0.9", edgecolor="0.6", linewidth=0.5, alpha=0.4, zorder=0
                )
            )


def _draw_sensing(ax: Axes, sol: NetworkSolution) -> None:
    """Each sensing slot: a dot on the trajectory joined to its target by a thin line."""
    sc = sol.scenario
    s = sol.sensing_slots
    for n in s:
        v = sc.target_xy[sol.target[n]]
        ax.plot(
            [sol.q[n, 0], v[0]],
            [sol.q[n, 1], v[1]],
            color="#d62728",
            linewidth=0.3,
            alpha=0.6,
            zorder=1,
        )
    ax.scatter(sol.q[s, 0], sol.q[s, 1], s=10, color="#d62728", zorder=3, label="sensing slot")


def _draw_nodes(ax: Axes, sc: Scenario) -> None:
    """Users (filled circles), targets (crosses), ``q_I`` (square) and ``q_F`` (triangle)."""
    ax.scatter(
        sc.user_xy[:, 0],
        sc.user_xy[:, 1],
        s=25,
        c=user_colors(sc.num_users),
        edgecolors="k",
        linewidths=0.4,
        zorder=4,
        label="users",
    )
    ax.scatter(
        sc.target_xy[:, 0],
        sc.target_xy[:, 1],
        s=30,
        marker="x",
        color="k",
        zorder=4,
        label="targets",
    )
    for (x, y), marker, label in ((sc.start, "s", r"$q_I$"), (sc.end, "^", r"$q_F$")):
        ax.scatter(
            x, y, marker=marker, s=25, facecolor="none", edgecolor="k", zorder=5, label=label
        )


def plot_network_solution(sol: NetworkSolution, path: str | PathLike[str] | None = None) -> Figure:
    """Two panels: the trajectory (:func:`plot_network_trajectory`) and the rate per slot.

    The lower panel shows ``R[n]`` against time, coloured by the served user, with
    the sensing slots marked and the average as a dashed line.

    Parameters
    ----------
    sol : NetworkSolution
    path : path-like, optional
        Save the figure there (format from the suffix).

    Returns
    -------
    Figure
    """
    if not isinstance(sol, NetworkSolution):
        raise TypeError(f"sol: expected a NetworkSolution, got {type(sol).__name__}")
    sc = sol.scenario
    with style():
        fig = plt.figure(figsize=(COLUMN_WIDTH, 5.6), layout="constrained")
        ax_q, ax_r = fig.subplots(2, 1, height_ratios=[1.6, 1.0])
        plot_network_trajectory(sol, ax_q)
        t = (np.arange(sc.num_slots) + 0.5) * sc.slot
        colors = user_colors(sc.num_users)
        for k in range(sc.num_users):
            on = sol.user == k
            ax_r.scatter(t[on], sol.rate[on], s=3, color=colors[k], label=f"user {k}")
        s = sol.sensing_slots
        ax_r.scatter(
            t[s],
            sol.rate[s],
            s=12,
            facecolor="none",
            edgecolor="#d62728",
            linewidths=0.5,
            label="sensing",
        )
        ax_r.axhline(sol.average_rate, color="0.3", linestyle="--", linewidth=0.7)
        for f in range(1, sc.num_frames):
            ax_r.axvline(f * sc.frame_length, color="0.7", linewidth=0.4)
        ax_r.set_xlim(0, sc.duration)
        ax_r.set_xlabel("t [s]")
        ax_r.set_ylabel("R [bit/s/Hz]")
        ax_r.legend(loc="best", fontsize=6, frameon=False, ncol=3)
        ax_r.grid(True, linewidth=0.3)
        if path is not None:
            save_figure(fig, path, formats=None)  # atomic; never over a device or FIFO
    return fig


# ------------------------------------------------------------- network sweeps
__all__ += ["sweep_plot_axes", "plot_network_sweep"]

_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def sweep_plot_axes(vary: Any, path: str | PathLike[str]) -> tuple[str, str | None]:
    """The horizontal axis and the curve groups of a sweep's plot, checked before any work.

    Parameters
    ----------
    vary : mapping
        The sweep's axes ``{field: values}``; ``seed`` (random placements) is averaged,
        the first other field is the horizontal axis, a second one splits the curves.
    path : path-like
        The plot file; its suffix picks the format (PNG, PDF or SVG).

    Returns
    -------
    (str, str or None)
        ``x`` and ``group`` for :func:`plot_network_sweep`.

    Raises
    ------
    ParameterError
        No axis but ``seed``, more than two, an axis whose values are not numbers, or
        an unknown format.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in _PLOT_SUFFIXES:
        raise ParameterError(
            f"--plot: {str(path)!r} has suffix {suffix or '(none)'!r}; "
            f"give a file ending in {', '.join(_PLOT_SUFFIXES)}"
        )
    axes = [k for k in vary if k != "seed"]
    if not axes or len(axes) > 2:
        raise ParameterError(
            f"--plot: draws the rate against one --vary axis (and curves for a second); "
            f"got {len(axes)} axes besides seed ({', '.join(axes) or 'none'}): "
            f"vary one or two fields"
        )
    for name in axes:
        values = np.asarray(vary[name], dtype=object)
        if values.ndim != 1 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
        ):
            raise ParameterError(
                f"--plot: the values of --vary {name} are not numbers; "
                "plot a field with numeric values"
            )
    return axes[0], (axes[1] if len(axes) > 1 else None)


def plot_network_sweep(
    result: Any, x: str, group: str | None = None, *, path: str | PathLike[str] | None = None
) -> Figure:
    """The average rate of every scheme of a network sweep against ``x``.

    A ``seed`` axis is drawn as the mean over the placements with its 95% confidence
    interval (:func:`ipsac.plotting.sweep.plot_sweep`); ``group`` splits the curves.

    Parameters
    ----------
    result : SweepResult
    x, group : str
        Fields of the sweep (:func:`sweep_plot_axes`).
    path : path-like, optional
        Save the figure there (format from the suffix).

    Returns
    -------
    Figure
    """

    fmt = (lambda v: f"{group} = {float(v):g}") if group is not None else None
    ax = plot_sweep(result, x, group=group, xlabel=x, group_format=fmt)
    fig = cast(Figure, ax.figure)  # plot_sweep draws on a figure of its own, never a subfigure
    if path is not None:
        with style():
            fig.savefig(path)
    return fig
