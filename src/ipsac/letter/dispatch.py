"""``solve`` and the scheme registry, above :mod:`ipsac.letter.plans` and :mod:`ipsac.letter.schemes.optimal`.

Import order: ``certificate`` (the rigorous upper bound of (P3)) <- ``schemes``
(the paper's designs; ``optimal``: lattice DP, refinement, certified) <- ``dispatch``. Nothing below
imports this module, so there is no import cycle; ``ipsac.solve``, ``ipsac.SCHEMES``
resolve here.
"""

from __future__ import annotations

import math
import time
from typing import Any

from ipsac.core.errors import ParameterError
from ipsac.letter.params import SystemParams
from ipsac.letter.schemes.closed_form import benchmark, proposed, upper_bound
from ipsac.letter.schemes.optimal import optimal
from ipsac.letter.solution import Solution

__all__ = ["SCHEMES", "SCHEME_OPTIONS", "OPTION_KINDS", "solve", "check_options"]

#: Scheme names accepted by :func:`solve`, in the order the paper lists them.
SCHEMES = ("upper-bound", "proposed", "optimal", "precoder-only", "time-division")

#: Kind of every option: ``"bool"`` (a real bool), ``"positive"`` (a real, finite,
#: positive number, not a bool), ``"positive-or-none"`` or ``"count"`` (a positive int).
OPTION_KINDS: dict[str, str] = {
    "time_step": "positive-or-none",
    "refine": "bool",
    "free_endpoints": "bool",
    "certify": "bool",
    "gap_tol": "positive",
    "certify_rounds": "count",
    "certify_work": "count",
    "certify_time": "positive-or-none",
    "memory_budget": "positive",
    "time_budget": "positive",
}

#: Options each scheme takes (keyword arguments of :func:`solve`).
SCHEME_OPTIONS: dict[str, tuple[str, ...]] = {name: () for name in SCHEMES} | {
    "optimal": (
        "time_step",
        "refine",
        "free_endpoints",
        "certify",
        "gap_tol",
        "certify_rounds",
        "certify_work",
        "certify_time",
        "memory_budget",
        "time_budget",
    )
}


def check_options(scheme: str, options: dict[str, Any]) -> None:
    """Raise :class:`ParameterError` unless every option is known to ``scheme`` and of its kind.

    Bools must be ``True``/``False`` (not ``"yes"``, not 1); numbers must be real,
    finite and positive, and not bools.
    """
    allowed = SCHEME_OPTIONS[scheme]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        takes = f"takes options {', '.join(allowed)}" if allowed else "takes no options"
        raise ParameterError(f"scheme {scheme!r} {takes}; got {', '.join(unknown)}")
    for name, value in options.items():
        kind = OPTION_KINDS[name]
        if kind == "bool":
            if not isinstance(value, bool):
                raise ParameterError(f"{name}: got {value!r}; must be True or False")
            continue
        if kind == "positive-or-none" and value is None:
            continue
        if kind == "count":
            if not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
                raise ParameterError(f"{name}: got {value!r}; must be a positive integer")
            continue
        ok = (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and math.isfinite(value)
            and value > 0
        )
        if not ok:
            extra = " or None" if kind == "positive-or-none" else ""
            raise ParameterError(f"{name}: got {value!r}; must be a finite positive number{extra}")


def solve(params: SystemParams, scheme: str = "proposed", **options: Any) -> Solution:
    """Solve (P1) with the named scheme.

    Parameters
    ----------
    params : SystemParams
    scheme : {"upper-bound", "proposed", "optimal", "precoder-only", "time-division"}
    **options
        Scheme options, validated strictly (:func:`check_options`); only
        ``"optimal"`` takes any (see :func:`ipsac.letter.schemes.optimal.optimal`).

    Returns
    -------
    Solution
        With ``info["seconds"]``, the wall time of the solve.

    Raises
    ------
    ParameterError
        Unknown scheme or option, or an option of the wrong type or range.
    InfeasibleError
        The scenario has no feasible solution for this scheme (the message says why).
    """
    if not isinstance(params, SystemParams):
        raise ParameterError(f"params: expected SystemParams, got {type(params).__name__}")
    if not isinstance(scheme, str) or scheme not in SCHEMES:
        raise ParameterError(f"scheme: got {scheme!r}; must be one of {', '.join(SCHEMES)}")
    check_options(scheme, options)
    t0 = time.perf_counter()
    if scheme == "upper-bound":
        sol = upper_bound(params)
    elif scheme == "proposed":
        sol = proposed(params)
    elif scheme == "optimal":
        sol = optimal(params, **options)
    else:
        sol = benchmark(params, time_division=(scheme == "time-division"))
    sol.info["seconds"] = time.perf_counter() - t0
    return sol
