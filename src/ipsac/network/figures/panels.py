"""The journal's figures drawn one by one: solves, per-slot CSVs, sweeps and plots.

The record of one figure (:class:`NetworkFigure`) and one maker per kind (rate
sweep, trajectory panels, Fig. 7's schedule, Fig. 8a's bound gap, the Monte Carlo
seed axis), with the per-slot CSV they write, :func:`read_slots` that reads it back,
and :func:`bound_gap`. The table of the figures (:data:`ipsac.network.figures.make.NETWORK_FIGURES`) and the driver
:func:`ipsac.network.figures.make.make_network_figures` live in
:mod:`ipsac.network.figures.make`, which re-exports the public names here; this module
imports nothing from it.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.network.scenario import Scenario
from ipsac.plotting.output import save_png_pdf

__all__ = [
    "NetworkFigure",
    "FIG7_GAIN_THRESHOLD",
    "MC_AREA",
    "read_slots",
    "bound_gap",
    "running_min_bound",
]

#: Fig. 7's threshold: the printed 1e-3 is M P_max / H^2 (sensible only from above).
FIG7_GAIN_THRESHOLD = 1e-4
_DEFAULT_POINT = {"gain_threshold": 6e-5, "frame_length": 20.0}
# Quick figures: slots of 1 s (N = 40 at T = 40 s) and coarse axes.
_QUICK = {"slot": 1.0}
#: Monte Carlo figure: placement area [m], the journal's 1 km square (the API's default).
MC_AREA = (0.0, 0.0, 1000.0, 1000.0)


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


def _save(fig: Any, out: Path, stem: str) -> list[Path]:

    return save_png_pdf(fig, out, stem)


def _atomic_write(path: Path, text: str) -> None:
    from ipsac.core.files import atomic_write_text

    atomic_write_text(path, text)


def _solve(sc: Scenario, scheme: str, options: Mapping[str, Any]) -> tuple[Any, str]:
    """A solution (or None) and its status."""
    from ipsac.network.dispatch import solve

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
    return [
        [
            json.dumps(label),
            scheme,
            n,
            repr(float(t[n])),
            repr(float(sol.q[n, 0])),
            repr(float(sol.q[n, 1])),
            int(sol.user[n]),
            int(sol.target[n]),
            repr(float(sol.rate[n])),
            repr(float(sol.average_rate)),
            status,
        ]
        for n in range(sc.num_slots)
    ]


_SLOT_HEADER = [
    "panel",
    "scheme",
    "slot",
    "t",
    "x",
    "y",
    "user",
    "target",
    "rate",
    "average_rate",
    "status",
]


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
    sc = Scenario.from_dict(json.loads(head[0][len("# scenario: ") :]))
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
def _rate_figure(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
    run: Mapping[str, Any],
) -> tuple[list[Path], Any]:
    from ipsac.engine.run import sweep

    sc = fig.scenario(base, quick)
    opts = {k: v for k, v in options.items() if k in schemes} or None
    result = sweep(sc, fig.grid(quick), schemes, options=opts, **run)
    path = out / f"{fig.stem}.csv"
    result.to_csv(path)
    return [path, *draw_rate_figure(fig, result, out, quick)], result


def draw_rate_figure(fig: NetworkFigure, result: Any, out: Path, quick: bool) -> list[Path]:
    """Draw a rate figure from its sweep result (e.g. read back from its CSV) and save
    ``<stem>.png`` and ``.pdf`` in ``out``; the paths written."""
    import matplotlib.pyplot as plt

    from ipsac.plotting.style import stamp
    from ipsac.plotting.sweep import plot_sweep

    exponent = float(result.rows[0]["pathloss_exponent"]) if result.rows else 2.0
    scale = {"gain_threshold": 1e-9 if exponent == 4 else 1e-5}.get(fig.x)
    transform = (
        (lambda v: 1.0 / np.asarray(v, dtype=float))
        if fig.x == "frame_length"
        else (lambda v, s=scale: np.asarray(v, dtype=float) / s)
        if scale
        else None
    )
    highlight = {
        k: v
        for k, v in {**_DEFAULT_POINT, "duration": 80.0}.items()
        if k in (fig.x, fig.group) and k in result.columns
    }
    if fig.key == "9b":
        highlight = {"gain_threshold": 8e-9}
    fmt = None
    if fig.group == "frame_length":
        fmt = lambda v: f"$T_L$ = {float(v):g} s"  # noqa: E731
    elif fig.group == "gain_threshold":
        fmt = lambda v: rf"$\Gamma$ = {float(v):g}"  # noqa: E731
    drawn, labels = result, None
    bound = [r for r in result.rows if r["status"] == "ok" and math.isfinite(r["upper_bound"])]
    if bound:  # the certificate's bound of "optimal", drawn as its own curve
        import dataclasses

        tight = running_min_bound(bound)
        drawn = dataclasses.replace(
            result,
            rows=tuple(result.rows)
            + tuple(
                {**r, "scheme": "upper-bound", "average_rate": u} for r, u in zip(bound, tight)
            ),
        )
        labels = _bound_label(fig)
    ax = plot_sweep(
        drawn,
        fig.x,
        group=fig.group,
        xscale="log" if fig.x == "frame_length" else "linear",
        transform=transform,
        xlabel=fig.xlabel,
        group_format=fmt,
        title=fig.title,
        highlight=highlight or None,
        labels=labels,
    )
    _note_infeasible(ax, result)
    if quick:
        stamp(ax.figure, "quick run: coarse axes, 1 s slots")
    try:
        return _save(ax.figure, out, fig.stem)
    finally:
        plt.close(ax.figure)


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
    from ipsac.network.sweep import NETWORK_RESULT_COLUMNS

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
        from ipsac.plotting.style import scheme_label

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


def _trajectory_figure(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
) -> tuple[list[Path], list[dict[str, Any]]]:
    import matplotlib.pyplot as plt

    from ipsac.network.plotting import plot_trajectory_panels
    from ipsac.plotting.style import stamp

    sc0 = fig.scenario(base, quick)
    ((name, values),) = fig.grid(quick).items()
    panels, rows = [], []
    for v in values:
        sc = sc0.replace(**{name: v})
        sols = []
        for s in schemes:
            sol, status = _solve(sc, s, options)
            sols.append((s, sol, status))
            rows += _slot_rows({name: v}, sol, s, status)
        label = rf"$\Gamma$ = {v:g}" if name == "gain_threshold" else f"$T_L$ = {v:g} s"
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


def _fig7(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
) -> tuple[list[Path], list[dict[str, Any]]]:
    import matplotlib.pyplot as plt

    from ipsac.network.plotting import plot_trajectory_schedule
    from ipsac.plotting.style import stamp

    sc = fig.scenario(base, quick)
    scheme = schemes[0]
    sol, status = _solve(sc, scheme, options)
    if sol is None:
        raise InfeasibleError(
            f"figure 7: {scheme} finds no solution at Gamma = {sc.thresholds[0]:g}: {status}"
        )
    rows = _slot_rows({"gain_threshold": FIG7_GAIN_THRESHOLD}, sol, scheme, status)
    path = out / f"{fig.stem}.csv"
    _write_slots(
        path,
        sc,
        rows,
        note="Gamma = 1e-4 instead of the printed 1e-3 = M P_max / H^2, "
        "which is sensible only from directly above a target",
    )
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
    from ipsac.network import model

    sc = sol.scenario
    rate = np.array(sol.rate, dtype=float)
    isac = np.flatnonzero((sol.target >= 0) & (sol.user >= 0))
    if isac.size:
        lb = model.isac_rate_bound(sc, sol.q[isac])  # (n, K, J)
        rate[isac] = lb[np.arange(isac.size), sol.user[isac], sol.target[isac]]
    return float(sol.average_rate), float(np.mean(rate))


def _fig8a(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
) -> list[Path]:
    import matplotlib.pyplot as plt

    from ipsac.network.plotting import plot_bound_gap
    from ipsac.plotting.style import stamp

    sc0 = fig.scenario(base, quick)
    scheme = schemes[0]
    rows = []
    for m in fig.grid(quick)["antennas"]:
        sc = sc0.replace(antennas_x=m, antennas_y=m)
        sol, status = _solve(sc, scheme, options)
        true, lower = bound_gap(sol) if sol is not None else (math.nan, math.nan)
        rows.append(
            {
                "antennas_x": m,
                "antennas_y": m,
                "M": m * m,
                "scheme": scheme,
                "true_rate": true,
                "bound_rate": lower,
                "gap": true - lower,
                "status": status,
            }
        )
    path = out / f"{fig.stem}.csv"
    buf = io.StringIO()
    buf.write(f"# scenario: {json.dumps(sc0.to_dict())}\n")
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(
        {k: repr(v) if isinstance(v, float) else v for k, v in r.items()} for r in rows
    )
    _atomic_write(path, buf.getvalue())
    figure = plot_bound_gap(rows, title=fig.title)
    if quick:
        stamp(figure, "quick run: 1 s slots")
    try:
        return [path, *_save(figure, out, fig.stem)]
    finally:
        plt.close(figure)


def _mc(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
    run: Mapping[str, Any],
) -> tuple[list[Path], Any]:
    from ipsac.engine.run import sweep

    sc = fig.scenario(base, quick)
    opts = {k: v for k, v in options.items() if k in schemes} or None
    result = sweep(sc, fig.grid(quick), schemes, options=opts, placement={"area": MC_AREA}, **run)
    path = out / f"{fig.stem}.csv"
    result.to_csv(path)
    return [path, *draw_mc_figure(fig, result, out, quick)], result


def draw_mc_figure(fig: NetworkFigure, result: Any, out: Path, quick: bool) -> list[Path]:
    """Draw the Monte Carlo figure from its sweep result (e.g. read back from its CSV):
    ``<stem>_summary.csv`` (mean and 95% CI per point and scheme), ``.png``, ``.pdf``."""
    import matplotlib.pyplot as plt

    from ipsac.engine.run import seed_summary
    from ipsac.plotting.style import stamp
    from ipsac.plotting.sweep import plot_sweep

    summary = seed_summary(result)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    cols = ["gain_threshold", "scheme", "mean", "ci_low", "ci_high", "n", "n_missing"]
    writer.writerow(cols)
    writer.writerows(
        [[repr(r[c]) if isinstance(r[c], float) else r[c] for c in cols] for r in summary]
    )
    summary_path = out / f"{fig.stem}_summary.csv"
    _atomic_write(summary_path, buf.getvalue())
    x0, y0, x1, y1 = (result.inputs.get("placement") or {}).get("area", MC_AREA)
    ax = plot_sweep(
        result,
        fig.x,
        transform=lambda v: np.asarray(v, dtype=float) / 1e-5,
        xlabel=fig.xlabel,
        title=f"{fig.title} in a {(x1 - x0) / 1e3:g} km x {(y1 - y0) / 1e3:g} km square",
        highlight={"gain_threshold": _DEFAULT_POINT["gain_threshold"]},
    )
    if quick:
        stamp(ax.figure, f"quick run: {len(set(result.column('seed').tolist()))} seeds, 1 s slots")
    try:
        return [summary_path, *_save(ax.figure, out, fig.stem)]
    finally:
        plt.close(ax.figure)
