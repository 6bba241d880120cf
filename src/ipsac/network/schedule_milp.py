"""The per-frame MILP of the exact scheduling, for frames where the QoS (J-12c) binds.

Variables ``y[c,k]`` (serve k only, an integer count over a class ``c`` of slots at
identical positions) and binaries ``z[c,k,j]`` (serve k, sense j) over the feasible
sensing options; every slot serves exactly one user (the dominance argument of
``docs/theory/network.md``, "Exact scheduling"). Solved by HiGHS
(:func:`scipy.optimize.milp`) to a relative gap of :data:`MIP_GAP` within a work budget
of :data:`MILP_NODE_LIMIT` branch-and-bound nodes, so a result never depends on the
machine's speed; a frame that reaches the budget keeps HiGHS's best schedule and
reports the gap it proved. A wall-clock ``time_limit`` is an optional safety stop.
HiGHS's own output is kept off stdout and stderr (:func:`ipsac.core.quiet.native_quiet`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, milp

from ipsac.core.errors import ParameterError, SolverError
from ipsac.core.quiet import native_quiet

__all__ = [
    "MIP_GAP",
    "MILP_NODE_LIMIT",
    "QOS_RTOL",
    "frame_milp",
    "min_slots",
    "check_budget",
]

#: Relative optimality gap asked of HiGHS for the per-frame MILP.
MIP_GAP = 1e-9

#: Work budget of one frame's MILP in branch-and-bound nodes; past it the best schedule
#: found is kept and its proved gap reported (:attr:`Schedule.mip_gap`).
MILP_NODE_LIMIT = 2_000

#: A frame's QoS counts as met when ``(1/N_L) sum R >= R_th (1 - QOS_RTOL)``.
QOS_RTOL = 1e-9


def _classes(q: NDArray) -> tuple[NDArray, NDArray]:
    """Slots of a frame at identical positions: ``(first, label)``, ``first[c]`` a slot of
    class ``c`` and ``label[n]`` the class of slot ``n`` (identical positions have
    identical rates, so their slots are interchangeable)."""
    _, first, label = np.unique(q, axis=0, return_index=True, return_inverse=True)
    return first, label.ravel()


def min_slots(rc: NDArray, count: NDArray, need: float) -> NDArray[np.float64]:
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
    the dominance argument (module docstring) an optimum of that form exists.
    With ``count`` all ones this is the per-slot MILP (``method="milp"``).
    """
    n = rc.shape[0]
    count = np.ones(n) if count is None else np.asarray(count, dtype=float)
    prob = _Problem(rc, ri, count, need, tight)
    options = {"mip_rel_gap": MIP_GAP, "node_limit": int(node_limit), "disp": False}
    if time_limit is not None:
        options["time_limit"] = float(time_limit)
    for margin in (1e-7, 0.0):  # aim slightly above R_th so HiGHS's tolerance cannot undercut it
        with native_quiet():
            res = milp(
                -prob.rate,
                constraints=prob.constraints(margin),
                integrality=np.ones(prob.rate.size),
                bounds=Bounds(0.0, prob.upper),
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
    choice = (prob.slot[pick], prob.who[pick], prob.tgt[pick], x[pick])
    gap = res.mip_gap if res.mip_gap is not None and np.isfinite(res.mip_gap) else 0.0
    stop = _stop(res) if limited else None
    return choice, max(float(gap), 0.0), stop


class _Problem:
    """The MILP's data: per variable its row (slot or class), user, target (-1: none),
    rate and upper bound; the constraint matrices of one serve per slot, each target
    once, the QoS and the fewest slots per user."""

    def __init__(self, rc: NDArray, ri: NDArray, count: NDArray, need: float, tight: bool):
        n, k = rc.shape
        sz, kz, jz = np.nonzero(~np.isnan(ri))  # feasible sensing options
        ny, nz = n * k, sz.size
        nv = ny + nz
        sy, ky = np.divmod(np.arange(ny), k)
        self.slot = np.concatenate([sy, sz])
        self.who = np.concatenate([ky, kz])
        self.tgt = np.concatenate([np.full(ny, -1), jz])
        self.rate = np.concatenate([rc.ravel(), ri[sz, kz, jz]])
        self.upper = np.concatenate([count[sy], np.ones(nz)])
        self.count, self.need = count, need
        cols = np.arange(nv)
        self.a_slot = sparse.csr_matrix((np.ones(nv), (self.slot, cols)), shape=(n, nv))
        self.a_target = sparse.csr_matrix(
            (np.ones(nz), (jz, ny + np.arange(nz))), shape=(ri.shape[2], nv)
        )
        self.a_qos = sparse.csr_matrix((self.rate, (self.who, cols)), shape=(k, nv))
        # Implied by a positive QoS: every user is served in at least one slot (stated
        # because HiGHS's feasibility tolerance, 1e-7, would accept 0 >= need for a tiny
        # need), and with ``tight`` in at least ``min_slots`` slots.
        self.a_served = sparse.csr_matrix((np.ones(nv), (self.who, cols)), shape=(k, nv))
        self.served_lo = (
            (min_slots(rc, count, need) if tight else np.ones(k)) if need > 0 else np.zeros(k)
        )

    def constraints(self, margin: float) -> list[LinearConstraint]:
        """The constraints, the QoS asked ``margin max(1, need)`` above ``need``."""
        need = self.need
        return [
            LinearConstraint(self.a_slot, self.count, self.count),
            LinearConstraint(self.a_target, 1.0, 1.0),
            LinearConstraint(self.a_qos, need + margin * max(1.0, need), np.inf),
            LinearConstraint(self.a_served, self.served_lo, np.inf),
        ]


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


def check_budget(node_limit: Any, time_limit: Any) -> None:
    """Raise :class:`ParameterError` unless ``node_limit`` is a positive integer and
    ``time_limit`` None or a positive number of seconds."""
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


def frame_milp(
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
