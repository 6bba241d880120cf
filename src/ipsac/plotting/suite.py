"""A solver's scores on a benchmark suite, drawn: its rate against the certificate."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ipsac.core.suite import SuiteScores
from ipsac.plotting.style import COLUMN_WIDTH, style

__all__ = ["plot_scores"]


def plot_scores(scores: SuiteScores) -> Figure:
    """One bar per scenario: the solver's rate and the best known rate, both as a
    fraction of the certified bound (1 = provably optimal); invalid results are
    marked with a cross at 0. Returns the (unsaved) figure."""
    names = [s.scenario for s in scores.scores]
    y = np.arange(len(names))
    frac = np.array([s.rate / s.certified_bound if s.valid else 0.0 for s in scores.scores])
    best = np.array([s.best_known / s.certified_bound for s in scores.scores])
    with style():
        fig = Figure(figsize=(COLUMN_WIDTH * 1.6, 0.8 + 0.22 * len(names)), layout="constrained")
        ax = fig.add_subplot()
        ax.barh(y, frac, height=0.6, color="C0", label=scores.solver)
        ax.scatter(best, y, marker="|", s=120, color="k", zorder=3, label="best known")
        bad = ~np.array([s.valid for s in scores.scores], dtype=bool)
        if bad.any():
            ax.scatter(
                np.zeros(int(bad.sum())), y[bad], marker="x", color="C3", zorder=3, label="invalid"
            )
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        lo = (
            float(np.min(np.concatenate([frac[~bad], best]))) if (~bad).any() else float(best.min())
        )
        ax.set_xlim(max(0.0, lo - 0.05), 1.005)
        ax.axvline(1.0, color="0.5", lw=0.8)
        ax.set_xlabel("rate / certified bound")
        ax.set_title(f"{scores.solver} on suite {scores.suite}")
        ax.legend(loc="lower left", fontsize=6)
    return fig
