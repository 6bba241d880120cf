"""The letter's closed-form schemes: the upper bound (SP2), Proposed (P3) and the benchmarks.

Each builds a sensing plan (:mod:`ipsac.letter.plans`) and turns it into a
:class:`~ipsac.letter.solution.Solution`.
"""

from __future__ import annotations

import math

import numpy as np

from ipsac.core.errors import InfeasibleError
from ipsac.letter.params import SystemParams
from ipsac.letter.plans import (
    plan_solution,
    proposed_plan_toward,
    require_sensing_region,
    sensing_location,
)
from ipsac.letter.solution import Solution

__all__ = ["upper_bound", "proposed", "benchmark"]


def upper_bound(params: SystemParams) -> Solution:
    """Upper bound of (P1): the optimum of (SP2), which ignores (P1d) (Lemmas 2-3).

    Frame 1 hovers ``tau0`` at ``x_r*`` sensing, then flies toward the user at
    ``V_max`` (hovering over it if reached); frame 2 is frame 1 reversed in time
    (Lemma 2), and so on. The rate is ``C(x_r*) / T_f``, an upper bound on every
    feasible (P1) solution: no frame can beat its best free-endpoint frame.
    """
    loc = sensing_location(params)
    L, tf, tau0 = params.frames, params.frame_length, params.sensing_time
    l = np.arange(1, L + 1)
    # Odd frames sense at their start, even frames at their end (time reversal).
    ts = np.where(l % 2 == 1, (l - 1) * tf, l * tf - tau0)
    xs = np.full(L, loc["x_r"])
    end = loc["x_r"] if L % 2 == 0 else math.copysign(loc["turn"], loc["x_r"])
    sol = plan_solution(
        params,
        "upper-bound",
        xs,
        ts,
        start=loc["x_r"],
        end=end,
        free_endpoints=True,
        info=dict(loc),
    )
    return sol


def proposed(params: SystemParams) -> Solution:
    """The Proposed location-constrained design for (P3) (Section III-C), made explicit.

    The paper's construction, stated precisely:

    1. ``x_r*`` is the sensing location of the upper bound (Lemma 2, eq. (9)).
    2. In frame ``l`` at instant ``t``, the positions the UAV can sense from while
       (P1d) stays satisfiable form the interval
       ``I_l(t) = [x_I ± V a] ∩ [x_F ± V b] ∩ S``, with ``a = t - (l-1) tau0`` the flight
       time since the start, ``b = T - t - (L-l+1) tau0`` the flight time left, and
       ``S`` the sensing-feasible interval. The UAV senses at the point of ``I_l(t)``
       nearest ``x_r*``: while ``x_r*`` is out of reach this is the UAV flying at
       ``V_max`` toward it ("tend to fly at its maximum speed toward x_r*"), then
       ``x_r*`` itself, and, near the end, the return at ``V_max`` to ``x_F``. When
       ``x_r*`` cannot be reached and left in time, this turns back halfway (the last
       sentence of Section III-C, whose inequality is reversed in the paper).
    3. Sensing instants follow Lemma 3 (its second condition): each frame's is chosen by a search over its
       start, its end (``t_l = l T_f - tau0``; the paper's "t_l = l T_f" means the
       interval ends there), the instants at which ``x_r*`` becomes reachable or
       must be left, and the instant at which the reach from ``x_I`` meets the reach
       to ``x_F`` (the turn back), by a Viterbi pass over the frames. Lemma 3's first
       condition joins the candidates: every local maximum ``x_s`` of ``R_s``
       (``g'(x) = 0``, :func:`rate_stationary_points`), sensed at the instants at
       which it becomes reachable or must be left (the point of ``I_l(t)`` nearest
       ``x_s`` then), so that a UAV passing ``x_s`` on its way senses there.
    4. Between sensing hovers the UAV flies the optimal MRT path (the hover-fly-hover
       sub-trajectories of eq. (8)).

    The plan is feasible whenever (P3) is: consecutive points of ``I_l`` move by at
    most ``V`` times the flight time between them, because each bound of the
    interval does. If (P3) is infeasible, :class:`InfeasibleError` says why.
    """
    loc = sensing_location(params)
    xs, ts = proposed_plan_toward(params, loc["x_r"])
    return plan_solution(
        params, "proposed", xs, ts, start=params.x_start, end=params.x_end, info={"x_r": loc["x_r"]}
    )


def benchmark(params: SystemParams, *, time_division: bool) -> Solution:
    """The two benchmarks of Section IV.

    In every frame the UAV hovers over the target (``x = D``) sensing for ``tau0`` at
    the frame's start, flies toward the user at ``V_max`` for half the remaining time
    ``(T_f - tau0)/2`` (hovering over the user if it gets there) and back to ``D`` by
    the frame's end. "Optimal precoder only" (``time_division=False``) uses
    Proposition 1's precoder while sensing; "Time division" beams all power to the
    target then and sends the user no data.

    If ``x_I != D``, the first sensing starts when the UAV reaches ``D`` at ``V_max``;
    if ``x_F != D``, the last frame's flight ends at ``x_F``. Raises
    :class:`InfeasibleError` if that is not possible within a frame.
    """
    require_sensing_region(params)
    L, tf, tau0, v = params.frames, params.frame_length, params.sensing_time, params.max_speed
    d = params.target_distance
    ts = (np.arange(L) * tf).astype(float)
    ts[0] = abs(params.x_start - d) / v
    if ts[0] > tf - tau0 + 1e-12 * tf:
        raise InfeasibleError(
            f"benchmarks: start = {params.x_start:g} m is too far from the target "
            f"D = {d:g} m to begin sensing over it within the first frame"
        )
    if abs(params.x_end - d) > v * (params.duration - ts[-1] - tau0) * (1 + 1e-12):
        raise InfeasibleError(
            f"benchmarks: end = {params.x_end:g} m cannot be reached from the "
            f"target D = {d:g} m after the last frame's sensing"
        )
    name = "time-division" if time_division else "precoder-only"
    return plan_solution(
        params,
        name,
        np.full(L, d),
        ts,
        start=params.x_start,
        end=params.x_end,
        data=not time_division,
    )
