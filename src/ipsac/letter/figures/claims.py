"""The letter's claims, checked on the figures' sweep results, and reading those results back.

:func:`read_results` reads the CSVs that :func:`ipsac.letter.figures.make.make_figures` wrote (only
those made for the figure's scenario and grid); :func:`check_claims` checks each claim
of Section IV of Meng et al. (2022) on them, a :class:`Claim` with a verdict in
:data:`VERDICTS` and its evidence; :func:`claims_markdown` makes the table. Re-exported
by :mod:`ipsac.letter.figures.make`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from ipsac.core.errors import ParameterError
from ipsac.engine.run import SweepResult
from ipsac.letter.figures.specs import FIGURES
from ipsac.letter.params import SystemParams
from ipsac.plotting.claims import (
    FLAT,
    VERDICTS,
    Claim,
    claims_markdown,
    combine_verdicts,
    curve,
    paired,
    short_number,
    trend_claim,
    values,
)

__all__ = ["read_results", "Claim", "check_claims", "claims_markdown", "VERDICTS"]


def _normalized_grid(grid: Mapping[Any, Sequence[Any]]) -> Any:
    """A sweep grid as its CSV header records it (zipped keys joined by commas)."""
    named = {",".join(k) if isinstance(k, tuple) else k: list(v) for k, v in grid.items()}
    return json.loads(json.dumps(named))


def read_results(
    directory: str | PathLike[str], params: SystemParams | None = None, quick: bool = False
) -> dict[str, Any]:
    """The sweep results of the figures whose CSVs are in ``directory``.

    Only CSVs made for the figure's scenario and grid (of the full or, with
    ``quick``, the quick figures, on ``params``) count; others (missing, unreadable,
    another scenario) are left out. ``check_claims(read_results("docs/figures"))``
    recomputes the committed claims table.

    Parameters
    ----------
    directory : path-like
    params : SystemParams, optional
        Base scenario; default the paper's.
    quick : bool

    Returns
    -------
    dict
        Figure key (``"2a"``, ...) to :class:`ipsac.engine.run.SweepResult`.
    """
    base = SystemParams() if params is None else params
    found: dict[str, Any] = {}
    for spec in FIGURES:
        path = Path(directory) / f"{spec.stem}.csv"
        if not path.is_file():
            continue
        try:
            res = SweepResult.from_csv(path)
        except ParameterError:
            continue
        scenario = spec.scenario(base, quick)
        if res.inputs.get("params") == json.loads(
            json.dumps(scenario.to_dict())
        ) and res.inputs.get("vary") == _normalized_grid(spec.grid(scenario, quick)):
            found[spec.key] = res
    return found


def _gamma(g: float) -> str:
    return f"Γ̃ = {g:g}"


def check_claims(results: Mapping[str, Any]) -> list[Claim]:
    """Check the paper's Section IV claims on sweep results, on every point of each curve.

    A trend ("grows as ...") holds only if every step of every curve goes its way;
    where some steps go the other way the verdict is ``"mixed"`` and the evidence
    names them.

    Parameters
    ----------
    results : mapping
        Figure key (``"2a"``, ``"2b"``, ``"2c"``, ``"3"``) to its
        :class:`ipsac.engine.run.SweepResult` (or anything with ``rows``); claims whose
        figure is missing are skipped.

    Returns
    -------
    list of Claim
        In the order of the paper's Section IV.
    """
    found: list[Claim | None] = [_close_to_bound_claim(results)]
    fig = results.get("2a")
    if fig is not None:
        found += [_frequency_gain_claim(fig), _time_division_claim(fig), _gamma_cost_claim(fig)]
    fig = results.get("2b")
    if fig is not None:
        found.append(_degrades_faster(fig))
    fig = results.get("2c")
    if fig is not None:
        found.append(_near_distance_claim(fig))
    fig = results.get("3")
    if fig is not None:
        found.append(_speed_gain_claim(fig))
    return [c for c in found if c is not None]


def _close_to_bound_claim(results: Mapping[str, Any]) -> Claim | None:
    """Proposed within 5% of the upper bound at every point of the sweeps (2a-3)."""
    sweeps = {k: r for k, r in results.items() if k in ("2a", "2b", "2c", "3")}
    if not sweeps:
        return None
    gaps, opt_gaps = [], []
    for res in sweeps.values():
        by_point: dict[Any, dict[str, float]] = {}
        for r in res.rows:
            if r["status"] == "ok":
                point = tuple(r[f] for f in SystemParams.field_names())
                by_point.setdefault(point, {})[r["scheme"]] = r["average_rate"]
        for rates in by_point.values():
            if "proposed" in rates and "upper-bound" in rates:
                gaps.append((rates["upper-bound"] - rates["proposed"]) / rates["upper-bound"])
            if "proposed" in rates and "optimal" in rates:
                opt_gaps.append((rates["optimal"] - rates["proposed"]) / rates["optimal"])
    if not gaps:
        return None
    g = np.array(gaps)
    far = int(np.sum(g >= 0.05))
    extra = (
        f"; Proposed is below the certified optimum by at most "
        f"{100 * max(opt_gaps):.3f}% (median {100 * float(np.median(opt_gaps)):.4f}%), "
        "so what separates it from the bound is the cost of x(0) = x_I, x(T) = x_F"
        if opt_gaps
        else ""
    )
    return Claim(
        "Proposed is close to the upper bound (within 5%)",
        ", ".join(sorted(sweeps)),
        "yes" if far == 0 else ("no" if far == g.size else "mixed"),
        f"over {g.size} points, (UB - Proposed)/UB is at most {100 * np.max(g):.2f}% "
        f"(median {100 * float(np.median(g)):.2f}%)"
        + (f", 5% or more at {far} point(s)" if far else "")
        + extra,
    )


def _frequency_gain_claim(fig: Any) -> Claim | None:
    """Fig. 2a: the gain over precoder-only grows as the sensing frequency falls."""
    curves = []
    for gm in values(fig, "gain_threshold"):
        tf, gain = paired(fig, "proposed", "precoder-only", "frame_length", gain_threshold=gm)
        curves.append((_gamma(gm), (1 / tf)[::-1], gain[::-1]))  # frequency ascending
    return trend_claim(
        'Gain over "Optimal precoder only" grows as the sensing frequency falls',
        "2a",
        curves,
        "Hz",
        "Proposed - Optimal precoder only",
        increasing_x=False,
    )


def _time_division_claim(fig: Any) -> Claim | None:
    """Fig. 2a: Proposed ahead of time division at high sensing frequency."""
    verdicts, parts, points = [], [], 0
    for gm in values(fig, "gain_threshold"):
        tf, adv = paired(fig, "proposed", "time-division", "frame_length", gain_threshold=gm)
        if tf.size == 0:
            continue
        tf_td, td = curve(fig, "time-division", "frame_length", gain_threshold=gm)
        rel = adv / td[np.searchsorted(tf_td, tf)]
        points += tf.size
        wins = adv > FLAT
        verdicts.append("yes" if np.all(wins) else ("no" if not np.any(wins) else "mixed"))
        low = int(np.argmin(adv))
        # tf ascending: index 0 is the highest sensing frequency
        text = (
            f"{_gamma(gm)}: +{adv[0]:.3f} ({100 * rel[0]:.0f}%) at {short_number(1 / tf[0])} Hz, "
            f"smallest {adv[low]:+.3f} ({100 * rel[low]:.0f}%) at {short_number(1 / tf[low])} Hz"
        )
        if not np.all(wins):
            text += f", not ahead at {int(np.sum(~wins))} point(s)"
        parts.append(text)
    if not verdicts:
        return None
    return Claim(
        'Proposed beats "Time division" at high sensing frequency',
        "2a",
        combine_verdicts(verdicts),
        f"Proposed - Time division [bit/s/Hz] at all {points} points: " + "; ".join(parts),
    )


def _gamma_cost_claim(fig: Any) -> Claim | None:
    """Fig. 2a: a higher threshold costs more at high sensing frequency."""
    gammas = values(fig, "gain_threshold")
    if len(gammas) < 2:
        return None
    curves = []
    for g_lo, g_hi in zip(gammas, gammas[1:]):
        tf_lo, lo = curve(fig, "proposed", "frame_length", gain_threshold=g_lo)
        tf_hi, hi_ = curve(fig, "proposed", "frame_length", gain_threshold=g_hi)
        common, i_lo, i_hi = np.intersect1d(tf_lo, tf_hi, return_indices=True)
        freq = 1 / common[::-1]
        curves.append((f"Γ̃ {g_lo:g} to {g_hi:g}", freq, (lo[i_lo] - hi_[i_hi])[::-1]))
    return trend_claim(
        "Higher Γ̃ hurts more at high sensing frequency",
        "2a",
        curves,
        "Hz",
        "Loss of Proposed as Γ̃ steps up",
        increasing_x=True,
    )


def _near_distance_claim(fig: Any) -> Claim | None:
    """Fig. 2c: for a target nearer than about 100 m the thresholds' curves coincide."""
    if len(values(fig, "gain_threshold")) < 2:
        return None
    curves = [
        curve(fig, "proposed", "target_distance", gain_threshold=g)
        for g in values(fig, "gain_threshold")
    ]
    d = curves[0][0]
    if not (all(np.array_equal(c[0], d) for c in curves) and d.size):
        return None
    rates = np.array([c[1] for c in curves])
    spread = (rates.max(axis=0) - rates.min(axis=0)) / rates.mean(axis=0)
    near = d <= 100
    far = int(np.argmax(spread))
    if not np.any(near):
        return None
    close = (spread[near] < 0.01) & (spread[near] < 0.2 * spread[far])
    return Claim(
        "For D below about 100 m the rates under different Γ̃ almost coincide",
        "2c",
        "yes" if np.all(close) else ("no" if not np.any(close) else "mixed"),
        "spread (max - min)/mean of Proposed across Γ̃: "
        + ", ".join(
            f"{100 * s:.2f}% at D = {short_number(x)} m" for x, s in zip(d[near], spread[near])
        )
        + f" (coinciding: below 1% and below a fifth of the largest spread, "
        f"{100 * spread[far]:.1f}% at D = {short_number(d[far])} m)",
    )


def _speed_gain_claim(fig: Any) -> Claim | None:
    """Fig. 3: the gain over precoder-only grows with the top speed."""
    curves = [
        (_gamma(gm), *paired(fig, "proposed", "precoder-only", "max_speed", gain_threshold=gm))
        for gm in values(fig, "gain_threshold")
    ]
    return trend_claim(
        'Gain over "Optimal precoder only" grows with V_max',
        "3",
        curves,
        "m/s",
        "Proposed - Optimal precoder only",
        increasing_x=True,
    )


def _base_value(result: Any, name: str = "gain_threshold") -> Any:
    """The base scenario's value of ``name`` recorded in a sweep result (None if absent)."""
    params = getattr(result, "inputs", {}).get("params", {}) if hasattr(result, "inputs") else {}
    return params.get(name)


def _degrades_faster(fig: Any) -> Claim | None:
    """Fig. 2(b): at every Γ̃ of the axis, the loss since the smallest Γ̃ is larger at a
    higher sensing frequency (every pair of neighbouring frequencies, every Γ̃)."""
    tfs = values(fig, "frame_length")  # ascending T_f: descending frequency
    losses, grid = [], None
    for tf in tfs:
        g, p = curve(fig, "proposed", "gain_threshold", frame_length=tf)
        if g.size < 2:
            continue
        if grid is None:
            grid = g
        if not np.array_equal(g, grid):
            return None
        losses.append((tf, p[0] - p))
    if len(losses) < 2 or grid is None:
        return None
    loss = np.array([lo for _, lo in losses])  # (frequencies, gammas), highest frequency first
    freq = [f"{short_number(1 / tf)} Hz" for tf, _ in losses]
    # Every neighbouring pair of frequencies at every Γ̃ beyond the first: does the
    # higher frequency lose more?
    more = loss[:-1, 1:] - loss[1:, 1:]
    ordered, against = more > FLAT, more < -FLAT
    verdict = "yes" if not np.any(against) else ("no" if not np.any(ordered) else "mixed")
    pairs = [
        f"{freq[k]} loses more than {freq[k + 1]} at {int(np.sum(ordered[k]))} of "
        f"{ordered.shape[1]} Γ̃ values"
        for k in range(len(freq) - 1)
    ]
    shown = [k for k in range(1, grid.size) if k == grid.size - 1 or grid[k] == _base_value(fig)]
    text = (
        "; ".join(pairs) + f". Loss of Proposed since Γ̃ = {grid[0]:g} at "
        f"{', '.join(freq)}: "
        + "; ".join(
            f"{loss[0, k]:.3f}, "
            + ", ".join(f"{v:.3f}" for v in loss[1:, k])
            + f" at Γ̃ = {grid[k]:g}"
            for k in shown
        )
    )
    text += (
        " (the paper's sentence is garbled: \"...under higher sensing frequency degrades "
        'faster as compared to that with a higher one"; read as: than with a lower one)'
    )
    return Claim(
        "As Γ̃ grows, the rate at higher sensing frequency degrades faster", "2b", verdict, text
    )
