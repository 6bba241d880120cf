"""The specs of the letter's figures: :class:`FigureSpec`, :data:`FIGURES`, :data:`TRAJECTORY`.

Which field goes on each figure's horizontal axis, which values it takes (the paper's
grids and the coarse quick ones), which field splits the curves, and the axis labels;
the table of figures is in :mod:`ipsac.letter.figures.make`, which makes them and re-exports these
names. Numerical only: nothing here draws.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ipsac.letter.params import SystemParams

__all__ = ["FigureSpec", "FIGURES", "TRAJECTORY", "FIGURE_KEYS", "QUICK", "QUICK_STAMP"]


#: Values of a vary axis: a sequence, or a function of the base parameters giving one.
Values = Sequence[Any] | Callable[[SystemParams], Sequence[Any]]


def _sensing_frequency(frame_length: np.ndarray) -> np.ndarray:
    """Sensing frequency ``1 / T_f`` [Hz]."""
    return 1.0 / np.asarray(frame_length, dtype=float)


def _per_1e4(gamma: np.ndarray) -> np.ndarray:
    """Γ̃ in units of 1e-4 (tick labels without an offset)."""
    return np.asarray(gamma, dtype=float) * 1e4


def _frequency_label(frame_length: Any) -> str:
    return f"$1/T_f$ = {1.0 / float(frame_length):g} Hz"


def _gamma_label(gamma: Any) -> str:
    # Drawn labels only: the formatter's module imports matplotlib, which importing the
    # figure specs must not load.
    from ipsac.plotting.sweep import format_number

    return rf"$\tilde{{\Gamma}} = {format_number(gamma)}$"


def _gamma_axis(fractions: Sequence[float]) -> Callable[[SystemParams], list[float]]:
    """Γ̃ values as fractions of the largest feasible one, ``M P_max / H^2``."""

    def values(base: SystemParams) -> list[float]:
        top = base.max_gain_threshold
        # Round all but the top value so that 0.025 * 4e-4 reads as 1e-05.
        return [top if f == 1 else float(f"{f * top:.12g}") for f in fractions]

    return values


def _gamma_limit(base: SystemParams) -> list[tuple[float, str]]:
    """Fig. 2(b)'s right end: no position can sense beyond Γ̃ = M P_max / H^2."""
    return [(base.max_gain_threshold, r"largest $\tilde{\Gamma}$: $M P_{\max}/H^2$")]


def _zip_distance(distances: Sequence[float]) -> list[tuple[float, float, float]]:
    return [(float(d), float(d), float(d)) for d in distances]


@dataclass(frozen=True)
class FigureSpec:
    """One figure: a sweep over ``vary`` drawn as rate versus ``x``.

    Attributes
    ----------
    key : str
        Short name used by ``only`` (``"2a"``).
    stem : str
        File name without suffix (``"fig2a_rate_vs_frequency"``).
    title : str
        Title drawn above the plot.
    x : str
        Field on the horizontal axis (a key, or part of a zipped key, of ``vary``).
    vary, quick_vary : mapping
        Sweep grids (see :func:`ipsac.sweep`) of the full and the quick figure; a
        value may be a function of the base parameters returning the values.
    group : str or None
        Field whose values give one curve per scheme each.
    base, quick_base : mapping
        Parameter changes applied to the base scenario (quick: on top of ``base``).
    xscale : str
    transform : callable or None
        Applied to the ``x`` values before plotting.
    xlabel : str or None
    group_format : callable or None
        Legend text of a group value.
    marks : callable or None
        Function of the base scenario giving vertical reference lines,
        ``[(x_value, text), ...]`` (e.g. the largest feasible Γ̃ in Fig. 2(b)).
    """

    key: str
    stem: str
    title: str
    x: str
    vary: Mapping[Any, Values]
    quick_vary: Mapping[Any, Values]
    group: str | None = None
    base: Mapping[str, Any] = field(default_factory=dict)
    quick_base: Mapping[str, Any] = field(default_factory=dict)
    xscale: str = "linear"
    transform: Callable[[np.ndarray], np.ndarray] | None = None
    xlabel: str | None = None
    group_format: Callable[[Any], str] | None = None
    marks: Callable[[SystemParams], list[tuple[float, str]]] | None = None

    def scenario(self, params: SystemParams, quick: bool = False) -> SystemParams:
        """The base scenario of this figure."""
        p = params.replace(**dict(self.base))
        return p.replace(**dict(self.quick_base)) if quick else p

    def grid(self, params: SystemParams, quick: bool = False) -> dict[Any, list[Any]]:
        """The sweep grid, with value functions evaluated on ``params``."""
        vary = self.quick_vary if quick else self.vary
        return {k: list(v(params) if callable(v) else v) for k, v in vary.items()}


#: Parameter changes of the quick figures: T = 40 s is a multiple of every quick T_f.
QUICK = {"duration": 40.0}
#: The stamp drawn on quick figures.
QUICK_STAMP = "QUICK RUN (T = 40 s, coarse axes): not the paper's figure"

FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec(
        key="2a",
        stem="fig2a_rate_vs_frequency",
        title="(a) Rate vs sensing frequency",
        x="frame_length",
        group="gain_threshold",
        vary={
            "frame_length": [0.5, 1.0, 2.0, 2.5, 4.0, 5.0, 10.0, 20.0],
            "gain_threshold": [4e-5, 6e-5, 1e-4],
        },
        quick_vary={"frame_length": [1.0, 5.0, 20.0], "gain_threshold": [6e-5, 1e-4]},
        quick_base=QUICK,
        xscale="log",
        transform=_sensing_frequency,
        xlabel="Sensing frequency $1/T_f$ [Hz]",
        group_format=_gamma_label,
    ),
    FigureSpec(
        key="2b",
        stem="fig2b_rate_vs_threshold",
        title="(b) Rate vs beam pattern gain threshold",
        x="gain_threshold",
        group="frame_length",
        vary={
            "gain_threshold": _gamma_axis(
                [0.025, 0.05, 0.1, 0.15, 0.2, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 0.975, 1.0]
            ),
            "frame_length": [1.0, 5.0, 20.0],
        },
        quick_vary={"gain_threshold": _gamma_axis([0.025, 0.5, 1.0]), "frame_length": [5.0, 20.0]},
        quick_base=QUICK,
        transform=_per_1e4,
        xlabel=r"Beam pattern gain threshold $\tilde{\Gamma}$ [$\times 10^{-4}$]",
        group_format=_frequency_label,
        marks=_gamma_limit,
    ),
    FigureSpec(
        key="2c",
        stem="fig2c_rate_vs_distance",
        title="(c) Rate vs target distance",
        x="target_distance",
        group="gain_threshold",
        vary={
            ("target_distance", "start", "end"): _zip_distance(range(50, 601, 50)),
            "gain_threshold": [4e-5, 6e-5, 1e-4],
        },
        quick_vary={
            ("target_distance", "start", "end"): _zip_distance([50, 300, 600]),
            "gain_threshold": [6e-5],
        },
        quick_base=QUICK,
        xlabel=r"Target distance $D$ [m] ($x_I = x_F = D$)",
        group_format=_gamma_label,
    ),
    FigureSpec(
        key="3",
        stem="fig3_rate_vs_speed",
        title="Rate vs maximum speed",
        x="max_speed",
        group="gain_threshold",
        vary={
            "max_speed": [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0],
            "gain_threshold": [6e-5, 1e-4],
        },
        quick_vary={"max_speed": [5.0, 30.0, 60.0], "gain_threshold": [6e-5]},
        quick_base=QUICK,
        xlabel=r"Maximum speed $V_{\max}$ [m/s]",
        group_format=_gamma_label,
    ),
)

#: The trajectory figure: stem and the frames shown.
TRAJECTORY: dict[str, Any] = {"key": "trajectory", "stem": "trajectory", "frames": (1, 4)}

#: Keys accepted by ``make_figures(only=...)``.
FIGURE_KEYS: tuple[str, ...] = tuple(f.key for f in FIGURES) + (TRAJECTORY["key"],)
