"""The letter's certificate: a rigorous upper bound on (P3), endpoints included.

Every solution of (P3) is a sensing plan (one hover ``(x_l, t_l)`` per frame) joined
by optimal MRT flights; the certificate bounds the best plan's throughput from above
by inequalities only. The routes, and the modules that hold them:

1. cutting the horizon into heads, middle frames (Lemma 2's free frame ``C*``) and
   tails (:func:`head_one_bound`, :func:`head_two_bound`,
   :mod:`ipsac.letter.certificate.chain`);
2. flights between position intervals (:func:`flight_bound`) and 3. the sensing rate
   of Proposition 1, eq. (6), over an interval (:func:`sensing_rate_bound`), in
   :mod:`ipsac.letter.certificate.bounds`;
4. branch and bound over sensing boxes of a few frames (:func:`chain_bound`);
5. the boundary-state max-plus chain (:func:`boundary_bound`,
   :mod:`ipsac.letter.certificate.boundary`), tight when ``L >= 2``;
6. the speed-limit envelope caps of the first and last frames
   (:func:`envelope_head_bound`, :func:`envelope_end_bound`).

This module holds the entry points :func:`p3_upper_bound` (routes 1-4) and
:func:`certify_solution` (the least of all routes, attached to a solution as a
:class:`Certificate`), and re-exports the routes. The derivation and proof are in the
docs, ``docs/theory/letter-certificate.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.letter.certificate.boundary import (
    BoundaryBound,
    boundary_bound,
    frame_operator_bound,
)
from ipsac.letter.certificate.bounds import (
    envelope_end_bound,
    envelope_head_bound,
    flight_bound,
    frame_bound,
    sensing_rate_bound,
    toward_user_throughput,
)
from ipsac.letter.certificate.chain import ChainBound, chain_bound, head_one_bound, head_two_bound
from ipsac.letter.certificate.result import Certificate
from ipsac.letter.params import SystemParams
from ipsac.letter.plans import plan_solution, plan_terms, plan_throughput
from ipsac.letter.solution import Solution

__all__ = [
    "Certificate",
    "P3Bound",
    "BoundaryBound",
    "ChainBound",
    "sensing_rate_bound",
    "flight_bound",
    "toward_user_throughput",
    "frame_bound",
    "envelope_head_bound",
    "envelope_end_bound",
    "chain_bound",
    "head_one_bound",
    "head_two_bound",
    "frame_operator_bound",
    "boundary_bound",
    "p3_upper_bound",
    "certify_solution",
    "CERTIFY_ROUNDS",
    "CERTIFY_WORK",
]

Plan = tuple[NDArray[np.float64], NDArray[np.float64]]

#: Default work budgets of :func:`certify_solution`: rounds of the head/chain route,
#: and cells (state x sensing intervals, summed over rounds) of the boundary chain.
CERTIFY_ROUNDS = 7
CERTIFY_WORK = 200_000


@dataclass(frozen=True)
class P3Bound:
    """Outcome of :func:`p3_upper_bound` (throughputs in bit/Hz)."""

    upper: float
    method: str
    parts: dict[str, float]
    plan: Plan | None = None


def _plan_value(params: SystemParams, plan: Plan) -> float:
    """Exact throughput [bit/Hz] of a whole-horizon sensing plan (positions, starts)."""
    xs, ts = plan
    node, edge, first, last = plan_terms(
        params, xs[:, None], ts[:, None], params.x_start, params.x_end
    )
    return float(node.sum() + edge.sum() + first[0] + last[0])


def _head_incumbent(params: SystemParams, plan: Plan | None, k: int, reverse: bool) -> float:
    """Value of a plan's first ``k`` frames (last ``k``, time-reversed) with a free end."""
    L, tf = params.frames, params.frame_length
    if plan is None or k > L:
        return -np.inf
    xs, ts = plan
    if reverse:
        xs, ts = xs[::-1], params.duration - ts[::-1] - params.sensing_time
    x0 = params.x_end if reverse else params.x_start
    node, edge, first, _ = plan_terms(params, xs[:k, None], ts[:k, None], x0, x0)
    fin = toward_user_throughput(
        params, np.array([xs[k - 1]]), np.array([k * tf - ts[k - 1] - params.sensing_time])
    )
    return float(node.sum() + edge.sum() + first[0] + fin[0])


def _combine_heads(
    heads: dict[tuple[bool, int], float], L: int, c_hi: float, cands: dict[str, float]
) -> None:
    """Add the head + middle + tail routes (step 1) to ``cands``, in place."""
    for (r1, k1), h1 in heads.items():
        for (r2, k2), h2 in heads.items():
            if not r1 and r2 and k1 + k2 <= L:
                cands[f"head{k1}+middle+tail{k2}"] = h1 + (L - k1 - k2) * c_hi + h2
    if L == 1:
        cands["head1"] = min(heads[(False, 1)], heads[(True, 1)])


def _whole_chain(
    params: SystemParams, plan: Plan | None, tol: float, deadline: float, max_boxes: int
) -> ChainBound:
    """Step 4 over the whole horizon (``deadline`` is a safety stop only)."""
    inc = -np.inf if plan is None else _plan_value(params, plan)
    return chain_bound(
        params,
        params.frames,
        params.x_start,
        params.x_end,
        incumbent=inc,
        tol=tol,
        deadline=deadline,
        max_boxes=max_boxes,
    )


def _add_head_twos(
    params: SystemParams,
    heads: dict[tuple[bool, int], float],
    plan: Plan | None,
    tol: float,
    deadline: float,
    max_intervals: int,
) -> None:
    """``Head(2)`` from the start and (time-reversed) from the end into ``heads``."""
    xi, xf = params.x_start, params.x_end
    for rev, x0 in ((False, xi), (True, xf)):
        if rev and xi == xf:
            heads[(True, 2)] = heads[(False, 2)]
            continue
        heads[(rev, 2)] = head_two_bound(
            params,
            x0,
            incumbent=_head_incumbent(params, plan, 2, rev),
            tol=tol,
            deadline=deadline,
            max_intervals=max_intervals,
        )[1]


def p3_upper_bound(
    params: SystemParams,
    *,
    incumbent_plan: Plan | None = None,
    tol: float = 1e-7,
    deadline: float = math.inf,
    chain_frames: int = 3,
    max_boxes: int = 600,
    head_two_intervals: int = 1000,
    head_two: bool = True,
) -> P3Bound:
    """Rigorous upper bound on the optimal throughput of (P3), routes 1-4.

    The smallest of: ``L C*``; ``Head(K1, x_I) + (L - K1 - K2) C* + Head(K2, x_F)``
    for ``K1, K2 in {1, 2}``, ``K1 + K2 <= L`` (``Head(1)`` by :func:`head_one_bound`,
    ``Head(2)`` by :func:`head_two_bound` unless ``head_two`` is false);
    and, for ``L <= chain_frames``, the whole chain (:func:`chain_bound`). The work is
    capped by ``max_boxes`` and ``head_two_intervals``; ``deadline``
    (``time.perf_counter``) is a safety stop only.
    ``incumbent_plan`` (sensing positions and starts of a feasible plan) seeds the
    pruning with the value of its own frames. Proof: ``docs/theory/letter-certificate.md``.
    """
    L = params.frames
    xi, xf = params.x_start, params.x_end
    c_lo, c_hi = frame_bound(params)
    cands: dict[str, float] = {"frame": L * c_hi}
    plan = None
    heads: dict[tuple[bool, int], float] = {}
    for rev, x0 in ((False, xi), (True, xf)):
        heads[(rev, 1)] = (
            heads[(False, 1)] if rev and xi == xf else head_one_bound(params, x0, tol=0.1 * tol)[1]
        )
    _combine_heads(heads, L, c_hi, cands)
    if L <= chain_frames:
        cb = _whole_chain(params, incumbent_plan, tol, deadline, max_boxes)
        cands["chain"] = cb.upper
        plan = (cb.plan_x, cb.plan_t)
    if head_two and L >= 2 and min(cands.values()) > 0:
        _add_head_twos(params, heads, incumbent_plan, tol, deadline, head_two_intervals)
        _combine_heads(heads, L, c_hi, cands)
    # A valid bound is finite and not below a feasible plan; anything else would be a
    # numerical failure of one route, and is dropped (L C* always remains).
    floor = -np.inf
    if incumbent_plan is not None:
        floor = _plan_value(params, incumbent_plan)
        floor -= 1e-9 * abs(floor)
    cands = {k: v for k, v in cands.items() if math.isfinite(v) and v >= floor} or {
        "frame": L * c_hi
    }
    method = min(cands, key=cands.__getitem__)
    parts = dict(cands, frame_lower=c_lo, frame_upper=c_hi)
    return P3Bound(upper=cands[method], method=method, parts=parts, plan=plan)


def _gap_left(sol: Solution, b: P3Bound | None, gap_tol: float) -> bool:
    """Whether bound ``b`` (or no bound yet) leaves a relative gap above ``gap_tol``."""
    return b is None or b.upper - sol.throughput > gap_tol * abs(sol.throughput)


def _with_boundary(
    sol: Solution, b: P3Bound | None, gap_tol: float, work: int, deadline: float
) -> P3Bound | None:
    """``b`` tightened by :func:`boundary_bound` run with ``work`` cells at most.

    The boundary-state chain sees what the cut at the heads cannot (the parity of the
    two-frame cycle, long transients through the envelope caps).
    """
    bb = boundary_bound(
        sol.params, incumbent=sol.throughput, tol=gap_tol, deadline=deadline, max_work=work
    )
    floor_ = sol.throughput * (1 - 1e-9)
    if not (math.isfinite(bb.upper) and floor_ <= bb.upper):
        return b
    if b is None:
        return P3Bound(upper=bb.upper, method="boundary", parts={"boundary": bb.upper})
    if bb.upper < b.upper:
        return dataclasses.replace(
            b, upper=bb.upper, method="boundary", parts=dict(b.parts, boundary=bb.upper)
        )
    return b


def _merged(bound: P3Bound | None, b: P3Bound) -> P3Bound:
    """The better of ``bound`` and a new round's ``b``, with the parts of both."""
    if bound is None:
        return b
    if b.upper < bound.upper:
        return dataclasses.replace(b, parts=dict(bound.parts, **b.parts))
    if bound.plan is None and b.plan is not None:
        return dataclasses.replace(bound, plan=b.plan)
    return bound


def _bound_rounds(
    sol: Solution, gap_tol: float, rounds: int, work: int, deadline: float
) -> tuple[P3Bound, int]:
    """Rounds of :func:`p3_upper_bound` and :func:`boundary_bound` until the gap is met
    or the budgets (``rounds``, ``work`` cells) are spent; the best bound and the last
    round's ``Head(2)`` intervals."""
    params = sol.params
    plan = (sol.sensing_positions, sol.sensing_starts)
    # The chains stop at a fraction of the tolerance: the rest of the gap is the plan's.
    # Finer partitions (x1.5 intervals per round) while the gap is above the tolerance.
    bound: P3Bound | None = None
    n = 300
    long = params.frames > 3
    if long:
        # Long horizons: the boundary chain is the tight route; the head/middle/tail
        # route then runs one round, with Head(1) only, while the gap is above tolerance.
        bound = _with_boundary(sol, bound, gap_tol, work, deadline)
    tried_boundary = long
    for k in range(1 if long else rounds):
        if bound is not None and not _gap_left(sol, bound, gap_tol):
            break
        if k:
            n = int(1.5 * n)
        b = p3_upper_bound(
            params,
            incumbent_plan=plan,
            tol=0.5 * gap_tol,
            deadline=deadline,
            head_two_intervals=n,
            head_two=not long,
        )
        bound = _merged(bound, b)
        if not tried_boundary and params.frames >= 2 and _gap_left(sol, bound, gap_tol):
            tried_boundary = True
            bound = _with_boundary(sol, bound, gap_tol, work, deadline)
    assert bound is not None  # the loop ran at least once, or the boundary chain bounded
    return bound, n


def _refined(
    sol: Solution, bound: P3Bound, refine: Callable[..., tuple[Any, Any, float]] | None
) -> Solution:
    """The solution, or the bound's best whole-horizon plan polished by ``refine`` if better."""
    params = sol.params
    if refine is None or bound.plan is None or bound.plan[0].size != params.frames:
        return sol
    xs, ts = bound.plan
    v0 = plan_throughput(params, xs, ts, params.x_start, params.x_end)
    if not (np.isfinite(v0) and v0 > sol.throughput * (1 - 1e-3)):
        return sol
    rx, rt, value = refine(xs, ts)
    if value <= sol.throughput:
        return sol
    info = dict(sol.info, refined_from="certificate")
    return plan_solution(
        params, sol.scheme, rx, rt, start=params.x_start, end=params.x_end, info=info
    )


def certify_solution(
    sol: Solution,
    *,
    gap_tol: float = 1e-6,
    rounds: int = CERTIFY_ROUNDS,
    work: int = CERTIFY_WORK,
    deadline: float = math.inf,
    refine: Callable[..., tuple[Any, Any, float]] | None = None,
) -> Solution:
    """Attach a :class:`Certificate` to a feasible (P3) solution (a new ``Solution``).

    The bound is the least of :func:`p3_upper_bound` and :func:`boundary_bound` (the
    latter first when ``L > 3``; for ``2 <= L <= 3`` after a first round of the former,
    if that round is not within ``gap_tol``), each with the solution as incumbent, until
    ``(upper - rate) / rate <= gap_tol`` or the work budgets are spent (``rounds``
    rounds of the former, ``work`` cells of the latter, see its ``max_work``): counts
    of work, so the same inputs give the same certificate on any machine. ``deadline`` (``time.perf_counter``) is only a safety stop: if it is
    passed, the certificate is not ``converged`` and ``info["certificate_stop"]`` says
    ``"deadline"`` (else ``None``). For a whole-horizon chain the best plan the bound
    finds is polished by ``refine(xs, ts) -> (xs, ts, value)`` (given by
    :func:`ipsac.letter.schemes.optimal.optimal`) and replaces the solution if better.
    """
    params = sol.params
    t0 = time.perf_counter()
    bound, n = _bound_rounds(sol, gap_tol, rounds, work, deadline)
    stopped = time.perf_counter() > deadline
    best = _refined(sol, bound, refine)
    rate = best.average_rate
    ub = max(bound.upper / params.duration, rate)
    gap = (ub - rate) / abs(rate) if rate != 0 else (0.0 if ub == rate else math.inf)
    cert = Certificate(
        upper_bound=float(ub),
        rate=float(rate),
        gap=float(gap),
        tol=float(gap_tol),
        converged=bool(gap <= gap_tol and not stopped),
        seconds=time.perf_counter() - t0,
        method=bound.method,
    )
    info = dict(
        best.info,
        certificate_parts=dict(bound.parts),
        certificate_intervals=n,
        certificate_stop="deadline" if stopped else None,
    )
    return dataclasses.replace(best, certificate=cert, info=info)
