"""The shared look of ipsac's plots: IEEE-column rcParams, scheme styles, axes helpers.

:data:`COLUMN_WIDTH`, :data:`SCHEME_STYLES`, :func:`style`, :func:`scheme_label` and
:func:`stamp`, and the helpers that create, finish and annotate axes, used by
the solution plots (:mod:`ipsac.letter.plotting`) and the sweep plots
(:mod:`ipsac.plotting.sweep`). Import them from :mod:`ipsac.letter.plotting`, which
re-exports every public name. Imports matplotlib (only the plotting modules do).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any, cast

import matplotlib as mpl
import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.transforms import offset_copy

from ipsac.plotting.rcparams import RC_PARAMS

#: IEEE single-column width [in].
COLUMN_WIDTH = 3.5

#: Display name, color and marker of each scheme, the same in every figure. Markers
#: are hollow so that near-coincident curves (upper bound, optimum, proposed) stay
#: distinguishable; unknown schemes get a gray style.
SCHEME_STYLES: dict[str, dict[str, Any]] = {
    "upper-bound": {
        "label": "Upper bound",
        "color": "black",
        "marker": "",
        "linestyle": (0, (4, 1.5)),
        "linewidth": 1.0,
        "zorder": 2.6,
    },
    # Thin over a thick "Proposed": the two nearly coincide and both stay visible.
    "optimal": {
        "label": "Optimal (DP)",
        "color": "#2ca02c",
        "marker": "x",
        "linewidth": 0.8,
        "zorder": 2.5,
    },
    "proposed": {
        "label": "Proposed",
        "color": "#d62728",
        "marker": "o",
        "linewidth": 1.8,
        "zorder": 2.4,
    },
    "precoder-only": {
        "label": "Optimal precoder only",
        "color": "#1f77b4",
        "marker": "s",
        "linewidth": 1.1,
        "zorder": 2.3,
    },
    "time-division": {
        "label": "Time division",
        "color": "#9467bd",
        "marker": "^",
        "linewidth": 1.1,
        "zorder": 2.2,
    },
}
# The network model's schemes (ipsac.network.SCHEMES).
SCHEME_STYLES.update(
    {
        "penalty-sca": {
            "label": "Algorithm 1 (penalty SCA)",
            "color": "#d62728",
            "marker": "o",
            "linewidth": 1.8,
            "zorder": 2.4,
        },
        "low-complexity": {
            "label": "Low-complexity",
            "color": "#ff7f0e",
            "marker": "D",
            "linewidth": 1.1,
            "zorder": 2.35,
        },
        "fly-hover-fly": {
            "label": "FHF",
            "color": "#1f77b4",
            "marker": "s",
            "linewidth": 1.1,
            "zorder": 2.3,
        },
        "straight-flight": {
            "label": "SF",
            "color": "#9467bd",
            "marker": "^",
            "linewidth": 1.1,
            "zorder": 2.2,
        },
    }
)


@contextlib.contextmanager
def style() -> Iterator[None]:
    """Context manager applying ipsac's IEEE-column rcParams (8 pt fonts).

    The plot functions apply it themselves while drawing; wrap ``savefig`` in it
    too if you save the figures yourself.
    """
    with mpl.rc_context(cast(Any, RC_PARAMS)):  # the stubs want literal keys
        yield


def scheme_label(scheme: str) -> str:
    """Display name of a scheme (the paper's names; "Optimal (DP)" for ipsac's optimum)."""
    return scheme_style(scheme)["label"]


def scheme_style(scheme: str) -> dict[str, Any]:
    """Label, color, marker (and line) style of a scheme; gray for an unknown one."""
    return SCHEME_STYLES.get(
        scheme, {"label": str(scheme), "color": "0.4", "marker": "v", "zorder": 2.0}
    )


def new_axes(ax: Axes | None, height: float = 2.4) -> Axes:
    """``ax``, checked, or the axes of a new one-column figure ``height`` [in] tall."""
    if ax is not None:
        if not isinstance(ax, Axes):
            raise TypeError(f"ax: expected a matplotlib Axes, got {type(ax).__name__}")
        return ax
    fig = plt.figure(figsize=(COLUMN_WIDTH, height), layout="constrained")
    return fig.add_subplot()


def below_axes(ax: Axes) -> Any:
    """Axes coordinates shifted down past the tick labels and the x label (fixed in
    points, so a legend anchored there never covers the label, whatever the axes height)."""
    return offset_copy(ax.transAxes, fig=cast(Figure, ax.figure), y=-31, units="points")


def finish_axes(ax: Axes) -> None:
    """The common last touches: tick sizes and a major grid."""
    ax.tick_params(labelsize=RC_PARAMS["xtick.labelsize"], width=0.6, length=3)
    ax.grid(True, which="major")


def stamp(fig: Figure, text: str) -> Any:
    """Write ``text`` across the top of ``fig`` in red (e.g. "QUICK RUN ..."); return the Text.

    A figure that has a title of its own (``suptitle``) keeps it, and the stamp goes
    across its bottom instead. The figure's constrained layout makes room for it, so
    nothing is covered.
    """
    if not isinstance(fig, Figure):
        raise TypeError(f"fig: expected a matplotlib Figure, got {type(fig).__name__}")
    # Figure.get_suptitle needs matplotlib 3.8; ipsac supports 3.7.
    own = getattr(fig, "_suptitle", None)
    titled = own is not None and bool(own.get_text())
    with style():
        put = fig.supxlabel if titled else fig.suptitle
        return put(text, color="#c00000", fontsize=7, fontweight="bold")
