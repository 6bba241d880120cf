"""A rigorous upper bound on (P3), endpoints included, by branch and bound.

What is bounded
---------------
Every solution of (P3) is, without loss, a sensing plan ``z_l = (x_l, t_l)`` (hover
position and sensing start of frame ``l``) joined by optimal MRT flights
(:mod:`ipsac.letter.flight`), with throughput

``Phi = G(x_I, x_1, t_1) + sum_l tau0 R_s(x_l) + sum_l G(x_l, x_{l+1}, t_{l+1} - t_l - tau0)
+ G(x_L, x_F, T - t_L - tau0)``

where ``G(a, b, d)`` is the best MRT flight from ``a`` to ``b`` in time ``d``.

The bound (every step an inequality)
------------------------------------
1. **Cutting the horizon.** Split ``[0, T]`` at ``K1 T_f`` and ``T - K2 T_f``. The
   throughput of any feasible trajectory over the first ``K1`` frames is at most
   ``Head(K1, x_I)``, the optimum of the same chain with a free end at ``K1 T_f``
   (its last flight ends anywhere, so the best one flies toward the user:
   ``J(|x|, s)`` below). By time reversal (the constraints of (P3) are symmetric in
   time, frame ``l`` <-> ``L + 1 - l``), the last ``K2`` frames give at most
   ``Head(K2, x_F)``. Each middle frame, with free endpoints, gives at most ``C* =
   max_x C(x)``, ``C(x) = tau0 R_s(x) + J(|x|, T_f - tau0)`` (Lemma 2's frame:
   sensing at ``x`` at instant ``t`` earns ``tau0 R_s(x) + J(|x|, a) + J(|x|, b)``
   with ``a + b = T_f - tau0``, and ``J(r, .)`` is convex with ``J(r, 0) = 0``, hence
   superadditive). So ``Phi <= Head(K1, x_I) + (L - K1 - K2) C* + Head(K2, x_F)``
   for every ``K1 + K2 <= L``; for small ``L`` the whole chain is bounded at once.
   ``Head(1)`` and ``Head(2)`` use that a plan's value is convex in its sensing
   instants for fixed positions (each flight value ``G`` is convex in its duration),
   so the instants sit at vertices (frame ends, or full-speed arrival/departure):
   :func:`head_one_bound`, :func:`head_two_bound`. The least of all these is kept.

   Known slack: free-end heads ignore the parity of the (SP2) two-frame cycle in
   the middle (for odd ``L`` with ``x_I = x_F`` a frame is lost that the bound
   does not see: the 20 s frames of the figures), and transients longer than two
   frames (short frames) are cut after two frames. Step 5 removes both.
2. **Flights.** For every ``a`` in an interval ``A``, ``b`` in ``B`` and ``d <= d_max``,
   the optimal flight satisfies ``|x(s)| >= e(s) = max(alpha - V s, beta - V (d - s), 0)``
   with ``alpha = min_A |x|``, ``beta = min_B |x|`` (speed limit), and ``f`` decreases
   in ``|x|``, so ``G(a, b, d) <= Gub(alpha, beta, d) = ∫_0^d f(e(s)) ds``, which is
   nondecreasing in ``d`` (the integrand grows with ``d`` and ``f > 0``): evaluate it
   at ``d_max``. ``Gub`` equals :func:`ipsac.letter.flight.connection_throughput` when
   ``|alpha - beta| <= V d`` and ``J(max(alpha, beta), d)`` otherwise, with
   ``J(r, d) = ∫_0^d f(max(r - V s, 0)) ds``. A box pair whose positions are farther
   apart than ``V d_max`` (or with ``d_max < 0``) admits no flight: ``-inf``.
3. **Sensing rate.** ``R_s = log2(1 + gamma0 P_max M / (x^2 + H^2) * phi(u, rho))``
   (Proposition 1) with ``phi = 1`` if ``rho^2 >= u``, else
   ``(sqrt(u) rho + sqrt(1-rho^2) sqrt(1-u))^2``. Writing ``u = sin^2 a``,
   ``rho = cos b`` the second branch is ``sin^2(a + b)`` on ``a + b >= pi/2``, so
   ``phi`` is nonincreasing in ``u`` and nondecreasing in ``rho``. Over an interval
   of ``x``: ``x^2 + H^2`` and ``u`` (proportional to ``(x - D)^2 + H^2``) take
   their minima in closed form; ``Delta = s_c - s_r`` (difference of the direction
   sines) lies in ``[min s_c - max s_r, max s_c - min s_r]`` (each sine is
   monotone in the distance to its point); ``rho(Delta) = |(1/M) sum_m exp(j pi m
   Delta)|`` is ``pi (M-1)/2``-Lipschitz, so on ``[D1, D2]`` it is at most
   ``(rho(D1) + rho(D2))/2 + pi (M-1)/4 (D2 - D1)``, and at most 1.
4. **Branch and bound.** Each frame's ``(x, t)`` domain is cut into boxes. With the
   node bound (3) and the edge bounds (2), a max-plus forward and backward pass gives,
   for every box, an upper bound on every plan through it; the largest is an upper
   bound on the chain. A box whose bound is below a feasible chain's value (the
   incumbent) holds no optimum and is dropped; the others are halved (in ``x`` or
   in ``t``, whichever is wider in units of ``V t``) until the bracket is below the
   tolerance or the budget is spent. The incumbent is the best of the plans handed
   in and of the box centres chosen jointly by a Viterbi pass (exact values).
   ``C*`` is bounded the same way in one dimension.

5. **Boundary-state chain** (:func:`boundary_bound`, the tightest route when ``L >= 2``).
   Frames interact only through the positions ``p_l = x(l T_f)`` at their boundaries,
   so the optimum is exactly the max-plus chain ``F(x_I, p_1) + ... + F(p_{L-1}, x_F)``
   of the one-frame value ``F(p, p')`` (one frame from ``p`` to ``p'`` with one sensing
   hover; the same function for every frame). Its interval bound ``F_UB``
   (:func:`frame_operator_bound`) uses the vertex argument of step 1 for the sensing
   instant, ties the two flights' durations (their sum is ``T_f - tau0``; the sum of
   two flight bounds is convex in the split, so the split's ends suffice), and caps
   each sensing box by its own free-endpoint value ``tau0 R_s + J(|x|, T_f - tau0)``
   (step 1's superadditivity), which makes the periodic middle exact. Long horizons
   cost a few frames: ``V_{k+2m} <= V_k + 2 m g'`` with ``g' = max (V_k - V_{k-2})/2``
   (two-frame steps, so the parity of the (SP2) cycle is kept). State and sensing
   intervals through which no chain can beat the incumbent are dropped, the others
   halved.

6. **Envelope caps** (:func:`envelope_head_bound`, :func:`envelope_end_bound`). Interval
   states let a chain gain up to a box width at every frame boundary (the frame before
   and the frame after each take the interval's point nearest the user); over the
   dozens of full-speed transient frames of short frames that dominated the gap. The
   speed limit alone bounds a head without any interval: by the start of frame ``j``
   the UAV has hovered ``(j - 1) tau0`` and flown at most ``V (j - 1)(T_f - tau0)``,
   so during the frame's flight ``|x| >= R_j - V a`` (``a`` the flight time elapsed in
   the frame) and frame ``j`` earns at most ``J(R_j, T_f - tau0) + tau0 sup{R_s :
   |x| >= R_{j+1}}``; ending at ``|x| >= r`` after ``k`` frames adds the backward
   envelope ``|x| >= r - V (flight time left)``. The chain's powers are capped by
   these (``V*_{l+1} <= T V*_l <= T min(U_l, cap_l)``), and the two-frame induction is
   read off ``T^2`` of the capped vector itself (``T^2 W <= W + 2 g'`` for any upper
   bound ``W``), after exact powers long enough for every state's chain to cross the
   range.

Every bound is rounded up by a relative ``1e-12`` against floating-point error.

Layout
------
The argument above stays here, with the entry points (:class:`Certificate`,
:func:`p3_upper_bound`, :func:`certify_solution`); the code it argues is split by
step and re-exported here: steps 2-3 and ``C*`` (:func:`sensing_rate_bound`,
:func:`flight_bound`, :func:`frame_bound`) in :mod:`ipsac.letter.certificate.bounds`; steps
1 and 4 (:func:`chain_bound`, :func:`head_one_bound`, :func:`head_two_bound`) in
:mod:`ipsac.letter.certificate.chain`; step 5 (:func:`frame_operator_bound`,
:func:`boundary_bound`) in :mod:`ipsac.letter.certificate.boundary`; step 6's envelopes in
:mod:`ipsac.letter.certificate.bounds`.

What is left: the interval states' error is first order in their width, about
``2 f(0) w / V`` per boundary where the UAV must fly at full speed on both sides of
it (a millimetre-scale state width would be needed for ``1e-5`` through the few
frames where a short-frame transient turns into the periodic cycle); the envelope
removes it on the straight part of the transient only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

# Re-exported: the bounds live in the modules named in the Layout paragraph above
# (``_j``, ``_powers`` and ``_extend`` are imported by the tests).
from ipsac.letter.certificate.boundary import (
    _powers,  # noqa: F401
    boundary_bound,
    frame_operator_bound,
)
from ipsac.letter.certificate.bounds import (
    _j,
    envelope_end_bound,
    envelope_head_bound,
    flight_bound,
    frame_bound,
    sensing_rate_bound,
)
from ipsac.letter.certificate.chain import ChainBound, chain_bound, head_one_bound, head_two_bound  # noqa: F401
from ipsac.letter.certificate.result import Certificate
from ipsac.letter.params import SystemParams

# Re-exported for the tests (explicit ``as`` form).
from ipsac.letter.certificate.boundary import BoundaryBound as BoundaryBound
from ipsac.letter.certificate.boundary import _extend as _extend

__all__ = [
    "Certificate",
    "sensing_rate_bound",
    "flight_bound",
    "frame_bound",
    "envelope_head_bound",
    "envelope_end_bound",
    "chain_bound",
    "head_one_bound",
    "head_two_bound",
    "frame_operator_bound",
    "boundary_bound",
    "p3_upper_bound",
]


@dataclass(frozen=True)
class P3Bound:
    """Outcome of :func:`p3_upper_bound` (throughputs in bit/Hz)."""

    upper: float
    method: str
    parts: dict[str, float]
    plan: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None


def p3_upper_bound(
    params: SystemParams,
    *,
    incumbent_plan: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    tol: float = 1e-7,
    deadline: float = math.inf,
    chain_frames: int = 3,
    max_boxes: int = 600,
    head_two_intervals: int = 1000,
) -> P3Bound:
    """Rigorous upper bound on the optimal throughput of (P3) (module docstring).

    The smallest of: ``L C*``; ``Head(K1, x_I) + (L - K1 - K2) C* + Head(K2, x_F)``
    for ``K1, K2 in {1, 2}``, ``K1 + K2 <= L`` (``Head(1)`` by :func:`head_one_bound`,
    ``Head(2)`` by :func:`head_two_bound` while time is left before ``deadline``);
    and, for ``L <= chain_frames``, the whole chain (:func:`chain_bound`).
    ``incumbent_plan`` (sensing positions and starts of a feasible plan) seeds the
    pruning with the value of its own frames.
    """
    from ipsac.letter.plans import plan_terms  # lower layer; no cycle

    L, tf = params.frames, params.frame_length
    xi, xf = params.x_start, params.x_end

    def head_incumbent(k: int, reverse: bool) -> float:
        if incumbent_plan is None or k > L:
            return -np.inf
        xs, ts = incumbent_plan
        if reverse:
            xs, ts = xs[::-1], params.duration - ts[::-1] - params.sensing_time
        x0 = xf if reverse else xi
        node, edge, first, _ = plan_terms(params, xs[:k, None], ts[:k, None], x0, x0)
        fin = _j(
            params, np.array([xs[k - 1]]), np.array([k * tf - ts[k - 1] - params.sensing_time])
        )
        return float(node.sum() + edge.sum() + first[0] + fin[0])

    c_lo, c_hi = frame_bound(params)
    cands: dict[str, float] = {"frame": L * c_hi}
    plan = None
    heads: dict[tuple[bool, int], float] = {}
    for rev, x0 in ((False, xi), (True, xf)):
        heads[(rev, 1)] = (
            heads[(False, 1)] if rev and xi == xf else head_one_bound(params, x0, tol=0.1 * tol)[1]
        )

    def combine() -> None:
        for (r1, k1), h1 in heads.items():
            for (r2, k2), h2 in heads.items():
                if not r1 and r2 and k1 + k2 <= L:
                    cands[f"head{k1}+middle+tail{k2}"] = h1 + (L - k1 - k2) * c_hi + h2
        if L == 1:
            cands["head1"] = min(heads[(False, 1)], heads[(True, 1)])

    combine()
    if L <= chain_frames:
        inc = -np.inf
        if incumbent_plan is not None:
            xs, ts = incumbent_plan
            node, edge, first, last = plan_terms(params, xs[:, None], ts[:, None], xi, xf)
            inc = float(node.sum() + edge.sum() + first[0] + last[0])
        left = deadline - time.perf_counter()
        cb = chain_bound(
            params,
            L,
            xi,
            xf,
            incumbent=inc,
            tol=tol,
            deadline=time.perf_counter() + 0.5 * left if math.isfinite(left) else deadline,
            max_boxes=max_boxes,
        )
        cands["chain"] = cb.upper
        plan = (cb.plan_x, cb.plan_t)
    if L >= 2 and min(cands.values()) > 0:
        for rev, x0 in ((False, xi), (True, xf)):
            if rev and xi == xf:
                heads[(True, 2)] = heads[(False, 2)]
                continue
            left = deadline - time.perf_counter()
            if left <= 0:
                break
            dl = time.perf_counter() + (0.5 * left if not rev else left)
            heads[(rev, 2)] = head_two_bound(
                params,
                x0,
                incumbent=head_incumbent(2, rev),
                tol=tol,
                deadline=dl,
                max_intervals=head_two_intervals,
            )[1]
        combine()
    # A valid bound is finite and not below a feasible plan; anything else would be a
    # numerical failure of one route, and is dropped (L C* always remains).
    floor = -np.inf
    if incumbent_plan is not None:
        xs, ts = incumbent_plan
        node, edge, first, last = plan_terms(params, xs[:, None], ts[:, None], xi, xf)
        floor = float(node.sum() + edge.sum() + first[0] + last[0])
        floor -= 1e-9 * abs(floor)
    cands = {k: v for k, v in cands.items() if math.isfinite(v) and v >= floor} or {
        "frame": L * c_hi
    }
    method = min(cands, key=cands.get)
    parts = dict(cands, frame_lower=c_lo, frame_upper=c_hi)
    return P3Bound(upper=cands[method], method=method, parts=parts, plan=plan)


def certify_solution(
    sol: Solution,
    *,
    gap_tol: float = 1e-6,
    deadline: float = math.inf,
    refine: Any = None,
) -> Solution:  # noqa: F821
    """Attach a :class:`Certificate` to a feasible (P3) solution (a new ``Solution``).

    The bound is the least of :func:`p3_upper_bound` and :func:`boundary_bound` (the
    latter first, with all the time, when ``L > 3``; for ``2 <= L <= 3`` after a first
    round of the former, with 80% of the time left, if that round is not within
    ``gap_tol``), each with the solution as incumbent, until ``(upper - rate) / rate <= gap_tol`` or ``deadline``
    (``time.perf_counter``). For a whole-horizon chain the best plan the bound finds
    is polished by ``refine(xs, ts) -> (xs, ts, value)`` (given by
    :func:`ipsac.letter.schemes.optimal.optimal`) and replaces the solution if better.
    """
    import dataclasses

    from ipsac.letter.plans import plan_solution, plan_throughput

    params = sol.params
    t0 = time.perf_counter()
    plan = (sol.sensing_positions, sol.sensing_starts)
    # The chains stop at a fraction of the tolerance: the rest of the gap is the plan's.
    # Finer partitions (x1.5 intervals per round) while the gap is above the tolerance
    # and the deadline allows another round (each round costs about 2.7x the last).
    bound, n, last = None, 300, 0.0
    tried_boundary = False

    def gap_left(b) -> bool:
        return b is None or b.upper - sol.throughput > gap_tol * abs(sol.throughput)

    def run_boundary(b, share: float):
        # The boundary-state chain sees what the cut at the heads cannot (the parity of
        # the two-frame cycle, long transients through the envelope caps).
        left = deadline - time.perf_counter()
        if left <= 0:
            return b
        bb = boundary_bound(
            params,
            incumbent=sol.throughput,
            tol=gap_tol,
            deadline=time.perf_counter() + share * left if math.isfinite(left) else deadline,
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

    if params.frames > 3:
        # Long horizons: the boundary chain is the tight route; it gets all of the time
        # (the head/middle/tail route still runs after it while its gap is above tolerance).
        tried_boundary = True
        bound = run_boundary(bound, 1.0)
    while gap_left(bound):
        t_round = time.perf_counter()
        b = p3_upper_bound(
            params, incumbent_plan=plan, tol=0.5 * gap_tol, deadline=deadline, head_two_intervals=n
        )
        if bound is None or b.upper < bound.upper:
            bound = (
                dataclasses.replace(b, parts=dict(bound.parts, **b.parts))
                if bound is not None
                else b
            )
        elif bound.plan is None and b.plan is not None:
            bound = dataclasses.replace(bound, plan=b.plan)
        if not tried_boundary and params.frames >= 2 and gap_left(bound):
            tried_boundary = True
            bound = run_boundary(bound, 0.8)
        last = time.perf_counter() - t_round
        if not gap_left(bound) or time.perf_counter() + 3.0 * last > deadline:
            break
        n = int(1.5 * n)
    best = sol
    if refine is not None and bound.plan is not None and bound.plan[0].size == params.frames:
        xs, ts = bound.plan
        v0 = plan_throughput(params, xs, ts, params.x_start, params.x_end)
        if np.isfinite(v0) and v0 > sol.throughput * (1 - 1e-3):
            rx, rt, value = refine(xs, ts)
            if value > sol.throughput:
                info = dict(sol.info, refined_from="certificate")
                best = plan_solution(
                    params, sol.scheme, rx, rt, start=params.x_start, end=params.x_end, info=info
                )
    rate = best.average_rate
    ub = max(bound.upper / params.duration, rate)
    gap = (ub - rate) / abs(rate) if rate != 0 else (0.0 if ub == rate else math.inf)
    cert = Certificate(
        upper_bound=float(ub),
        rate=float(rate),
        gap=float(gap),
        tol=float(gap_tol),
        converged=bool(gap <= gap_tol),
        seconds=time.perf_counter() - t0,
        method=bound.method,
    )
    info = dict(best.info, certificate_parts=dict(bound.parts), certificate_intervals=n)
    return dataclasses.replace(best, certificate=cert, info=info)
