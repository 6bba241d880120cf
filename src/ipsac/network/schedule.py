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
   ``MIP_GAP``. A frame whose MILP does not close within ``MILP_TIME_LIMIT``
   seconds (rare: some random placements in a large area) keeps HiGHS's best
   feasible schedule, and :attr:`Schedule.mip_gap` reports the gap HiGHS proved for
   it, so the result is never silently called optimal; with no feasible schedule
   found in time, :class:`~ipsac.errors.SolverError` says so.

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

from ..errors import InfeasibleError, ParameterError, SolverError
from . import model
from .scenario import Scenario

__all__ = ["Schedule", "schedule", "evaluate_schedule", "slot_rates", "MIP_GAP", "MILP_TIME_LIMIT",
           "QOS_RTOL"]

#: Relative optimality gap asked of HiGHS for the per-frame MILP.
MIP_GAP = 1e-9

#: Wall-clock limit of one frame's MILP [s]; past it the best schedule found is kept.
MILP_TIME_LIMIT = 20.0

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
        Per frame: ``"assignment"`` (no QoS binding) or ``"milp"``; ``"given"`` for
        :func:`evaluate_schedule`.
    seconds : float
        Wall-clock time of the scheduling [s].
    mip_gap : float
        Largest relative optimality gap proved over the frames: at most ``MIP_GAP``
        when every frame was solved to optimality, larger only where a frame's MILP
        reached ``MILP_TIME_LIMIT`` (0 for assignment frames).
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

    def to_dict(self) -> dict[str, Any]:
        return {"user": self.user.tolist(), "target": self.target.tolist(), "rate": self.rate.tolist(),
                "user_frame_rates": self.user_frame_rates.tolist(), "method": list(self.method),
                "seconds": self.seconds, "mip_gap": self.mip_gap, "average_rate": self.average_rate}


def _trajectory(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"q: got {q!r:.80}; expected finite positions of shape ({sc.num_slots}, 2) "
                             "[m], one per slot") from None
    if q.shape != (sc.num_slots, 2) or not np.all(np.isfinite(q)):
        raise ParameterError(f"q: expected finite positions of shape ({sc.num_slots}, 2) "
                             f"(one per slot), got shape {q.shape}")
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


def _milp(rc: NDArray, ri: NDArray, need: float, time_limit: float = MILP_TIME_LIMIT):
    """Frame optimum with QoS ``sum_n alpha_k R_k >= need`` for every k. None if infeasible.

    Returns ``(user, target, gap)``, ``gap`` the relative optimality gap HiGHS proved
    (``<= MIP_GAP`` unless ``time_limit`` [s] stopped it with a feasible schedule).

    Binaries ``y[n,k]`` (serve k only) and ``z`` over the feasible (n, k, j) (serve k,
    sense j). Every slot serves exactly one user: by the dominance argument of the
    module docstring an optimum of that form exists.
    """
    n, k = rc.shape
    sz, kz, jz = np.nonzero(~np.isnan(ri))         # feasible sensing options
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
    # Implied by a positive QoS: every user is served in at least one slot. Stated
    # explicitly because HiGHS's feasibility tolerance (1e-7) would accept 0 >= need
    # for a tiny need.
    a_served = sparse.csr_matrix((np.ones(nv), (who, cols)), shape=(k, nv))
    for margin in (1e-7, 0.0):  # aim slightly above R_th so HiGHS's tolerance cannot undercut it
        cons = [LinearConstraint(a_slot, 1.0, 1.0), LinearConstraint(a_target, 1.0, 1.0),
                LinearConstraint(a_qos, need + margin * max(1.0, need), np.inf),
                LinearConstraint(a_served, 1.0 if need > 0 else 0.0, np.inf)]
        res = milp(-rate, constraints=cons, integrality=np.ones(nv), bounds=Bounds(0.0, 1.0),
                   options={"mip_rel_gap": MIP_GAP, "time_limit": time_limit})
        if res.status == 0 or (res.status == 1 and res.x is not None):  # 1: limit, incumbent kept
            break
        if res.status == 1:
            raise SolverError(f"scheduling MILP (HiGHS) found no feasible schedule within "
                              f"{time_limit:g} s (ipsac.network.schedule.MILP_TIME_LIMIT)")
        if res.status != 2:  # 2 = infeasible
            raise SolverError(f"scheduling MILP (HiGHS) failed: {res.message}")
    else:
        return None
    x = np.round(res.x).astype(bool)
    user = np.full(n, -1)
    target = np.full(n, -1)
    user[slot[x]] = who[x]
    pick = x[ny:]
    target[sz[pick]] = jz[pick]
    gap = res.mip_gap if res.mip_gap is not None and np.isfinite(res.mip_gap) else 0.0
    return user, target, max(float(gap), 0.0)


def _why_infeasible(sc: Scenario, frame: int, rc: NDArray, ri: NDArray, qos: bool) -> str:
    where = f"frame {frame + 1} (slots {frame * sc.slots_per_frame + 1}..{(frame + 1) * sc.slots_per_frame})"
    feas = np.any(~np.isnan(ri), axis=1)  # (n, J)
    never = np.flatnonzero(~feas.any(axis=0))
    if never.size:
        j = int(never[0])
        return (f"{where}: target {j + 1} cannot be sensed from any slot (the trajectory stays more than "
                f"{float(sc.sensing_radius[j]):.6g} m from it horizontally)")
    if not qos:
        return (f"{where}: the targets cannot each be sensed in a slot of their own (too few slots "
                "within sensing range of them)")
    best = rc.sum(axis=0) / sc.slots_per_frame
    short = np.flatnonzero(best < sc.min_rate)
    if short.size:
        k = int(short[0])
        return (f"{where}: user {k + 1} gets at most {best[k]:.6g} bit/s/Hz even if served in every slot, "
                f"below min_rate = {sc.min_rate:.6g}")
    return (f"{where}: the users' QoS (min_rate = {sc.min_rate:.6g} bit/s/Hz each) cannot be met "
            "together with sensing every target once")


def schedule(sc: Scenario, q: ArrayLike, *, method: str = "auto",
             time_limit: float = MILP_TIME_LIMIT) -> Schedule:
    """Exactly optimal scheduling and association for the trajectory ``q``.

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (N, 2)
        UAV position of each slot [m].
    method : {"auto", "milp"}
        ``"auto"`` (default): the assignment problem per frame, the MILP only where
        the QoS binds. ``"milp"``: the MILP in every frame (for tests and benchmarks).
    time_limit : float
        Wall-clock limit of one frame's MILP [s] (see :attr:`Schedule.mip_gap`).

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
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) or not time_limit > 0:
        raise ParameterError(f"time_limit: got {time_limit!r}; must be a positive number of seconds")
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
            got = _milp(rc[sl], ri[sl], need, time_limit)
            if got is None:
                raise InfeasibleError(_why_infeasible(sc, frame, rc[sl], ri[sl], qos=need > 0))
            *got, frame_gap = got
            gap = max(gap, frame_gap)
            served = np.bincount(got[0][got[0] >= 0], weights=_rates(rc[sl], ri[sl], *got)[got[0] >= 0],
                                 minlength=sc.num_users)
            if np.any(served < need * (1.0 - QOS_RTOL)):
                raise InfeasibleError(f"frame {frame + 1}: the QoS (min_rate = {sc.min_rate:.6g}) can be met "
                                      "only within the MILP solver's tolerance; lower min_rate slightly")
            methods.append("milp")
        users[sl], targets[sl] = got
        solved[key] = (got[0], got[1], methods[-1])
    rate = _rates(rc, ri, users, targets)
    return Schedule(users, targets, rate, _frame_rates(sc, users, rate), tuple(methods),
                    time.perf_counter() - start, gap)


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
        if arr.shape != (sc.num_slots,) or not np.issubdtype(arr.dtype, np.integer) \
                or arr.min() < -1 or arr.max() >= size:
            raise ParameterError(f"{name}: expected {sc.num_slots} integers in [-1, {size - 1}]")
    user, target = user.astype(int), target.astype(int)
    rc, ri = slot_rates(sc, q)
    rate = _rates(rc, ri, user, target)
    bad = (target >= 0) & ~model.sensing_feasible(sc, q)[np.arange(sc.num_slots), np.maximum(target, 0)]
    if np.any(bad):
        n = int(np.flatnonzero(bad)[0])
        raise InfeasibleError(f"slot {n + 1} (index {n}) senses target {int(target[n]) + 1} "
                              f"from q = {q[n].tolist()}, "
                              "where sensing it is infeasible")
    return Schedule(user, target, rate, _frame_rates(sc, user, rate), ("given",) * sc.num_frames,
                    time.perf_counter() - start)
