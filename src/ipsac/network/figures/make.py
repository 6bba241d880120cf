"""The journal's figures (Figs. 3-9) regenerated, and its claims checked on the numbers.

Each figure is sweep (or a few solves) + plot + save: a CSV with the numbers behind
it, a PNG and a PDF, written by :func:`make_network_figures`. The journal did not
publish its values; the axes below are ipsac's. Every figure starts from the default
scenario (the journal's figures give no coordinates), with ``T = 40 s`` unless the
axis is ``T``, and marks the default point (``Gamma = 6e-5``, ``T_L = 20 s``) with a
star. Fig. 7 uses ``Gamma = 1e-4`` for the printed, infeasible ``1e-3``, and the
bounds drawn with ``optimal`` are running minima along the provably monotone axes:
both are argued in ``docs/theory/network.md``, "Figures".

=====  ================================================  ======================================
key    what                                               schemes
=====  ================================================  ======================================
3      trajectories, Gamma in {0, 2e-5, 6e-5, 12e-5}      penalty-sca, fly-hover-fly, straight-flight
4      rate vs Gamma (0..1.2e-4), T_L in {20, 5} s         + optimal (with its bound)
5      trajectories, T_L in {40, 20, 10, 5} s              the first of penalty-sca, optimal, FHF
6      rate vs 1/T_L, Gamma in {2e-5, 6e-5, 1e-4}          penalty-sca, optimal, FHF, SF
7      trajectory, speed, schedule, two beam patterns,     the first of penalty-sca, optimal, FHF
       T = T_L = 40 s, Gamma = 1e-4
8a     rate with Lemma 2's bound vs the true rate vs M     the first of penalty-sca, optimal, FHF
8b     rate vs T (40..240 s)                               penalty-sca, optimal, low-complexity, FHF, SF
9a     trajectories, path-loss exponent 4, Gamma = 8e-9   penalty-sca, FHF, SF
9b     rate vs Gamma with exponent 4                       penalty-sca, optimal, FHF, SF
mc     rate vs Gamma over 32 random placements in the      low-complexity, FHF, SF
       1 km square: mean and 95% CI
=====  ================================================  ======================================

``schemes=None`` asks for every scheme a figure names; a scheme missing from
:data:`ipsac.network.SCHEMES` is then a :class:`~ipsac.core.errors.ParameterError`
naming it. Give ``schemes`` to draw a subset. The makers of each kind of figure are in
:mod:`ipsac.network.figures.panels` and :mod:`ipsac.network.figures.rates`, the
claims in :mod:`ipsac.network.figures.claims`.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

from ipsac.core.errors import ParameterError
from ipsac.core.files import atomic_write_text
from ipsac.engine.run import SweepResult
from ipsac.network import dispatch
from ipsac.network.figures.claims import PRIMARY_SCHEMES, check_network_claims
from ipsac.network.figures.panels import (
    FIG7_GAIN_THRESHOLD,
    MC_AREA,
    NetworkFigure,
    bound_gap,
    make_fig7,
    make_fig8a,
    make_trajectory_figure,
    read_slots,
)
from ipsac.network.figures.rates import (
    draw_mc_figure,
    draw_rate_figure,
    make_mc_figure,
    make_rate_figure,
    running_min_bound,
)
from ipsac.network.scenario import Scenario
from ipsac.plotting.claims import claims_markdown
from ipsac.plotting.output import progress_enabled

__all__ = [
    "NetworkFigure",
    "NETWORK_FIGURES",
    "NETWORK_FIGURE_KEYS",
    "PRIMARY_SCHEMES",
    "FIG7_GAIN_THRESHOLD",
    "MC_AREA",
    "make_network_figures",
    "redraw_network_figures",
    "check_network_claims",
    "running_min_bound",
    "read_slots",
    "bound_gap",
]

_ALL_RATE = ("penalty-sca", "optimal", "fly-hover-fly", "straight-flight")
_T = {"duration": 40.0}

_GAMMA_LABEL = r"Sensing threshold $\Gamma$ [$\times 10^{-5}$]"

NETWORK_FIGURES: tuple[NetworkFigure, ...] = (
    NetworkFigure(
        "3",
        "fig3_trajectories",
        "trajectory",
        ("penalty-sca", "fly-hover-fly", "straight-flight"),
        "Fig. 3: trajectories, $T$ = 40 s, $T_L$ = 20 s",
        base=_T,
        vary={"gain_threshold": [0.0, 2e-5, 6e-5, 12e-5]},
        quick_vary={"gain_threshold": [0.0, 6e-5]},
    ),
    NetworkFigure(
        "4",
        "fig4_rate_vs_threshold",
        "rate",
        _ALL_RATE,
        "Fig. 4: rate vs sensing threshold ($T$ = 40 s)",
        base=_T,
        vary={
            "gain_threshold": [0.0, 1e-5, 2e-5, 4e-5, 6e-5, 8e-5, 1e-4, 1.2e-4],
            "frame_length": [20.0, 5.0],
        },
        quick_vary={"gain_threshold": [0.0, 6e-5, 1.2e-4], "frame_length": [20.0]},
        x="gain_threshold",
        group="frame_length",
        xlabel=_GAMMA_LABEL,
    ),
    NetworkFigure(
        "5",
        "fig5_trajectories_vs_period",
        "trajectory",
        PRIMARY_SCHEMES,
        "Fig. 5: trajectories vs sensing period, $T$ = 40 s",
        base=_T,
        vary={"frame_length": [40.0, 20.0, 10.0, 5.0]},
        quick_vary={"frame_length": [40.0, 10.0]},
        single=True,
    ),
    NetworkFigure(
        "6",
        "fig6_rate_vs_frequency",
        "rate",
        _ALL_RATE,
        "Fig. 6: rate vs sensing frequency ($T$ = 40 s)",
        base=_T,
        vary={"frame_length": [40.0, 20.0, 10.0, 5.0], "gain_threshold": [2e-5, 6e-5, 1e-4]},
        quick_vary={"frame_length": [40.0, 10.0], "gain_threshold": [6e-5]},
        x="frame_length",
        group="gain_threshold",
        xlabel="Sensing frequency $1/T_L$ [Hz]",
    ),
    NetworkFigure(
        "7",
        "fig7_trajectory_schedule",
        "fig7",
        PRIMARY_SCHEMES,
        "Fig. 7: $T = T_L$ = 40 s, $\\Gamma$ = 1e-4 (printed 1e-3: infeasible)",
        base={"duration": 40.0, "frame_length": 40.0, "gain_threshold": FIG7_GAIN_THRESHOLD},
        single=True,
    ),
    NetworkFigure(
        "8a",
        "fig8a_bound_gap_vs_antennas",
        "fig8a",
        PRIMARY_SCHEMES,
        "Fig. 8(a): Lemma 2 bound vs true rate",
        base=_T,
        vary={"antennas": [3, 4, 6, 8, 10]},
        quick_vary={"antennas": [3, 4]},
        single=True,
    ),
    NetworkFigure(
        "8b",
        "fig8b_rate_vs_duration",
        "rate",
        ("penalty-sca", "optimal", "low-complexity", "fly-hover-fly", "straight-flight"),
        "Fig. 8(b): rate vs flight time ($T_L$ = 20 s)",
        vary={"duration": [40.0, 80.0, 120.0, 160.0, 200.0, 240.0]},
        quick_vary={"duration": [40.0, 80.0]},
        x="duration",
        xlabel="Flight time $T$ [s]",
    ),
    NetworkFigure(
        "9a",
        "fig9a_trajectories_pathloss4",
        "trajectory",
        ("penalty-sca", "fly-hover-fly", "straight-flight"),
        "Fig. 9(a): sensing path-loss exponent 4, $\\Gamma$ = 8e-9",
        base={**_T, "pathloss_exponent": 4.0, "gain_threshold": 8e-9},
        vary={"gain_threshold": [8e-9]},
        quick_vary={"gain_threshold": [8e-9]},
    ),
    NetworkFigure(
        "9b",
        "fig9b_rate_vs_threshold_pathloss4",
        "rate",
        _ALL_RATE,
        "Fig. 9(b): rate vs $\\Gamma$, path-loss exponent 4",
        base={**_T, "pathloss_exponent": 4.0, "gain_threshold": 8e-9},
        vary={"gain_threshold": [2e-9, 4e-9, 6e-9, 8e-9, 1e-8, 1.2e-8]},
        quick_vary={"gain_threshold": [2e-9, 8e-9]},
        x="gain_threshold",
        xlabel=r"Sensing threshold $\Gamma$ [$\times 10^{-9}$]",
    ),
    NetworkFigure(
        "mc",
        "mc_rate_vs_threshold",
        "mc",
        ("low-complexity", "fly-hover-fly", "straight-flight"),
        "Random placements",
        base={**_T, "frame_length": 20.0},
        vary={"gain_threshold": [2e-5, 6e-5, 1e-4], "seed": list(range(32))},
        quick_vary={"gain_threshold": [2e-5, 6e-5], "seed": [0, 1, 2]},
        x="gain_threshold",
        xlabel=_GAMMA_LABEL,
    ),
)

#: Keys accepted by ``make_network_figures(only=...)``.
NETWORK_FIGURE_KEYS: tuple[str, ...] = tuple(f.key for f in NETWORK_FIGURES)


# --------------------------------------------------------------------- helpers
def _select(only: str | Iterable[str] | None) -> list[str]:
    if only is None:
        return list(NETWORK_FIGURE_KEYS)
    names = (
        [s.strip() for s in only.split(",")] if isinstance(only, str) else [str(s) for s in only]
    )
    names = [n[3:] if n.startswith("fig") else n for n in names if n]
    unknown = [n for n in names if n not in NETWORK_FIGURE_KEYS]
    if unknown or not names:
        raise ParameterError(
            f"only: unknown figure(s) {', '.join(map(repr, unknown)) or '(none given)'}; "
            f"choose from {', '.join(NETWORK_FIGURE_KEYS)}"
        )
    return [k for k in NETWORK_FIGURE_KEYS if k in names]


def _schemes_for(fig: NetworkFigure, selection: Sequence[str] | None) -> list[str]:
    """The schemes a figure draws; a missing one is a clear error."""
    registered = dispatch.SCHEMES  # looked up at call time (tests replace it)
    if selection is None:
        wanted = list(fig.schemes)
        if fig.single:  # the first that is registered; error only if none is
            have = [s for s in wanted if s in registered]
            if not have:
                raise ParameterError(
                    f"figure {fig.key}: none of its schemes ({', '.join(wanted)}) is "
                    "registered in ipsac.network.SCHEMES"
                )
            return have[:1]
        missing = [s for s in wanted if s not in registered]
        if missing:
            raise ParameterError(
                f"figure {fig.key} needs scheme(s) {', '.join(missing)}, not registered in "
                f"ipsac.network.SCHEMES (available: {', '.join(registered)}); merge the branch that "
                f"provides it, or choose the schemes to draw (schemes=... / --scheme)"
            )
        return wanted
    used = [s for s in fig.schemes if s in selection]
    if not used:
        raise ParameterError(
            f"figure {fig.key} draws {', '.join(fig.schemes)}; none of them is in "
            f"the chosen schemes ({', '.join(selection)})"
        )
    return used[:1] if fig.single else used


def _check_selection(schemes: Sequence[str] | None) -> list[str] | None:
    if schemes is None:
        return None
    registered = dispatch.SCHEMES  # looked up at call time (tests replace it)
    chosen = [schemes] if isinstance(schemes, str) else list(schemes)
    bad = [s for s in chosen if s not in registered]
    if bad or not chosen:
        raise ParameterError(
            f"schemes: {', '.join(map(repr, bad)) or '(none)'} not registered in "
            f"ipsac.network.SCHEMES; available: {', '.join(registered)}"
        )
    return chosen


def make_network_figures(
    out_dir: str | PathLike[str],
    only: str | Iterable[str] | None = None,
    quick: bool = False,
    workers: int | None = None,
    dask: Any = None,
    progress: bool | None = None,
    cache_dir: str | PathLike[str] | None = None,
    *,
    scenario: Scenario | None = None,
    schemes: Sequence[str] | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[Path]:
    """Regenerate the journal's Figs. 3-9 (and the Monte Carlo figure): CSV, PNG, PDF, claims.

    Parameters
    ----------
    out_dir : path-like
        Directory for ``<stem>.csv``, ``.png``, ``.pdf`` of every figure and
        ``claims.md`` (created if missing).
    only : str or iterable of str, optional
        Keys of :data:`NETWORK_FIGURE_KEYS` (``"3"``, ..., ``"9b"``, ``"mc"``); a string
        may list several separated by commas. Default: all.
    quick : bool
        Coarse axes and 1 s slots: for tests and smoke runs.
    workers, dask, progress, cache_dir
        Passed to :func:`ipsac.engine.run.sweep` for the rate and Monte Carlo figures
        (trajectory figures solve their few points serially, uncached).
    scenario : Scenario, optional
        Base scenario; default the journal's defaults (``docs/theory/network.md``).
    schemes : sequence of str, optional
        Draw only these schemes (module docstring); default every scheme a figure names.
    options : mapping, optional
        Per-scheme options ``{scheme: {option: value}}``.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ParameterError
        Unknown figure or scheme, a scheme a figure needs that is not registered.
    """
    keys = _select(only)
    base = Scenario() if scenario is None else scenario
    if not isinstance(base, Scenario):
        raise ParameterError(
            f"scenario: expected an ipsac.network.Scenario, got {type(base).__name__}"
        )
    selection = _check_selection(schemes)
    figs = {f.key: f for f in NETWORK_FIGURES}
    plan = {k: _schemes_for(figs[k], selection) for k in keys}  # every error before any work
    opts = dict(options or {})
    out = _out_dir(out_dir)
    announce = progress_enabled(progress)
    run = {
        "workers": workers,
        "dask": dask,
        "progress": progress,
        "cache_dir": None if cache_dir is None else Path(cache_dir),
    }
    written: list[Path] = []
    results: dict[str, Any] = {}
    for key in keys:
        fig, used = figs[key], plan[key]
        if announce:
            print(
                f"ipsac network figures: {fig.stem} ({', '.join(used)}){' (quick)' if quick else ''}",
                file=sys.stderr,
                flush=True,
            )
        paths, result = _make_one(fig, base, out, quick, used, opts, run)
        if fig.kind != "fig8a":
            results[key] = result
        written += paths
    _load_missing(results, out, keys)
    return written + _write_claims(out, results, quick)


def _out_dir(out_dir: str | PathLike[str]) -> Path:
    """``out_dir`` as a Path, created if missing."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"out_dir: cannot create {str(out)!r}: {exc.strerror or exc}") from exc
    return out


def _make_one(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
    run: Mapping[str, Any],
) -> tuple[list[Path], Any]:
    """One figure by the maker of its kind: the paths written and its result for the
    claims (None for Fig. 8a). Trajectory figures solve their few points serially,
    uncached, so ``run`` goes to the sweeps only."""
    if fig.kind == "rate":
        return make_rate_figure(fig, base, out, quick, schemes, options, run)
    if fig.kind == "mc":
        return make_mc_figure(fig, base, out, quick, schemes, options, run)
    if fig.kind == "trajectory":
        return make_trajectory_figure(fig, base, out, quick, schemes, options)
    if fig.kind == "fig7":
        return make_fig7(fig, base, out, quick, schemes, options)
    return make_fig8a(fig, base, out, quick, schemes, options), None


def _write_claims(out: Path, results: dict[str, Any], quick: bool) -> list[Path]:
    """``claims.md`` from the figures' results (none if no claim applies)."""
    claims = check_network_claims(results)
    if not claims:
        return []

    head = (
        "Claims of the journal (Meng et al., IEEE TWC 2023) checked on the regenerated "
        "numbers (`ipsac.network.figures.make.check_network_claims`); every point of every "
        "curve counts.\n\n"
    )
    if quick:
        head = (
            "Quick run (coarse axes, 1 s slots): a smoke test, not the journal's scenario.\n\n"
            + head
        )
    path = out / "claims.md"
    atomic_write_text(path, head + claims_markdown(claims))
    return [path]


def redraw_network_figures(
    out_dir: str | PathLike[str], only: str | Iterable[str] | None = None, quick: bool = False
) -> list[Path]:
    """Redraw the rate and Monte Carlo figures (PNG, PDF; the Monte Carlo summary CSV)
    and ``claims.md`` from the CSVs in ``out_dir``, solving nothing.

    For a change of drawing only (the CSVs, the numbers, stay as they are). Figures
    of another kind, or whose CSV is missing, are skipped.

    Parameters
    ----------
    out_dir : path-like
        A directory written by :func:`make_network_figures`.
    only : str or iterable of str, optional
        Keys as for :func:`make_network_figures`; default all.
    quick : bool
        Stamp the figures as a quick run.

    Returns
    -------
    list of Path
        The files written.
    """
    out, written = Path(out_dir), []
    figs = {f.key: f for f in NETWORK_FIGURES}
    draw = {"rate": draw_rate_figure, "mc": draw_mc_figure}
    for key in _select(only):
        path = out / f"{figs[key].stem}.csv"
        if figs[key].kind in draw and path.is_file():
            written += draw[figs[key].kind](figs[key], SweepResult.from_csv(path), out, quick)
    results: dict[str, Any] = {}
    _load_missing(results, out, [])
    return written + _write_claims(out, results, quick)


def _load_missing(results: dict[str, Any], out: Path, keys: Sequence[str]) -> None:
    """Claims of figures not rerun: read from their CSVs in ``out`` when present."""
    for fig in NETWORK_FIGURES:
        if fig.key in results or fig.kind not in ("rate", "trajectory", "fig7", "mc"):
            continue
        path = out / f"{fig.stem}.csv"
        if not path.is_file():
            continue
        try:
            results[fig.key] = (
                SweepResult.from_csv(path) if fig.kind in ("rate", "mc") else read_slots(path)
            )
        except (ParameterError, ValueError, KeyError):
            continue
