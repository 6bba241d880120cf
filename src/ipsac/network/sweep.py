"""The network model's side of :func:`ipsac.sweep`: its adapter, tasks, and random placements.

:data:`ADAPTER` tells the sweep engine (:mod:`ipsac.engine`) how to sweep an
:class:`~ipsac.network.Scenario`: one task is :func:`ipsac.network.solve` then
:func:`ipsac.network.validate_network` (:func:`run_network_task`); every field is a
JSON column; a ``seed`` axis draws the users and targets of each seed
(:func:`random_placement`, through :func:`place`). :mod:`ipsac.sweep` registers it.

Placement rule (also in ``docs/figures/network/README.md``)
--------------------------------------------------
With ``c`` the midpoint of ``q_I`` and ``q_F``, a seed's ``numpy.random.Generator``
(``numpy.random.default_rng(seed)``) draws

* the K users uniformly in the area (a rectangle, the journal's 1 km square by
  default);
* the J targets uniformly in the part of the area within ``radius`` of ``c``
  (rejection sampling: uniform in the disc, redrawn while outside the area).

The default ``radius`` is 0.9 times the smallest sensing radius ``r_j`` (the
horizontal distance within which ``M P_max / d_j^a >= Gamma_j``) over every point of
the sweep, so at every point and for every seed **every target is sensible from
``c``**, with a 10% margin. A seed's placement is the same at every point of the
sweep (common random numbers), so curves over another field compare like with
like. Whether a scheme then finds a feasible schedule (reaching ``c`` in time, the
QoS) is the scheme's business: an infeasible row is recorded as such, and
:func:`ipsac.engine.result.seed_summary` counts it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.engine.adapter import JSON_COLUMN, ModelAdapter, task_record
from ipsac.network import dispatch
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import MIP_GAP
from ipsac.network.solution import NetworkSolution
from ipsac.network.validate import validate_network

__all__ = [
    "NETWORK_RESULT_COLUMNS",
    "ADAPTER",
    "DEFAULT_AREA",
    "PLACEMENT_MARGIN",
    "random_placement",
    "placement_radius",
    "run_network_task",
    "base_scenario",
    "place",
    "task_cost",
]

#: Columns that follow the :class:`ipsac.network.Scenario` fields (and ``seed``, when
#: swept) in every row of a network sweep; ``upper_bound`` is the certificate's bound
#: [bit/s/Hz] when the scheme gives one (``optimal``), NaN otherwise; ``schedule_gap``
#: the exact scheduling's proved relative gap (0 when proved optimal, and then
#: ``status`` is ``"ok"``; ``"gap"`` otherwise).
NETWORK_RESULT_COLUMNS = (
    "scheme",
    "average_rate",
    "upper_bound",
    "schedule_gap",
    "valid",
    "seconds",
    "status",
)

#: The journal's 1 km square, ``(x_min, y_min, x_max, y_max)`` [m].
DEFAULT_AREA = (0.0, 0.0, 1000.0, 1000.0)
#: Targets lie within this fraction of the smallest sensing radius of the midpoint.
PLACEMENT_MARGIN = 0.9


def base_scenario(params: Any) -> Scenario:
    """The base scenario of a network sweep: ``None`` -> defaults, a mapping -> ``from_dict``."""
    if params is None:
        return Scenario()
    if isinstance(params, Scenario):
        return params
    if isinstance(params, Mapping):
        return Scenario.from_dict(params)
    raise ParameterError(
        f"params: expected an ipsac.network.Scenario or a mapping, got {type(params).__name__}"
    )


def _record(sol: NetworkSolution, t0: float) -> dict[str, Any]:
    cert = sol.certificate or {}
    gap = sol.schedule_gap
    return {
        "average_rate": float(sol.average_rate),
        "upper_bound": float(cert.get("upper_bound", math.nan)),
        "schedule_gap": gap,
        "valid": bool(validate_network(sol).ok),
        "seconds": float(sol.info.get("seconds", time.perf_counter() - t0)),
        "status": "ok" if gap <= MIP_GAP else "gap",
    }


def run_network_task(sc: Scenario, scheme: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """Solve one (point, scheme) of a network sweep; the record of its row.

    Returns
    -------
    dict
        ``average_rate`` [bit/s/Hz] (NaN unless solved), ``upper_bound`` (the
        certificate's, NaN without one), ``schedule_gap`` (the exact scheduling's
        proved relative gap, :attr:`NetworkSolution.schedule_gap`), ``valid``
        (:func:`validate_network`, about the constraints only), ``seconds``,
        ``status`` (``"ok"``; ``"gap"`` when a frame's scheduling MILP stopped at its
        budget before proving optimality; ``"infeasible: ..."``, ``"failed: ..."``).

    Raises
    ------
    ParameterError
        If the scheme rejects its options (an error of the sweep's specification).
    """
    # dispatch.solve is looked up at call time, so that a test can stand in for it.
    return task_record(
        scheme, lambda: dispatch.solve(sc, scheme, **dict(options)), _record, NETWORK_RESULT_COLUMNS
    )


def placement_radius(points: Sequence[Scenario]) -> float:
    """Default target radius: ``PLACEMENT_MARGIN`` x the smallest sensing radius [m]
    over ``points`` (every target's, at every point)."""
    r = min(float(np.min(p.sensing_radius)) for p in points)
    return PLACEMENT_MARGIN * r


def _check_area(area: Any) -> tuple[float, float, float, float]:
    try:
        x0, y0, x1, y1 = (float(v) for v in area)
    except (TypeError, ValueError):
        raise ParameterError(
            f"placement area: got {area!r}; expected (x_min, y_min, x_max, y_max) [m]"
        ) from None
    if not all(map(math.isfinite, (x0, y0, x1, y1))) or not (x1 > x0 and y1 > y0):
        raise ParameterError(
            f"placement area: got {area!r}; need finite x_min < x_max, y_min < y_max"
        )
    return x0, y0, x1, y1


def random_placement(
    sc: Scenario, seed: int, *, area: Sequence[float] = DEFAULT_AREA, radius: float | None = None
) -> Scenario:
    """``sc`` with its K users and J targets drawn at random (the module's rule).

    Parameters
    ----------
    sc : Scenario
        Gives K, J, ``start``, ``end`` and (for the default ``radius``) the sensing radii.
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same placement.
    area : (x_min, y_min, x_max, y_max)
        Rectangle [m] holding every user and target.
    radius : float, optional
        Targets lie within ``radius`` [m] of the midpoint ``c`` of ``start`` and
        ``end``; default ``PLACEMENT_MARGIN`` x the smallest sensing radius of ``sc``.

    Returns
    -------
    Scenario
        Users uniform in ``area``; targets uniform in ``area`` within ``radius`` of ``c``.

    Raises
    ------
    ParameterError
        Bad seed, area or radius, or ``c`` farther than ``radius`` outside the area.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed: got {seed!r}; must be an integer >= 0")
    x0, y0, x1, y1 = _check_area(area)
    if radius is None:
        radius = placement_radius([sc])
    radius = float(radius)
    if not math.isfinite(radius):  # Gamma = 0: no sensing constraint; the whole area
        radius = math.hypot(x1 - x0, y1 - y0)
    if not radius > 0:
        raise ParameterError(
            f"placement radius: got {radius!r}; must be > 0 m (a sensing radius of 0 "
            "leaves only the point above the target)"
        )
    c = (np.asarray(sc.start, dtype=float) + np.asarray(sc.end, dtype=float)) / 2.0
    gap = np.hypot(max(x0 - c[0], 0.0, c[0] - x1), max(y0 - c[1], 0.0, c[1] - y1))
    if gap >= radius:
        raise ParameterError(
            f"placement area: the midpoint {c.tolist()} of start and end is "
            f"{gap:.6g} m outside it, beyond the target radius {radius:.6g} m"
        )
    rng = np.random.default_rng(int(seed))
    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    users = lo + (hi - lo) * rng.random((sc.num_users, 2))
    targets = _draw_targets(rng, sc.num_targets, c, radius, lo, hi)
    return sc.replace(
        users=tuple(map(tuple, users.tolist())), targets=tuple(map(tuple, targets.tolist()))
    )


def _draw_targets(
    rng: np.random.Generator,
    n: int,
    c: NDArray[np.float64],
    radius: float,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``n`` targets, shape (n, 2) [m], uniform in the disc of ``radius`` around ``c``
    within the box ``lo``-``hi`` (rejection: a point outside the box is redrawn)."""
    targets = np.empty((n, 2))
    for j in range(n):
        while True:  # a few draws: the disc mostly lies in the area
            r = radius * math.sqrt(rng.random())
            phi = 2.0 * math.pi * rng.random()
            v = c + r * np.array([math.cos(phi), math.sin(phi)])
            if np.all(v >= lo) and np.all(v <= hi):
                targets[j] = v
                break
    return targets


def place(
    points: list[Scenario], seeds: Sequence[int], placement: Mapping[str, Any] | None
) -> tuple[list[Scenario], dict[str, Any]]:
    """Apply each point's seed (the sweep's seed axis): the placed points and the rule used."""
    spec = dict(placement or {})
    unknown = set(spec) - {"area", "radius"}
    if unknown:
        raise ParameterError(
            f"placement: unknown key(s) {', '.join(sorted(unknown))}; known keys are area, radius"
        )
    area = _check_area(spec.get("area", DEFAULT_AREA))
    radius = spec.get("radius")
    if radius is None:
        radius = placement_radius(points)
    elif isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0:
        raise ParameterError(f"placement radius: got {radius!r}; must be a number > 0 [m]")
    placed = [random_placement(p, int(s), area=area, radius=radius) for p, s in zip(points, seeds)]
    return placed, {
        "area": list(area),
        "radius": float(radius),
        "rule": "users uniform in area; "
        "targets uniform in area within radius of the midpoint of start and end",
    }


# Rough relative cost per slot of the network schemes (the defaults' ordering).
_SCHEME_COST = {
    "straight-flight": 1.0,
    "fly-hover-fly": 3.0,
    "low-complexity": 10.0,
    "penalty-sca": 30.0,
    "optimal": 100.0,
}


def task_cost(sc: Scenario, scheme: str) -> float:
    """Relative cost of a task: the slots times the scheme's rough cost per slot."""
    return float(sc.num_slots) * _SCHEME_COST.get(scheme, 30.0)


def _row(sc: Scenario) -> dict[str, Any]:
    return sc.to_dict()


def _run(sc: Scenario, scheme: str, options: Mapping[str, Any]) -> dict[str, Any]:
    # Looked up at call time, so that a test can stand in for run_network_task.
    return run_network_task(sc, scheme, options)


#: The network model as the sweep engine sees it: every scenario field is a JSON
#: column (points, lists of points).
ADAPTER = ModelAdapter(
    name="network",
    params_type=Scenario,
    params_label="ipsac.network.Scenario",
    schemes=tuple(dispatch.SCHEMES),
    default_schemes=("fly-hover-fly",),
    base=base_scenario,
    run=_run,
    cost=task_cost,
    result_columns=NETWORK_RESULT_COLUMNS,
    column_types={
        **{name: JSON_COLUMN for name in Scenario.field_names()},
        "seed": int,
        "scheme": str,
        "average_rate": float,
        "upper_bound": float,
        "schedule_gap": float,
        "valid": bool,
        "seconds": float,
        "status": str,
    },
    row=_row,
    place=place,
    placement_fields=("users", "targets"),
)
