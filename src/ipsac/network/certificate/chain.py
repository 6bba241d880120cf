"""Step 10 of the network certificate: the first and last frames chained on faces.

Step 1 lets a frame end, and the next start, anywhere; the face DP of step 9 runs
through consecutive frames as well (their boundary slots are one relaxed move apart,
(J-12e), and the set of targets sensed starts empty again), so a run of frames of a
feasible solution is a relaxed path of the chain. Derivation:
``docs/theory/network-certificate.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.network.certificate.cells import CellRewards
from ipsac.network.certificate.face_dp import face_bound
from ipsac.network.certificate.faces import FaceLattice
from ipsac.network.certificate.result import FrameBound
from ipsac.network.scenario import Scenario

__all__ = ["chain_bound", "best_chain"]


def best_chain(
    sc: Scenario,
    faces: Sequence[FaceLattice],
    rewards: Sequence[CellRewards],
    frames: int,
    start: ArrayLike | None,
    end: ArrayLike | None,
    rows: Sequence[NDArray[np.float64]],
) -> tuple[float, float, int, NDArray[np.float64]]:
    """The smallest chain of ``frames`` frames over the rotated copies, at ``rows`` and at 0.

    ``rows``: one multiplier vector (K,) per frame. Returns the value [bit/s/Hz], the
    rotation [rad] of the copy that gave it, the candidate's index (0: ``rows``, 1:
    zero) and its multipliers (frames, K).
    """
    cands = [np.array(rows)]
    if np.any(cands[0] > 0):
        cands.append(np.zeros_like(cands[0]))
    return min(
        (
            (
                face_bound(sc, f, m, start=start, end=end, rewards=r, frames=frames),
                f.base.angle,
                i,
                m,
            )
            for f, r in zip(faces, rewards)
            for i, m in enumerate(cands)
        ),
        key=lambda t: t[:3],
    )


def chain_bound(
    sc: Scenario,
    faces: Sequence[FaceLattice],
    rewards: Sequence[CellRewards],
    parts: Sequence[FrameBound],
    chain_frames: int,
) -> tuple[float, float, NDArray[np.float64] | None]:
    """Step 10: the first and last frames chained to their neighbours on faces.

    ``L <= 2 chain_frames``: one chain of all ``L`` frames from ``q_I`` to ``q_F``.
    Otherwise a chain of ``chain_frames`` frames from ``q_I`` (free end), one of as many
    frames to ``q_F`` (free start), and the free frames' bound for those in between.
    Each chain is evaluated on every rotated copy at its frames' multipliers (the
    dual's, or those step 9 chose when the frames were solved on faces) and at 0, and
    the smallest value kept. Returns it, and when one chain covers all frames the
    rotation [rad] and the multipliers (L, K) that gave it (NaN and None otherwise).
    """
    L = sc.num_frames
    lam = {p.kind: p.multipliers for p in parts}
    middle = next((p.value for p in parts if p.kind == "middle"), 0.0)
    zero = np.zeros(sc.num_users)
    if L <= 2 * chain_frames:
        rows = [lam["first"]] + [lam.get("middle", zero)] * (L - 2) + [lam["last"]]
        value, angle, _, m = best_chain(sc, faces, rewards, L, sc.start_xy, sc.end_xy, rows)
        return value, angle, m
    k = chain_frames
    head = best_chain(
        sc, faces, rewards, k, sc.start_xy, None, [lam["first"]] + [lam["middle"]] * (k - 1)
    )[0]
    tail = best_chain(
        sc, faces, rewards, k, None, sc.end_xy, [lam["middle"]] * (k - 1) + [lam["last"]]
    )[0]
    return (k * head + (L - 2 * k) * middle + k * tail) / L, math.nan, None
