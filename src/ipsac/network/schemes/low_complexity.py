"""The journal's low-complexity design (Section IV): one frame, shuttled.

Without ``q[1] = q_I``, ``q[N] = q_F`` (problem (J-44)) some optimal trajectory repeats
one frame, time-reversed in every other frame (Lemma 3), so one frame is all that
needs optimizing. The steps (derivation and the choices the journal leaves open in
``docs/theory/network-schemes.md``, "Low-complexity design"):

1. one frame of ``N_L`` slots without endpoints (J-44) by Algorithm 1, started from
   the best hovering position of the criterion (J-48) (:func:`hover_start`) or, where
   no position senses every target, from a tour of the targets (:func:`tour_frame`);
   over ``frame_budget`` or ``memory_budget`` it runs in coarser slots
   (:func:`frame_coarsening`, :func:`refine_path`);
2. the shuttle ``P, reversed P, P, ...`` (:func:`shuttle_trajectory`);
3. transit legs from ``q_I`` and to ``q_F`` at ``V_max``, the shuttle aligned with the
   frames (``alignment="frames"``) or joined at once (``"immediate"``);
4. exact re-scheduling of the whole trajectory
   (:class:`~ipsac.network.schemes.frame_cache.FrameScheduler`), the best feasible
   phase kept, the other phases tried as a screened fallback.

Every move is at most ``V_max dt``, ``q[1] = q_I`` and ``q[N] = q_F``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import schedule
from ipsac.network.schemes.benchmarks import grid_top, hover_frame_value
from ipsac.network.schemes.frame_cache import FrameScheduler
from ipsac.network.schemes.penalty_sca_loop import PenaltySCAOptions, PenaltySCAResult, penalty_sca
from ipsac.network.schemes.penalty_sca_trajectory import tour_trajectory
from ipsac.network.schemes.shuttle import (
    Shuttle,
    first_phases,
    screened_phases,
    shuttle_trajectory,
)
from ipsac.network.solution import NetworkSolution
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
) -> NetworkSolution:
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
    _check_options(alignment, grid, frame_budget, memory_budget)
    start = time.perf_counter()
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
    frame = _one_frame(sc, opts, grid, frame_budget, memory_budget)
    frames = FrameScheduler(sc)
    frame_rate = frames.frame_rate(frame.path)  # the value of (J-44): the path as its own frame
    search = _PhaseSearch(sc, frame.path, frames)
    phases = first_phases(sc, frame.path, alignment)
    for phase in phases:
        search.attempt(phase, False)
    if search.best is None:
        # Fallback: the other phases of the shuttle, screened cheaply (every target
        # within sensing range somewhere in every frame), best communication rate first.
        for phase in screened_phases(sc, frame.path, exclude=phases)[:_FALLBACK_PHASES]:
            search.attempt(phase, True)
    if search.best is None:
        raise InfeasibleError(
            "low-complexity: no shuttle phase gives a feasible schedule: "
            + "; ".join(search.failures)
        )
    sol, phase, legs = search.best
    sol.info.update(
        {
            "alignment": alignment,
            "start": frame.start_kind,
            "hover_start": None if frame.hover is None else frame.hover.tolist(),
            "frame_rate": frame_rate,
            "frame_bound_rate": frame.result.bound_rate,
            "frame_coarsening": frame.factor,
            "frame_slot": frame.slot,
            **frames.stats(),
            "phase": phase,
            "join": legs["join"],
            "leave": legs["leave"],
            "transit_slots": legs["join"] + (sc.num_slots - 1 - legs["leave"]),
            "candidates": search.tried,
            **_algorithm_info(frame.result),
            "seconds": time.perf_counter() - start,
        }
    )
    return sol


def _check_options(alignment: Any, grid: Any, frame_budget: Any, memory_budget: Any) -> None:
    """Raise :class:`ParameterError` naming the first bad option of :func:`solve_low_complexity`."""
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


@dataclass(frozen=True)
class _OneFrame:
    """Step 1's outcome: the one-frame path in slots of ``dt`` and how it was found."""

    path: NDArray[np.float64]  # (N_L, 2) [m]
    result: PenaltySCAResult  # Algorithm 1 on the (coarsened) one-frame problem
    factor: int  # coarsening c (1: slots of dt)
    slot: float  # slot of the one-frame problem [s]
    hover: NDArray[np.float64] | None  # the hovering start, None for a tour
    start_kind: str  # "hover" or "tour"


def _one_frame(
    sc: Scenario, opts: PenaltySCAOptions, grid: int, frame_budget: int, memory_budget: float
) -> _OneFrame:
    """Step 1: one frame without endpoints (J-44) by Algorithm 1, coarsened to fit the budgets."""
    nl = sc.slots_per_frame
    factor = frame_coarsening(sc, frame_budget, memory_budget)
    coarse = sc if factor == 1 else sc.replace(slot=sc.frame_length / (nl // factor), end=sc.start)
    hover: NDArray[np.float64] | None
    try:
        hover = hover_start(sc, grid, memory_budget)
        q0, start_kind = np.repeat(hover[None], nl // factor, axis=0), "hover"
    except InfeasibleError:
        hover, q0, start_kind = None, tour_frame(coarse), "tour"
    res = penalty_sca(coarse, q0, frames=1, options=opts)
    path = res.q if factor == 1 else refine_path(res.q, factor)
    return _OneFrame(path, res, factor, coarse.slot, hover, start_kind)


class _PhaseSearch:
    """Step 4: shuttle phases scheduled exactly, the best feasible one kept."""

    def __init__(self, sc: Scenario, path: NDArray[np.float64], frames: FrameScheduler) -> None:
        self.sc, self.path, self.frames = sc, path, frames
        self.best: tuple[NetworkSolution, int, dict[str, int]] | None = None
        self.tried: list[dict[str, Any]] = []
        self.failures: list[str] = []

    def attempt(self, phase: int, fallback: bool) -> None:
        """Schedule the trajectory of ``phase``; record it in ``tried`` (or ``failures``)."""
        try:
            shuttle = shuttle_trajectory(self.sc, self.path, phase)
            sol = self.frames.solution("low-complexity", project_trajectory(self.sc, shuttle.q))
        except InfeasibleError as exc:
            self.failures.append(f"phase {phase}: {exc}")
            self.tried.append({"phase": phase, "average_rate": None, "fallback": fallback})
            return
        self.tried.append(
            {
                "phase": phase,
                "average_rate": sol.average_rate,
                "fallback": fallback,
                "join": shuttle.join,
                "leave": shuttle.leave,
            }
        )
        if self.best is None or sol.average_rate > self.best[0].average_rate:
            self.best = (sol, phase, {"join": shuttle.join, "leave": shuttle.leave})


def _algorithm_info(res: PenaltySCAResult) -> dict[str, Any]:
    """Algorithm 1's statistics on the one-frame problem, for ``info``."""
    calls = res.solver_calls
    secs = {k: v for k, v in res.solver_seconds.items() if k in calls}
    return {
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
    }
