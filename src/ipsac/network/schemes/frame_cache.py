"""Exact scheduling of many trajectories of one scenario, each distinct frame solved once.

The schedule of a trajectory splits into one problem per frame
(:mod:`ipsac.network.schedule`), and a frame's problem depends only on its ``N_L``
positions. A frame's slots are interchangeable in that problem (every constraint
and the objective are sums over the frame's slots), so a frame flown backwards has
the reversed optimal schedule. The cheap schemes try several trajectories that share
frames (fly-hover-fly: its candidates' hover frames; low-complexity: the one-frame
path, its reversal and the two shuttle phases), so :class:`FrameScheduler` keeps every
frame it has solved, keyed by its positions' bytes, and finds a frame or its
reversal there before solving it (:func:`ipsac.network.schedule.schedule` on a
one-frame scenario: the same assignment problem or MILP, the same optimum).

:meth:`FrameScheduler.bound` is the cheap upper bound used to skip a candidate
before its exact schedule: per frame, the optimum without the QoS (an assignment
problem, exact), which no schedule meeting the QoS exceeds.
"""

from __future__ import annotations

import re
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from ipsac.core.errors import InfeasibleError
from ipsac.network import model
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import Schedule, schedule
from ipsac.network.solution import NetworkSolution

__all__ = ["FrameScheduler"]

_FRAME_1 = re.compile(r"^frame 1( \(slots 1\.\.\d+\))?")  # messages count from 1


class FrameScheduler:
    """Exact schedules of trajectories of ``sc``, every distinct frame solved once.

    Attributes
    ----------
    solved, reused : int
        Frames solved exactly / found (as given or reversed) among those solved.
    """

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        # One frame of the scenario; start and end play no part in scheduling.
        self._one = sc.replace(duration=sc.frame_length, end=sc.start)
        self._frames: dict[
            bytes, tuple[NDArray[np.int_], NDArray[np.int_], NDArray[np.float64], str, float]
        ] = {}
        self._bounds: dict[bytes, float] = {}
        self.solved = 0
        self.reused = 0
        self.seconds = 0.0

    def _frames_of(self, q: ArrayLike) -> NDArray[np.float64]:
        q = np.ascontiguousarray(q, dtype=float)
        return q.reshape(self.sc.num_frames, self.sc.slots_per_frame, 2)

    def _frame(self, qf: NDArray[np.float64], index: int):
        key = qf.tobytes()
        got = self._frames.get(key)
        if got is not None:
            self.reused += 1
            return got
        back = self._frames.get(np.ascontiguousarray(qf[::-1]).tobytes())
        if back is not None:
            self.reused += 1
            got = (
                back[0][::-1].copy(),
                back[1][::-1].copy(),
                back[2][::-1].copy(),
                back[3],
                back[4],
            )
        else:
            try:
                s = schedule(self._one, qf)
            except InfeasibleError as exc:
                nl = self.sc.slots_per_frame
                where = f"frame {index + 1} (slots {index * nl + 1}..{(index + 1) * nl})"
                raise InfeasibleError(_FRAME_1.sub(where, str(exc), count=1)) from exc
            self.solved += 1
            self.seconds += s.seconds
            got = (s.user, s.target, s.rate, s.method[0], s.mip_gap)
        self._frames[key] = got
        return got

    def frame_rate(self, qf: ArrayLike) -> float:
        """Exact average rate of one frame ``qf`` (N_L, 2) scheduled on its own [bit/s/Hz].

        Raises
        ------
        InfeasibleError
            The frame has no feasible schedule.
        """
        qf = np.ascontiguousarray(qf, dtype=float)
        return float(np.mean(self._frame(qf.reshape(self.sc.slots_per_frame, 2), 0)[2]))

    def schedule(self, q: ArrayLike) -> Schedule:
        """The exact schedule of ``q`` (N, 2), as :func:`ipsac.network.schedule.schedule` gives.

        Raises
        ------
        InfeasibleError
            Some frame has no feasible schedule (the message names it).
        """
        start = time.perf_counter()
        parts = [self._frame(qf, i) for i, qf in enumerate(self._frames_of(q))]
        user = np.concatenate([p[0] for p in parts])
        target = np.concatenate([p[1] for p in parts])
        rate = np.concatenate([p[2] for p in parts])
        nl, k = self.sc.slots_per_frame, self.sc.num_users
        served = (user[:, None] == np.arange(k)) * rate[:, None]
        frame_rates = served.reshape(self.sc.num_frames, nl, k).sum(axis=1) / nl
        return Schedule(
            user=user,
            target=target,
            rate=rate,
            user_frame_rates=frame_rates,
            method=tuple(p[3] for p in parts),
            seconds=time.perf_counter() - start,
            mip_gap=max(p[4] for p in parts),
        )

    def solution(self, scheme: str, q: ArrayLike, info: dict[str, Any] | None = None):
        """:meth:`NetworkSolution.from_trajectory` with the frames taken from this cache
        (``scheduling_seconds``, ``scheduling_methods``, ``scheduling_mip_gap`` in ``info``).

        Raises
        ------
        InfeasibleError
            Some frame has no feasible schedule.
        """
        sched = self.schedule(q)
        info = dict(info or {})
        info["scheduling_seconds"] = sched.seconds
        info["scheduling_methods"] = list(sched.method)
        info["scheduling_mip_gap"] = sched.mip_gap
        return NetworkSolution.from_schedule(self.sc, scheme, q, sched, info)

    def bound(self, q: ArrayLike) -> float:
        """Upper bound on the exact average rate of ``q`` [bit/s/Hz]: each frame's optimum
        without the QoS (``-inf`` if some frame cannot sense every target in slots of its own)."""
        total = 0.0
        for qf in self._frames_of(q):
            key = qf.tobytes()
            if key not in self._bounds:
                self._bounds[key] = _frame_bound(self.sc, qf)
            total += self._bounds[key]
        return total / self.sc.num_slots

    def stats(self) -> dict[str, Any]:
        """``frames_scheduled``, ``frames_reused`` and their ``scheduling_seconds``."""
        return {
            "frames_scheduled": self.solved,
            "frames_reused": self.reused,
            "frame_scheduling_seconds": self.seconds,
        }


def _frame_bound(sc: Scenario, qf: NDArray[np.float64]) -> float:
    """Sum rate of the frame ``qf`` (N_L, 2) without the QoS: the best user in every slot,
    less the cheapest assignment of the targets to slots of their own."""
    rc = model.comm_rate(sc, qf)
    ri = model.isac_rate(sc, qf)
    best_c = rc.max(axis=1)
    best_i = np.max(np.where(np.isnan(ri), -np.inf, ri), axis=1)  # (N_L, J)
    cost = (best_c[:, None] - best_i).T  # (J, N_L); inf: infeasible
    try:
        rows, cols = linear_sum_assignment(cost)
    except ValueError:  # "cost matrix is infeasible": too few slots within range of the targets
        return -np.inf
    if not np.all(np.isfinite(cost[rows, cols])):
        return -np.inf
    return float(best_c.sum() - cost[rows, cols].sum())
