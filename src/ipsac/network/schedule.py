"""Exact scheduling for a fixed trajectory: user association and sensing slots per frame.

For a given trajectory ``q`` (N, 2) problem (J-12) in the binaries alone splits into
one problem per frame (the constraints (J-1), (J-2), (J-7), (J-12c) never couple two
frames): in every slot serve user k only (rate ``R^C_k[n]``, (J-19)), or sense target
j and serve user k (the true Proposition 1 rate ``R^I_kj[n]``, (J-20)), with every
target sensed in exactly one slot of the frame and each user's QoS (J-12c) met, to
maximize the frame's sum rate. Sensing or idling without serving anyone is dominated,
so the optimum serves someone in every slot (``docs/theory/network.md``, "Exact
scheduling"). :func:`schedule` solves each frame exactly:

1. without QoS, an **assignment problem** (target j in slot n costs
   ``max_k R^C_k[n] - max_k R^I_kj[n]``), :func:`scipy.optimize.linear_sum_assignment`;
   if its result meets the QoS it is optimal with QoS too;
2. otherwise the **MILP** of :mod:`ipsac.network.schedule_milp` (HiGHS, to
   :data:`MIP_GAP` within :data:`MILP_NODE_LIMIT` nodes, the gap reported when the
   budget stops it: :attr:`Schedule.mip_gap`).

Frames flown over exactly the same positions (hovering) are solved once.
:func:`evaluate_schedule` gives the rates of a schedule a scheme chose itself.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network import model
from ipsac.network.scenario import Scenario
from ipsac.network.schedule_milp import (
    MILP_NODE_LIMIT,
    MIP_GAP,
    QOS_RTOL,
    check_budget,
    frame_milp,
)

__all__ = [
    "Schedule",
    "schedule",
    "evaluate_schedule",
    "slot_rates",
    "MIP_GAP",
    "MILP_NODE_LIMIT",
    "QOS_RTOL",
]


@dataclass(frozen=True)
class Schedule:
    """An (exactly optimal, for :func:`schedule`) schedule for a fixed trajectory.

    Attributes
    ----------
    user : ndarray of int, shape (N,)
        Served user per slot (0-based), -1 for none.
    target : ndarray of int, shape (N,)
        Sensed target per slot, -1 for none.
    rate : ndarray, shape (N,)
        Rate of each slot [bit/s/Hz]: ``R^C`` or the true ``R^I`` (Proposition 1), 0 if nobody is served.
    user_frame_rates : ndarray, shape (L, K)
        ``(1/N_L) sum_{n in frame l} alpha_k[n] R_k[n]`` [bit/s/Hz] (the QoS of J-12c).
    method : tuple of str
        Per frame: ``"assignment"`` (no QoS binding), ``"milp"`` (proved to
        ``MIP_GAP``), ``"milp (node limit)"`` or ``"milp (time limit)"`` (a budget
        stopped it: see ``mip_gap``); ``"given"`` for :func:`evaluate_schedule`.
    seconds : float
        Wall-clock time of the scheduling [s].
    mip_gap : float
        Largest relative optimality gap proved over the frames: at most ``MIP_GAP``
        when every frame was solved to optimality, larger only where a frame's MILP
        reached its budget (0 for assignment frames).
    """

    user: NDArray[np.int_]
    target: NDArray[np.int_]
    rate: NDArray[np.float64]
    user_frame_rates: NDArray[np.float64]
    method: tuple[str, ...] = field(default=())
    seconds: float = 0.0
    mip_gap: float = 0.0

    @property
    def average_rate(self) -> float:
        """Time-average sum rate ``(1/N) sum_n R[n]`` [bit/s/Hz] (objective of J-12)."""
        return float(np.mean(self.rate))

    @property
    def proved(self) -> bool:
        """True when every frame is proved optimal (``mip_gap <= MIP_GAP``)."""
        return self.mip_gap <= MIP_GAP

    def to_dict(self) -> dict[str, Any]:
        """The schedule as plain lists and numbers (JSON-ready), with ``average_rate``."""
        return {
            "user": self.user.tolist(),
            "target": self.target.tolist(),
            "rate": self.rate.tolist(),
            "user_frame_rates": self.user_frame_rates.tolist(),
            "method": list(self.method),
            "seconds": self.seconds,
            "mip_gap": self.mip_gap,
            "average_rate": self.average_rate,
        }


def _trajectory(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"q: got {q!r:.80}; expected finite positions of shape ({sc.num_slots}, 2) "
            "[m], one per slot"
        ) from None
    if q.shape != (sc.num_slots, 2) or not np.all(np.isfinite(q)):
        raise ParameterError(
            f"q: expected finite positions of shape ({sc.num_slots}, 2) "
            f"(one per slot), got shape {q.shape}"
        )
    return q


def slot_rates(sc: Scenario, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every slot's rate for every option, [bit/s/Hz].

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (N, 2)
        UAV position of each slot [m].

    Returns
    -------
    rc : ndarray, shape (N, K)
        ``R^C_k[n]``, serving user k only (J-19).
    ri : ndarray, shape (N, K, J)
        The true ``R^I_kj[n]`` (Proposition 1, (J-20)), NaN where sensing j is infeasible.
    """
    q = np.asarray(q, dtype=float)
    return model.comm_rate(sc, q), model.isac_rate(sc, q)


def _frame_rates(sc: Scenario, user, rate) -> NDArray[np.float64]:
    nl, k = sc.slots_per_frame, sc.num_users
    served = (user[:, None] == np.arange(k)) * rate[:, None]  # (N, K)
    return served.reshape(sc.num_frames, nl, k).sum(axis=1) / nl


def _assignment(rc: NDArray, ri: NDArray):
    """Frame optimum without QoS. rc (n, K), ri (n, K, J). Returns user, target or None."""
    best_c = rc.max(axis=1)
    best_i = np.max(np.where(np.isnan(ri), -np.inf, ri), axis=1)  # (n, J)
    cost = (best_c[:, None] - best_i).T  # (J, n); +inf where infeasible
    try:
        rows, cols = linear_sum_assignment(cost)
    except ValueError:  # "cost matrix is infeasible"
        return None
    if not np.all(np.isfinite(cost[rows, cols])):
        return None
    user = np.argmax(rc, axis=1)
    target = np.full(rc.shape[0], -1)
    target[cols] = rows
    ri_filled = np.where(np.isnan(ri), -np.inf, ri)
    user[cols] = np.argmax(ri_filled[cols, :, rows], axis=1)
    return user, target


def _why_infeasible(sc: Scenario, frame: int, rc: NDArray, ri: NDArray, qos: bool) -> str:
    where = f"frame {frame + 1} (slots {frame * sc.slots_per_frame + 1}..{(frame + 1) * sc.slots_per_frame})"
    feas = np.any(~np.isnan(ri), axis=1)  # (n, J)
    never = np.flatnonzero(~feas.any(axis=0))
    if never.size:
        j = int(never[0])
        return (
            f"{where}: target {j + 1} cannot be sensed from any slot (the trajectory stays more than "
            f"{float(sc.sensing_radius[j]):.6g} m from it horizontally)"
        )
    if not qos:
        return (
            f"{where}: the targets cannot each be sensed in a slot of their own (too few slots "
            "within sensing range of them)"
        )
    best = rc.sum(axis=0) / sc.slots_per_frame
    short = np.flatnonzero(best < sc.min_rate)
    if short.size:
        k = int(short[0])
        return (
            f"{where}: user {k + 1} gets at most {best[k]:.6g} bit/s/Hz even if served in every slot, "
            f"below min_rate = {sc.min_rate:.6g}"
        )
    return (
        f"{where}: the users' QoS (min_rate = {sc.min_rate:.6g} bit/s/Hz each) cannot be met "
        "together with sensing every target once"
    )


def schedule(
    sc: Scenario,
    q: ArrayLike,
    *,
    method: str = "auto",
    node_limit: int = MILP_NODE_LIMIT,
    time_limit: float | None = None,
) -> Schedule:
    """Exactly optimal scheduling and association for the trajectory ``q``.

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (N, 2)
        UAV position of each slot [m].
    method : {"auto", "milp"}
        ``"auto"`` (default): the assignment problem per frame, the MILP only where
        the QoS binds, with the slots of a frame at identical positions (hovering)
        merged into one integer count each. ``"milp"``: the per-slot MILP in every
        frame (the reference, for tests and benchmarks).
    node_limit : int
        Work budget of one frame's MILP in branch-and-bound nodes
        (``MILP_NODE_LIMIT``). If it is reached, the best schedule found is kept and
        its proved gap is reported (:attr:`Schedule.mip_gap`, ``method`` entry
        ``"milp (node limit)"``).
    time_limit : float, optional
        A wall-clock safety stop per frame [s], off by default; when it fires the
        frame's ``method`` says ``"milp (time limit)"`` and its gap is reported.

    Returns
    -------
    Schedule

    Raises
    ------
    InfeasibleError
        If some frame admits no feasible schedule; the message names the frame
        and the reason (a target out of reach, too few slots near the targets,
        a user whose QoS cannot be met).
    """
    if method not in ("auto", "milp"):
        raise ParameterError(f"method: got {method!r}; must be 'auto' or 'milp'")
    check_budget(node_limit, time_limit)
    start = time.perf_counter()
    q = _trajectory(sc, q)
    rc, ri = slot_rates(sc, q)
    nl = sc.slots_per_frame
    users = np.empty(sc.num_slots, dtype=int)
    targets = np.empty(sc.num_slots, dtype=int)
    methods = []
    gap = 0.0
    solved: dict[bytes, tuple[NDArray, NDArray, str]] = {}  # frames flown over the same positions
    for frame in range(sc.num_frames):
        sl = slice(frame * nl, (frame + 1) * nl)
        key = q[sl].tobytes()
        if key not in solved:
            user, target, frame_gap, how = _frame(
                sc, frame, rc[sl], ri[sl], q[sl], method, node_limit, time_limit
            )
            gap = max(gap, frame_gap)
            solved[key] = (user, target, how)
        users[sl], targets[sl], how = solved[key]
        methods.append(how)
    rate = _rates(rc, ri, users, targets)
    return Schedule(
        users,
        targets,
        rate,
        _frame_rates(sc, users, rate),
        tuple(methods),
        time.perf_counter() - start,
        gap,
    )


def _frame(
    sc: Scenario,
    frame: int,
    rc: NDArray,
    ri: NDArray,
    q: NDArray,
    method: str,
    node_limit: int,
    time_limit: float | None,
) -> tuple[NDArray, NDArray, float, str]:
    """One frame's optimum ``(user, target, gap, how)``: the assignment problem where it
    meets the QoS (``method="auto"``), else the MILP. Raises :class:`InfeasibleError`."""
    need = sc.slots_per_frame * sc.min_rate
    if method == "auto":
        got = _assignment(rc, ri)
        if got is None:
            raise InfeasibleError(_why_infeasible(sc, frame, rc, ri, qos=False))
        served = np.bincount(got[0], weights=_rates(rc, ri, *got), minlength=sc.num_users)
        if not (need > 0 and np.any(served < need * (1.0 - QOS_RTOL))):
            return got[0], got[1], 0.0, "assignment"
    milp = frame_milp(rc, ri, q, need, method == "auto", node_limit, time_limit)
    if milp is None:
        raise InfeasibleError(_why_infeasible(sc, frame, rc, ri, qos=need > 0))
    user, target, frame_gap, how = milp
    on = user >= 0
    served = np.bincount(user[on], weights=_rates(rc, ri, user, target)[on], minlength=sc.num_users)
    if np.any(served < need * (1.0 - QOS_RTOL)):
        raise InfeasibleError(
            f"frame {frame + 1}: the QoS (min_rate = {sc.min_rate:.6g}) can be met "
            "only within the MILP solver's tolerance; lower min_rate slightly"
        )
    return user, target, frame_gap, how


def _rates(rc, ri, user, target) -> NDArray[np.float64]:
    n = np.arange(rc.shape[0])
    u = np.maximum(user, 0)
    t = np.maximum(target, 0)
    rate = np.where(target >= 0, ri[n, u, t], rc[n, u])
    return np.where(user >= 0, rate, 0.0)


def evaluate_schedule(sc: Scenario, q: ArrayLike, user: ArrayLike, target: ArrayLike) -> Schedule:
    """Rates of a given schedule on ``q`` (a scheme's own scheduling), unchanged.

    Parameters
    ----------
    user, target : array_like of int, shape (N,)
        -1 for none.

    Raises
    ------
    ParameterError
        Wrong shapes or indices out of range.
    InfeasibleError
        A slot senses a target from where it is infeasible.

    The constraints (J-1), (J-2), (J-12c) are not enforced here; the validator
    checks them.
    """
    start = time.perf_counter()
    q = _trajectory(sc, q)
    user = np.asarray(user)
    target = np.asarray(target)
    for name, arr, size in (("user", user, sc.num_users), ("target", target, sc.num_targets)):
        if (
            arr.shape != (sc.num_slots,)
            or not np.issubdtype(arr.dtype, np.integer)
            or arr.min() < -1
            or arr.max() >= size
        ):
            raise ParameterError(f"{name}: expected {sc.num_slots} integers in [-1, {size - 1}]")
    user, target = user.astype(int), target.astype(int)
    rc, ri = slot_rates(sc, q)
    rate = _rates(rc, ri, user, target)
    bad = (target >= 0) & ~model.sensing_feasible(sc, q)[
        np.arange(sc.num_slots), np.maximum(target, 0)
    ]
    if np.any(bad):
        n = int(np.flatnonzero(bad)[0])
        raise InfeasibleError(
            f"slot {n + 1} (index {n}) senses target {int(target[n]) + 1} "
            f"from q = {q[n].tolist()}, "
            "where sensing it is infeasible"
        )
    return Schedule(
        user,
        target,
        rate,
        _frame_rates(sc, user, rate),
        ("given",) * sc.num_frames,
        time.perf_counter() - start,
    )
