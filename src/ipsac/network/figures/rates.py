"""The rate figures (Figs. 4, 6, 8b, 9b) and the Monte Carlo figure: sweep, CSV, plot.

Each is a sweep of :func:`ipsac.engine.run.sweep` written to ``<stem>.csv`` and drawn
by :func:`draw_rate_figure` or :func:`draw_mc_figure`, which also redraw a figure from
its CSV. A figure that draws ``optimal`` draws its certificate's upper bound too,
tightened along the axes where the optimum is provably monotone
(:func:`running_min_bound`; the argument is in ``docs/theory/network.md``, "Figures").
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ipsac.core.files import atomic_write_text
from ipsac.engine.run import SweepResult, seed_summary, sweep
from ipsac.network.figures.panels import DEFAULT_POINT, MC_AREA, NetworkFigure
from ipsac.network.scenario import Scenario
from ipsac.network.sweep import NETWORK_RESULT_COLUMNS
from ipsac.plotting.output import save_png_pdf
from ipsac.plotting.style import scheme_label, stamp
from ipsac.plotting.sweep import plot_sweep

__all__ = [
    "make_rate_figure",
    "draw_rate_figure",
    "make_mc_figure",
    "draw_mc_figure",
    "running_min_bound",
]


def make_rate_figure(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
    run: Mapping[str, Any],
) -> tuple[list[Path], SweepResult]:
    """Sweep a rate figure's grid from ``base``, write ``<stem>.csv`` and draw it.

    ``options`` are per-scheme options, ``run`` the keywords of
    :func:`ipsac.engine.run.sweep` (workers, dask, progress, cache_dir). Returns the
    paths written and the sweep result.
    """
    sc = fig.scenario(base, quick)
    opts = {k: v for k, v in options.items() if k in schemes} or None
    result = sweep(sc, _grid(fig, quick), schemes, options=opts, **run)
    path = out / f"{fig.stem}.csv"
    result.to_csv(path)
    return [path, *draw_rate_figure(fig, result, out, quick)], result


def draw_rate_figure(fig: NetworkFigure, result: Any, out: Path, quick: bool) -> list[Path]:
    """Draw a rate figure from its sweep result (e.g. read back from its CSV) and save
    ``<stem>.png`` and ``.pdf`` in ``out``; the paths written."""
    highlight = {
        k: v
        for k, v in {**DEFAULT_POINT, "duration": 80.0}.items()
        if k in (fig.x, fig.group) and k in result.columns
    }
    if fig.key == "9b":
        highlight = {"gain_threshold": 8e-9}
    drawn, labels = _with_bound(fig, result)
    ax = plot_sweep(
        drawn,
        fig.x,
        group=fig.group,
        xscale="log" if fig.x == "frame_length" else "linear",
        transform=_x_transform(fig, result),
        xlabel=fig.xlabel,
        group_format=_group_format(fig.group),
        title=fig.title,
        highlight=highlight or None,
        labels=labels,
    )
    _note_infeasible(ax, result)
    figure = _figure_of(ax)
    if quick:
        stamp(figure, "quick run: coarse axes, 1 s slots")
    try:
        return save_png_pdf(figure, out, fig.stem)
    finally:
        plt.close(figure)


def _grid(fig: NetworkFigure, quick: bool) -> dict[str | tuple[str, ...], Any]:
    """The figure's sweep grid, typed as :func:`ipsac.engine.run.sweep` takes it."""
    return {k: v for k, v in fig.grid(quick).items()}


def _figure_of(ax: Axes) -> Figure:
    """The figure of an axes drawn by :func:`ipsac.plotting.sweep.plot_sweep` (no subfigure)."""
    return cast(Figure, ax.figure)


def _x_transform(fig: NetworkFigure, result: Any) -> Callable[[Any], np.ndarray] | None:
    """The horizontal axis's transform: ``1/T_L`` (the sensing frequency) along
    ``frame_length``, Gamma in units of 1e-5 (1e-9 for path-loss exponent 4)."""
    if fig.x == "frame_length":
        return lambda v: 1.0 / np.asarray(v, dtype=float)
    exponent = float(result.rows[0]["pathloss_exponent"]) if result.rows else 2.0
    scale = {"gain_threshold": 1e-9 if exponent == 4 else 1e-5}.get(fig.x)
    if not scale:
        return None
    return lambda v: np.asarray(v, dtype=float) / scale


def _group_format(group: str | None) -> Callable[[Any], str] | None:
    """Legend label of a curve group's value."""
    if group == "frame_length":
        return lambda v: f"$T_L$ = {float(v):g} s"
    if group == "gain_threshold":
        return lambda v: rf"$\Gamma$ = {float(v):g}"
    return None


def _with_bound(fig: NetworkFigure, result: Any) -> tuple[Any, dict[str, str] | None]:
    """The result with the certificate's bound of ``optimal`` as its own ``upper-bound``
    curve (tightened by :func:`running_min_bound`), and the curve's legend label."""
    bound = [r for r in result.rows if r["status"] == "ok" and math.isfinite(r["upper_bound"])]
    if not bound:
        return result, None
    tight = running_min_bound(bound)
    drawn = dataclasses.replace(
        result,
        rows=tuple(result.rows)
        + tuple({**r, "scheme": "upper-bound", "average_rate": u} for r, u in zip(bound, tight)),
    )
    return drawn, _bound_label(fig)


#: Fields along which the optimum of (J-12) provably never rises (the figures README):
#: a larger Gamma shrinks the feasible set; a frame_length that divides a longer one
#: gives a solution for the longer one (keep each target's first sensing slot of the
#: long frame, serve by MRT in the others: no rate falls, every per-frame QoS holds).
_MONOTONE = {"gain_threshold": r"smaller $\Gamma$", "frame_length": r"multiples of $T_L$"}


def running_min_bound(rows: Sequence[Mapping[str, Any]]) -> np.ndarray:
    """Each row's upper bound tightened by the bounds of the rows whose optimum is
    provably no smaller: the same scenario but a Gamma at most as large and a
    ``frame_length`` that is a whole multiple of the row's.

    Parameters
    ----------
    rows : sequence of mapping
        Sweep rows (every :class:`Scenario` field and ``upper_bound`` [bit/s/Hz]).

    Returns
    -------
    ndarray, shape (len(rows),)
        ``min`` of ``upper_bound`` over the dominating rows (the row itself included);
        a valid upper bound on the row's optimum.
    """
    if not rows:
        return np.zeros(0)
    skip = {*_MONOTONE, *NETWORK_RESULT_COLUMNS}
    keys = [json.dumps([_plain_cell(r[c]) for c in r if c not in skip]) for r in rows]
    same = np.array(keys)[:, None] == np.array(keys)[None, :]
    gamma = np.array([float(r["gain_threshold"]) for r in rows])
    period = np.array([float(r["frame_length"]) for r in rows])
    ratio = period[:, None] / period[None, :]  # [a, b]: T_L of row a over that of row b
    nested = (ratio >= 1.0 - 1e-9) & (np.abs(ratio - np.round(ratio)) <= 1e-9 * ratio)
    dominates = same & (gamma[:, None] <= gamma[None, :]) & nested  # [a, b]: opt(b) <= opt(a)
    ub = np.array([float(r["upper_bound"]) for r in rows])
    return np.min(np.where(dominates, ub[:, None], np.inf), axis=0)


def _plain_cell(value: Any) -> Any:
    return value.tolist() if isinstance(value, np.ndarray) else value


def _bound_label(fig: NetworkFigure) -> dict[str, str] | None:
    over = [text for name, text in _MONOTONE.items() if name in fig.vary]
    if not over:
        return None
    return {"upper-bound": "Upper bound: running min.\nover " + ", ".join(over)}


def _note_infeasible(ax: Any, result: Any) -> None:
    bad = [r for r in result.rows if r["status"] not in ("ok", "gap")]
    if bad:
        names = sorted({scheme_label(r["scheme"]) for r in bad})
        ax.text(
            0.01,
            0.01,
            f"{len(bad)} point(s) infeasible or failed ({', '.join(names)}): not drawn",
            transform=ax.transAxes,
            fontsize=5.5,
            color="0.3",
            va="bottom",
        )


def make_mc_figure(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
    run: Mapping[str, Any],
) -> tuple[list[Path], SweepResult]:
    """Sweep the Monte Carlo figure (seeded placements in :data:`MC_AREA`), write
    ``<stem>.csv`` and draw it; arguments as for :func:`make_rate_figure`."""
    sc = fig.scenario(base, quick)
    opts = {k: v for k, v in options.items() if k in schemes} or None
    result = sweep(sc, _grid(fig, quick), schemes, options=opts, placement={"area": MC_AREA}, **run)
    path = out / f"{fig.stem}.csv"
    result.to_csv(path)
    return [path, *draw_mc_figure(fig, result, out, quick)], result


def draw_mc_figure(fig: NetworkFigure, result: Any, out: Path, quick: bool) -> list[Path]:
    """Draw the Monte Carlo figure from its sweep result (e.g. read back from its CSV):
    ``<stem>_summary.csv`` (mean and 95% CI per point and scheme), ``.png``, ``.pdf``."""
    summary = seed_summary(result)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    cols = ["gain_threshold", "scheme", "mean", "ci_low", "ci_high", "n", "n_missing"]
    writer.writerow(cols)
    writer.writerows(
        [[repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols] for r in summary]
    )
    summary_path = out / f"{fig.stem}_summary.csv"
    atomic_write_text(summary_path, buf.getvalue())
    x0, y0, x1, y1 = (result.inputs.get("placement") or {}).get("area", MC_AREA)
    ax = plot_sweep(
        result,
        fig.x,
        transform=lambda v: np.asarray(v, dtype=float) / 1e-5,
        xlabel=fig.xlabel,
        title=f"{fig.title} in a {(x1 - x0) / 1e3:g} km x {(y1 - y0) / 1e3:g} km square",
        highlight={"gain_threshold": DEFAULT_POINT["gain_threshold"]},
    )
    figure = _figure_of(ax)
    if quick:
        stamp(figure, f"quick run: {len(set(result.column('seed').tolist()))} seeds, 1 s slots")
    try:
        return [summary_path, *save_png_pdf(figure, out, fig.stem)]
    finally:
        plt.close(figure)
