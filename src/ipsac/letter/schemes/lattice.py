"""The time-position lattice of the letter's optimal scheme and its sizing.

Time is cut into steps ``dt = T_f / n`` and positions into cells of spacing
``V_max dt`` anchored at the target; :func:`lattice_for` picks ``n`` from a target
step and a memory and time budget (:func:`lattice_cost`). The DP over the lattice is
in :mod:`ipsac.letter.schemes.optimal_lattice`, which re-exports these names; the
method is described in ``docs/theory/letter-schemes.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.letter.params import SystemParams
from ipsac.letter.plans import require_sensing_region

__all__ = ["Lattice", "lattice_for", "lattice_cost"]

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
