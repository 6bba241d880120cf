"""The network schemes by name, and ``solve(scenario, scheme, **options)``.

Registering a scheme: add one line to :data:`SCHEMES` (or, for a scheme ``"optimal"``
may start from, to :data:`ipsac.network.schemes.registry.START_SCHEMES`). A scheme is a function
``fn(scenario: Scenario, **options) -> NetworkSolution``; its keyword options are
checked against its signature before it runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ipsac.network.scenario import Scenario
from ipsac.network.schemes import optimal
from ipsac.network.schemes.registry import START_SCHEMES, options_of, run_scheme
from ipsac.network.solution import NetworkSolution

__all__ = ["SCHEMES", "solve", "scheme_options"]

#: Scheme name -> solver function ``fn(scenario, **options) -> NetworkSolution``.
SCHEMES: dict[str, Callable[..., NetworkSolution]] = {
    **START_SCHEMES,
    "optimal": optimal.solve_optimal,
}


def scheme_options(scheme: str) -> tuple[str, ...]:
    """Names of the keyword options a scheme takes."""
    return options_of(SCHEMES, scheme)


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
    return run_scheme(SCHEMES, scenario, scheme, **options)
