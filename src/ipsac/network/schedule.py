"""Exact scheduling for a fixed trajectory: user association and sensing slots per frame.

For a given trajectory ``q`` (N, 2) the problem (J-12) in the binaries alone splits
into one problem per frame (the constraints (J-1), (J-2), (J-7), (J-12c) never
couple two frames): choose for every slot one of

- serve user k only, rate ``R^C_k[n]`` (J-19);
- sense target j and serve user k, rate ``R^I_kj[n]`` (J-20, the true Proposition 1 rate);
- sense target j and serve nobody (rate 0); idle (rate 0);

with every target sensed in exactly one slot of the frame, at most one target per
slot, sensing j only where it is feasible, and the QoS
``(1/N_L) sum_{n in frame} alpha_k[n] R_k[n] >= R_th`` for every user, to maximize
the frame's sum rate.

Since every rate is >= 0 and ``R^I_kj >= 0``, "sense j, serve nobody" is never
better than "sense j, serve some k" and idling never better than serving: both
are dominated (they lower no constraint's slack), so the optimum serves someone in
every slot. :func:`schedule` uses that:

1. Without QoS the frame is an **assignment problem**: target j put in slot n costs
   ``max_k R^C_k[n] - max_k R^I_kj[n]`` over the communication-only optimum, each
   target gets its own slot; solved exactly by
   :func:`scipy.optimize.linear_sum_assignment`. If the result already meets the QoS
   it is optimal with QoS too (the QoS only removes schedules).
2. Otherwise a **MILP** over ``y[n,k]`` (serve k only) and ``z[n,k,j]`` (serve k,
   sense j), solved by HiGHS (:func:`scipy.optimize.milp`) to a relative gap of
   ``MIP_GAP``. Slots of a frame at identical positions (hovering) have identical
   rates, so ``"auto"`` merges them into one class whose ``y`` is an integer count
   (no symmetric copies for the branch and bound), and adds the valid cut "user k
   is served in at least m_k slots", m_k the fewest slots whose largest ``R^C_k``
   reach the QoS (:func:`_min_slots`). The MILP's budget counts work,
   ``MILP_NODE_LIMIT`` branch-and-bound nodes, so a result never depends on the
   machine's speed; a frame that reaches it keeps HiGHS's best feasible schedule,
   its ``method`` entry says ``"milp (node limit)"`` and :attr:`Schedule.mip_gap`
   reports the gap HiGHS proved, so the result is never silently called optimal.
   A wall-clock ``time_limit`` exists only as an optional safety stop and says when
   it fired. HiGHS's own output is kept off stdout and stderr
   (:func:`ipsac.core.quiet.native_quiet`).

Frames flown over exactly the same positions (hovering) are solved once.
``tests/network/test_schedule.py`` checks both against an enumeration of every
schedule (all four options per slot, including the dominated ones) on tiny
instances, and checks that they agree where the QoS does not bind.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, linear_sum_assignment, milp

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.core.quiet import native_quiet
from ipsac.network import model
from ipsac.network.scenario import Scenario

__all__ = [
    "Schedule",
    "schedule",
    "evaluate_schedule",
    "slot_rates",
    "MIP_GAP",
    "MILP_NODE_LIMIT",
    "QOS_RTOL",
]

#: Relative optimality gap asked of HiGHS for the per-frame MILP.
MIP_GAP = 1e-9

#: Work budget of one frame's MILP in branch-and-bound nodes; past it the best schedule
#: found is kept and its proved gap reported (:attr:`Schedule.mip_gap`).
MILP_NODE_LIMIT = 2_000

#: A frame's QoS counts as met when ``(1/N_L) sum R >= R_th (1 - QOS_RTOL)``.
QOS_RTOL = 1e-9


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
    """``R^C`` (N, K) and the true ``R^I`` (N, K, J), NaN where sensing is infeasible."""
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


def _classes(q: NDArray) -> tuple[NDArray, NDArray]:
    """Slots of a frame at identical positions: ``(first, label)``, ``first[c]`` a slot of
    class ``c`` and ``label[n]`` the class of slot ``n`` (identical positions have
    identical rates, so their slots are interchangeable)."""
    _, first, label = np.unique(q, axis=0, return_index=True, return_inverse=True)
    return first, label.ravel()


def _min_slots(rc: NDArray, count: NDArray, need: float) -> NDArray[np.float64]:
    """Fewest slots in which each user can collect ``need``: a valid cut, shape (K,).

    A slot gives user k at most ``R^C_k[n]`` (``R^I_kj <= R^C_k``), so a user served
    in m slots collects at most the sum of its m largest ``R^C_k`` (a class counted
    ``count[c]`` times). The smallest m whose sum reaches ``need (1 - 2 QOS_RTOL)``
    (the QoS accepts ``need (1 - QOS_RTOL)``; the extra margin covers the rounding of
    the sums) is a lower bound on the slots of k in every accepted schedule;
    ``sum(count) + 1`` if no m does (the QoS is then infeasible).
    """
    per_slot = np.repeat(rc, count.astype(int), axis=0)  # (N_L, K)
    top = np.cumsum(-np.sort(-per_slot, axis=0), axis=0)  # sums of the m largest
    goal = need * (1.0 - 2.0 * QOS_RTOL)
    m = np.array([np.searchsorted(top[:, k], goal) + 1 for k in range(rc.shape[1])], dtype=float)
    return np.maximum(m, 1.0)


def _milp(
    rc: NDArray,
    ri: NDArray,
    need: float,
    node_limit: int = MILP_NODE_LIMIT,
    time_limit: float | None = None,
    count: NDArray | None = None,
    tight: bool = False,
):
    """Frame optimum with QoS ``sum_n alpha_k R_k >= need`` for every k. None if infeasible.

    Returns ``(choice, gap, stop)``: per row of ``rc`` (a slot, or a class of
    ``count[c]`` identical slots) the options chosen as ``(row, user, target,
    how_many)`` arrays; ``gap`` the relative optimality gap HiGHS proved (``<=
    MIP_GAP`` unless a budget stopped it with a feasible schedule); ``stop`` None,
    ``"node limit"`` or ``"time limit"``.

    Integers ``y[c,k]`` in ``[0, count[c]]`` (serve k only) and binaries ``z`` over
    the feasible (c, k, j) (serve k, sense j). Every slot serves exactly one user: by
    the dominance argument of the module docstring an optimum of that form exists.
    With ``count`` all ones this is the per-slot MILP (``method="milp"``).
    """
    n, k = rc.shape
    count = np.ones(n) if count is None else np.asarray(count, dtype=float)
    sz, kz, jz = np.nonzero(~np.isnan(ri))  # feasible sensing options
    ny, nz = n * k, sz.size
    nv = ny + nz
    sy, ky = np.divmod(np.arange(ny), k)
    slot = np.concatenate([sy, sz])
    who = np.concatenate([ky, kz])
    rate = np.concatenate([rc.ravel(), ri[sz, kz, jz]])
    cols = np.arange(nv)
    a_slot = sparse.csr_matrix((np.ones(nv), (slot, cols)), shape=(n, nv))
    a_target = sparse.csr_matrix((np.ones(nz), (jz, ny + np.arange(nz))), shape=(ri.shape[2], nv))
    a_qos = sparse.csr_matrix((rate, (who, cols)), shape=(k, nv))
    # Implied by a positive QoS: every user is served in at least one slot (stated
    # because HiGHS's feasibility tolerance, 1e-7, would accept 0 >= need for a tiny
    # need), and with ``tight`` in at least ``_min_slots`` slots.
    a_served = sparse.csr_matrix((np.ones(nv), (who, cols)), shape=(k, nv))
    served_lo = (_min_slots(rc, count, need) if tight else np.ones(k)) if need > 0 else np.zeros(k)
    upper = np.concatenate([count[sy], np.ones(nz)])
    options = {"mip_rel_gap": MIP_GAP, "node_limit": int(node_limit), "disp": False}
    if time_limit is not None:
        options["time_limit"] = float(time_limit)
    for margin in (1e-7, 0.0):  # aim slightly above R_th so HiGHS's tolerance cannot undercut it
        cons = [
            LinearConstraint(a_slot, count, count),
            LinearConstraint(a_target, 1.0, 1.0),
            LinearConstraint(a_qos, need + margin * max(1.0, need), np.inf),
            LinearConstraint(a_served, served_lo, np.inf),
        ]
        with native_quiet():
            res = milp(
                -rate,
                constraints=cons,
                integrality=np.ones(nv),
                bounds=Bounds(0.0, upper),
                options=options,
            )
        limited = _limited(res)
        if res.status == 0 or (limited and res.x is not None):  # budget hit, incumbent kept
            break
        if limited:
            raise SolverError(
                f"scheduling MILP (HiGHS) stopped with no feasible schedule: {_stop(res)} "
                f"(node_limit = {int(node_limit)} nodes, time_limit = {time_limit}); "
                "raise the limit that fired"
            )
        if res.status != 2:  # 2 = infeasible
            raise SolverError(f"scheduling MILP (HiGHS) failed: {res.message}")
    else:
        return None
    x = np.round(res.x).astype(int)
    pick = np.flatnonzero(x > 0)
    tgt = np.concatenate([np.full(ny, -1), jz])
    choice = (slot[pick], who[pick], tgt[pick], x[pick])
    gap = res.mip_gap if res.mip_gap is not None and np.isfinite(res.mip_gap) else 0.0
    stop = _stop(res) if limited else None
    return choice, max(float(gap), 0.0), stop


def _limited(res) -> bool:
    """HiGHS stopped at a budget (scipy reports the node limit as an unknown status 16)."""
    return res.status == 1 or (res.status == 4 and "limit" in str(res.message).lower())


def _stop(res) -> str:
    """Which budget stopped HiGHS: ``"time limit"`` (the safety stop) or ``"node limit"``."""
    return "time limit" if "time" in str(res.message).lower() else "node limit"


def _expand(choice, label: NDArray) -> tuple[NDArray, NDArray]:
    """Per-slot ``(user, target)`` from a class-level choice (slots of a class in order)."""
    row, who, tgt, many = choice
    order = np.lexsort((tgt < 0, row))  # within a class: sensing options first
    users = np.repeat(who[order], many[order])
    targets = np.repeat(tgt[order], many[order])
    classes = np.repeat(row[order], many[order])
    slots = np.argsort(label, kind="stable")  # slots grouped by class, classes ascending
    if not np.array_equal(np.sort(classes, kind="stable"), label[slots]):
        raise SolverError(
            "scheduling MILP (HiGHS) returned counts that do not fill every slot once"
        )
    user = np.empty(label.size, dtype=int)
    target = np.empty(label.size, dtype=int)
    user[slots] = users[np.argsort(classes, kind="stable")]
    target[slots] = targets[np.argsort(classes, kind="stable")]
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


def _check_budget(node_limit: Any, time_limit: Any) -> None:
    if (
        isinstance(node_limit, bool)
        or not isinstance(node_limit, (int, np.integer))
        or node_limit < 1
    ):
        raise ParameterError(
            f"node_limit: got {node_limit!r}; must be a positive whole number of "
            "branch-and-bound nodes"
        )
    if time_limit is not None and (
        isinstance(time_limit, bool)
        or not isinstance(time_limit, (int, float))
        or not time_limit > 0
    ):
        raise ParameterError(
            f"time_limit: got {time_limit!r}; must be None or a positive number of seconds"
        )


def _frame_milp(
    rc: NDArray,
    ri: NDArray,
    q: NDArray,
    need: float,
    aggregate: bool,
    node_limit: int,
    time_limit: float | None,
):
    """One frame by MILP: ``(user, target, gap, how)`` or None if infeasible."""
    if aggregate:
        first, label = _classes(q)
        count = np.bincount(label, minlength=first.size)
        got = _milp(rc[first], ri[first], need, node_limit, time_limit, count, tight=True)
    else:
        label = np.arange(rc.shape[0])
        got = _milp(rc, ri, need, node_limit, time_limit)
    if got is None:
        return None
    choice, gap, stop = got
    user, target = _expand(choice, label)
    return user, target, gap, "milp" if stop is None else f"milp ({stop})"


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
    _check_budget(node_limit, time_limit)
    start = time.perf_counter()
    q = _trajectory(sc, q)
    rc, ri = slot_rates(sc, q)
    nl = sc.slots_per_frame
    need = nl * sc.min_rate
    users = np.empty(sc.num_slots, dtype=int)
    targets = np.empty(sc.num_slots, dtype=int)
    methods = []
    gap = 0.0
    solved: dict[bytes, tuple[NDArray, NDArray, str]] = {}  # frames flown over the same positions
    for frame in range(sc.num_frames):
        sl = slice(frame * nl, (frame + 1) * nl)
        key = q[sl].tobytes()
        if key in solved:
            users[sl], targets[sl], how = solved[key]
            methods.append(how)
            continue
        got = None
        if method == "auto":
            got = _assignment(rc[sl], ri[sl])
            if got is None:
                raise InfeasibleError(_why_infeasible(sc, frame, rc[sl], ri[sl], qos=False))
            rate = _rates(rc[sl], ri[sl], *got)
            served = np.bincount(got[0], weights=rate, minlength=sc.num_users)
            if need > 0 and np.any(served < need * (1.0 - QOS_RTOL)):
                got = None
            else:
                methods.append("assignment")
        if got is None:
            got = _frame_milp(rc[sl], ri[sl], q[sl], need, method == "auto", node_limit, time_limit)
            if got is None:
                raise InfeasibleError(_why_infeasible(sc, frame, rc[sl], ri[sl], qos=need > 0))
            *got, frame_gap, how = got
            gap = max(gap, frame_gap)
            served = np.bincount(
                got[0][got[0] >= 0],
                weights=_rates(rc[sl], ri[sl], *got)[got[0] >= 0],
                minlength=sc.num_users,
            )
            if np.any(served < need * (1.0 - QOS_RTOL)):
                raise InfeasibleError(
                    f"frame {frame + 1}: the QoS (min_rate = {sc.min_rate:.6g}) can be met "
                    "only within the MILP solver's tolerance; lower min_rate slightly"
                )
            methods.append(how)
        users[sl], targets[sl] = got
        solved[key] = (got[0], got[1], methods[-1])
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
