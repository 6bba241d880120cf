"""Drawings of the journal's figures: trajectory panels, Fig. 7's schedule, Fig. 8a's gap.

Called by the makers of :mod:`ipsac.network.figures.panels`; every function returns a
:class:`matplotlib.figure.Figure` in the shared IEEE-column style
(:func:`ipsac.plotting.style.style`).
"""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ipsac.network import model
from ipsac.network.plotting import draw_map, plot_network_trajectory, user_colors
from ipsac.network.solution import NetworkSolution
from ipsac.plotting.style import COLUMN_WIDTH, scheme_label, scheme_style, style

__all__ = ["plot_trajectory_panels", "plot_trajectory_schedule", "plot_bound_gap"]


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
            draw_map(ax, sc)
            for scheme, sol, _status in sols:
                _draw_path(ax, scheme, sol)
            _finish_panel(ax, label)
        for ax in axes[n:]:
            ax.set_axis_off()
        if title:
            fig.suptitle(
                title + "\n(dots: sensing slots; x: targets, circles: users; "
                "square q_I, triangle q_F)",
                fontsize=7,
            )
    return fig


def _draw_path(ax: Axes, scheme: str, sol: NetworkSolution | None) -> None:
    """One scheme's path with its sensing slots as dots, its rate in the legend (an
    empty dotted entry "infeasible" for ``sol=None``)."""
    st = scheme_style(scheme)
    if sol is None:
        ax.plot(
            [], [], color=st["color"], linestyle=":", label=f"{scheme_label(scheme)}: infeasible"
        )
        return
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


def _finish_panel(ax: Axes, label: str) -> None:
    """Title, equal axes, grid and the legend below the panel."""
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
    sc = sol.scenario
    t = (np.arange(sc.num_slots) + 0.5) * sc.slot
    with style():
        fig = plt.figure(figsize=(2 * COLUMN_WIDTH, 5.2), layout="constrained")
        (ax_q, ax_v), (ax_s, ax_b) = fig.subplots(2, 2)
        plot_network_trajectory(sol, ax_q)
        ax_q.legend(loc="upper left", fontsize=5, frameon=True, framealpha=0.8)
        ax_q.set_title(f"(a) trajectory: {sol.average_rate:.4g} bit/s/Hz")
        _speed_panel(ax_v, sol, t)
        _schedule_panel(ax_s, sol, t)
        _beam_panel(ax_b, sol, t)
        if title:
            fig.suptitle(title, fontsize=8)
    return fig


def _speed_panel(ax: Axes, sol: NetworkSolution, t: np.ndarray) -> None:
    """Fig. 7(b): the speed ``||q[n+1] - q[n]|| / dt`` [m/s] against ``V_max``."""
    sc = sol.scenario
    speed = np.linalg.norm(np.diff(sol.q, axis=0), axis=1) / sc.slot
    ax.step(t[:-1] + sc.slot / 2, speed, where="post", color="0.2", linewidth=0.9)
    ax.axhline(sc.max_speed, color="#d62728", linestyle="--", linewidth=0.7, label=r"$V_{\max}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("speed [m/s]")
    ax.set_ylim(0, sc.max_speed * 1.15)
    ax.set_title("(b) speed")
    ax.legend(loc="lower right", fontsize=6)
    ax.grid(True, linewidth=0.3)


def _schedule_panel(ax: Axes, sol: NetworkSolution, t: np.ndarray) -> None:
    """Fig. 7(c): the served user and the sensed target of every slot."""
    sc = sol.scenario
    colors = user_colors(sc.num_users)
    for k in range(sc.num_users):
        on = sol.user == k
        ax.scatter(t[on], np.full(on.sum(), k), s=4, color=colors[k], marker="|")
    sens = sol.sensing_slots
    ax.scatter(t[sens], sc.num_users + sol.target[sens], s=14, color="#d62728", marker="*")
    ax.set_yticks(list(range(sc.num_users)) + [sc.num_users + j for j in range(sc.num_targets)])
    ax.set_yticklabels(
        [f"user {k}" for k in range(sc.num_users)] + [f"target {j}" for j in range(sc.num_targets)],
        fontsize=6,
    )
    ax.set_xlabel("t [s]")
    ax.set_title("(c) schedule: served user, sensed target")
    ax.grid(True, linewidth=0.3)


def _beam_panel(ax: Axes, sol: NetworkSolution, t: np.ndarray) -> None:
    """Fig. 7(d): the beam pattern gain ``|a(q, p)^H w|^2`` of the first two sensing
    slots that also serve a user, along the ground line from the served user (s = 0)
    through the sensed target (s = 1), with the required ``Gamma d^a`` at the target."""
    sc = sol.scenario
    isac = [int(n) for n in sol.sensing_slots if sol.user[n] >= 0][:2]
    s = np.linspace(-0.5, 1.5, 801)
    for i, n in enumerate(isac):
        u, v = sc.user_xy[sol.user[n]], sc.target_xy[sol.target[n]]
        pts = u[None, :] + s[:, None] * (v - u)[None, :]
        a = np.stack([model.steering_vector(sc, sol.q[n], p) for p in pts])  # (S, M)
        gain = np.abs(np.conj(a) @ sol.precoder[n]) ** 2
        d = np.sqrt(sc.altitude**2 + np.sum((sol.q[n] - v) ** 2))
        need = sc.thresholds[sol.target[n]] * d**sc.pathloss_exponent
        line = ax.plot(
            s,
            10 * np.log10(np.maximum(gain, 1e-12)),
            linewidth=0.9,
            linestyle=("-", "--")[i],
            label=f"slot {n} (t = {t[n]:.3g} s): user {sol.user[n]}, target {sol.target[n]}",
        )
        ax.plot([1.0], [10 * np.log10(need)], marker="v", color=line[0].get_color(), markersize=4)
    ax.axvline(0.0, color="0.6", linewidth=0.5)
    ax.axvline(1.0, color="0.6", linewidth=0.5)
    ax.set_xlabel("ground point: s = 0 served user, s = 1 sensed target")
    ax.set_ylabel(r"$|a^H w|^2$ [dB]")
    ax.set_title(r"(d) beam pattern (triangles: required $\Gamma d^a$)")
    if isac:
        ax.legend(loc="lower center", fontsize=5.5)
    ax.grid(True, linewidth=0.3)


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
