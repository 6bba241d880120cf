"""The network model's benchmark suite: shared scenarios with certified upper bounds.

:func:`suite_recipe` lists the scenarios: the journal's defaults, some of its figure
points, and seeded random placements (small and large K and J, a long flight, a
binding QoS). ``bench/network/make_suite.py`` solves each with every built-in
scheme, keeps the best validated rate and the certificate of ``optimal``, and writes
the versioned file this module loads (:func:`load_suite`). :func:`score` runs a
user's solver on the suite: it takes a :class:`~ipsac.network.Scenario` and returns
slot positions ``q`` (shape (N, 2) [m]) or a :class:`~ipsac.network.NetworkSolution`;
each result is scheduled exactly where needed and validated independently
(:func:`~ipsac.network.validate_network`) before it is scored.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from ipsac.core.errors import IpsacError
from ipsac.core.suite import (
    Judgement,
    SuiteEntry,
    SuiteScores,
    entries_from_data,
    judgement_of,
    judgement_of_evaluation,
    read_suite_file,
    run_suite,
)
from ipsac.network.evaluate import evaluate
from ipsac.network.scenario import Scenario
from ipsac.network.solution import NetworkSolution
from ipsac.network.sweep import random_placement
from ipsac.network.validate import validate_network

__all__ = ["SUITE_VERSION", "suite_recipe", "load_suite", "judge", "score", "suite_data"]

#: Version of the shipped suite; a new recipe or new numbers get a new version.
SUITE_VERSION = "1"

_FIGURE_BASE = {"duration": 40.0}


def _random(
    name: str, seed: int, users: int, targets: int, **fields: Any
) -> tuple[str, Scenario, tuple[str, ...]]:
    base = Scenario(
        users=tuple((400.0, 200.0) for _ in range(users)),
        targets=tuple((400.0, 200.0) for _ in range(targets)),
        **fields,
    )
    return name, random_placement(base, seed), ("random",)


def suite_recipe() -> list[tuple[str, Scenario, tuple[str, ...]]]:
    """The suite's scenarios as ``(name, scenario, tags)``, in order.

    The journal's defaults (Section V), five of its figure points (Figs. 4, 6 and 9 at
    T = 40 s), and seeded random placements drawn by
    :func:`ipsac.network.sweep.random_placement`.
    """
    out: list[tuple[str, Scenario, tuple[str, ...]]] = [
        ("defaults", Scenario(), ("defaults", "figure"))
    ]
    figure_points: list[tuple[str, dict[str, Any]]] = [
        ("fig4-gamma-2e-5", {"gain_threshold": 2e-5}),
        ("fig4-gamma-1.2e-4", {"gain_threshold": 1.2e-4}),
        ("fig6-frame-10", {"frame_length": 10.0}),
        ("fig6-frame-40", {"frame_length": 40.0}),
        ("fig9-antennas-3x3", {"antennas_x": 3, "antennas_y": 3}),
    ]
    for name, fields in figure_points:
        out.append((name, Scenario(**{**_FIGURE_BASE, **fields}), ("figure",)))
    short = {"duration": 20.0, "frame_length": 10.0}
    draws: list[tuple[str, int, int, int, dict[str, Any]]] = [
        ("random-k2-j1", 1, 2, 1, short),
        ("random-k2-j2", 2, 2, 2, short),
        ("random-k3-j1", 3, 3, 1, short),
        ("random-k3-j2", 4, 3, 2, short),
        ("random-k3-j3", 5, 3, 3, short),
        ("random-k4-j2", 6, 4, 2, short),
        ("random-k5-j1", 7, 5, 1, short),
        ("random-k6-j2", 8, 6, 2, short),
        ("random-k6-j3", 9, 6, 3, short),
        ("random-k8-j2", 10, 8, 2, short),
        ("random-k3-j2-T40", 11, 3, 2, {"duration": 40.0, "frame_length": 20.0}),
        ("random-k4-j2-long", 12, 4, 2, {"duration": 120.0, "frame_length": 20.0}),
        ("random-k3-j2-qos", 13, 3, 2, {**short, "min_rate": 1.0}),
        ("random-k4-j1-qos", 14, 4, 1, {**short, "min_rate": 1.5}),
    ]
    for name, seed, k, j, fields in draws:
        n, sc, tags = _random(name, seed, k, j, **fields)
        if "min_rate" in fields:
            tags = (*tags, "qos")
        if fields.get("duration", 20.0) > 40.0:
            tags = (*tags, "long")
        out.append((n, sc, tags))
    return out


def suite_data(version: str = SUITE_VERSION) -> dict[str, Any]:
    """The shipped suite file ``ipsac/network/data/suite-<version>.json``, parsed."""
    return read_suite_file("ipsac.network", version)


def load_suite(
    version: str = SUITE_VERSION, names: Sequence[str] | None = None
) -> list[SuiteEntry]:
    """The suite's entries: scenario, best known validated rate, certified bound.

    ``names`` keeps only those scenarios (in the suite's order); an unknown name is a
    :class:`~ipsac.core.errors.ParameterError`.
    """
    return entries_from_data(suite_data(version), "scenario", Scenario, names)


def judge(entry: SuiteEntry, returned: Any) -> Judgement:
    """Validate what a solver returned for ``entry`` (never raises for bad output).

    A :class:`NetworkSolution` must be of the entry's scenario and is validated as
    it is; anything else is taken as slot positions ``q`` (N, 2) [m] and evaluated
    (:func:`ipsac.network.evaluate`: scheduled exactly, validated, each broken
    constraint named).
    """
    sc = entry.params
    if isinstance(returned, NetworkSolution):
        if returned.scenario != sc:
            return Judgement(math.nan, False, "the solution is for another scenario")
        return judgement_of(validate_network, returned)
    try:
        ev = evaluate(sc, returned)
    except (IpsacError, ValueError, TypeError) as exc:  # not slot positions at all
        return Judgement(math.nan, False, f"{type(exc).__name__}: {exc}")
    return judgement_of_evaluation(ev)


def score(
    solver: Callable[[Scenario], Any],
    *,
    version: str = SUITE_VERSION,
    names: Sequence[str] | None = None,
    time_limit: float = 60.0,
    solver_name: str | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> SuiteScores:
    """Score ``solver`` on the network suite (see the module docstring).

    Returns
    -------
    SuiteScores
        A row per scenario: rate, gap to the certified bound, ratio to the best known,
        seconds, valid or why not; ``.table()``, ``.to_csv()``.
    """
    entries = load_suite(version, names)
    name = solver_name or getattr(solver, "__name__", repr(solver))
    return run_suite(
        entries,
        solver,
        judge,
        solver_name=name,
        suite_name=f"network-{version}",
        time_limit=time_limit,
        progress=progress,
    )
