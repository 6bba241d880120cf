"""The letter's benchmark suite: shared scenarios with certified upper bounds.

:func:`suite_recipe` lists the scenarios: the letter's Section IV defaults and its
geometry at a few durations T, frame lengths T_f and target distances D.
``bench/letter/make_suite.py`` solves each with every built-in scheme, keeps the best
validated average rate and the certificate of ``optimal``, and writes the versioned
file :func:`load_suite` reads. :func:`score` runs a user's solver on the suite: it
takes a :class:`~ipsac.SystemParams` and returns a :class:`~ipsac.Solution`, which is
validated independently (:func:`ipsac.validate`) before it is scored.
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
from ipsac.letter.evaluate import evaluate
from ipsac.letter.params import SystemParams
from ipsac.letter.solution import Solution
from ipsac.letter.validate import validate

__all__ = ["SUITE_VERSION", "suite_recipe", "load_suite", "judge", "score", "suite_data"]

#: Version of the shipped suite; a new recipe or new numbers get a new version.
SUITE_VERSION = "1"


def suite_recipe() -> list[tuple[str, SystemParams, tuple[str, ...]]]:
    """The suite's scenarios as ``(name, params, tags)``, in order."""
    points: list[tuple[str, dict[str, Any], tuple[str, ...]]] = [
        ("defaults", {}, ("defaults", "figure")),
        ("T-50", {"duration": 50.0}, ("duration",)),
        ("T-100", {"duration": 100.0}, ("duration",)),
        ("T-200", {"duration": 200.0}, ("duration",)),
        ("Tf-2", {"frame_length": 2.0}, ("figure",)),
        ("Tf-10", {"frame_length": 10.0}, ("figure",)),
        ("Tf-20", {"frame_length": 20.0}, ("figure",)),
        ("D-200", {"target_distance": 200.0}, ("figure",)),
        ("D-800", {"target_distance": 800.0}, ("figure",)),
        ("gamma-2e-4", {"gain_threshold": 2e-4}, ("figure",)),
        ("speed-10", {"max_speed": 10.0}, ("figure",)),
        ("endpoints", {"duration": 100.0, "start": 300.0, "end": 500.0}, ("endpoints",)),
    ]
    return [(name, SystemParams(**fields), tags) for name, fields, tags in points]


def suite_data(version: str = SUITE_VERSION) -> dict[str, Any]:
    """The shipped suite file ``ipsac/letter/data/suite-<version>.json``, parsed."""
    return read_suite_file("ipsac.letter", version)


def load_suite(
    version: str = SUITE_VERSION, names: Sequence[str] | None = None
) -> list[SuiteEntry]:
    """The suite's entries: scenario, best known validated rate, certified bound.

    ``names`` keeps only those scenarios (in the suite's order); an unknown name is a
    :class:`~ipsac.core.errors.ParameterError`.
    """
    return entries_from_data(suite_data(version), "params", SystemParams, names)


def judge(entry: SuiteEntry, returned: Any) -> Judgement:
    """Validate what a solver returned for ``entry`` (never raises for bad output).

    An :class:`~ipsac.Solution` must be for the entry's parameters and is validated as
    it is; a tuple ``(times, positions, sensing_starts)`` is a trajectory and is
    evaluated (:func:`ipsac.evaluate`: optimal precoders, validated, each broken
    constraint named).
    """
    if isinstance(returned, tuple) and len(returned) == 3:
        try:
            ev = evaluate(entry.params, *returned)
        except (IpsacError, ValueError, TypeError) as exc:
            return Judgement(math.nan, False, f"{type(exc).__name__}: {exc}")
        return judgement_of_evaluation(ev)
    if not isinstance(returned, Solution):
        return Judgement(
            math.nan,
            False,
            f"expected an ipsac.Solution or (times, positions, sensing_starts), got "
            f"{type(returned).__name__}",
        )
    if returned.params != entry.params:
        return Judgement(math.nan, False, "the solution is for other parameters")
    return judgement_of(validate, returned)


def score(
    solver: Callable[[SystemParams], Any],
    *,
    version: str = SUITE_VERSION,
    names: Sequence[str] | None = None,
    time_limit: float = 60.0,
    solver_name: str | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> SuiteScores:
    """Score ``solver`` on the letter's suite (see the module docstring)."""
    entries = load_suite(version, names)
    name = solver_name or getattr(solver, "__name__", repr(solver))
    return run_suite(
        entries,
        solver,
        judge,
        solver_name=name,
        suite_name=f"letter-{version}",
        time_limit=time_limit,
        progress=progress,
    )
