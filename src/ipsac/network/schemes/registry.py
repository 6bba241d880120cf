"""The start schemes by name, and the checked call of a scheme from a table of schemes.

Below both :mod:`ipsac.network.dispatch` (which adds ``"optimal"`` to this table) and
:mod:`ipsac.network.schemes.optimal` (which runs these schemes for its starts), so that
the two import one way. A scheme is a function
``fn(scenario: Scenario, **options) -> NetworkSolution``; before it runs, its keyword
options are checked against its signature (the names) and against
:data:`~ipsac.network.schemes.options.OPTION_SPECS` (types and ranges), and the
scenario's QoS against the rate any trajectory can reach.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.scenario import Scenario
from ipsac.network.schemes import benchmarks, low_complexity, penalty_sca
from ipsac.network.schemes.options import OPTION_SPECS, Option, check_options, derived_spec
from ipsac.network.solution import NetworkSolution

__all__ = ["START_SCHEMES", "run_scheme", "options_of", "option_spec", "check_qos_reachable"]

#: Scheme name -> solver function, every scheme but ``"optimal"`` (which starts from them).
START_SCHEMES: dict[str, Callable[..., NetworkSolution]] = {
    "straight-flight": benchmarks.solve_straight_flight,
    "fly-hover-fly": benchmarks.solve_fly_hover_fly,
    "penalty-sca": penalty_sca.solve_penalty_sca,
    "low-complexity": low_complexity.solve_low_complexity,
}


def _lookup(
    schemes: Mapping[str, Callable[..., NetworkSolution]], scheme: str
) -> Callable[..., NetworkSolution]:
    if not isinstance(scheme, str):
        raise ParameterError(
            f"scheme: expected one scheme name (a str), got {scheme!r} of type "
            f"{type(scheme).__name__}; must be one of {', '.join(schemes)}"
        )
    if scheme not in schemes:
        raise ParameterError(
            f"scheme: unknown scheme {scheme!r}; must be one of {', '.join(schemes)}"
        )
    return schemes[scheme]


def options_of(
    schemes: Mapping[str, Callable[..., NetworkSolution]], scheme: str
) -> tuple[str, ...]:
    """Names of the keyword options of ``schemes[scheme]``.

    Raises
    ------
    ParameterError
        ``scheme`` is not a key of ``schemes``.
    """
    fn = _lookup(schemes, scheme)
    params = list(inspect.signature(fn).parameters.values())[1:]
    return tuple(p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))


def option_spec(
    schemes: Mapping[str, Callable[..., NetworkSolution]], scheme: str
) -> dict[str, Option]:
    """How the options of ``schemes[scheme]`` are checked: its declared
    :data:`~ipsac.network.schemes.options.OPTION_SPECS` entry if that declares exactly the
    function's options, else :func:`~ipsac.network.schemes.options.derived_spec`."""
    declared = OPTION_SPECS.get(scheme)
    if declared is not None and tuple(declared) == options_of(schemes, scheme):
        return declared
    return derived_spec(_lookup(schemes, scheme))


def check_qos_reachable(sc: Scenario) -> None:
    """Raise :class:`InfeasibleError` naming ``min_rate`` if no trajectory can meet the QoS.

    One user is served per slot (J-7) at a rate at most ``R^C`` directly above it,
    ``log2(1 + gamma0 M P_max / H^2)`` (J-19; an ISAC rate is no higher), so the K users'
    frame rates (J-12c) sum to at most that: ``K R_th`` above it is infeasible.
    """
    ceiling = math.log2(1.0 + sc.gamma0 * sc.antennas * sc.max_power / sc.altitude**2)
    k = sc.num_users
    if k * sc.min_rate > ceiling * (1.0 + 1e-12):
        raise InfeasibleError(
            f"min_rate: the QoS of {sc.min_rate:.6g} bit/s/Hz for each of the {k} user(s) cannot be met by any "
            f"trajectory: one user is served per slot, at most {ceiling:.6g} bit/s/Hz (directly above it), so "
            f"the users share at most {ceiling:.6g} per frame: lower min_rate to at most {ceiling / k:.6g}"
        )


def run_scheme(
    schemes: Mapping[str, Callable[..., NetworkSolution]],
    scenario: Scenario,
    scheme: str,
    **options: Any,
) -> NetworkSolution:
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
        Unknown scheme or option, or an option of the wrong type or out of its range
        (:data:`~ipsac.network.schemes.options.OPTION_SPECS`).
    InfeasibleError
        The QoS is out of every trajectory's reach (:func:`check_qos_reachable`), or
        the scheme finds no feasible solution (the message says why).
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    fn = _lookup(schemes, scheme)
    known = options_of(schemes, scheme)
    bad = sorted(set(options) - set(known))
    if bad:
        raise ParameterError(
            f"option: {scheme!r} takes no option {bad[0]!r}; "
            f"its options are {', '.join(known) or '(none)'}"
        )
    options = check_options(scheme, option_spec(schemes, scheme), scenario, options)
    check_qos_reachable(scenario)
    start = time.perf_counter()
    sol = fn(scenario, **options)
    sol.info.setdefault("seconds", time.perf_counter() - start)
    return sol
