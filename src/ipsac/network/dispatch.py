"""The network schemes by name, and ``solve(scenario, scheme, **options)``.

Registering a scheme: add one line to :data:`SCHEMES`. A scheme is a function
``fn(scenario: Scenario, **options) -> NetworkSolution``; its keyword options are
checked against its signature before it runs.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from typing import Any

from ..errors import ParameterError
from .scenario import Scenario
from .schemes import benchmarks, low_complexity, penalty_sca
from .schemes import optimal
from .solution import NetworkSolution

__all__ = ["SCHEMES", "solve", "scheme_options"]

#: Scheme name -> solver function ``fn(scenario, **options) -> NetworkSolution``.
SCHEMES: dict[str, Callable[..., NetworkSolution]] = {
    "straight-flight": benchmarks.solve_straight_flight,
    "fly-hover-fly": benchmarks.solve_fly_hover_fly,
    "penalty-sca": penalty_sca.solve_penalty_sca,
    "low-complexity": low_complexity.solve_low_complexity,
    "optimal": optimal.solve_optimal,
}


def scheme_options(scheme: str) -> tuple[str, ...]:
    """Names of the keyword options a scheme takes."""
    fn = _lookup(scheme)
    params = list(inspect.signature(fn).parameters.values())[1:]
    return tuple(p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))


def _lookup(scheme: str) -> Callable[..., NetworkSolution]:
    if scheme not in SCHEMES:
        raise ParameterError(f"scheme: unknown scheme {scheme!r}; must be one of {', '.join(SCHEMES)}")
    return SCHEMES[scheme]


def solve(scenario: Scenario, scheme: str, **options: Any) -> NetworkSolution:
    """Solve ``scenario`` with ``scheme`` (a key of :data:`SCHEMES`).

    Parameters
    ----------
    scenario : Scenario
    scheme : str
    **options
        Scheme options (see :func:`scheme_options`).

    Returns
    -------
    NetworkSolution
        ``info["seconds"]`` holds the wall-clock time if the scheme did not set it.

    Raises
    ------
    ParameterError
        Unknown scheme or option.
    InfeasibleError
        The scheme finds no feasible solution (the message says why).
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    fn = _lookup(scheme)
    known = scheme_options(scheme)
    bad = sorted(set(options) - set(known))
    if bad:
        raise ParameterError(f"option: {scheme!r} takes no option {bad[0]!r}; "
                             f"its options are {', '.join(known) or '(none)'}")
    start = time.perf_counter()
    sol = fn(scenario, **options)
    sol.info.setdefault("seconds", time.perf_counter() - start)
    return sol
