"""The shuttle of the low-complexity design (steps 2-3): transit legs and frame alignment.

A one-frame path ``P`` repeated as ``P, reversed P, P, ...`` (Lemma 3 of the journal),
joined from ``q_I`` and left for ``q_F`` straight at ``V_max``
(``docs/theory/network-schemes.md``, "Low-complexity design").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError
from ipsac.network import model
from ipsac.network.scenario import Scenario

__all__ = [
    "Shuttle",
    "shuttle_trajectory",
    "first_phases",
    "screened_phases",
    "moves_needed",
    "straight_leg",
]


def moves_needed(dist: float, step: float) -> int:
    """Moves of at most ``step`` needed to cover ``dist`` (a 1e-12 relative slack)."""
    return int(math.ceil(dist / step * (1.0 - 1e-12))) if dist > 0 else 0


def straight_leg(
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
    q[1 : join + 1] = straight_leg(sc.start_xy, g[join], join, step)
    q[join : leave + 1] = g[join : leave + 1]
    q[leave + 1 :] = straight_leg(g[leave], sc.end_xy, n - 1 - leave, step)
    q[-1] = sc.end_xy
    return Shuttle(q=q, phase=int(phase), join=join, leave=leave)


def screened_phases(sc: Scenario, path: NDArray[np.float64], exclude: list[int]) -> list[int]:
    """Shuttle phases whose trajectory fits and senses every target somewhere in every
    frame, by decreasing sum over slots of the best user's ``R^C`` (cheap proxies)."""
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


def first_phases(sc: Scenario, path: NDArray[np.float64], alignment: str) -> list[int]:
    """Step 3: the shuttle phases tried first, ``[0, N_L]`` (aligned with the frames) or the
    one phase that starts the shuttle at its nearer end on arrival (``"immediate"``)."""
    nl = sc.slots_per_frame
    if alignment == "frames":
        return [0, nl]
    ends = np.array([np.hypot(*(path[0] - sc.start_xy)), np.hypot(*(path[-1] - sc.start_xy))])
    near = int(np.argmin(ends))
    arrive = moves_needed(float(ends[near]), sc.step)
    return [(arrive if near == 0 else arrive - nl) % (2 * nl)]
