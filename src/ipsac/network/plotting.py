"""Plots of network solutions (the only matplotlib importer of :mod:`ipsac.network`).

:func:`plot_network_solution` draws the 2-D trajectory with the users, the targets
(and their sensing discs), the start and end and the sensing slots marked, and the
rate per slot coloured by the served user. It uses the shared IEEE-column style
(:func:`ipsac.plotting.style.style`).
"""

from __future__ import annotations

from os import PathLike
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ipsac.core.files import save_figure
from ipsac.network.solution import NetworkSolution
from ipsac.plotting.style import COLUMN_WIDTH, scheme_label, scheme_style, style
from ipsac.plotting.sweep import plot_sweep

__all__ = ["plot_network_trajectory", "plot_network_solution"]


def _colors(k: int) -> list[Any]:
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
        colors = _colors(sc.num_users)
        if discs:
            for (x, y), r in zip(sc.targets, sc.sensing_radius):
                if np.isfinite(r):
                    ax.add_patch(
                        Circle(
                            (x, y),
                            r,
                            facecolor="0.9",
                            edgecolor="0.6",
                            linewidth=0.5,
                            alpha=0.4,
                            zorder=0,
                        )
                    )
        ax.plot(sol.q[:, 0], sol.q[:, 1], color="0.2", linewidth=1.0, zorder=2, label="trajectory")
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
        ax.scatter(
            sc.user_xy[:, 0],
            sc.user_xy[:, 1],
            s=25,
            c=colors,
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
        ax.scatter(
            *sc.start, marker="s", s=25, facecolor="none", edgecolor="k", zorder=5, label=r"$q_I$"
        )
        ax.scatter(
            *sc.end, marker="^", s=25, facecolor="none", edgecolor="k", zorder=5, label=r"$q_F$"
        )
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{sol.scheme}: {sol.average_rate:.4g} bit/s/Hz")
        ax.legend(loc="best", fontsize=6, frameon=False)
        ax.grid(True, linewidth=0.3)
    return ax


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
        colors = _colors(sc.num_users)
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


# ------------------------------------------------------------- journal figures
# Appended for ipsac.network.figures.make (the journal's Figs. 3-9).
__all__ += ["plot_trajectory_panels", "plot_trajectory_schedule", "plot_bound_gap"]


def _scene(ax: Axes, sc: Any) -> None:
    """Users, targets with their sensing discs, q_I and q_F."""
    for (x, y), r in zip(sc.targets, sc.sensing_radius):
        if np.isfinite(r) and r > 0:
            ax.add_patch(
                Circle((x, y), r, facecolor="0.92", edgecolor="0.7", linewidth=0.4, zorder=0)
            )
    ax.scatter(
        sc.user_xy[:, 0],
        sc.user_xy[:, 1],
        s=18,
        c=_colors(sc.num_users),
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
    ax.scatter(*sc.start, marker="s", s=18, facecolor="none", edgecolor="k", zorder=5)
    ax.scatter(*sc.end, marker="^", s=18, facecolor="none", edgecolor="k", zorder=5)


def plot_trajectory_panels(panels: Any, title: str = "") -> Figure:
    """Trajectories of several schemes on several scenarios, one panel per scenario.

    Parameters
    ----------
    panels : sequence of (label, Scenario, [(scheme, NetworkSolution or None, status)])
        A solution ``None`` (infeasible) is listed in the panel's legend as such.
    title : str

    Returns
    -------
    Figure
        Sensing slots are dots on each path; users are coloured circles, targets
        crosses with their sensing discs, ``q_I`` a square, ``q_F`` a triangle.
    """

    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    with style():
        fig = plt.figure(
            figsize=(2 * COLUMN_WIDTH if cols > 1 else COLUMN_WIDTH, 3.0 * rows + 0.6),
            layout="constrained",
        )
        axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
        for ax, (label, sc, sols) in zip(axes, panels):
            _scene(ax, sc)
            for scheme, sol, status in sols:
                st = scheme_style(scheme)
                if sol is None:
                    ax.plot(
                        [],
                        [],
                        color=st["color"],
                        linestyle=":",
                        label=f"{scheme_label(scheme)}: infeasible",
                    )
                    continue
                ax.plot(
                    sol.q[:, 0],
                    sol.q[:, 1],
                    color=st["color"],
                    linewidth=1.0,
                    zorder=2,
                    label=f"{scheme_label(scheme)}: {sol.average_rate:.3f}",
                )
                s = sol.sensing_slots
                ax.scatter(
                    sol.q[s, 0],
                    sol.q[s, 1],
                    s=9,
                    color=st["color"],
                    marker=st.get("marker") or "o",
                    edgecolors="k",
                    linewidths=0.3,
                    zorder=3,
                )
            ax.set_title(label)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.grid(True, linewidth=0.3)
            ax.legend(
                loc="upper center",
                bbox_to_anchor=(0.5, -0.16),
                fontsize=5.5,
                ncol=2,
                title="average rate [bit/s/Hz]",
                title_fontsize=5.5,
                frameon=False,
            )
        for ax in axes[n:]:
            ax.set_axis_off()
        if title:
            fig.suptitle(
                title + "\n(dots: sensing slots; x: targets, circles: users; "
                "square q_I, triangle q_F)",
                fontsize=7,
            )
    return fig


def plot_trajectory_schedule(sol: NetworkSolution, title: str = "") -> Figure:
    """Fig. 7: trajectory, speed, schedule and the beam pattern of two sensing slots.

    Panels: (a) the trajectory with the sensing slots; (b) the speed
    ``||q[n+1] - q[n]|| / dt`` [m/s] against ``V_max``; (c) the served user and the
    sensed target of every slot; (d) the beam pattern gain ``|a(q, p)^H w|^2`` of the
    first two sensing slots that also serve a user, along the ground line through
    the served user (s = 0) and the sensed target (s = 1), with the required gain
    ``Gamma d^a`` at the target.

    Returns
    -------
    Figure
    """
    from ipsac.network import model

    sc = sol.scenario
    t = (np.arange(sc.num_slots) + 0.5) * sc.slot
    with style():
        fig = plt.figure(figsize=(2 * COLUMN_WIDTH, 5.2), layout="constrained")
        (ax_q, ax_v), (ax_s, ax_b) = fig.subplots(2, 2)
        plot_network_trajectory(sol, ax_q)
        ax_q.legend(loc="upper left", fontsize=5, frameon=True, framealpha=0.8)
        ax_q.set_title(f"(a) trajectory: {sol.average_rate:.4g} bit/s/Hz")
        speed = np.linalg.norm(np.diff(sol.q, axis=0), axis=1) / sc.slot
        ax_v.step(t[:-1] + sc.slot / 2, speed, where="post", color="0.2", linewidth=0.9)
        ax_v.axhline(
            sc.max_speed, color="#d62728", linestyle="--", linewidth=0.7, label=r"$V_{\max}$"
        )
        ax_v.set_xlabel("t [s]")
        ax_v.set_ylabel("speed [m/s]")
        ax_v.set_ylim(0, sc.max_speed * 1.15)
        ax_v.set_title("(b) speed")
        ax_v.legend(loc="lower right", fontsize=6)
        ax_v.grid(True, linewidth=0.3)
        colors = _colors(sc.num_users)
        for k in range(sc.num_users):
            on = sol.user == k
            ax_s.scatter(t[on], np.full(on.sum(), k), s=4, color=colors[k], marker="|")
        sens = sol.sensing_slots
        ax_s.scatter(t[sens], sc.num_users + sol.target[sens], s=14, color="#d62728", marker="*")
        ax_s.set_yticks(
            list(range(sc.num_users)) + [sc.num_users + j for j in range(sc.num_targets)]
        )
        ax_s.set_yticklabels(
            [f"user {k}" for k in range(sc.num_users)]
            + [f"target {j}" for j in range(sc.num_targets)],
            fontsize=6,
        )
        ax_s.set_xlabel("t [s]")
        ax_s.set_title("(c) schedule: served user, sensed target")
        ax_s.grid(True, linewidth=0.3)
        isac = [int(n) for n in sens if sol.user[n] >= 0][:2]
        s = np.linspace(-0.5, 1.5, 801)
        for i, n in enumerate(isac):
            u, v = sc.user_xy[sol.user[n]], sc.target_xy[sol.target[n]]
            pts = u[None, :] + s[:, None] * (v - u)[None, :]
            q = np.broadcast_to(sol.q[n], pts.shape)
            a = np.stack([model.steering_vector(sc, sol.q[n], p) for p in pts])  # (S, M)
            gain = np.abs(np.conj(a) @ sol.precoder[n]) ** 2
            del q
            d = np.sqrt(sc.altitude**2 + np.sum((sol.q[n] - v) ** 2))
            need = sc.thresholds[sol.target[n]] * d**sc.pathloss_exponent
            line = ax_b.plot(
                s,
                10 * np.log10(np.maximum(gain, 1e-12)),
                linewidth=0.9,
                linestyle=("-", "--")[i],
                label=f"slot {n} (t = {t[n]:.3g} s): user {sol.user[n]}, target {sol.target[n]}",
            )
            ax_b.plot(
                [1.0], [10 * np.log10(need)], marker="v", color=line[0].get_color(), markersize=4
            )
        ax_b.axvline(0.0, color="0.6", linewidth=0.5)
        ax_b.axvline(1.0, color="0.6", linewidth=0.5)
        ax_b.set_xlabel("ground point: s = 0 served user, s = 1 sensed target")
        ax_b.set_ylabel(r"$|a^H w|^2$ [dB]")
        ax_b.set_title(r"(d) beam pattern (triangles: required $\Gamma d^a$)")
        if isac:
            ax_b.legend(loc="lower center", fontsize=5.5)
        ax_b.grid(True, linewidth=0.3)
        if title:
            fig.suptitle(title, fontsize=8)
    return fig


def plot_bound_gap(rows: Any, title: str = "") -> Figure:
    """Fig. 8(a): the true average rate and the same schedule's Lemma 2 bound vs M.

    Parameters
    ----------
    rows : sequence of mapping
        ``M``, ``true_rate``, ``bound_rate`` [bit/s/Hz] (NaN where infeasible).

    Returns
    -------
    Figure
        Two panels: both rates, and their gap.
    """
    m = np.array([r["M"] for r in rows], dtype=float)
    true = np.array([r["true_rate"] for r in rows], dtype=float)
    low = np.array([r["bound_rate"] for r in rows], dtype=float)
    with style():
        fig = plt.figure(figsize=(COLUMN_WIDTH, 3.6), layout="constrained")
        ax, ax_g = fig.subplots(2, 1, sharex=True, height_ratios=[1.4, 1.0])
        ax.plot(m, true, marker="o", color="#d62728", label="true rate (Prop. 1)")
        ax.plot(m, low, marker="s", color="#1f77b4", linestyle="--", label="Lemma 2 bound (J-21)")
        ax.set_ylabel("Average rate [bit/s/Hz]")
        ax.legend(loc="lower right", fontsize=6)
        ax.grid(True, linewidth=0.3)
        ax_g.plot(m, true - low, marker="o", color="0.2")
        ax_g.set_xlabel(r"Antennas $M = M_x M_y$")
        ax_g.set_ylabel("gap [bit/s/Hz]")
        ax_g.grid(True, linewidth=0.3)
        if title:
            ax.set_title(f"{title}\non the trajectories of {scheme_label(rows[0]['scheme'])}")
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
    from pathlib import Path

    from ipsac.core.errors import ParameterError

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
    if path is not None:
        with style():
            ax.figure.savefig(path)
    return ax.figure
