"""The journal's claims checked on the numbers of its regenerated figures.

:func:`check_network_claims` reads the results of :func:`ipsac.network.figures.make.make_network_figures`
(sweep tables and per-slot rows) and checks the trends the journal states, with the
letter's machinery (:class:`ipsac.plotting.claims.Claim` and its trend test). The figure
specs and their making live in :mod:`ipsac.network.figures.make`, which re-exports
:func:`check_network_claims` and :data:`PRIMARY_SCHEMES`; this module imports nothing
from it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ipsac.engine.run import seed_summary
from ipsac.plotting.claims import Claim, curve, paired, trend_claim
from ipsac.plotting.claims import values as column_values

__all__ = ["PRIMARY_SCHEMES", "check_network_claims"]

#: The journal's design first, then the fallbacks, for figures that draw one scheme.
PRIMARY_SCHEMES = ("penalty-sca", "optimal", "low-complexity", "fly-hover-fly")


def _primary(result: Any) -> str | None:
    present = {r["scheme"] for r in result.rows}
    return next((s for s in PRIMARY_SCHEMES if s in present), None)


def _fraction_claim(claim: str, figure: str, hits: int, total: int, evidence: str) -> Claim:
    verdict = "yes" if hits == total else ("no" if hits == 0 else "mixed")
    return Claim(claim, figure, verdict, evidence)


def check_network_claims(results: Mapping[str, Any]) -> list[Claim]:
    """Check the journal's stated claims on figure results, on every point of each curve.

    Uses the letter's machinery (:class:`ipsac.plotting.claims.Claim`, its trend test: a
    trend holds only if every step of every curve goes its way; ``"mixed"``
    otherwise, with the steps that break it named).

    Parameters
    ----------
    results : mapping
        Figure key to its result: a :class:`~ipsac.engine.run.SweepResult` for ``"4"``,
        ``"6"``, ``"8b"``, ``"9b"``, ``"mc"``; ``{"scenario": Scenario, "rows": [...]}``
        with per-slot dicts (``scheme``, ``user``, ``target``, ``panel``) for ``"3"``,
        ``"5"``, ``"7"``, ``"9a"`` (:func:`read_slots`). Claims whose figures are missing are skipped.

    Returns
    -------
    list of ipsac.plotting.claims.Claim
        Rate falls as Gamma grows (4, 9b, mc); rate falls as the sensing frequency
        grows (6); the gain over SF grows as sensing gets looser (4: as Gamma falls;
        6: as the frequency falls); the gain over FHF is largest at the lowest
        sensing frequency (6); the UAV serves the user nearest the sensed target
        (every ISAC slot of 3, 5, 7, 9a).
    """
    claims = [
        _rate_falls_with_gamma(results),
        _rate_falls_with_frequency(results),
        *(_gain_over_sf(results, *axis) for axis in _GAIN_AXES),
        _gain_over_fhf(results),
        _nearest_user(results),
    ]
    return [c for c in claims if c is not None]


def _rate_falls_with_gamma(results: Mapping[str, Any]) -> Claim | None:
    """Claim 1: rate falls as Gamma grows, every curve of Figs. 4, 9b and the MC means."""
    curves = []
    for key in ("4", "9b"):
        res = results.get(key)
        if res is None:
            continue
        groups = column_values(res, "frame_length") if key == "4" else [None]
        for scheme in dict.fromkeys(r["scheme"] for r in res.rows):
            for tl in groups:
                fixed = {"frame_length": tl} if tl is not None else {}
                g, rate = curve(res, scheme, "gain_threshold", **fixed)
                label = f"Fig. {key} {scheme}" + (f" T_L={tl:g} s" if tl is not None else "")
                curves.append((label, g, rate))
    res = results.get("mc")
    if res is not None:
        summ = seed_summary(res)
        for scheme in dict.fromkeys(r["scheme"] for r in summ):
            pts = sorted(
                (r["gain_threshold"], r["mean"])
                for r in summ
                if r["scheme"] == scheme and r["n_missing"] == 0
            )
            if pts:
                g, m = np.array(pts).T
                curves.append((f"MC mean {scheme}", g, m))
    return trend_claim(
        "Rate falls as Γ grows",
        ", ".join(k for k in ("4", "9b", "mc") if k in results),
        curves,
        "",
        "Average rate",
        increasing_x=False,
    )


def _rate_falls_with_frequency(results: Mapping[str, Any]) -> Claim | None:
    """Claim 2: rate falls as the sensing frequency grows (Fig. 6)."""
    res = results.get("6")
    if res is None:
        return None
    curves = []
    for scheme in dict.fromkeys(r["scheme"] for r in res.rows):
        for gm in column_values(res, "gain_threshold"):
            tl, rate = curve(res, scheme, "frame_length", gain_threshold=gm)
            curves.append((f"{scheme} Γ={gm:g}", (1 / tl)[::-1], rate[::-1]))
    return trend_claim(
        "Rate falls as the sensing frequency grows",
        "6",
        curves,
        "Hz",
        "Average rate",
        increasing_x=False,
    )


#: Claim 3's figures: (figure key, its axis, how sensing gets looser along it).
_GAIN_AXES = (
    ("4", "gain_threshold", "Γ falls"),
    ("6", "frame_length", "the sensing frequency falls"),
)


def _gain_over_sf(results: Mapping[str, Any], key: str, x: str, name: str) -> Claim | None:
    """Claim 3: the gain of the primary scheme over SF grows as sensing gets looser."""
    res = results.get(key)
    if res is None:
        return None
    prim = _primary(res)
    schemes = {r["scheme"] for r in res.rows}
    if prim is None or "straight-flight" not in schemes:
        return None
    curves = []
    group, values = (
        ("frame_length", column_values(res, "frame_length"))
        if key == "4"
        else ("gain_threshold", column_values(res, "gain_threshold"))
    )
    for v in values:
        xs, gain = paired(res, prim, "straight-flight", x, **{group: v})
        if key == "6":
            xs, gain = (1 / xs)[::-1], gain[::-1]
        curves.append((f"{group}={v:g}", xs, gain))
    return trend_claim(
        f"Gain over SF grows as sensing gets looser ({name})",
        key,
        curves,
        "Hz" if key == "6" else "",
        f"{prim} - SF",
        increasing_x=False,
    )


def _gain_over_fhf(results: Mapping[str, Any]) -> Claim | None:
    """Claim 4: the gain over FHF is largest at low sensing frequency (Fig. 6): the lowest
    frequency's gain against every other point of its curve."""
    res = results.get("6")
    if res is None:
        return None
    prim = _primary(res)
    if (
        prim is None
        or prim == "fly-hover-fly"
        or "fly-hover-fly" not in {r["scheme"] for r in res.rows}
    ):
        return None
    hits = total = 0
    parts = []
    for gm in column_values(res, "gain_threshold"):
        tl, gain = paired(res, prim, "fly-hover-fly", "frame_length", gain_threshold=gm)
        if tl.size < 2:
            continue
        low = int(np.argmax(tl))  # longest period = lowest frequency
        others = np.delete(gain, low)
        hits += int(np.sum(gain[low] >= others - 1e-6))
        total += others.size
        top = int(np.argmax(gain))
        parts.append(
            f"Γ={gm:g}: {gain[low]:.3f} at {1 / tl[low]:g} Hz, largest {gain[top]:.3f} "
            f"at {1 / tl[top]:g} Hz"
        )
    if not total:
        return None
    return _fraction_claim(
        "Gain over FHF is largest at low sensing frequency",
        "6",
        hits,
        total,
        f"{prim} - FHF [bit/s/Hz]; the lowest frequency's gain is at least that of "
        f"{hits} of {total} other points: " + "; ".join(parts),
    )


def _nearest_user(results: Mapping[str, Any]) -> Claim | None:
    """Claim 5: the UAV serves the user nearest the sensed target (ISAC slots of the designs)."""
    hits = total = 0
    figs = []
    for key in ("3", "5", "7", "9a"):
        got = results.get(key)
        if not got:
            continue
        users, targets = got["scenario"].user_xy, got["scenario"].target_xy
        for r in got["rows"]:
            if (
                r["scheme"] in ("straight-flight",)
                or r.get("user") in (None, "")
                or r.get("target") in (None, "")
            ):
                continue
            k, j = int(r["user"]), int(r["target"])
            if k < 0 or j < 0:
                continue
            nearest = int(np.argmin(np.hypot(*(users - targets[j]).T)))
            hits += int(nearest == k)
            total += 1
        figs.append(key)
    if not total:
        return None
    return _fraction_claim(
        "The UAV serves the user nearest the sensed target",
        ", ".join(figs),
        hits,
        total,
        f"in {hits} of {total} sensing slots that also serve a user (every scheme but SF, "
        f"whose path is fixed) the served user is the one nearest the sensed target",
    )
