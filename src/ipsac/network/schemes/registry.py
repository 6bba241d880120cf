"""The start schemes by name, and the checked call of a scheme from a table of schemes.

Below both :mod:`ipsac.network.dispatch` (which adds ``"optimal"`` to this table) and
:mod:`ipsac.network.schemes.optimal` (which runs these schemes for its starts), so that
the two import one way. A scheme is a function
``fn(scenario: Scenario, **options) -> NetworkSolution``; its keyword options are checked
against its signature before it runs.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Mapping
from typing import Any

from ...errors import ParameterError
from ..scenario import Scenario
from ..solution import NetworkSolution
from . import benchmarks, low_complexity, penalty_sca

__all__ = ["START_SCHEMES", "run_scheme", "options_of"]

#: Scheme name -> solver function, every scheme but ``"optimal"`` (which starts from them).
START_SCHEMES: dict[str, Callable[..., NetworkSolution]] = {
    "straight-flight": benchmarks.solve_straight_flight,
    "fly-hover-fly": benchmarks.solve_fly_hover_fly,
    "penalty-sca": penalty_sca.solve_penalty_sca,
    "low-complexity": low_complexity.solve_low_complexity,
}


def _lookup(schemes: Mapping[str, Callable[..., NetworkSolution]], scheme: str) -> Callable[..., NetworkSolution]:
    if scheme not in schemes:
        raise ParameterError(f"scheme: unknown scheme {scheme!r}; must be one of {', '.join(schemes)}")
    return schemes[scheme]


def options_of(schemes: Mapping[str, Callable[..., NetworkSolution]], scheme: str) -> tuple[str, ...]:
    """Names of the keyword options of ``schemes[scheme]``.

    Raises
    ------
    ParameterError
        ``scheme`` is not a key of ``schemes``.
    """
    fn = _lookup(schemes, scheme)
    params = list(inspect.signature(fn).parameters.values())[1:]
    return tuple(p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))


def run_scheme(schemes: Mapping[str, Callable[..., NetworkSolution]], scenario: Scenario, scheme: str,
               **options: Any) -> NetworkSolution:
    """Solve ``scenario`` with ``schemes[scheme]``, its options checked first.

    Parameters
    ----------
    schemes : mapping of str to callable
        The table to look ``scheme`` up in (:data:`START_SCHEMES`, or
        :data:`ipsac.network.dispatch.SCHEMES`).
    scenario : Scenario
    scheme : str
    **options
        Scheme options (see :func:`options_of`).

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
    fn = _lookup(schemes, scheme)
    known = options_of(schemes, scheme)
    bad = sorted(set(options) - set(known))
    if bad:
        raise ParameterError(f"option: {scheme!r} takes no option {bad[0]!r}; "
                             f"its options are {', '.join(known) or '(none)'}")
    start = time.perf_counter()
    sol = fn(scenario, **options)
    sol.info.setdefault("seconds", time.perf_counter() - start)
    return sol
