"""The lattice dynamic programme of :mod:`ipsac.letter.schemes.optimal`: the DP over the lattice.

The time-position :class:`Lattice` and its sizing from a memory and time budget
(:func:`lattice_for`, :func:`lattice_cost`) are in :mod:`ipsac.letter.schemes.lattice`
and re-exported here. This module holds the step rewards and the one-frame kernel
vectorized over start cells, the max-plus chaining of frames (:func:`dp_solve`,
:class:`DPResult`) and the backtracking of the lattice path. The method (steps
``dt = T_f / n``, spacing ``V_max dt``, exact step throughputs) is described in
:mod:`ipsac.letter.schemes.optimal`, which re-exports every public name; the continuous refinement
and the certified entry point :func:`ipsac.letter.schemes.optimal.optimal` stay there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError
from ipsac.letter.flight import segment_throughput
from ipsac.letter.model import communication_rate, sensing_feasible, sensing_rate
from ipsac.letter.params import SystemParams
from ipsac.letter.schemes.lattice import Lattice, lattice_cost, lattice_for

__all__ = ["Lattice", "lattice_for", "lattice_cost", "dp_solve", "DPResult"]

_NEG = -np.inf


# --------------------------------------------------------------------------- kernels
@dataclass(frozen=True)
class _Rewards:
    hover: NDArray[np.float64]  # (N,)   f(x_c) dt
    move: NDArray[np.float64]  # (N-1,) throughput of one step between c and c+1
    sense: NDArray[np.float64]  # (N,)   k-step sensing hover, -inf where infeasible


def _rewards(params: SystemParams, lat: Lattice) -> _Rewards:
    x = lat.positions
    f = communication_rate(params, x)
    hold = lat.sense_steps * lat.dt
    feasible = sensing_feasible(params, x)
    rs = np.where(
        feasible, sensing_rate(params, np.where(feasible, x, params.target_distance)), 0.0
    )
    sense = np.where(feasible, params.sensing_time * rs + (hold - params.sensing_time) * f, _NEG)
    return _Rewards(
        hover=f * lat.dt, move=segment_throughput(params, x[:-1], x[1:], lat.dt), sense=sense
    )


def _step(
    values: NDArray[np.float64], rw: _Rewards, record: bool
) -> tuple[NDArray[np.float64], NDArray[np.int8] | None]:
    """One lattice step: stay (0), arrive from the left (1) or from the right (2)."""
    stay = values + rw.hover
    left = np.full_like(values, _NEG)
    right = np.full_like(values, _NEG)
    left[..., 1:] = values[..., :-1] + rw.move
    right[..., :-1] = values[..., 1:] + rw.move
    if not record:
        return np.maximum(np.maximum(stay, left), right), None
    stacked = np.stack([stay, left, right])
    choice = np.argmax(stacked, axis=0).astype(np.int8)
    return np.take_along_axis(stacked, choice[None].astype(np.intp), axis=0)[0], choice


@dataclass
class _FrameRun:
    before_last: NDArray[np.float64]  # sensed-state values after n-1 steps, (B, N)
    last: NDArray[np.float64]  # sensed-state values after n steps, (B, N)
    choice_a: NDArray[np.int8] | None  # (n+1, B, N) moves into the not-yet-sensed state
    choice_b: NDArray[np.int8] | None  # (n+1, B, N) moves into the sensed state, 3 = sensing
    first: int  # first step computed by the lattice recursion


def _run_frame(
    lat: Lattice, rw: _Rewards, init: NDArray[np.float64], first: int, record: bool = False
) -> _FrameRun:
    """Run one frame from not-yet-sensed values ``init`` (B, N) given at step ``first``."""
    n, k = lat.steps, lat.sense_steps
    a_hist = {first: init}
    b = np.full_like(init, _NEG)
    ca: Any = np.zeros((n + 1,) + init.shape, np.int8) if record else None
    cb: Any = np.zeros((n + 1,) + init.shape, np.int8) if record else None
    before_last = b
    a = init
    ch_b: Any
    for j in range(first + 1, n + 1):
        a, ch_a = _step(a, rw, record)
        b, ch_b = _step(b, rw, record)
        a_hist[j] = a
        if j - k >= first:
            sensed = a_hist[j - k] + rw.sense
            if record:
                better = sensed > b
                ch_b = np.where(better, np.int8(3), ch_b)
            b = np.maximum(b, sensed)
        a_hist.pop(j - k - 1, None)
        if record:
            ca[j], cb[j] = ch_a, ch_b
        if j == n - 1:
            before_last = b
    if n == 1 and first == 0:
        before_last = np.full_like(init, _NEG)
    return _FrameRun(before_last=before_last, last=b, choice_a=ca, choice_b=cb, first=first)


def _entry(params: SystemParams, lat: Lattice, x0: float) -> tuple[NDArray[np.float64], int]:
    """Initial not-yet-sensed values for a frame starting at ``x0`` and the step they hold at."""
    i = lat.index(x0)
    init = np.full(lat.size, _NEG)
    if i is not None:
        init[i] = 0.0
        return init, 0
    near = np.abs(lat.positions - x0) <= lat.dx * (1 + 1e-12)
    init[near] = segment_throughput(params, x0, lat.positions[near], lat.dt)
    return init, 1


def _exit(params: SystemParams, lat: Lattice, x1: float) -> tuple[int | None, NDArray[np.float64]]:
    """For a frame ending at ``x1``: its lattice index, or the last partial step's rewards."""
    i = lat.index(x1)
    if i is not None:
        return i, np.empty(0)
    term = np.full(lat.size, _NEG)
    near = np.abs(lat.positions - x1) <= lat.dx * (1 + 1e-12)
    term[near] = segment_throughput(params, lat.positions[near], x1, lat.dt)
    return None, term


@dataclass(frozen=True)
class DPResult:
    """Outcome of :func:`dp_solve`: the lattice, the optimal lattice trajectory and its value."""

    lattice: Lattice
    throughput: float
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    sensing_starts: NDArray[np.float64]
    sensing_positions: NDArray[np.float64]


def dp_solve(
    params: SystemParams,
    time_step: float | None = None,
    *,
    free_endpoints: bool = False,
    memory_budget: float = 2e9,
    time_budget: float = 60.0,
) -> DPResult:
    """Globally optimal lattice trajectory of (P3) (or of (SP2) with ``free_endpoints``).

    Raises
    ------
    InfeasibleError
        If no lattice trajectory meets every constraint.
    """
    lat = lattice_for(
        params,
        time_step,
        free_endpoints=free_endpoints,
        memory_budget=memory_budget,
        time_budget=time_budget,
    )
    rw = _rewards(params, lat)
    L, N = params.frames, lat.size
    eye = np.where(np.eye(N, dtype=bool), 0.0, _NEG)
    full = _run_frame(lat, rw, eye, 0)
    W, W_prev = full.last, full.before_last  # (N, N): start cell -> end cell

    value, last_mid, back = _chain(params, lat, rw, W, W_prev, free_endpoints)
    if not np.isfinite(value):
        raise InfeasibleError(
            "no lattice trajectory meets the constraints (P1a)-(P1d): the "
            "scenario is infeasible or the lattice too coarse (try a smaller time_step)"
        )
    # Frame boundaries (cells at the end of frames 1..L-1), by backtracking.
    if L == 1:
        bounds = np.zeros(0, dtype=np.intp)
    else:
        assert last_mid is not None and back is not None  # set by _chain for L > 1
        bounds = np.empty(L - 1, dtype=np.intp)
        bounds[-1] = int(np.argmax(last_mid))
        for l in range(L - 3, -1, -1):
            bounds[l] = back[l, bounds[l + 1]]
    times, positions, s_t, s_x = _trace(params, lat, rw, bounds, free_endpoints, W)
    return DPResult(
        lattice=lat,
        throughput=float(value),
        times=times,
        positions=positions,
        sensing_starts=s_t,
        sensing_positions=s_x,
    )


def _chain(
    params: SystemParams,
    lat: Lattice,
    rw: _Rewards,
    W: NDArray[np.float64],
    W_prev: NDArray[np.float64],
    free_endpoints: bool,
) -> tuple[float, NDArray[np.float64] | None, NDArray[np.intp] | None]:
    """Best value over all frames by the max-plus chain of the frame matrix ``W``
    (N, N), with the last frame's values over its start cell and the argmax table
    (L-2, N) to backtrack the frame boundaries (both None when ``L == 1`` with ends)."""
    L, N = params.frames, lat.size
    # Frame 1 values over its end cell, and frame L's value as a function of its start cell.
    if free_endpoints:
        start_vals = np.max(W, axis=0)
        end_vals = np.max(W, axis=1)
    else:
        e_init, e_first = _entry(params, lat, params.x_start)
        i_end, term = _exit(params, lat, params.x_end)
        if L == 1:
            run = _run_frame(lat, rw, e_init[None], e_first)
            value = run.last[0, i_end] if i_end is not None else np.max(run.before_last[0] + term)
            return float(value), None, None
        start_vals = _run_frame(lat, rw, e_init[None], e_first).last[0]
        end_vals = W[:, i_end] if i_end is not None else np.max(W_prev + term[None], axis=1)
    # Max-plus chain over frames 2..L-1 (the last frame enters through end_vals).
    u = start_vals
    back = np.zeros((max(L - 2, 0), N), dtype=np.intp)
    for l in range(L - 2):  # one max-plus product per frame, vectorized over cells
        tot = u[:, None] + W
        back[l] = np.argmax(tot, axis=0)
        u = tot[back[l], np.arange(N)]
    last_mid = u + end_vals
    value = float(np.max(last_mid)) if L > 1 else float(np.max(start_vals))
    return value, last_mid, back


def _trace(
    params: SystemParams,
    lat: Lattice,
    rw: _Rewards,
    bounds: NDArray[np.intp],
    free_endpoints: bool,
    W: NDArray[np.float64],
):
    """Recover the lattice path of every frame, given the cells at frame boundaries.

    The frames are re-run with their decisions recorded, one batch row per distinct
    start, and backtracked together: a loop over the ``n`` steps of a frame,
    vectorized over frames.
    """
    L, n, dt = params.frames, lat.steps, lat.dt
    pos = lat.positions
    if free_endpoints:
        first_cell = int(np.argmax(W[:, bounds[0]])) if L > 1 else int(np.argmax(np.max(W, axis=1)))
        start_x = float(pos[first_cell])
        last_cell = int(np.argmax(W[bounds[-1]])) if L > 1 else int(np.argmax(W[first_cell]))
        end_cell: int | None = last_cell
        term: NDArray[np.float64] | None = None
    else:
        start_x = params.x_start
        end_cell, term = _exit(params, lat, params.x_end)
        term = None if end_cell is not None else term
    init0, first0 = _entry(params, lat, start_x)
    end_cells = np.append(bounds, end_cell if end_cell is not None else -1).astype(np.intp)
    grid_x = np.empty((L, n + 1))
    s_t = np.empty(L)
    s_x = np.empty(L)
    # Batches of frames that start at a lattice step `first`: frame 1 alone if it
    # enters off the lattice, the others grouped by start cell.
    starts = np.concatenate([[int(np.argmax(init0))], bounds]).astype(np.intp)
    batches: list[tuple[Any, ...]] = []
    if first0 == 1:
        batches.append((np.array([0]), init0[None], 1))
        on = np.arange(1, L)
    else:
        on = np.arange(L)
    if on.size:
        cells, row = np.unique(starts[on], return_inverse=True)
        init = np.full((cells.size, lat.size), _NEG)
        init[np.arange(cells.size), cells] = 0.0
        batches.append((on, init, 0, row))
    for batch in batches:
        _trace_batch(params, lat, rw, batch, end_cells, term, start_x, (grid_x, s_t, s_x))
    times = np.arange(L)[:, None] * params.frame_length + np.arange(n + 1)[None] * dt
    times[:, -1] = (np.arange(L) + 1) * params.frame_length
    t = np.concatenate([times[:, :-1].ravel(), [params.duration]])
    x = np.concatenate([grid_x[:, :-1].ravel(), [grid_x[-1, -1]]])
    return t, x, s_t, s_x


def _trace_batch(
    params: SystemParams,
    lat: Lattice,
    rw: _Rewards,
    batch: tuple[Any, ...],
    end_cells: NDArray[np.intp],
    term: NDArray[np.float64] | None,
    start_x: float,
    out: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
) -> None:
    """Re-run one batch of frames with decisions recorded and backtrack them together,
    writing the positions on the step grid and the sensing starts and positions into
    ``out = (grid_x (L, n + 1), s_t (L,), s_x (L,))``."""
    grid_x, s_t, s_x = out
    n, k, dt = lat.steps, lat.sense_steps, lat.dt
    pos = lat.positions
    frames, init, first = batch[0], batch[1], batch[2]
    row = batch[3] if len(batch) > 3 else np.zeros(frames.size, dtype=np.intp)
    run = _run_frame(lat, rw, init, first, record=True)
    assert run.choice_a is not None and run.choice_b is not None  # recorded
    cell = end_cells[frames].copy()
    j_cur = np.full(frames.size, n)
    open_end = cell < 0  # the last frame ending off the lattice, at x_F
    if np.any(open_end):
        assert term is not None  # only the last frame ends off the lattice, with its rewards
        r = row[open_end]
        cell[open_end] = np.argmax(run.before_last[r] + term[None], axis=1)
        grid_x[frames[open_end], n] = params.x_end
        j_cur[open_end] = n - 1
    sensed = np.ones(frames.size, dtype=bool)
    for j in range(n, first, -1):  # loop over the steps of a frame; frames vectorized
        act = j_cur == j
        if not np.any(act):
            continue
        grid_x[frames[act], j] = pos[cell[act]]
        c = np.where(sensed, run.choice_b[j, row, cell], run.choice_a[j, row, cell])
        sense = act & sensed & (c == 3)
        if np.any(sense):
            f = frames[sense]
            s_t[f] = f * params.frame_length + (j - k) * dt
            s_x[f] = pos[cell[sense]]
            grid_x[f[:, None], (j - k + np.arange(k + 1))[None, :]] = pos[cell[sense]][:, None]
            j_cur[sense] = j - k
            sensed[sense] = False
        move = act & ~sense
        cell = np.where(move & (c == 1), cell - 1, np.where(move & (c == 2), cell + 1, cell))
        j_cur[move] = j - 1
    grid_x[frames, first] = pos[cell]
    if first == 1:
        grid_x[frames, 0] = start_x
