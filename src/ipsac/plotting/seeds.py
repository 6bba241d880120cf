"""A sweep with a ``seed`` axis, as a sweep plot draws it: the mean over the seeds and
its confidence interval (:func:`ipsac.engine.result.seed_summary`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes

from ipsac.engine.result import seed_summary

__all__ = ["SeedMeans", "seed_means", "draw_ci"]


class SeedMeans:
    """A sweep with a seed axis as one row per point and scheme: the mean over the seeds
    (``average_rate``), ``ci_low``, ``ci_high``, ``n`` and ``n_missing``."""

    def __init__(self, rows: list[dict[str, Any]], seeds: int) -> None:
        self.rows, self.seeds = rows, seeds

    def column(self, name: str) -> np.ndarray:
        """The values of one column, shape (rows,), dtype object; KeyError if absent."""
        if not self.rows or name not in self.rows[0]:
            raise KeyError(name)
        return np.array([r[name] for r in self.rows], dtype=object)

    def missing_note(self, scheme: str) -> str:
        """A legend line counting the rows of ``scheme`` left out (none: empty)."""
        missing = sum(int(r["n_missing"]) for r in self.rows if r["scheme"] == scheme)
        return f"\n({missing} infeasible rows left out)" if missing else ""


def seed_means(result: Any, x: str, group: str | None) -> SeedMeans | None:
    """``result`` reduced over its ``seed`` axis, or None if it has none (or plots it)."""
    if "seed" not in getattr(result, "columns", ()) or "seed" in (x, group):
        return None
    rows = [
        {**r, "average_rate": r["mean"], "status": "ok" if r["n"] else "no feasible seed"}
        for r in seed_summary(result)
    ]
    return SeedMeans(rows, len(set(result.column("seed").tolist())))


def draw_ci(ax: Axes, xv: np.ndarray, seeds: SeedMeans, rows: np.ndarray, color: Any) -> None:
    """The 95% confidence interval of a curve of means: a light band with error bars.

    ``xv``, shape (n,): the curve's x values; ``rows``, shape (n,): its rows in ``seeds``.
    """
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
