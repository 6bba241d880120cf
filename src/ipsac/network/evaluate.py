"""Score a user's network trajectory: schedule it exactly, validate it, name what breaks.

:func:`evaluate` takes the slot positions ``q[n]`` of a trajectory designed
elsewhere, schedules it exactly (:meth:`NetworkSolution.from_trajectory`, scheme
``"user"``), validates it (:func:`validate_network`) and lists every constraint of
(J-12) it breaks as a :class:`~ipsac.core.evaluation.Violation`. A trajectory that
cannot be scheduled gets its reasons named (a target out of reach in a frame, a user
whose QoS is out of reach), not a traceback. ``certify=True`` adds the gap to the
scenario's certified upper bound (:mod:`ipsac.network.certificate.certify`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.checks import RTOL
from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.core.evaluation import Evaluation, Violation
from ipsac.network import model
from ipsac.network.certificate import certify as network_certify
from ipsac.network.scenario import Scenario
from ipsac.network.solution import NetworkSolution
from ipsac.network.validate import validate_network

__all__ = ["evaluate", "trajectory_positions"]

#: Checks of the rate itself: a consequence of a broken constraint when there is one
#: (the solution's rate assumes a feasible trajectory), listed only when there is none.
_DERIVED = ("slot rates", "average rate")

#: The validator's checks that :func:`evaluate` reports as violations of its own.
_NAMED = {"speed": ("speed",), "start/end": ("start", "end")}


def trajectory_positions(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """Check a trajectory's shape and values; the positions ``q`` (N, 2) [m].

    ``q`` is ``(N, 2)``: one horizontal position per slot, ``N = T / dt``; or ``(N, 3)``
    whose third column is the altitude, equal to the scenario's ``H`` (the UAV flies
    level) to 1e-9 relative.

    Raises
    ------
    ParameterError
        Not numbers, the wrong number of columns or slots, a transposed array, a NaN
        or infinity, or an altitude column other than ``H``.
    """
    n = sc.num_slots
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"q: not an array of numbers; expected shape ({n}, 2), one position [m] per slot"
        ) from None
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        hint = (
            "; transpose it (one row per slot)"
            if arr.ndim == 2 and arr.shape[0] in (2, 3) and arr.shape[1] == n
            else ""
        )
        raise ParameterError(
            f"q: got shape {arr.shape}; expected ({n}, 2) (x, y per slot) or ({n}, 3) "
            f"with the altitude H = {sc.altitude:g} m{hint}"
        )
    if arr.shape[0] != n:
        raise ParameterError(
            f"q: got {arr.shape[0]} slot positions; the scenario has N = T / dt = "
            f"{sc.duration:g} / {sc.slot:g} = {n} slots (one row each)"
        )
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if bad.size:
        raise ParameterError(
            f"q: slot {bad[0] + 1} is {arr[bad[0]].tolist()}; every position must be finite "
            f"({bad.size} slot(s) are not)"
        )
    if arr.shape[1] == 3:
        off = np.abs(arr[:, 2] - sc.altitude)
        worst = int(np.argmax(off))
        if off[worst] > RTOL * max(1.0, sc.altitude):
            raise ParameterError(
                f"q: altitude {arr[worst, 2]:.9g} m in slot {worst + 1}; the UAV flies at "
                f"H = {sc.altitude:g} m (give (N, 2) positions or a third column equal to H)"
            )
    return np.ascontiguousarray(arr[:, :2])


def _geometry(
    sc: Scenario, q: NDArray[np.float64], area: Sequence[float] | None
) -> list[Violation]:
    """Start and end (J-12f), speed (J-12e) and, if given, the area box."""
    out: list[Violation] = []
    scale = max(1.0, float(np.max(np.abs(q))))
    for name, n, want in (("start", 0, sc.start_xy), ("end", sc.num_slots - 1, sc.end_xy)):
        miss = float(np.linalg.norm(q[n] - want))
        if np.max(np.abs(q[n] - want)) > RTOL * scale:
            out.append(
                Violation(
                    name,
                    f"slot {n + 1}",
                    miss,
                    f"q[{n + 1}] = ({q[n, 0]:.6g}, {q[n, 1]:.6g}) is {miss:.6g} m from "
                    f"q_{'I' if name == 'start' else 'F'} = ({want[0]:g}, {want[1]:g})",
                )
            )
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    limit = sc.step * (1 + RTOL) + RTOL * scale
    for i in np.flatnonzero(steps > limit).tolist():
        excess = (steps[i] - sc.step) / sc.slot
        out.append(
            Violation(
                "speed",
                f"slots {i + 1}-{i + 2}",
                float(excess),
                f"moves {steps[i]:.6g} m in one slot, limit V_max dt = {sc.step:.6g} m "
                f"({excess:.6g} m/s too fast)",
            )
        )
    if area is not None:
        out += _outside(q, area)
    return out


def _outside(q: NDArray[np.float64], area: Sequence[float]) -> list[Violation]:
    """Slots outside the box ``(x0, y0, x1, y1)`` [m], one violation per run of slots."""
    try:
        x0, y0, x1, y1 = (float(v) for v in area)
    except (TypeError, ValueError):
        raise ParameterError(f"area: got {area!r}; expected (x0, y0, x1, y1) [m]") from None
    if not (x0 < x1 and y0 < y1):
        raise ParameterError(f"area: got {area!r}; need x0 < x1 and y0 < y1 [m]")
    dx = np.maximum(np.maximum(x0 - q[:, 0], q[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - q[:, 1], q[:, 1] - y1), 0.0)
    dist = np.hypot(dx, dy)
    out = []
    bad = dist > 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        worst = float(dist[a:b].max())
        where = f"slot {a + 1}" if b == a + 1 else f"slots {a + 1}-{b}"
        out.append(
            Violation(
                "area",
                where,
                worst,
                f"leaves the area [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] m by up to {worst:.6g} m",
            )
        )
    return out


def _reach(sc: Scenario, q: NDArray[np.float64]) -> list[Violation]:
    """Frames that no schedule can serve: a target never sensing-feasible (J-12a), or a
    user below its QoS (J-12c) even if served in every slot of the frame."""
    nl, frames = sc.slots_per_frame, sc.num_frames
    out: list[Violation] = []
    feas = model.sensing_feasible(sc, q).reshape(frames, nl, sc.num_targets).any(axis=1)
    horiz = np.linalg.norm(q[:, None, :] - sc.target_xy[None], axis=-1)
    closest = horiz.reshape(frames, nl, sc.num_targets).min(axis=1)
    for f, j in np.argwhere(~feas):
        short = float(closest[f, j] - sc.sensing_radius[j])
        out.append(
            Violation(
                "sensing gain",
                f"frame {f + 1}, target {j + 1}",
                short,
                f"no slot of frame {f + 1} can sense target {j + 1}: the closest comes "
                f"{closest[f, j]:.6g} m from it horizontally, {short:.6g} m beyond its "
                f"sensing radius {sc.sensing_radius[j]:.6g} m (Gamma = {sc.thresholds[j]:.6g})",
            )
        )
    best = model.comm_rate(sc, q).reshape(frames, nl, sc.num_users).sum(axis=1) / nl
    for f, k in np.argwhere(best < sc.min_rate * (1 - RTOL)):
        short = float(sc.min_rate - best[f, k])
        out.append(
            Violation(
                "QoS",
                f"frame {f + 1}, user {k + 1}",
                short,
                f"user {k + 1} gets at most {best[f, k]:.6g} bit/s/Hz in frame {f + 1} even if "
                f"served in every slot, {short:.6g} below min_rate = {sc.min_rate:.6g}",
            )
        )
    return out


def _unschedulable(exc: InfeasibleError) -> Violation:
    """The scheduler's own reason (the frame it names) as a violation."""
    found = re.match(r"frame (\d+)", str(exc))
    return Violation(
        "schedule", f"frame {found.group(1)}" if found else "trajectory", math.nan, str(exc)
    )


def evaluate(
    sc: Scenario,
    q: ArrayLike,
    *,
    certify: bool = False,
    area: Sequence[float] | None = None,
) -> Evaluation:
    """Schedule, validate and score the trajectory ``q`` on the scenario ``sc`` (J-12).

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (N, 2) or (N, 3)
        UAV position in each slot [m] (:func:`trajectory_positions`).
    certify : bool
        Also compute the scenario's certified upper bound
        (:func:`ipsac.network.certificate.certify.certify`) and the gap to it.
    area : (x0, y0, x1, y1), optional
        A box [m] the trajectory must stay in (not part of (J-12): a benchmark's
        flight area); slots outside it are violations ``"area"``.

    Returns
    -------
    Evaluation
        ``solution`` None when no schedule exists; ``violations`` name each broken
        constraint: ``start``/``end`` (slot 1 / N, m), ``speed`` (slots n-n+1, m/s
        too fast), ``area`` (m), ``sensing gain`` (frame l, target j: m beyond its
        sensing radius), ``QoS`` (frame l, user k: bit/s/Hz short), ``schedule``.

    Raises
    ------
    ParameterError
        ``sc`` is not a Scenario, or ``q`` is malformed (:func:`trajectory_positions`).
    """
    if not isinstance(sc, Scenario):
        raise ParameterError(f"scenario: expected a Scenario, got {type(sc).__name__}")
    q = trajectory_positions(sc, q)
    violations = _geometry(sc, q, area)
    reach = _reach(sc, q)
    violations += reach
    sol, report = None, None
    if not reach:
        try:
            sol = NetworkSolution.from_trajectory(sc, "user", q)
        except InfeasibleError as exc:
            violations.append(_unschedulable(exc))
    if sol is not None:
        report = validate_network(sol)
        named = {v.constraint for v in violations}
        for check in report.failed:
            if check.name in _DERIVED and violations:
                continue
            if not set(_NAMED.get(check.name, (check.name,))) & named:
                worst = math.nan if check.worst is None else float(check.worst)
                violations.append(Violation(check.name, "solution", worst, check.detail))
    bound = float(network_certify.certify(sc).value) if certify else None
    return Evaluation(sol, report, tuple(violations), bound)
