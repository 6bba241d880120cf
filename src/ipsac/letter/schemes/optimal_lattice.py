"""The lattice dynamic programme of :mod:`ipsac.letter.schemes.optimal`: the lattice and the DP over it.

Holds the time-position :class:`Lattice`, its sizing from a memory and time budget
(:func:`lattice_for`, :func:`lattice_cost`), the step rewards and the one-frame kernel
vectorized over start cells, the max-plus chaining of frames (:func:`dp_solve`,
:class:`DPResult`) and the backtracking of the lattice path. The method (steps
``dt = T_f / n``, spacing ``V_max dt``, exact step throughputs) is described in
:mod:`ipsac.letter.schemes.optimal`, which re-exports every public name; the continuous refinement
and the certified entry point :func:`ipsac.letter.schemes.optimal.optimal` stay there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.letter.flight import segment_throughput
from ipsac.letter.model import communication_rate, sensing_feasible, sensing_rate
from ipsac.letter.params import SystemParams
from ipsac.letter.plans import require_sensing_region

__all__ = ["Lattice", "lattice_for", "lattice_cost", "dp_solve", "DPResult"]

_NEG = -np.inf
_MIN_STEPS = 5  # default lattices have at least this many steps per frame


@dataclass(frozen=True)
class Lattice:
    """Time-position lattice of the DP.

    Attributes
    ----------
    steps : int
        Steps per frame ``n``; ``dt = T_f / n``.
    dt, dx : float
        Time step [s] and position spacing ``V_max dt`` [m].
    sense_steps : int
        Steps of a sensing hover ``k = ceil(tau0 / dt)``.
    positions : ndarray, shape (N,)
        Lattice positions [m] (``D + i dx``).
    """

    steps: int
    dt: float
    dx: float
    sense_steps: int
    positions: NDArray[np.float64]

    @property
    def size(self) -> int:
        return int(self.positions.size)

    def index(self, x: float) -> int | None:
        """Index of the lattice point at ``x``, or None if ``x`` is off the lattice."""
        i = int(np.argmin(np.abs(self.positions - x)))
        return i if abs(self.positions[i] - x) <= 1e-9 * max(self.dx, 1.0) else None


def _span(params: SystemParams, free_endpoints: bool) -> tuple[float, float]:
    """Positions the lattice must cover [m].

    The sensing-feasible interval and the user, clipped to what the UAV can use:
    with fixed endpoints every position lies within ``V T`` of both ``x_I`` and
    ``x_F``; with free endpoints the positions of ``ipsac.letter.plans.sensing_location``'s
    search, ``|x| <= 2 D + 10 H`` (farther out both ``f`` and ``R_s`` only fall).
    """
    lo_s, hi_s = require_sensing_region(params)
    d, h = params.target_distance, params.altitude
    far = 2 * abs(d) + 10 * h
    if free_endpoints:
        lo, hi = max(min(0.0, lo_s), -far), min(max(0.0, hi_s), far)
    else:
        reach = params.max_speed * params.duration
        lo = max(
            min(0.0, params.x_start, params.x_end, lo_s),
            max(params.x_start, params.x_end) - reach,
            -far - abs(params.x_start) - abs(params.x_end),
        )
        hi = min(
            max(0.0, params.x_start, params.x_end, hi_s),
            min(params.x_start, params.x_end) + reach,
            far + abs(params.x_start) + abs(params.x_end),
        )
    return lo, max(hi, lo)


def lattice_cost(steps: int, sense_steps: int, cells: int, frames: int) -> tuple[float, float]:
    """Estimated peak memory [bytes] and time [s] of :func:`dp_solve` on a lattice.

    Memory: the ``sense_steps + 6`` float arrays of ``cells x cells`` that one frame's
    run holds, plus the int8 decisions of the backtracking (``2 (steps + 1)`` arrays of
    ``min(cells, frames) x cells``). Time: linear in cell pairs times steps (the
    frame runs), in cell pairs times frames (the max-plus chain) and in steps
    (interpreter overhead), with coefficients fitted with margin on a small machine.
    """
    n2 = float(cells) ** 2
    mem = 8.0 * n2 * (sense_steps + 6) + 2.0 * (steps + 1) * min(cells, frames) * cells
    sec = 3e-8 * n2 * steps * 2 + 1e-8 * n2 * frames + 1.5e-4 * steps
    return mem, sec


def _default_time_step(params: SystemParams, span: float) -> float:
    """``tau0`` divided (or multiplied) by an integer so that ``V_max dt`` is near or
    above 1/250 of the span [m] of useful positions."""
    tau0, v = params.sensing_time, params.max_speed
    target_dx = max(span, params.altitude) / 250.0
    q = v * tau0 / target_dx
    return tau0 / math.floor(q) if q >= 1 else tau0 * max(1, round(1 / q))


def _check_time_step(time_step: Any) -> None:
    """ParameterError unless ``time_step`` is a finite positive number [s]."""
    if not (
        isinstance(time_step, (int, float))
        and not isinstance(time_step, bool)
        and math.isfinite(time_step)
        and time_step > 0
    ):
        raise ParameterError(f"time_step: got {time_step!r}; must be a positive number of seconds")


def lattice_for(
    params: SystemParams,
    time_step: float | None = None,
    *,
    free_endpoints: bool = False,
    memory_budget: float = 2e9,
    time_budget: float = 60.0,
) -> Lattice:
    """The DP lattice for ``params``, sized within a memory and time budget.

    Parameters
    ----------
    time_step : float, optional
        Target ``dt`` [s]; the actual ``dt = T_f / n`` with ``n = round(T_f / time_step)``.
        Default: ``tau0`` divided by the largest integer (or multiplied by the
        integer) that keeps the position spacing ``V_max dt`` near or above 1/250 of
        the span of useful positions (:func:`_span`), and at least 5 steps per
        frame. The refinement that follows makes the result insensitive to this choice.
    memory_budget, time_budget : float
        Bytes and seconds (:func:`lattice_cost`) the DP may use: the lattice is made
        coarser (fewer steps per frame) until it fits, whatever ``time_step`` asks.

    Raises
    ------
    ParameterError
        If not even one step per frame fits the budget (``optimal`` then falls back
        on the Proposed plan, refined).
    """
    tf, tau0, v = params.frame_length, params.sensing_time, params.max_speed
    d = params.target_distance
    span_lo, span_hi = _span(params, free_endpoints)
    default_step = time_step is None
    if time_step is None:
        time_step = _default_time_step(params, span_hi - span_lo)
    _check_time_step(time_step)
    n = max(1, int(round(min(tf / time_step, 1e9))))
    if default_step:
        n = max(n, _MIN_STEPS)

    def build(n: int) -> tuple[Lattice | None, float, float]:
        dt = tf / n
        k = min(max(1, int(math.ceil(tau0 / dt - 1e-9))), n)
        dx = v * dt
        i_lo = int(math.floor((span_lo - d) / dx)) - 1
        i_hi = int(math.ceil((span_hi - d) / dx)) + 1
        cells = i_hi - i_lo + 1
        mem, sec = lattice_cost(n, k, cells, params.frames)
        lat = (
            Lattice(
                steps=n,
                dt=dt,
                dx=dx,
                sense_steps=k,
                positions=d + dx * np.arange(i_lo, i_hi + 1, dtype=float),
            )
            if (mem <= memory_budget and sec <= time_budget)
            else None
        )
        return lat, mem, sec

    while True:
        # Size from the estimate before building anything (n can be huge).
        dt = tf / n
        k = min(max(1, int(math.ceil(tau0 / dt - 1e-9))), n)
        cells = int((span_hi - span_lo) / (v * dt)) + 4
        mem, sec = lattice_cost(n, k, cells, params.frames)
        if mem <= memory_budget and sec <= time_budget:
            lat, mem, sec = build(n)
            if lat is not None:
                return lat
        if n == 1:
            raise ParameterError(
                f"memory_budget/time_budget: the coarsest lattice (one step per frame) needs "
                f"{mem:.3g} bytes and {sec:.3g} s, over the budget of {memory_budget:.3g} bytes "
                f"and {time_budget:.3g} s"
            )
        n = max(1, int(n / 1.5))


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
