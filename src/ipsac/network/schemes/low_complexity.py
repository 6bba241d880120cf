"""The journal's low-complexity design (Section IV): one frame, shuttled.

Meng et al., IEEE TWC 2023, Section IV; the model is described in ``docs/network.md``.
Without ``q[1] = q_I``, ``q[N] = q_F`` (problem J-44) some optimal trajectory repeats
one frame, time-reversed in every other frame (Lemma 3), so one frame is all that
needs optimizing. The design:

1. **One frame** of ``N_L`` slots without endpoints (J-44) is optimized by Algorithm 1
   (:func:`ipsac.network.schemes.penalty_sca.penalty_sca` with ``frames=1``,
   ``endpoints=False``), started from hovering at the best static position of the
   fly-hover-fly benchmark's criterion (J-48) (:func:`~ipsac.network.schemes.benchmarks.hover_frame_value`
   on a grid over the positions that can sense every target). Its path is ``P[0..N_L-1]``.
   Where no position senses every target (a large ``Gamma``), the start is instead a
   tour over the targets within the frame (:func:`tour_frame`), if its exact
   scheduling is feasible.
2. **The shuttle**: the ``2 N_L``-periodic sequence ``P, reversed P, P, ...``
   (consecutive positions never move more than ``V_max dt``; at each turn the UAV
   stays put for one slot).
3. **Transit legs and frame alignment** (the paper leaves them open). The shuttle is
   *aligned with the frames*: every frame that lies wholly on the shuttle is exactly
   ``P`` or reversed ``P``, i.e. the one-frame optimum. Of the two phases that do this
   (frame 1 forward or reversed), each gives an **earliest join slot** ``n_j`` (the
   first slot whose shuttle position the UAV can reach from ``q_I`` at ``V_max``) and a
   **latest leave slot** ``n_x`` (the last slot from which ``q_F`` can still be reached at
   ``V_max`` by slot N). The UAV flies straight at ``V_max`` from ``q_I`` toward the join
   position, waits there if early, follows the shuttle from ``n_j`` to ``n_x``, flies
   straight at ``V_max`` to ``q_F`` and stays there. The transit slots thus *borrow from
   the first and the last frame*: those frames hold part of a transit leg and part of
   the shuttle, and the exact scheduling still senses every target once in them
   (step 4 reports a frame where that is impossible). The join is the paper's "nearer
   end of the path" when the phase puts an end there first; in general it is the
   earliest reachable shuttle point, which keeps the most slots on the shuttle.
   ``alignment="immediate"`` instead starts the shuttle at the nearer end the moment
   the UAV arrives there (the literal reading; frames are then cut out of the
   shuttle at an arbitrary phase).
4. **Re-scheduling**: the scheduling of the whole trajectory is re-optimized exactly
   (:class:`~ipsac.network.schemes.frame_cache.FrameScheduler`: each distinct frame, or
   its reversal, solved once over all phases); of the candidate phases the best
   feasible one is returned. If neither is feasible (a frame cut by a transit leg
   that cannot sense some target), the other phases are tried as a fallback:
   screened by "every target within range somewhere in every frame", best summed
   communication rate first, at most four exact schedules (``info["candidates"]``
   marks them ``fallback``).

Every move is at most ``V_max dt``, ``q[1] = q_I`` and ``q[N] = q_F``.

**Budgets.** Algorithm 1 on the one frame costs about ``(N_L K J)^2`` bytes (its QP's
construction) and time that grows with ``N_L K J``. Where that exceeds ``frame_budget``
variables or ``memory_budget`` bytes (T = 320 s, K = J = 8, slot 0.05 s: 25,600
variables), step 1 runs in slots of ``c dt`` for the smallest divisor ``c`` of ``N_L`` that
fits (:func:`frame_coarsening`); its path, each move then split into ``c`` equal moves
(:func:`refine_path`), is the one-frame path of steps 2-4, which schedule it in slots of
``dt`` exactly as before. ``info["frame_coarsening"]`` reports ``c`` (1: not coarsened).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.scenario import Scenario
from ipsac.network.schemes.frame_cache import FrameScheduler
from ipsac.network.schemes.penalty_sca_loop import PenaltySCAOptions, penalty_sca
from ipsac.network.schemes.penalty_sca_trajectory import tour_trajectory
from ipsac.network.trajectory import project_trajectory

__all__ = [
    "Shuttle",
    "hover_start",
    "shuttle_trajectory",
    "solve_low_complexity",
    "tour_frame",
    "FRAME_BUDGET",
    "frame_problem_bytes",
    "frame_coarsening",
    "refine_path",
]

_ALIGNMENTS = ("frames", "immediate")
_FALLBACK_PHASES = 4  # exact schedules tried when the chosen phases are infeasible


def hover_start(sc: Scenario, grid: int = 61, memory_budget: float = 2e9) -> NDArray[np.float64]:
    """Best static position by the fly-hover-fly criterion (J-48), shape (2,) [m].

    A ``grid x grid`` search over the box of positions within sensing range of
    every target (:func:`~ipsac.network.schemes.benchmarks.hover_frame_value`, scored
    in chunks of at most ``memory_budget`` bytes by
    :func:`~ipsac.network.schemes.benchmarks.grid_top`).

    Raises
    ------
    InfeasibleError
        If no position can sense every target.
    ParameterError
        ``memory_budget`` below one position's score.
    """
    from ipsac.network.schemes.benchmarks import grid_top, hover_frame_value

    r = sc.sensing_radius
    finite = np.isfinite(r)
    pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy, sc.end_xy])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if np.any(finite):
        lo = np.maximum(lo, np.max(sc.target_xy[finite] - r[finite, None], axis=0))
        hi = np.minimum(hi, np.min(sc.target_xy[finite] + r[finite, None], axis=0))
    if np.any(lo > hi):
        raise InfeasibleError(
            "low-complexity: no position can sense every target (their sensing "
            "discs do not intersect), so no hovering frame starts the one-frame design"
        )
    best, _ = grid_top(sc, lambda p: hover_frame_value(sc, p), lo, hi, grid, 1, memory_budget)
    if best.shape[0] == 0:
        raise InfeasibleError(
            "low-complexity: no position can sense every target and meet the QoS "
            "while hovering, so no hovering frame starts the one-frame design"
        )
    return best[0]


def tour_frame(sc: Scenario) -> NDArray[np.float64]:
    """One frame that tours the targets, shape (N_L, 2) [m]: the fallback start.

    :func:`~ipsac.network.schemes.penalty_sca.tour_trajectory` of a one-frame scenario
    that starts and ends over the westmost target.

    Raises
    ------
    InfeasibleError
        If that frame has no exact schedule (some target missed, or the QoS out of reach).
    """
    from ipsac.network.schedule import schedule

    west = tuple(sc.target_xy[int(np.argmin(sc.target_xy[:, 0]))])
    one = sc.replace(duration=sc.frame_length, start=west, end=west)
    path = tour_trajectory(one)
    try:
        schedule(one, path)
    except InfeasibleError as exc:
        raise InfeasibleError(
            "low-complexity: no position can sense every target, and a frame "
            f"touring the targets has no schedule ({exc})"
        ) from exc
    return path


#: Default work budget of the one-frame problem: Algorithm 1's association variables ``N_L K J``.
FRAME_BUDGET = 5120


def frame_problem_bytes(slots: int, users: int, targets: int) -> float:
    """Peak bytes of Algorithm 1 on a one-frame problem of ``slots`` slots (upper estimate).

    Its association QP (cvxpy, :mod:`~ipsac.network.schemes.penalty_sca_qp`) holds
    about 32 bytes per pair of its ``n = slots K J`` variables while it is built; the
    estimate is ``40 n^2`` bytes plus 64 MB.
    """
    n = float(slots) * users * targets
    return 40.0 * n * n + 64e6


def frame_coarsening(
    sc: Scenario, frame_budget: int = FRAME_BUDGET, memory_budget: float = 2e9
) -> int:
    """Smallest factor ``c`` (a divisor of ``N_L``) whose one-frame problem of ``N_L / c``
    slots of ``c dt`` fits both budgets: ``(N_L / c) K J <= frame_budget`` variables and
    :func:`frame_problem_bytes` ``<= memory_budget``. ``N_L / c >= J`` (a slot per target).

    Raises
    ------
    ParameterError
        If even ``N_L / c = J`` (or the fewest slots ``c`` can give) exceeds a budget.
    """
    nl, k, j = sc.slots_per_frame, sc.num_users, sc.num_targets
    fewest = nl
    for c in range(1, nl + 1):
        if nl % c or nl // c < j:
            continue
        m = nl // c
        fewest = m
        if m * k * j <= frame_budget and frame_problem_bytes(m, k, j) <= memory_budget:
            return c
    raise ParameterError(
        f"frame_budget/memory_budget: the coarsest one-frame problem ({fewest} slots, {fewest * k * j} "
        f"variables, about {frame_problem_bytes(fewest, k, j):.3g} bytes) exceeds frame_budget = "
        f"{frame_budget} or memory_budget = {memory_budget:.3g}; raise them, or use fewer users or targets"
    )


def refine_path(coarse: ArrayLike, factor: int) -> NDArray[np.float64]:
    """A path of ``M`` positions in slots of ``factor dt`` as ``factor M`` slots of ``dt``.

    Coarse position ``i`` is slot ``i factor``, the moves between are straight and
    equal (each at most ``V_max dt`` when the coarse moves are at most ``V_max factor dt``),
    and the last position is held for ``factor - 1`` slots. Shape (factor M, 2) [m].
    """
    coarse = np.asarray(coarse, dtype=float)
    m = coarse.shape[0]
    i, r = np.divmod(np.arange(m * factor), factor)
    frac = np.where(i == m - 1, 0.0, r / factor)
    return coarse[i] + (coarse[np.minimum(i + 1, m - 1)] - coarse[i]) * frac[:, None]


def _moves(dist: float, step: float) -> int:
    """Moves of at most ``step`` needed to cover ``dist`` (a 1e-12 relative slack)."""
    return int(math.ceil(dist / step * (1.0 - 1e-12))) if dist > 0 else 0


def _leg(
    a: NDArray[np.float64], b: NDArray[np.float64], slots: int, step: float
) -> NDArray[np.float64]:
    """``slots`` positions from ``a`` (excluded) toward ``b`` at ``step`` per slot, then at ``b``."""
    d = float(np.hypot(*(b - a)))
    if slots <= 0:
        return np.zeros((0, 2))
    s = np.minimum(step * np.arange(1, slots + 1), d)
    return a + (b - a) * (s / d)[:, None] if d > 0 else np.repeat(a[None], slots, axis=0)


@dataclass(frozen=True)
class Shuttle:
    """A full trajectory built on a one-frame path (:func:`shuttle_trajectory`).

    Attributes
    ----------
    q : ndarray, shape (N, 2)
        Positions [m].
    phase : int
        Shuttle phase (slot ``n`` is at index ``(n - phase) mod 2 N_L`` of ``P, reversed P``).
    join, leave : int
        First and last slot (0-based) on the shuttle.
    """

    q: NDArray[np.float64]
    phase: int
    join: int
    leave: int


def shuttle_trajectory(sc: Scenario, path: ArrayLike, phase: int) -> Shuttle:
    """The full trajectory for a one-frame ``path`` and a shuttle ``phase``.

    Parameters
    ----------
    sc : Scenario
    path : array_like, shape (N_L, 2)
        The one-frame path ``P`` [m] (moves of at most ``V_max dt``).
    phase : int
        Slot ``n`` of the trajectory is at shuttle index ``(n - phase) mod 2 N_L`` of
        ``P, reversed P``; ``0`` and ``N_L`` align the shuttle with the frames.

    Returns
    -------
    Shuttle

    Raises
    ------
    InfeasibleError
        If ``q_I -> shuttle -> q_F`` does not fit in ``T``.
    """
    p = np.asarray(path, dtype=float)
    nl, n, step = sc.slots_per_frame, sc.num_slots, sc.step
    cycle = np.vstack([p, p[::-1]])
    idx = (np.arange(n) - int(phase)) % (2 * nl)
    g = cycle[idx]  # (N, 2)
    slots = np.arange(n)
    d_in = np.linalg.norm(g - sc.start_xy, axis=1)
    d_out = np.linalg.norm(g - sc.end_xy, axis=1)
    reach_in = np.ceil(d_in / step * (1.0 - 1e-12)) <= slots
    reach_out = np.ceil(d_out / step * (1.0 - 1e-12)) <= n - 1 - slots
    if not reach_in.any() or not reach_out.any():
        raise InfeasibleError(
            "low-complexity: the one-frame path cannot be reached from start and left "
            "for end in time (raise duration, or use another scheme)"
        )
    join = int(np.argmax(reach_in))
    leave = int(n - 1 - np.argmax(reach_out[::-1]))
    if leave < join:
        raise InfeasibleError(
            "low-complexity: the one-frame path cannot be reached from start and left "
            "for end in time (raise duration, or use another scheme)"
        )
    q = np.empty((n, 2))
    q[0] = sc.start_xy
    q[1 : join + 1] = _leg(sc.start_xy, g[join], join, step)
    q[join : leave + 1] = g[join : leave + 1]
    q[leave + 1 :] = _leg(g[leave], sc.end_xy, n - 1 - leave, step)
    q[-1] = sc.end_xy
    return Shuttle(q=q, phase=int(phase), join=join, leave=leave)


def _screened_phases(sc: Scenario, path: NDArray[np.float64], exclude: list[int]) -> list[int]:
    """Shuttle phases whose trajectory fits and senses every target somewhere in every
    frame, by decreasing sum over slots of the best user's ``R^C`` (cheap proxies)."""
    from ipsac.network import model

    nl = sc.slots_per_frame
    scored: list[tuple[float, int]] = []
    for phase in range(2 * nl):
        if phase in exclude:
            continue
        try:
            q = shuttle_trajectory(sc, path, phase).q
        except InfeasibleError:
            continue
        feas = model.sensing_feasible(sc, q).reshape(sc.num_frames, nl, -1).any(axis=1)
        if feas.all():
            scored.append((float(model.comm_rate(sc, q).max(axis=1).sum()), phase))
    return [phase for _, phase in sorted(scored, reverse=True)]


def solve_low_complexity(
    sc: Scenario,
    *,
    alignment: str = "frames",
    eta0: float | None = None,
    shrink: float = 0.3,
    xi: float = 1e-3,
    eps1: float = 1e-3,
    max_inner: int = 10,
    max_sweeps: int = 80,
    solver: str = "CLARABEL",
    grid: int = 61,
    frame_budget: int = FRAME_BUDGET,
    memory_budget: float = 2e9,
) -> Any:
    """Scheme ``"low-complexity"``: the one-frame design of Section IV (module docstring).

    Parameters
    ----------
    sc : Scenario
    alignment : {"frames", "immediate"}
        How the shuttle lines up with the frames (module docstring, step 3).
    eta0, shrink, xi, eps1, max_inner, max_sweeps, solver
        Algorithm 1's settings for the one-frame problem
        (:class:`~ipsac.network.schemes.penalty_sca.PenaltySCAOptions`).
    grid : int
        Grid points per axis of the hovering start of the one-frame problem (>= 3).
    frame_budget : int
        Most association variables ``N_L K J`` of the one-frame problem (work budget).
    memory_budget : float
        Bytes the one-frame problem (:func:`frame_problem_bytes`) and the grid's
        scoring may hold. Over either budget the one-frame problem is solved in slots of
        ``c dt`` (:func:`frame_coarsening`), its path refined to slots of ``dt``
        (:func:`refine_path`) and then scheduled exactly as usual; ``info["frame_coarsening"]``
        is ``c``, ``info["frame_slot"]`` the slot it used [s].

    Returns
    -------
    NetworkSolution
        ``info``: ``frame_rate`` (the one-frame path's exact rate, the value of
        (J-44) it reaches), ``frame_bound_rate`` (Algorithm 1's Lemma 2 objective),
        ``phase``, ``join``, ``leave`` (0-based slots), ``transit_slots``,
        ``frame_coarsening``, ``frame_slot``, ``frames_scheduled`` and ``frames_reused``
        (frames, or their reversals, shared by the phases are scheduled once),
        ``candidates`` (every phase tried), Algorithm 1's ``iterations``,
        ``converged``, ``stopped``, ``failures``, ``failed_steps`` (a failed convex
        subproblem of the one-frame problem never aborts the design: see
        :mod:`~ipsac.network.schemes.penalty_sca`, "Statuses"), ``solver_calls``,
        ``solver_seconds``, ``seconds_per_call``.

    Raises
    ------
    ParameterError
        A bad option, or budgets that not even the coarsest one-frame problem fits.
    InfeasibleError
        If no position can sense every target and a frame touring them has no
        schedule, the path cannot be reached and left in time, or no phase gives a
        feasible schedule.
    """
    if alignment not in _ALIGNMENTS:
        raise ParameterError(
            f"alignment: got {alignment!r}; must be one of {', '.join(_ALIGNMENTS)}"
        )
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 3:
        raise ParameterError(f"grid: got {grid!r}; must be an integer >= 3")
    if isinstance(frame_budget, bool) or not isinstance(frame_budget, int) or frame_budget < 1:
        raise ParameterError(f"frame_budget: got {frame_budget!r}; must be an integer >= 1")
    if (
        isinstance(memory_budget, bool)
        or not isinstance(memory_budget, (int, float))
        or not memory_budget > 0
    ):
        raise ParameterError(
            f"memory_budget: got {memory_budget!r}; must be a positive number of bytes"
        )
    start = time.perf_counter()
    nl = sc.slots_per_frame
    factor = frame_coarsening(sc, frame_budget, memory_budget)
    coarse = sc if factor == 1 else sc.replace(slot=sc.frame_length / (nl // factor), end=sc.start)
    opts = PenaltySCAOptions(
        init="straight-flight",
        eta0=eta0,
        shrink=shrink,
        xi=xi,
        eps1=eps1,
        max_inner=max_inner,
        max_sweeps=max_sweeps,
        solver=solver,
        endpoints=False,
        backend="cvxpy",  # its rates as before; the direct route moves them (issue 21)
    )
    try:
        p0 = hover_start(sc, grid, memory_budget)
        q0, start_kind = np.repeat(p0[None], nl // factor, axis=0), "hover"
    except InfeasibleError:
        p0, q0, start_kind = None, tour_frame(coarse), "tour"
    res = penalty_sca(coarse, q0, frames=1, options=opts)
    path = res.q if factor == 1 else refine_path(res.q, factor)
    # The one-frame value of (J-44): the path scheduled exactly as a frame of its own.
    frames = FrameScheduler(sc)
    frame_rate = frames.frame_rate(path)

    if alignment == "frames":
        phases = [0, nl]
    else:
        ends = np.array([np.hypot(*(path[0] - sc.start_xy)), np.hypot(*(path[-1] - sc.start_xy))])
        near = int(np.argmin(ends))
        arrive = _moves(float(ends[near]), sc.step)
        phases = [(arrive if near == 0 else arrive - nl) % (2 * nl)]
    best = None
    tried: list[dict[str, Any]] = []
    failures: list[str] = []

    def attempt(phase: int, fallback: bool) -> None:
        nonlocal best
        try:
            shuttle = shuttle_trajectory(sc, path, phase)
            sol = frames.solution("low-complexity", project_trajectory(sc, shuttle.q))
        except InfeasibleError as exc:
            failures.append(f"phase {phase}: {exc}")
            tried.append({"phase": phase, "average_rate": None, "fallback": fallback})
            return
        tried.append(
            {
                "phase": phase,
                "average_rate": sol.average_rate,
                "fallback": fallback,
                "join": shuttle.join,
                "leave": shuttle.leave,
            }
        )
        if best is None or sol.average_rate > best[0].average_rate:
            best = (sol, phase, {"join": shuttle.join, "leave": shuttle.leave})

    for phase in phases:
        attempt(phase, False)
    if best is None:
        # Fallback: the other phases of the shuttle, screened cheaply (every target
        # within sensing range somewhere in every frame), best communication rate first.
        for phase in _screened_phases(sc, path, exclude=phases)[:_FALLBACK_PHASES]:
            attempt(phase, True)
    if best is None:
        raise InfeasibleError(
            "low-complexity: no shuttle phase gives a feasible schedule: " + "; ".join(failures)
        )
    sol, phase, legs = best
    calls = res.solver_calls
    secs = {k: v for k, v in res.solver_seconds.items() if k in calls}
    sol.info.update(
        {
            "alignment": alignment,
            "start": start_kind,
            "hover_start": None if p0 is None else p0.tolist(),
            "frame_rate": frame_rate,
            "frame_bound_rate": res.bound_rate,
            "frame_coarsening": factor,
            "frame_slot": coarse.slot,
            **frames.stats(),
            "phase": phase,
            "join": legs["join"],
            "leave": legs["leave"],
            "transit_slots": legs["join"] + (sc.num_slots - 1 - legs["leave"]),
            "candidates": tried,
            "iterations": res.iterations,
            "converged": res.converged,
            "stopped": res.stopped,
            "failures": [dict(f) for f in res.failures],
            "failed_steps": {
                b: sum(f["block"] == b for f in res.failures) for b in ("association", "trajectory")
            },
            "solver_calls": dict(calls),
            "solver_seconds": secs,
            "seconds_per_call": {k: secs[k] / max(calls[k], 1) for k in calls},
            "seconds": time.perf_counter() - start,
        }
    )
    return sol
