"""Step 3b of the scheme ``optimal``: splicing several polished trajectories into one.

Different starts of the polish (lattices at other angles, the reversed problem)
end in different local optima, each good on some stretches of the flight (the
first frame's climb, a sensing excursion, the last frame's descent) and worse on
others. :func:`splice` picks, slot by slot, which candidate to follow, by dynamic
programming over (slot, candidate), as described in
:mod:`ipsac.network.schemes.optimal`, which calls it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import Schedule

__all__ = ["splice"]


def _sensed_so_far(sc: Scenario, target: NDArray[np.int_]) -> NDArray[np.int_]:
    """Bit mask of the targets sensed in the current frame up to and including each slot, (C, N)."""
    C, N = target.shape
    bits = np.where(target >= 0, np.left_shift(1, np.maximum(target, 0)), 0)
    frames = bits.reshape(C, sc.num_frames, sc.slots_per_frame)
    return np.bitwise_or.accumulate(frames, axis=2).reshape(C, N)


def _allowed_switches(
    sc: Scenario, Q: NDArray[np.float64], T: NDArray[np.int_]
) -> NDArray[np.bool_]:
    """``(a, b, n)``: may slot ``n`` follow candidate ``a`` and slot ``n + 1`` candidate ``b``.

    ``Q`` (C, N, 2) the candidates' trajectories, ``T`` (C, N) their sensed targets.
    """
    N = Q.shape[1]
    mask = _sensed_so_far(sc, T)
    jump = np.linalg.norm(Q[:, None, :-1] - Q[None, :, 1:], axis=-1) <= sc.step * (
        1 + 1e-12
    )  # (a, b, n)
    same = mask[:, None, :-1] == mask[None, :, :-1]
    boundary = (np.arange(1, N) % sc.slots_per_frame) == 0
    return jump & (same | boundary)


def splice(
    sc: Scenario, trajectories: Sequence[NDArray[np.float64]], schedules: Sequence[Schedule]
) -> tuple[NDArray[np.float64], float, NDArray[np.int_]]:
    """Best trajectory made of pieces of the candidates, under their own schedules.

    Slot ``n`` of the result is slot ``n`` of some candidate ``c[n]``, with that
    candidate's association and sensing in that slot. The DP over (slot, candidate)
    maximizes the sum of those slot rates subject to

    - **speed** (J-12e): a switch from candidate ``a`` at slot ``n`` to ``b`` at
      ``n + 1`` only if ``||q^a[n] - q^b[n + 1]|| <= V_max dt`` (without a switch the
      candidate's own step is feasible); the endpoints (J-12f) are every candidate's;
    - **sensing once per frame** (J-1): inside a frame a switch only if both
      candidates have sensed the same targets of the frame up to slot ``n``; then
      the pieces sense every target of the frame exactly once (a before the switch,
      b's remaining ones after it). At a frame boundary any switch is allowed.

    Sensing feasibility (J-12a) holds slot by slot (each slot keeps its candidate's
    position and target). The QoS (J-12c) is not imposed: the caller schedules the
    result exactly (:func:`ipsac.network.schedule.schedule`), which can only raise
    the rate over the pieces' schedule when that schedule meets the QoS.

    Parameters
    ----------
    sc : Scenario
    trajectories : sequence of ndarray, shape (N, 2)
        Feasible trajectories (speed, endpoints).
    schedules : sequence of Schedule
        A schedule of each, sensing every target once per frame.

    Returns
    -------
    q : ndarray, shape (N, 2)
        The spliced trajectory.
    value : float
        Its average rate under the pieces' schedules.
    pieces : ndarray of int, shape (N,)
        Candidate followed at each slot.
    """
    if len(trajectories) != len(schedules) or not trajectories:
        raise ParameterError("splice: needs as many schedules as trajectories, at least one")
    Q = np.stack([np.asarray(q, dtype=float) for q in trajectories])  # (C, N, 2)
    R = np.stack([s.rate for s in schedules])  # (C, N)
    T = np.stack([s.target for s in schedules])
    C, N = R.shape
    allowed = _allowed_switches(sc, Q, T)
    V = R[:, 0].copy()
    back = np.zeros((N, C), dtype=int)
    for n in range(N - 1):  # N C^2 work: negligible next to one polish step
        cand = np.where(allowed[:, :, n], V[:, None], -np.inf)
        back[n + 1] = np.argmax(cand, axis=0)
        V = cand[back[n + 1], np.arange(C)] + R[:, n + 1]
    c = int(np.argmax(V))
    pieces = np.empty(N, dtype=int)
    for n in range(N - 1, -1, -1):
        pieces[n] = c
        c = back[n][c]
    q = Q[pieces, np.arange(N)]
    return q, float(np.mean(R[pieces, np.arange(N)])), pieces
