"""The journal's figures (Figs. 3-9) regenerated, and its claims checked on the numbers.

Each figure is sweep (or a few solves) + plot + save: a CSV with the numbers behind
it, a PNG and a PDF, written by :func:`make_network_figures`. The journal did not
publish its values; the axes below are ipsac's (``docs/network.md``). Every figure
starts from the default scenario of ``docs/network.md`` (the coordinates of the
journal's figures are not given: the default users, targets, ``q_I`` and ``q_F``
are assumed), with ``T = 40 s`` unless the axis is ``T``, and marks the default
point (``Gamma = 6e-5``, ``T_L = 20 s``) with a star.

=====  ================================================  ======================================
key    what                                               schemes
=====  ================================================  ======================================
3      trajectories, Gamma in {0, 2e-5, 6e-5, 12e-5}      penalty-sca, fly-hover-fly, straight-flight
4      rate vs Gamma (0..1.2e-4), T_L in {20, 5} s         + optimal (with its bound)
5      trajectories, T_L in {40, 20, 10, 5} s              the first of penalty-sca, optimal, FHF
6      rate vs sensing frequency 1/T_L, Gamma in           penalty-sca, optimal, FHF, SF
       {2e-5, 6e-5, 1e-4}
7      trajectory, speed, schedule and two sensing slots'  the first of penalty-sca, optimal, FHF
       beam patterns, T = T_L = 40 s, Gamma = 1e-4 (the
       printed 1e-3 = M P_max / H^2 is sensible only from
       directly above a target: see below)
8a     rate with Lemma 2's bound vs the true rate vs M     the first of penalty-sca, optimal, FHF
8b     rate vs T (40..240 s)                               penalty-sca, low-complexity, FHF, SF
9a     trajectories with sensing path-loss exponent 4,     penalty-sca, FHF, SF
       Gamma = 8e-9
9b     rate vs Gamma with exponent 4                       penalty-sca, optimal, FHF, SF
mc     Monte Carlo: rate vs Gamma over 8 random            low-complexity, FHF, SF
       placements (seed axis), mean and 95% CI
=====  ================================================  ======================================

Fig. 7's Gamma. The journal prints Gamma = 1e-3 for Fig. 7; at H = 40 m,
M P_max / H^2 = 16 x 0.1 / 1600 = 1e-3 exactly, so every target can be sensed only
from the single point above it (sensing radius 0), which no trajectory of a 2-D
flight with four targets and slots of positive length meets with margin: a
misprint. ipsac uses Gamma = 1e-4 (sensing radius 120 m), the printed mantissa
with the exponent of the other figures' values, and says so on the figure.

Schemes. ``schemes=None`` asks for every scheme a figure names; a scheme missing
from :data:`ipsac.network.SCHEMES` (its branch not merged) is then a
:class:`~ipsac.errors.ParameterError` naming it. Give ``schemes`` to draw a subset
(the figures then use the schemes they name that are in it).
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InfeasibleError, ParameterError, SolverError
from .scenario import Scenario

__all__ = ["NetworkFigure", "NETWORK_FIGURES", "NETWORK_FIGURE_KEYS", "PRIMARY_SCHEMES",
           "FIG7_GAIN_THRESHOLD", "make_network_figures", "check_network_claims"]

#: The journal's design first, then the fallbacks, for figures that draw one scheme.
PRIMARY_SCHEMES = ("penalty-sca", "optimal", "low-complexity", "fly-hover-fly")
#: Fig. 7's threshold: the printed 1e-3 is M P_max / H^2 (sensible only from above).
FIG7_GAIN_THRESHOLD = 1e-4
_ALL_RATE = ("penalty-sca", "optimal", "fly-hover-fly", "straight-flight")
_DEFAULT_POINT = {"gain_threshold": 6e-5, "frame_length": 20.0}
_T = {"duration": 40.0}
# Quick figures: slots of 1 s (N = 40 at T = 40 s) and coarse axes.
_QUICK = {"slot": 1.0}
#: Monte Carlo figure: placement area (a 500 m square around the midpoint of the
#: default q_I, q_F). The journal's 1 km square is the API's default; in it, the exact
#: scheduling MILP of a few placements takes minutes (HiGHS), too slow for a figure.
MC_AREA = (150.0, -50.0, 650.0, 450.0)


@dataclass(frozen=True)
class NetworkFigure:
    """One journal figure.

    Attributes
    ----------
    key : str
        Short name for ``only`` (``"4"``, ``"8a"``, ``"mc"``).
    stem : str
        File name without suffix.
    kind : {"rate", "trajectory", "fig7", "fig8a", "mc"}
        Rate sweep, trajectory panels, or one of the special figures.
    schemes : tuple of str
        Schemes the figure names (rate figures: all drawn; single-solution figures:
        the first available is drawn).
    base : mapping
        Changes to the default scenario.
    vary, quick_vary : mapping
        Sweep grid (rate, mc) or panel values (trajectory: one field -> values).
    x, group : str
        Rate figures: field on the horizontal axis and field of the curve groups.
    title, xlabel : str
    """

    key: str
    stem: str
    kind: str
    schemes: tuple[str, ...]
    title: str
    base: Mapping[str, Any] = field(default_factory=dict)
    vary: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    quick_vary: Mapping[str, Sequence[Any]] = field(default_factory=dict)
    x: str = ""
    group: str | None = None
    xlabel: str = ""
    single: bool = False

    def scenario(self, base: Scenario, quick: bool) -> Scenario:
        """This figure's base scenario."""
        sc = base.replace(**dict(self.base))
        return sc.replace(**_QUICK) if quick else sc

    def grid(self, quick: bool) -> dict[str, list[Any]]:
        """The sweep grid (or panel values)."""
        return {k: list(v) for k, v in (self.quick_vary if quick else self.vary).items()}


_GAMMA_LABEL = r"Sensing threshold $\Gamma$ [$\times 10^{-5}$]"

NETWORK_FIGURES: tuple[NetworkFigure, ...] = (
    NetworkFigure("3", "fig3_trajectories", "trajectory", ("penalty-sca", "fly-hover-fly", "straight-flight"),
                  "Fig. 3: trajectories, $T$ = 40 s, $T_L$ = 20 s", base=_T,
                  vary={"gain_threshold": [0.0, 2e-5, 6e-5, 12e-5]},
                  quick_vary={"gain_threshold": [0.0, 6e-5]}),
    NetworkFigure("4", "fig4_rate_vs_threshold", "rate", _ALL_RATE,
                  "Fig. 4: rate vs sensing threshold ($T$ = 40 s)", base=_T,
                  vary={"gain_threshold": [0.0, 1e-5, 2e-5, 4e-5, 6e-5, 8e-5, 1e-4, 1.2e-4],
                        "frame_length": [20.0, 5.0]},
                  quick_vary={"gain_threshold": [0.0, 6e-5, 1.2e-4], "frame_length": [20.0]},
                  x="gain_threshold", group="frame_length", xlabel=_GAMMA_LABEL),
    NetworkFigure("5", "fig5_trajectories_vs_period", "trajectory", PRIMARY_SCHEMES,
                  "Fig. 5: trajectories vs sensing period, $T$ = 40 s", base=_T,
                  vary={"frame_length": [40.0, 20.0, 10.0, 5.0]},
                  quick_vary={"frame_length": [40.0, 10.0]}, single=True),
    NetworkFigure("6", "fig6_rate_vs_frequency", "rate", _ALL_RATE,
                  "Fig. 6: rate vs sensing frequency ($T$ = 40 s)", base=_T,
                  vary={"frame_length": [40.0, 20.0, 10.0, 5.0],
                        "gain_threshold": [2e-5, 6e-5, 1e-4]},
                  quick_vary={"frame_length": [40.0, 10.0], "gain_threshold": [6e-5]},
                  x="frame_length", group="gain_threshold",
                  xlabel="Sensing frequency $1/T_L$ [Hz]"),
    NetworkFigure("7", "fig7_trajectory_schedule", "fig7", PRIMARY_SCHEMES,
                  "Fig. 7: $T = T_L$ = 40 s, $\\Gamma$ = 1e-4 (printed 1e-3: infeasible)",
                  base={"duration": 40.0, "frame_length": 40.0, "gain_threshold": FIG7_GAIN_THRESHOLD},
                  single=True),
    NetworkFigure("8a", "fig8a_bound_gap_vs_antennas", "fig8a", PRIMARY_SCHEMES,
                  "Fig. 8(a): Lemma 2 bound vs true rate", base=_T,
                  vary={"antennas": [3, 4, 6, 8, 10]}, quick_vary={"antennas": [3, 4]}, single=True),
    NetworkFigure("8b", "fig8b_rate_vs_duration", "rate",
                  ("penalty-sca", "low-complexity", "fly-hover-fly", "straight-flight"),
                  "Fig. 8(b): rate vs flight time ($T_L$ = 20 s)",
                  vary={"duration": [40.0, 80.0, 120.0, 160.0, 200.0, 240.0]},
                  quick_vary={"duration": [40.0, 80.0]}, x="duration",
                  xlabel="Flight time $T$ [s]"),
    NetworkFigure("9a", "fig9a_trajectories_pathloss4", "trajectory",
                  ("penalty-sca", "fly-hover-fly", "straight-flight"),
                  "Fig. 9(a): sensing path-loss exponent 4, $\\Gamma$ = 8e-9",
                  base={**_T, "pathloss_exponent": 4.0, "gain_threshold": 8e-9},
                  vary={"gain_threshold": [8e-9]}, quick_vary={"gain_threshold": [8e-9]}),
    NetworkFigure("9b", "fig9b_rate_vs_threshold_pathloss4", "rate", _ALL_RATE,
                  "Fig. 9(b): rate vs $\\Gamma$, path-loss exponent 4",
                  base={**_T, "pathloss_exponent": 4.0, "gain_threshold": 8e-9},
                  vary={"gain_threshold": [2e-9, 4e-9, 6e-9, 8e-9, 1e-8, 1.2e-8]},
                  quick_vary={"gain_threshold": [2e-9, 8e-9]}, x="gain_threshold",
                  xlabel=r"Sensing threshold $\Gamma$ [$\times 10^{-9}$]"),
    NetworkFigure("mc", "mc_rate_vs_threshold", "mc", ("low-complexity", "fly-hover-fly", "straight-flight"),
                  "Random placements", base={**_T, "frame_length": 20.0},
                  vary={"gain_threshold": [2e-5, 6e-5, 1e-4], "seed": list(range(8))},
                  quick_vary={"gain_threshold": [2e-5, 6e-5], "seed": [0, 1, 2]},
                  x="gain_threshold", xlabel=_GAMMA_LABEL),
)

#: Keys accepted by ``make_network_figures(only=...)``.
NETWORK_FIGURE_KEYS: tuple[str, ...] = tuple(f.key for f in NETWORK_FIGURES)


# --------------------------------------------------------------------- helpers
def _select(only: str | Iterable[str] | None) -> list[str]:
    if only is None:
        return list(NETWORK_FIGURE_KEYS)
    names = [s.strip() for s in only.split(",")] if isinstance(only, str) else [str(s) for s in only]
    names = [n[3:] if n.startswith("fig") else n for n in names if n]
    unknown = [n for n in names if n not in NETWORK_FIGURE_KEYS]
    if unknown or not names:
        raise ParameterError(f"only: unknown figure(s) {', '.join(map(repr, unknown)) or '(none given)'}; "
                             f"choose from {', '.join(NETWORK_FIGURE_KEYS)}")
    return [k for k in NETWORK_FIGURE_KEYS if k in names]


def _schemes_for(fig: NetworkFigure, selection: Sequence[str] | None) -> list[str]:
    """The schemes a figure draws; a missing one is a clear error."""
    from .dispatch import SCHEMES

    if selection is None:
        wanted = list(fig.schemes)
        if fig.single:  # the first that is registered; error only if none is
            have = [s for s in wanted if s in SCHEMES]
            if not have:
                raise ParameterError(f"figure {fig.key}: none of its schemes ({', '.join(wanted)}) is "
                                     "registered in ipsac.network.SCHEMES")
            return have[:1]
        missing = [s for s in wanted if s not in SCHEMES]
        if missing:
            raise ParameterError(
                f"figure {fig.key} needs scheme(s) {', '.join(missing)}, not registered in "
                f"ipsac.network.SCHEMES (available: {', '.join(SCHEMES)}); merge the branch that "
                f"provides it, or choose the schemes to draw (schemes=... / --scheme)")
        return wanted
    used = [s for s in fig.schemes if s in selection]
    if not used:
        raise ParameterError(f"figure {fig.key} draws {', '.join(fig.schemes)}; none of them is in "
                             f"the chosen schemes ({', '.join(selection)})")
    return used[:1] if fig.single else used


def _check_selection(schemes: Sequence[str] | None) -> list[str] | None:
    if schemes is None:
        return None
    from .dispatch import SCHEMES

    chosen = [schemes] if isinstance(schemes, str) else list(schemes)
    bad = [s for s in chosen if s not in SCHEMES]
    if bad or not chosen:
        raise ParameterError(f"schemes: {', '.join(map(repr, bad)) or '(none)'} not registered in "
                             f"ipsac.network.SCHEMES; available: {', '.join(SCHEMES)}")
    return chosen


def _save(fig: Any, out: Path, stem: str) -> list[Path]:
    from ..figures import _save as save_letter

    return save_letter(fig, out, stem)


def _atomic_write(path: Path, text: str) -> None:
    from ..sweep import _atomic_write_text

    _atomic_write_text(path, text)


def _solve(sc: Scenario, scheme: str, options: Mapping[str, Any]) -> tuple[Any, str]:
    """A solution (or None) and its status."""
    from .dispatch import solve

    try:
        return solve(sc, scheme, **dict(options.get(scheme, {}))), "ok"
    except InfeasibleError as exc:
        return None, f"infeasible: {str(exc).splitlines()[0]}"
    except SolverError as exc:
        return None, f"failed: {str(exc).splitlines()[0]}"


def _slot_rows(label: Any, sol: Any, scheme: str, status: str) -> list[list[Any]]:
    if sol is None:
        return [[json.dumps(label), scheme, "", "", "", "", "", "", "", "", status]]
    sc = sol.scenario
    t = (np.arange(sc.num_slots) + 0.5) * sc.slot
    return [[json.dumps(label), scheme, n, repr(float(t[n])), repr(float(sol.q[n, 0])),
             repr(float(sol.q[n, 1])), int(sol.user[n]), int(sol.target[n]), repr(float(sol.rate[n])),
             repr(float(sol.average_rate)), status] for n in range(sc.num_slots)]


_SLOT_HEADER = ["panel", "scheme", "slot", "t", "x", "y", "user", "target", "rate", "average_rate", "status"]


def _write_slots(path: Path, sc: Scenario, rows: list[list[Any]], note: str = "") -> None:
    buf = io.StringIO()
    buf.write(f"# scenario: {json.dumps(sc.to_dict())}\n")
    if note:
        buf.write(f"# note: {json.dumps(note)}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(_SLOT_HEADER)
    writer.writerows(rows)
    _atomic_write(path, buf.getvalue())


def read_slots(path: str | PathLike[str]) -> dict[str, Any]:
    """A trajectory figure's CSV: ``{"scenario": Scenario, "rows": [dict per slot]}``
    (``panel`` parsed from JSON, numbers typed)."""
    text = Path(path).read_text(encoding="utf-8").splitlines()
    head = [ln for ln in text if ln.startswith("# scenario: ")]
    if not head:
        raise ParameterError(f"{str(path)!r}: no '# scenario:' line; not a trajectory figure's CSV")
    sc = Scenario.from_dict(json.loads(head[0][len("# scenario: "):]))
    lines = [ln for ln in text if not ln.startswith("#")]
    out = []
    for r in csv.DictReader(lines):
        row: dict[str, Any] = dict(r)
        row["panel"] = json.loads(r["panel"])
        for k in ("slot", "user", "target"):
            row[k] = int(r[k]) if r[k] != "" else None
        for k in ("t", "x", "y", "rate", "average_rate"):
            row[k] = float(r[k]) if r[k] != "" else math.nan
        out.append(row)
    return {"scenario": sc, "rows": out}


# --------------------------------------------------------------------- figures
def _rate_figure(fig: NetworkFigure, base: Scenario, out: Path, quick: bool, schemes: list[str],
                 options: Mapping[str, Any], run: Mapping[str, Any]) -> tuple[list[Path], Any]:
    import matplotlib.pyplot as plt

    from ..plotting import plot_sweep, stamp
    from ..sweep import sweep

    sc = fig.scenario(base, quick)
    opts = {k: v for k, v in options.items() if k in schemes} or None
    result = sweep(sc, fig.grid(quick), schemes, options=opts, **run)
    path = out / f"{fig.stem}.csv"
    result.to_csv(path)
    scale = {"gain_threshold": 1e-9 if sc.pathloss_exponent == 4 else 1e-5}.get(fig.x)
    transform = ((lambda v: 1.0 / np.asarray(v, dtype=float)) if fig.x == "frame_length"
                 else (lambda v, s=scale: np.asarray(v, dtype=float) / s) if scale else None)
    highlight = {k: v for k, v in {**_DEFAULT_POINT, "duration": 80.0}.items()
                 if k in (fig.x, fig.group) and k in result.columns}
    if fig.key == "9b":
        highlight = {"gain_threshold": 8e-9}
    fmt = None
    if fig.group == "frame_length":
        fmt = lambda v: f"$T_L$ = {float(v):g} s"  # noqa: E731
    elif fig.group == "gain_threshold":
        fmt = lambda v: rf"$\Gamma$ = {float(v):g}"  # noqa: E731
    drawn = result
    bound = [{**r, "scheme": "upper-bound", "average_rate": r["upper_bound"]} for r in result.rows
             if r["status"] == "ok" and math.isfinite(r["upper_bound"])]
    if bound:  # the certificate's bound of "optimal", drawn as its own curve
        import dataclasses

        drawn = dataclasses.replace(result, rows=tuple(result.rows) + tuple(bound))
    ax = plot_sweep(drawn, fig.x, group=fig.group, xscale="log" if fig.x == "frame_length" else "linear",
                    transform=transform, xlabel=fig.xlabel, group_format=fmt, title=fig.title,
                    highlight=highlight or None)
    _note_infeasible(ax, result)
    if quick:
        stamp(ax.figure, "quick run: coarse axes, 1 s slots")
    try:
        return [path, *_save(ax.figure, out, fig.stem)], result
    finally:
        plt.close(ax.figure)


def _note_infeasible(ax: Any, result: Any) -> None:
    bad = [r for r in result.rows if r["status"] != "ok"]
    if bad:
        from ..plotting import scheme_label

        names = sorted({scheme_label(r["scheme"]) for r in bad})
        ax.text(0.01, 0.01, f"{len(bad)} point(s) infeasible or failed ({', '.join(names)}): not drawn",
                transform=ax.transAxes, fontsize=5.5, color="0.3", va="bottom")


def _trajectory_figure(fig: NetworkFigure, base: Scenario, out: Path, quick: bool, schemes: list[str],
                       options: Mapping[str, Any]) -> tuple[list[Path], list[dict[str, Any]]]:
    import matplotlib.pyplot as plt

    from ..plotting import stamp
    from .plotting import plot_trajectory_panels

    sc0 = fig.scenario(base, quick)
    (name, values), = fig.grid(quick).items()
    panels, rows = [], []
    for v in values:
        sc = sc0.replace(**{name: v})
        sols = []
        for s in schemes:
            sol, status = _solve(sc, s, options)
            sols.append((s, sol, status))
            rows += _slot_rows({name: v}, sol, s, status)
        label = (rf"$\Gamma$ = {v:g}" if name == "gain_threshold" else f"$T_L$ = {v:g} s")
        panels.append((label, sc, sols))
    path = out / f"{fig.stem}.csv"
    _write_slots(path, sc0, rows)
    figure = plot_trajectory_panels(panels, title=fig.title)
    if quick:
        stamp(figure, "quick run: 1 s slots")
    try:
        return [path, *_save(figure, out, fig.stem)], _slots_result(sc0, rows)
    finally:
        plt.close(figure)


def _slots_result(sc: Scenario, rows: list[list[Any]]) -> dict[str, Any]:
    """A trajectory figure's result: its scenario and per-slot rows as dicts."""
    out = []
    for r in rows:
        d = dict(zip(_SLOT_HEADER, r))
        d["panel"] = json.loads(d["panel"])
        out.append(d)
    return {"scenario": sc, "rows": out}


def _fig7(fig: NetworkFigure, base: Scenario, out: Path, quick: bool, schemes: list[str],
          options: Mapping[str, Any]) -> tuple[list[Path], list[dict[str, Any]]]:
    import matplotlib.pyplot as plt

    from ..plotting import stamp
    from .plotting import plot_trajectory_schedule

    sc = fig.scenario(base, quick)
    scheme = schemes[0]
    sol, status = _solve(sc, scheme, options)
    if sol is None:
        raise InfeasibleError(f"figure 7: {scheme} finds no solution at Gamma = {sc.thresholds[0]:g}: {status}")
    rows = _slot_rows({"gain_threshold": FIG7_GAIN_THRESHOLD}, sol, scheme, status)
    path = out / f"{fig.stem}.csv"
    _write_slots(path, sc, rows, note="Gamma = 1e-4 instead of the printed 1e-3 = M P_max / H^2, "
                                      "which is sensible only from directly above a target")
    figure = plot_trajectory_schedule(sol, title=fig.title)
    if quick:
        stamp(figure, "quick run: 1 s slots")
    try:
        return [path, *_save(figure, out, fig.stem)], _slots_result(sc, rows)
    finally:
        plt.close(figure)


def bound_gap(sol: Any) -> tuple[float, float]:
    """True average rate of ``sol`` and the same schedule's rate with Lemma 2's bound (J-21)
    in its ISAC slots, [bit/s/Hz]."""
    from . import model

    sc = sol.scenario
    rate = np.array(sol.rate, dtype=float)
    isac = np.flatnonzero((sol.target >= 0) & (sol.user >= 0))
    if isac.size:
        lb = model.isac_rate_bound(sc, sol.q[isac])  # (n, K, J)
        rate[isac] = lb[np.arange(isac.size), sol.user[isac], sol.target[isac]]
    return float(sol.average_rate), float(np.mean(rate))


def _fig8a(fig: NetworkFigure, base: Scenario, out: Path, quick: bool, schemes: list[str],
           options: Mapping[str, Any]) -> list[Path]:
    import matplotlib.pyplot as plt

    from ..plotting import stamp
    from .plotting import plot_bound_gap

    sc0 = fig.scenario(base, quick)
    scheme = schemes[0]
    rows = []
    for m in fig.grid(quick)["antennas"]:
        sc = sc0.replace(antennas_x=m, antennas_y=m)
        sol, status = _solve(sc, scheme, options)
        true, lower = bound_gap(sol) if sol is not None else (math.nan, math.nan)
        rows.append({"antennas_x": m, "antennas_y": m, "M": m * m, "scheme": scheme, "true_rate": true,
                     "bound_rate": lower, "gap": true - lower, "status": status})
    path = out / f"{fig.stem}.csv"
    buf = io.StringIO()
    buf.write(f"# scenario: {json.dumps(sc0.to_dict())}\n")
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: repr(v) if isinstance(v, float) else v for k, v in r.items()} for r in rows)
    _atomic_write(path, buf.getvalue())
    figure = plot_bound_gap(rows, title=fig.title)
    if quick:
        stamp(figure, "quick run: 1 s slots")
    try:
        return [path, *_save(figure, out, fig.stem)]
    finally:
        plt.close(figure)


def _mc(fig: NetworkFigure, base: Scenario, out: Path, quick: bool, schemes: list[str],
        options: Mapping[str, Any], run: Mapping[str, Any]) -> tuple[list[Path], Any]:
    import matplotlib.pyplot as plt

    from ..plotting import stamp
    from ..sweep import seed_summary, sweep
    from .plotting import plot_seed_summary

    sc = fig.scenario(base, quick)
    opts = {k: v for k, v in options.items() if k in schemes} or None
    result = sweep(sc, fig.grid(quick), schemes, options=opts, placement={"area": MC_AREA}, **run)
    path = out / f"{fig.stem}.csv"
    result.to_csv(path)
    summary = seed_summary(result)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    cols = ["gain_threshold", "scheme", "mean", "ci_low", "ci_high", "n", "n_missing"]
    writer.writerow(cols)
    writer.writerows([[repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols] for r in summary])
    summary_path = out / f"{fig.stem}_summary.csv"
    _atomic_write(summary_path, buf.getvalue())
    seeds = len(fig.grid(quick)["seed"])
    figure = plot_seed_summary(summary, "gain_threshold", scale=1e-5, xlabel=fig.xlabel,
                               title=f"{fig.title} ({seeds} seeds): mean, 95% CI", highlight=6e-5)
    if quick:
        stamp(figure, "quick run: 3 seeds, 1 s slots")
    try:
        return [path, summary_path, *_save(figure, out, fig.stem)], result
    finally:
        plt.close(figure)


def make_network_figures(out_dir: str | PathLike[str], only: str | Iterable[str] | None = None,
                         quick: bool = False, workers: int | None = None, dask: Any = None,
                         progress: bool | None = None, cache_dir: str | PathLike[str] | None = None, *,
                         scenario: Scenario | None = None, schemes: Sequence[str] | None = None,
                         options: Mapping[str, Mapping[str, Any]] | None = None) -> list[Path]:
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
        Passed to :func:`ipsac.sweep.sweep` for the rate and Monte Carlo figures
        (trajectory figures solve their few points serially, uncached).
    scenario : Scenario, optional
        Base scenario; default the journal's defaults (``docs/network.md``).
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
        raise ParameterError(f"scenario: expected an ipsac.network.Scenario, got {type(base).__name__}")
    selection = _check_selection(schemes)
    figs = {f.key: f for f in NETWORK_FIGURES}
    plan = {k: _schemes_for(figs[k], selection) for k in keys}  # every error before any work
    opts = dict(options or {})
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"out_dir: cannot create {str(out)!r}: {exc.strerror or exc}") from exc
    from ..figures import _progress_enabled

    announce = _progress_enabled(progress)
    written: list[Path] = []
    results: dict[str, Any] = {}
    for key in keys:
        fig, used = figs[key], plan[key]
        run = {"workers": workers, "dask": dask, "progress": progress,
               "cache_dir": None if cache_dir is None else Path(cache_dir)}
        if announce:
            print(f"ipsac network figures: {fig.stem} ({', '.join(used)}){' (quick)' if quick else ''}",
                  file=sys.stderr, flush=True)
        if fig.kind == "rate":
            paths, results[key] = _rate_figure(fig, base, out, quick, used, opts, run)
        elif fig.kind == "mc":
            paths, results[key] = _mc(fig, base, out, quick, used, opts, run)
        elif fig.kind == "trajectory":
            paths, results[key] = _trajectory_figure(fig, base, out, quick, used, opts)
        elif fig.kind == "fig7":
            paths, results[key] = _fig7(fig, base, out, quick, used, opts)
        else:
            paths = _fig8a(fig, base, out, quick, used, opts)
        written += paths
    _load_missing(results, out, keys)
    claims = check_network_claims(results)
    if claims:
        from ..figures import claims_markdown

        text = claims_markdown(claims)
        head = ("Claims of the journal (Meng et al., IEEE TWC 2023) checked on the regenerated "
                "numbers (`ipsac.network.figures.check_network_claims`); every point of every "
                "curve counts.\n\n")
        if quick:
            head = "Quick run (coarse axes, 1 s slots): a smoke test, not the journal's scenario.\n\n" + head
        path = out / "claims.md"
        _atomic_write(path, head + text)
        written.append(path)
    return written


def _load_missing(results: dict[str, Any], out: Path, keys: Sequence[str]) -> None:
    """Claims of figures not rerun: read from their CSVs in ``out`` when present."""
    from ..sweep import SweepResult

    for fig in NETWORK_FIGURES:
        if fig.key in results or fig.kind not in ("rate", "trajectory", "fig7", "mc"):
            continue
        path = out / f"{fig.stem}.csv"
        if not path.is_file():
            continue
        try:
            results[fig.key] = (SweepResult.from_csv(path) if fig.kind in ("rate", "mc")
                                else read_slots(path))
        except (ParameterError, ValueError, KeyError):
            continue


# ---------------------------------------------------------------------- claims
def _primary(result: Any) -> str | None:
    present = {r["scheme"] for r in result.rows}
    return next((s for s in PRIMARY_SCHEMES if s in present), None)


def _fraction_claim(claim: str, figure: str, hits: int, total: int, evidence: str) -> Any:
    from ..figures import Claim

    verdict = "yes" if hits == total else ("no" if hits == 0 else "mixed")
    return Claim(claim, figure, verdict, evidence)


def check_network_claims(results: Mapping[str, Any]) -> list[Any]:
    """Check the journal's stated claims on figure results, on every point of each curve.

    Uses the letter's machinery (:class:`ipsac.figures.Claim`, its trend test: a
    trend holds only if every step of every curve goes its way; ``"mixed"``
    otherwise, with the steps that break it named).

    Parameters
    ----------
    results : mapping
        Figure key to its result: a :class:`~ipsac.sweep.SweepResult` for ``"4"``,
        ``"6"``, ``"8b"``, ``"9b"``, ``"mc"``; ``{"scenario": Scenario, "rows": [...]}``
        with per-slot dicts (``scheme``, ``user``, ``target``, ``panel``) for ``"3"``,
        ``"5"``, ``"7"``, ``"9a"`` (:func:`read_slots`). Claims whose figures are missing are skipped.

    Returns
    -------
    list of ipsac.figures.Claim
        Rate falls as Gamma grows (4, 9b, mc); rate falls as the sensing frequency
        grows (6); the gain over SF grows as sensing gets looser (4: as Gamma falls;
        6: as the frequency falls); the gain over FHF is largest at the lowest
        sensing frequency (6); the UAV serves the user nearest the sensed target
        (every ISAC slot of 3, 5, 7, 9a).
    """
    from ..figures import _curve, _paired, _trend_claim, _values

    claims: list[Any] = []
    # 1. Rate falls as Gamma grows.
    curves = []
    for key in ("4", "9b"):
        res = results.get(key)
        if res is None:
            continue
        groups = _values(res, "frame_length") if key == "4" else [None]
        for scheme in dict.fromkeys(r["scheme"] for r in res.rows):
            for tl in groups:
                fixed = {"frame_length": tl} if tl is not None else {}
                g, rate = _curve(res, scheme, "gain_threshold", **fixed)
                label = f"Fig. {key} {scheme}" + (f" T_L={tl:g} s" if tl is not None else "")
                curves.append((label, g, rate))
    res = results.get("mc")
    if res is not None:
        from ..sweep import seed_summary

        summ = seed_summary(res)
        for scheme in dict.fromkeys(r["scheme"] for r in summ):
            pts = sorted((r["gain_threshold"], r["mean"]) for r in summ if r["scheme"] == scheme
                         and r["n_missing"] == 0)
            if pts:
                g, m = np.array(pts).T
                curves.append((f"MC mean {scheme}", g, m))
    claim = _trend_claim("Rate falls as Γ grows", ", ".join(k for k in ("4", "9b", "mc") if k in results),
                         curves, "", "Average rate", increasing_x=False)
    if claim is not None:
        claims.append(claim)
    # 2. Rate falls as the sensing frequency grows; 3b and 4 on Fig. 6.
    res = results.get("6")
    if res is not None:
        curves = []
        for scheme in dict.fromkeys(r["scheme"] for r in res.rows):
            for gm in _values(res, "gain_threshold"):
                tl, rate = _curve(res, scheme, "frame_length", gain_threshold=gm)
                curves.append((f"{scheme} Γ={gm:g}", (1 / tl)[::-1], rate[::-1]))
        claim = _trend_claim("Rate falls as the sensing frequency grows", "6", curves, "Hz",
                             "Average rate", increasing_x=False)
        if claim is not None:
            claims.append(claim)
    # 3. Gain over SF grows as sensing gets looser.
    for key, x, name in (("4", "gain_threshold", "Γ falls"), ("6", "frame_length", "the sensing frequency falls")):
        res = results.get(key)
        if res is None:
            continue
        prim = _primary(res)
        schemes = {r["scheme"] for r in res.rows}
        if prim is None or "straight-flight" not in schemes:
            continue
        curves = []
        group, values = (("frame_length", _values(res, "frame_length")) if key == "4"
                         else ("gain_threshold", _values(res, "gain_threshold")))
        for v in values:
            xs, gain = _paired(res, prim, "straight-flight", x, **{group: v})
            if key == "6":
                xs, gain = (1 / xs)[::-1], gain[::-1]
            curves.append((f"{group}={v:g}", xs, gain))
        claim = _trend_claim(f"Gain over SF grows as sensing gets looser ({name})", key, curves,
                             "Hz" if key == "6" else "", f"{prim} - SF", increasing_x=False)
        if claim is not None:
            claims.append(claim)
    # 4. Gain over FHF is largest at low sensing frequency (Fig. 6): the lowest
    # frequency's gain against every other point of its curve.
    res = results.get("6")
    if res is not None:
        prim = _primary(res)
        if prim is not None and prim != "fly-hover-fly" and "fly-hover-fly" in {r["scheme"] for r in res.rows}:
            hits = total = 0
            parts = []
            for gm in _values(res, "gain_threshold"):
                tl, gain = _paired(res, prim, "fly-hover-fly", "frame_length", gain_threshold=gm)
                if tl.size < 2:
                    continue
                low = int(np.argmax(tl))  # longest period = lowest frequency
                others = np.delete(gain, low)
                hits += int(np.sum(gain[low] >= others - 1e-6))
                total += others.size
                top = int(np.argmax(gain))
                parts.append(f"Γ={gm:g}: {gain[low]:.3f} at {1 / tl[low]:g} Hz, largest {gain[top]:.3f} "
                             f"at {1 / tl[top]:g} Hz")
            if total:
                claims.append(_fraction_claim(
                    "Gain over FHF is largest at low sensing frequency", "6", hits, total,
                    f"{prim} - FHF [bit/s/Hz]; the lowest frequency's gain is at least that of "
                    f"{hits} of {total} other points: " + "; ".join(parts)))
    # 5. The UAV serves the user nearest the sensed target (ISAC slots of the designs).
    hits = total = 0
    figs = []
    for key in ("3", "5", "7", "9a"):
        got = results.get(key)
        if not got:
            continue
        users, targets = got["scenario"].user_xy, got["scenario"].target_xy
        for r in got["rows"]:
            if r["scheme"] in ("straight-flight",) or r.get("user") in (None, "") or r.get("target") in (None, ""):
                continue
            k, j = int(r["user"]), int(r["target"])
            if k < 0 or j < 0:
                continue
            nearest = int(np.argmin(np.hypot(*(users - targets[j]).T)))
            hits += int(nearest == k)
            total += 1
        figs.append(key)
    if total:
        claims.append(_fraction_claim(
            "The UAV serves the user nearest the sensed target", ", ".join(figs), hits, total,
            f"in {hits} of {total} sensing slots that also serve a user (every scheme but SF, "
            f"whose path is fixed) the served user is the one nearest the sensed target"))
    return claims
