"""The journal's benchmarks (Section V): straight flight (SF) and fly-hover-fly (FHF).

Both fix a trajectory and then schedule it exactly
(:meth:`ipsac.network.NetworkSolution.from_trajectory`: per-frame assignment
problem, MILP where the QoS binds) with Proposition 1 precoders.

Slot alignment (the journal states the benchmarks in continuous time):

- **SF** samples the segment from ``q_I`` to ``q_F`` at ``N`` equally spaced points,
  ``q[n] = q_I + (q_F - q_I) n / (N - 1)``, so that ``q[1] = q_I`` and ``q[N] = q_F``
  exactly (the speed is ``||q_F - q_I|| / ((N - 1) dt)``, within one slot of the
  journal's ``||q_F - q_I|| / T``).
- **FHF** leaves ``q_I`` toward the hover position ``p`` in moves of exactly
  ``V_max dt`` (the last one shorter), hovers, and reaches ``q_F`` from ``p`` in moves
  of ``V_max dt`` ending at slot N: with ``n_1 = ceil(||p - q_I|| / (V_max dt))`` and
  ``n_2 = ceil(||q_F - p|| / (V_max dt))`` it needs ``n_1 + n_2 <= N - 1`` moves.

FHF's hover position (J-48): the position from which every target can be sensed
that maximizes a hover frame's scheduled rate. A frame spent at one position ``p``
senses each target once and serves users in the other ``N_L - J`` slots; its value
is scored by :func:`hover_frame_value` (exact without QoS; with QoS, users short of
``R_th`` get the fractional number of communication slots they need, each costing
the rate difference to the best user). The search is a dense grid over the
positions within reach of every target (vectorized), a Nelder-Mead refinement of
the best few grid points, and an exact evaluation (full trajectory, exact
scheduling) of those candidates; the best exact rate wins.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network import model
from ipsac.network.scenario import Scenario
from ipsac.network.schemes.frame_cache import FrameScheduler
from ipsac.network.solution import NetworkSolution
from ipsac.network.trajectory import project_trajectory

__all__ = [
    "solve_straight_flight",
    "solve_fly_hover_fly",
    "straight_flight_trajectory",
    "fly_hover_fly_trajectory",
    "hover_frame_value",
    "grid_top",
    "score_bytes_per_point",
    "MAX_CANDIDATES",
    "POINT_BUDGET",
]


def straight_flight_trajectory(sc: Scenario) -> NDArray[np.float64]:
    """SF: ``N`` equally spaced points from ``q_I`` to ``q_F`` (both included), shape (N, 2)."""
    n = sc.num_slots
    if n == 1:
        return sc.start_xy[None, :].copy()
    t = np.arange(n)[:, None] / (n - 1)
    q = sc.start_xy + (sc.end_xy - sc.start_xy) * t
    q[-1] = sc.end_xy
    return q


def solve_straight_flight(sc: Scenario) -> NetworkSolution:
    """SF benchmark: straight flight at constant speed, exact scheduling.

    Raises
    ------
    InfeasibleError
        If some frame of the straight flight cannot sense every target (or meet the QoS).
    """
    start = time.perf_counter()
    q = project_trajectory(sc, straight_flight_trajectory(sc))
    sol = NetworkSolution.from_trajectory(sc, "straight-flight", q, {"iterations": 0})
    sol.info["seconds"] = time.perf_counter() - start
    return sol


def _moves(dist: NDArray[np.float64] | float, step: float):
    """Number of moves of at most ``step`` to cover ``dist`` (1e-12 slack for rounding)."""
    return np.ceil(np.asarray(dist) / step - 1e-12).astype(int)


def fly_hover_fly_trajectory(sc: Scenario, p: ArrayLike) -> NDArray[np.float64]:
    """FHF trajectory through hover position ``p``: shape (N, 2), ``q[0] = q_I``, ``q[-1] = q_F``.

    Raises
    ------
    InfeasibleError
        If ``p`` cannot be reached from ``q_I`` and left for ``q_F`` in ``N - 1`` moves.
    """
    p = np.asarray(p, dtype=float)
    step, n = sc.step, sc.num_slots
    d1 = float(np.hypot(*(p - sc.start_xy)))
    d2 = float(np.hypot(*(sc.end_xy - p)))
    n1, n2 = int(_moves(d1, step)), int(_moves(d2, step))
    if n1 + n2 > n - 1:
        raise InfeasibleError(
            f"hover position {p.tolist()} needs {n1 + n2} moves of {step:.6g} m "
            f"but the flight has {n - 1}"
        )
    q = np.tile(p, (n, 1))
    if d1 > 0:
        q[: n1 + 1] = sc.start_xy + np.minimum(np.arange(n1 + 1) * step, d1)[:, None] * (
            (p - sc.start_xy) / d1
        )
    if d2 > 0:
        back = np.arange(n2, -1, -1)  # moves left before q_F, for slots N-1-n2 .. N-1
        q[n - 1 - n2 :] = sc.end_xy + np.minimum(back * step, d2)[:, None] * ((p - sc.end_xy) / d2)
    q[0], q[-1] = sc.start_xy, sc.end_xy
    return q


def hover_frame_value(sc: Scenario, p: ArrayLike) -> NDArray[np.float64]:
    """Score of a frame spent hovering at ``p`` (J-48): average sum rate of the frame.

    Each target is sensed once, serving the user with the best ISAC rate
    ``max_k R^I_kj``; the other ``N_L - J`` slots serve the best user
    ``k* = argmax R^C_k``. With QoS, a user ``k`` whose frame rate ``s_k`` falls short
    of ``N_L R_th`` gets ``t_k = (N_L R_th - s_k) / R^C_k`` (fractional) communication
    slots instead of ``k*``, each losing ``R^C_k* - R^C_k``. Exact without QoS
    (slots at one position are interchangeable); a feasible fractional point of the
    per-frame problem with QoS.

    Parameters
    ----------
    p : array_like, shape (..., 2)

    Returns
    -------
    ndarray, shape (...)
        [bit/s/Hz]; ``-inf`` where some target cannot be sensed from ``p`` or the QoS
        cannot be met by this allocation.
    """
    p = np.asarray(p, dtype=float)
    nl, k, j = sc.slots_per_frame, sc.num_users, sc.num_targets
    rc = model.comm_rate(sc, p)  # (..., K)
    ri = model.isac_rate(sc, p)  # (..., K, J)
    ok = np.all(~np.isnan(ri[..., 0, :]), axis=-1)
    ri = np.where(np.isnan(ri), -np.inf, ri)
    best_i = ri.max(axis=-2)  # (..., J)
    who = ri.argmax(axis=-2)  # (..., J)
    kstar = rc.argmax(axis=-1)
    best_c = rc.max(axis=-1)
    free = nl - j
    sense_rate = np.where(ok[..., None], best_i, 0.0)
    # frame rate each user gets from the sensing slots
    sense_got = np.sum(
        (who[..., None, :] == np.arange(k)[:, None]) * sense_rate[..., None, :], axis=-1
    )
    others = np.arange(k) != kstar[..., None]  # (..., K)
    need = nl * sc.min_rate
    slots = np.where(others, np.maximum(need - sense_got, 0.0) / rc, 0.0)
    kept = free - slots.sum(axis=-1)  # slots left to k*
    kstar_rate = np.take_along_axis(sense_got, kstar[..., None], axis=-1)[..., 0] + kept * best_c
    value = (
        sense_rate.sum(axis=-1) + free * best_c - np.sum(slots * (best_c[..., None] - rc), axis=-1)
    ) / nl
    feasible = ok & (kept >= -1e-12) & (kstar_rate >= need * (1 - 1e-12))
    return np.where(feasible, value, -np.inf)


def _finite_or_big(score):
    """``-score(z)``, or a large number where the score is -inf (for Nelder-Mead)."""

    def fn(z: NDArray[np.float64]) -> float:
        v = float(score(z))
        return -v if np.isfinite(v) else 1e9

    return fn


def _search_box(sc: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy, sc.end_xy])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    r = sc.sensing_radius[:, None]
    lo = np.maximum(lo, np.max(sc.target_xy - r, axis=0))
    hi = np.minimum(hi, np.min(sc.target_xy + r, axis=0))
    return lo, hi


def score_bytes_per_point(sc: Scenario) -> int:
    """Peak bytes per position of scoring a chunk of the hover grid (upper estimate).

    :func:`hover_frame_value` holds about eight float64 arrays of shape (..., K, J)
    and four of shape (..., K) or (..., J) at once; the reach test, the positions, their
    grid indices and the merge of the best points add about 32 floats a position.
    """
    k, j = sc.num_users, sc.num_targets
    return 8 * (10 * k * j + 6 * (k + j) + 32)


#: Most grid positions scored at once (fewer where ``memory_budget`` says so).
CHUNK_POINTS = 1 << 16


def grid_top(
    sc: Scenario,
    score,
    lo: ArrayLike,
    hi: ArrayLike,
    grid: int,
    keep: int,
    memory_budget: float,
    ties: str = "index",
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``keep`` best finite scores on a ``grid x grid`` grid over the box ``[lo, hi]``.

    The grid is scored in chunks of at most ``CHUNK_POINTS`` positions and
    ``memory_budget`` bytes (:func:`score_bytes_per_point`), never materialized whole; point ``i`` is
    ``(gx[i // grid], gy[i % grid])`` (``numpy.meshgrid(..., indexing="ij")`` order).

    Parameters
    ----------
    score : callable
        Positions (P, 2) [m] -> scores (P,), ``-inf`` where infeasible.
    keep : int
        How many of the best points to return.
    ties : {"index", "argsort"}
        Equal scores in grid-index order, or (``"argsort"``, where the grid is scored
        in one chunk) in the order of ``numpy.argsort(-scores)`` over the whole grid,
        as fly-hover-fly always ranked them (in several chunks: grid-index order).

    Returns
    -------
    pts : ndarray, shape (M, 2)
        ``M <= keep`` positions [m], by decreasing score.
    vals : ndarray, shape (M,)

    Raises
    ------
    ParameterError
        ``memory_budget`` below one point's score.
    """
    per = score_bytes_per_point(sc)
    chunk = int(memory_budget // per)
    if chunk < 1:
        raise ParameterError(
            f"memory_budget: got {memory_budget!r} bytes, below the {per} bytes that scoring "
            "one hover position needs; raise memory_budget"
        )
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    gx, gy = np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid)
    total = grid * grid
    chunk = min(chunk, CHUNK_POINTS, total)
    if ties == "argsort" and chunk == total:
        pts = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
        v = np.asarray(score(pts), dtype=float)
        order = np.argsort(-v)
        order = order[np.isfinite(v[order])][:keep]
        return pts[order], v[order]
    best_i = np.zeros(0, dtype=np.int64)
    best_v = np.zeros(0)
    for first in range(0, total, chunk):
        idx = np.arange(first, min(first + chunk, total), dtype=np.int64)
        v = np.asarray(score(np.stack([gx[idx // grid], gy[idx % grid]], axis=-1)), dtype=float)
        ok = np.isfinite(v)
        idx, v = np.concatenate([best_i, idx[ok]]), np.concatenate([best_v, v[ok]])
        top = np.lexsort((idx, -v))[:keep]
        best_i, best_v = idx[top], v[top]
    return np.stack([gx[best_i // grid], gy[best_i % grid]], axis=-1), best_v


def _separated(
    pts: NDArray[np.float64], spacing: NDArray[np.float64], count: int
) -> list[NDArray[np.float64]]:
    """The first ``count`` of ``pts`` (in order) each more than two cells from every earlier pick."""
    chosen = np.zeros((0, 2))
    for p in pts:
        if not np.any(np.all(np.abs(chosen - p) <= 2 * spacing, axis=1)):
            chosen = np.vstack([chosen, p])
            if len(chosen) == count:
                break
    return list(chosen)


#: Most candidates fly-hover-fly refines and schedules exactly (each is a full schedule).
MAX_CANDIDATES = 100

#: Default work budget of the hover grid: positions scored (``grid`` is lowered to fit).
POINT_BUDGET = 1_000_000


def _check_fhf_options(grid: Any, candidates: Any, point_budget: Any, memory_budget: Any) -> None:
    for name, value, low in (
        ("grid", grid, 3),
        ("candidates", candidates, 1),
        ("point_budget", point_budget, 9),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ParameterError(f"{name}: got {value!r}; must be an integer >= {low}")
    if candidates > MAX_CANDIDATES:
        raise ParameterError(
            f"candidates: got {candidates!r}; must be at most {MAX_CANDIDATES} (each "
            "candidate is refined and scheduled exactly): lower candidates"
        )
    if (
        isinstance(memory_budget, bool)
        or not isinstance(memory_budget, (int, float))
        or not memory_budget > 0
    ):
        raise ParameterError(
            f"memory_budget: got {memory_budget!r}; must be a positive number of bytes"
        )


def solve_fly_hover_fly(
    sc: Scenario,
    *,
    grid: int = 121,
    candidates: int = 3,
    point_budget: int = POINT_BUDGET,
    memory_budget: float = 2e9,
) -> NetworkSolution:
    """FHF benchmark: fly at V_max to the best static position, hover, fly at V_max to q_F.

    Parameters
    ----------
    grid : int
        Grid points per axis of the hover-position search (>= 3); lowered to
        ``isqrt(point_budget)`` if ``grid^2`` exceeds the work budget (``info["grid"]`` is
        the grid used, ``info["grid_requested"]`` the one asked for).
    candidates : int
        Best distinct grid points refined and evaluated exactly (1 .. ``MAX_CANDIDATES``).
        A candidate whose cheap bound (each frame's optimum without the QoS,
        :meth:`~ipsac.network.schemes.frame_cache.FrameScheduler.bound`) is no better
        than the best exact rate so far is not scheduled (``"pruned"`` in
        ``info["candidates"]``); frames shared by candidates are scheduled once.
    point_budget : int
        Most hover positions scored on the grid (work budget).
    memory_budget : float
        Bytes the grid's scoring may hold at once; the grid is scored in chunks of that size.

    Raises
    ------
    ParameterError
        A bad option, or ``memory_budget`` below one position's score.
    InfeasibleError
        No position senses every target and fits the flight time, or no candidate
        trajectory admits a feasible schedule.
    """
    _check_fhf_options(grid, candidates, point_budget, memory_budget)
    start = time.perf_counter()
    lo, hi = _search_box(sc)
    if np.any(lo > hi):
        raise InfeasibleError(
            "fly-hover-fly: no position from which every target can be sensed "
            "(their sensing discs do not intersect)"
        )
    score = functools.partial(_reachable_hover_value, sc)
    used = min(int(grid), math.isqrt(int(point_budget)))
    chosen, spacing = _grid_candidates(sc, score, lo, hi, used, int(candidates), memory_budget)
    frames = FrameScheduler(sc)
    best, evaluated, failures = _evaluate_candidates(sc, score, chosen, spacing, frames)
    if best is None:
        raise InfeasibleError(
            f"fly-hover-fly: no candidate trajectory can be scheduled: {failures[0]}"
        )
    p = np.asarray(
        max((e for e in evaluated if "average_rate" in e), key=lambda e: e["average_rate"])[
            "hover_position"
        ]
    )
    n1 = int(_moves(np.hypot(*(p - sc.start_xy)), sc.step))
    n2 = int(_moves(np.hypot(*(sc.end_xy - p)), sc.step))
    best.info.update(
        {
            "iterations": sum("average_rate" in e for e in evaluated),
            "hover_position": p.tolist(),
            "hover_slots": sc.num_slots - n1 - n2,
            "transit_moves": [n1, n2],
            "grid": used,
            "grid_requested": int(grid),
            "candidates": evaluated,
            "pruned": sum(bool(e.get("pruned")) for e in evaluated),
            **frames.stats(),
            "seconds": time.perf_counter() - start,
        }
    )
    return best


def _reachable_hover_value(sc: Scenario, p: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`hover_frame_value` of positions ``p`` (P, 2), ``-inf`` where the flight
    ``q_I -> p -> q_F`` at ``V_max`` does not fit in ``N - 1`` moves."""
    v = hover_frame_value(sc, p)
    reach = _moves(np.linalg.norm(p - sc.start_xy, axis=-1), sc.step) + _moves(
        np.linalg.norm(p - sc.end_xy, axis=-1), sc.step
    )
    return np.where(reach <= sc.num_slots - 1, v, -np.inf)


def _grid_candidates(
    sc: Scenario,
    score: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    used: int,
    candidates: int,
    memory_budget: float,
) -> tuple[list[NDArray[np.float64]], NDArray[np.float64]]:
    """The ``candidates`` best grid points of the ``used x used`` grid over ``[lo, hi]``,
    each more than two cells from the others, and the grid spacing [m]."""
    # Each pick rules out at most the 25 grid points within two cells of it, so the
    # first `candidates` picks lie among the 25 * candidates best points.
    pts, _ = grid_top(
        sc, score, lo, hi, used, min(25 * candidates, used * used), memory_budget, ties="argsort"
    )
    if pts.shape[0] == 0:
        raise InfeasibleError(
            "fly-hover-fly: no position senses every target, meets the QoS while "
            "hovering and fits the flight time"
        )
    spacing = np.maximum((hi - lo) / (used - 1), 1e-9)
    return _separated(pts, spacing, candidates), spacing


def _refine(score, p0: NDArray[np.float64], spacing: NDArray[np.float64]) -> NDArray[np.float64]:
    """Nelder-Mead from the grid point ``p0`` (kept if the refinement does not improve it)."""
    simplex = np.array([p0, p0 + [spacing[0], 0.0], p0 + [0.0, spacing[1]]])
    res = minimize(
        _finite_or_big(score),
        p0,
        method="Nelder-Mead",
        options={
            "initial_simplex": simplex,
            "xatol": 1e-4 * max(1.0, float(np.max(spacing))),
            "fatol": 1e-10,
            "maxiter": 300,
        },
    )
    return res.x if np.isfinite(score(res.x)) and -res.fun >= float(score(p0)) else p0


def _evaluate_candidates(sc: Scenario, score, chosen, spacing, frames: FrameScheduler):
    """Refine each candidate, then schedule its trajectory exactly unless its bound cannot
    beat the best so far. Returns ``(best solution or None, records, failure messages)``."""
    best: NetworkSolution | None = None
    failures: list[str] = []
    evaluated: list[dict[str, Any]] = []
    for p0 in chosen:
        p = _refine(score, p0, spacing)
        record: dict[str, Any] = {
            "hover_position": p.tolist(),
            "hover_frame_value": float(score(p)),
        }
        try:
            q = project_trajectory(sc, fly_hover_fly_trajectory(sc, p))
            if best is not None:
                bound = frames.bound(q)
                if bound <= best.average_rate:
                    evaluated.append({**record, "pruned": True, "bound": bound})
                    continue
            sol = frames.solution("fly-hover-fly", q)
        except InfeasibleError as exc:
            failures.append(str(exc))
            continue
        evaluated.append({**record, "average_rate": sol.average_rate})
        if best is None or sol.average_rate > best.average_rate:
            best = sol
    return best, evaluated, failures
