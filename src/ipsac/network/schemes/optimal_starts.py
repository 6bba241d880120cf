"""The start schemes of ``optimal``: which ones, their trajectories, and the candidates.

Besides the lattice DPs of step 1, other schemes' trajectories are starts of steps
2-3 (:data:`DEFAULT_STARTS`); each is scheduled exactly, every start with a feasible
schedule is a candidate of the polish, and the result of ``optimal`` is never below a
start scheme's own valid solution (the final max, :func:`not_below_starts`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import Schedule, evaluate_schedule, schedule
from ipsac.network.schemes.registry import START_SCHEMES as SCHEMES  # every scheme but optimal
from ipsac.network.schemes.registry import run_scheme
from ipsac.network.validate import validate_network

__all__ = [
    "DEFAULT_STARTS",
    "PENALTY_SCA_WORK",
    "default_starts",
    "checked_starts",
    "own_start",
    "not_below_starts",
    "gather_candidates",
]

#: Schemes whose trajectories serve as extra starts by default (those registered); the
#: result is never below any of them. ``penalty-sca`` only while
#: ``N (K + J) <= PENALTY_SCA_WORK`` (its cost grows with the slots; the defaults skip it).
DEFAULT_STARTS = ("straight-flight", "fly-hover-fly", "low-complexity", "penalty-sca")

#: Largest ``N (K + J)`` at which ``penalty-sca`` is a default start.
PENALTY_SCA_WORK = 2000


def default_starts(sc: Scenario) -> tuple[str, ...]:
    """The registered schemes of :data:`DEFAULT_STARTS` (``penalty-sca`` only while cheap)."""
    cheap = sc.num_slots * (sc.num_users + sc.num_targets) <= PENALTY_SCA_WORK
    return tuple(s for s in DEFAULT_STARTS if s in SCHEMES and (s != "penalty-sca" or cheap))


def checked_starts(sc: Scenario, starts: Sequence[str] | None) -> tuple[str, ...]:
    """The start schemes: the defaults, or those given (ParameterError for an unknown one)."""
    if starts is None:
        return default_starts(sc)
    starts = tuple(starts)
    bad = [s for s in starts if s not in SCHEMES or s == "optimal"]
    if bad:
        raise ParameterError(
            f"starts: unknown scheme {bad[0]!r}; choose among "
            f"{', '.join(s for s in SCHEMES if s != 'optimal')}"
        )
    return starts


def own_start(sc: Scenario, name: str):
    """A start scheme's trajectory, its exact schedule, and its own solution (None if infeasible)."""
    try:
        other = run_scheme(SCHEMES, sc, name)
    except InfeasibleError:
        return name, None, None, None
    try:
        s = schedule(sc, other.q)
    except InfeasibleError:
        s = None
    return name, np.array(other.q), s, other


def not_below_starts(sc: Scenario, best_q, best_s, best_name, others):
    """The final max: a start scheme's own valid solution if it beats the result."""
    for name, q, _, sol in others:
        if sol is None or sol.average_rate <= best_s.average_rate:
            continue
        if validate_network(sol).ok:
            best_q, best_name = q, name
            best_s = evaluate_schedule(sc, q, sol.user, sol.target)
    return best_q, best_s, best_name


def gather_candidates(grids, found, others, info: dict[str, Any]):
    """Every start with a feasible schedule, as (rate, name, q, schedule); InfeasibleError if none."""
    candidates: list[tuple[float, str, NDArray[np.float64], Schedule]] = []
    start_rates: dict[str, float | None] = {}
    for i, ((h, angle), got) in enumerate(zip(grids, found)):
        name = "lattice" if i == 0 else f"lattice {h:g} m {angle:g} deg"
        start_rates[name] = None if got is None else got[1].average_rate
        if got is not None:
            candidates.append((got[1].average_rate, name, got[0], got[1]))
    info["lattice_rate"] = start_rates.get("lattice")
    for name, q, s, _ in others:
        start_rates[name] = None if s is None else s.average_rate
        if s is not None:
            candidates.append((s.average_rate, name, q, s))
    info["start_rates"] = start_rates
    if not candidates:
        if not grids:
            raise ParameterError(
                "memory_budget: no search lattice fits memory_budget / work_budget and no "
                "start scheme is feasible; raise memory_budget or work_budget"
            )
        raise InfeasibleError(
            "optimal: neither the lattice nor any start scheme gives a feasible trajectory"
        )
    return candidates
