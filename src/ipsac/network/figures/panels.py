"""The journal's figures drawn one by one: the figure record and the trajectory figures.

:class:`NetworkFigure` (one journal figure: its schemes, base scenario, axes), the
per-slot CSV of the trajectory figures (written by them, read back by
:func:`read_slots`), and the makers of the figures that solve a few points serially:
the trajectory panels (Figs. 3, 5, 9a, :func:`make_trajectory_figure`), Fig. 7's
schedule (:func:`make_fig7`) and Fig. 8a's bound gap (:func:`make_fig8a`,
:func:`bound_gap`). The rate and Monte Carlo figures are in
:mod:`ipsac.network.figures.rates`; the table of the figures and the driver in
:mod:`ipsac.network.figures.make`.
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

import matplotlib.pyplot as plt
import numpy as np

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.core.files import atomic_write_text
from ipsac.network import dispatch, model
from ipsac.network.figures.plots import (
    plot_bound_gap,
    plot_trajectory_panels,
    plot_trajectory_schedule,
)
from ipsac.network.scenario import Scenario
from ipsac.network.solution import NetworkSolution
from ipsac.plotting.output import save_png_pdf
from ipsac.plotting.style import stamp

__all__ = [
    "NetworkFigure",
    "FIG7_GAIN_THRESHOLD",
    "MC_AREA",
    "DEFAULT_POINT",
    "solve_point",
    "read_slots",
    "bound_gap",
    "make_trajectory_figure",
    "make_fig7",
    "make_fig8a",
]

#: Fig. 7's threshold: the printed 1e-3 is M P_max / H^2 (sensible only from above).
FIG7_GAIN_THRESHOLD = 1e-4
#: The default point every figure marks with a star.
DEFAULT_POINT = {"gain_threshold": 6e-5, "frame_length": 20.0}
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


def solve_point(
    sc: Scenario, scheme: str, options: Mapping[str, Any]
) -> tuple[NetworkSolution | None, str]:
    """``scheme`` on ``sc`` with its options from ``options`` (``{scheme: {option: value}}``):
    the solution, or None if infeasible or failed, and its status (``"ok"``,
    ``"infeasible: ..."``, ``"failed: ..."``)."""
    try:
        return dispatch.solve(sc, scheme, **dict(options.get(scheme, {}))), "ok"
    except InfeasibleError as exc:
        return None, f"infeasible: {str(exc).splitlines()[0]}"
    except SolverError as exc:
        return None, f"failed: {str(exc).splitlines()[0]}"


def _slot_rows(
    label: Any, sol: NetworkSolution | None, scheme: str, status: str
) -> list[list[Any]]:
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
    atomic_write_text(path, buf.getvalue())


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
def make_trajectory_figure(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
) -> tuple[list[Path], dict[str, Any]]:
    """Trajectory panels (Figs. 3, 5, 9a): every scheme at each panel value, solved
    serially; ``<stem>.csv`` (per slot), ``.png``, ``.pdf``. Returns the paths written
    and the per-slot rows as :func:`read_slots` gives them."""
    sc0 = fig.scenario(base, quick)
    ((name, values),) = fig.grid(quick).items()
    panels, rows = [], []
    for v in values:
        sc = sc0.replace(**{name: v})
        sols = []
        for s in schemes:
            sol, status = solve_point(sc, s, options)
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
        return [path, *save_png_pdf(figure, out, fig.stem)], _slots_result(sc0, rows)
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


def make_fig7(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
) -> tuple[list[Path], dict[str, Any]]:
    """Fig. 7: one solution's trajectory, speed, schedule and two sensing slots' beam
    patterns at Gamma = :data:`FIG7_GAIN_THRESHOLD`; outputs as
    :func:`make_trajectory_figure`.

    Raises
    ------
    InfeasibleError
        The figure's scheme finds no solution.
    """
    sc = fig.scenario(base, quick)
    scheme = schemes[0]
    sol, status = solve_point(sc, scheme, options)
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
        return [path, *save_png_pdf(figure, out, fig.stem)], _slots_result(sc, rows)
    finally:
        plt.close(figure)


def bound_gap(sol: NetworkSolution) -> tuple[float, float]:
    """True average rate of ``sol`` and the same schedule's rate with Lemma 2's bound (J-21)
    in its ISAC slots, [bit/s/Hz]."""
    sc = sol.scenario
    rate = np.array(sol.rate, dtype=float)
    isac = np.flatnonzero((sol.target >= 0) & (sol.user >= 0))
    if isac.size:
        lb = model.isac_rate_bound(sc, sol.q[isac])  # (n, K, J)
        rate[isac] = lb[np.arange(isac.size), sol.user[isac], sol.target[isac]]
    return float(sol.average_rate), float(np.mean(rate))


def make_fig8a(
    fig: NetworkFigure,
    base: Scenario,
    out: Path,
    quick: bool,
    schemes: list[str],
    options: Mapping[str, Any],
) -> list[Path]:
    """Fig. 8a: the rate with Lemma 2's bound (J-21) against the true rate over the
    array size ``M = m x m`` (:func:`bound_gap`); ``<stem>.csv``, ``.png``, ``.pdf``."""
    sc0 = fig.scenario(base, quick)
    scheme = schemes[0]
    rows = []
    for m in fig.grid(quick)["antennas"]:
        sc = sc0.replace(antennas_x=m, antennas_y=m)
        sol, status = solve_point(sc, scheme, options)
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
    atomic_write_text(path, buf.getvalue())
    figure = plot_bound_gap(rows, title=fig.title)
    if quick:
        stamp(figure, "quick run: 1 s slots")
    try:
        return [path, *save_png_pdf(figure, out, fig.stem)]
    finally:
        plt.close(figure)
