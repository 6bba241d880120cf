"""Max-plus powers of the one-frame operator and their two-frame extension.

Part of step 5 of the letter's certificate (:mod:`ipsac.letter.certificate.boundary`):
``V_{l+1} = T V_l`` with the one-frame operator ``(T V)(i) = max_j F_UB[i, j] + V(j)``,
capped by the envelope bounds of step 6, and the induction
``T^2 V_k <= V_k + 2 g'  =>  V_{k+2m} <= V_k + 2 m g'`` for horizons longer than the
powers computed. Derivation: ``docs/theory/letter-certificate.md``, step 5.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ipsac.letter.certificate.bounds import NEG

__all__ = ["maxplus_vec", "capped_powers", "growth", "growths", "extend_powers"]


def maxplus_vec(vec: NDArray[np.float64], mat: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[j] = max_i vec[i] + mat[i, j]``."""
    fin = np.isfinite(vec)
    if not np.any(fin):
        return np.full(mat.shape[1], NEG)
    return np.max(vec[fin, None] + mat[fin], axis=0)


def capped_powers(
    vec: NDArray[np.float64],
    mat: NDArray[np.float64],
    k: int,
    cap: NDArray[np.float64] | None = None,
) -> list[NDArray[np.float64]]:
    """``out[l + 1] = min(T out[l], cap[l + 1])`` for ``l < k`` (``T`` the max-plus product
    with ``mat``; no cap if ``cap`` is None or past its end). With ``V*_l <= cap[l]`` pointwise each
    ``out[l]`` bounds ``V*_l``: ``V*_{l+1} <= T V*_l <= T out[l]`` (``T`` is monotone)."""
    caps = [] if cap is None else list(cap)
    out = [vec if not caps else np.minimum(vec, caps[0])]
    for l in range(k):
        nxt = maxplus_vec(out[-1], mat)
        out.append(nxt if l + 1 >= len(caps) else np.minimum(nxt, caps[l + 1]))
    return out


def growth(seq: list[NDArray[np.float64]], k: int, mat: NDArray[np.float64] | None = None) -> float:
    """``g'`` with ``T^2 W <= W + 2 g'`` pointwise for ``W = seq[k]``.

    Without ``mat`` the sequence must be the exact powers (``seq[k] = T^2 seq[k-2]``):
    ``g' = max_i (V_k(i) - V_{k-2}(i)) / 2``, since ``V_k <= V_{k-2} + 2 g'`` gives
    ``T^2 V_k <= T^2 V_{k-2} + 2 g' = V_k + 2 g'``. With ``mat`` (capped sequences, where
    ``seq[k]`` may lie below ``T^2 seq[k-2]``) ``T^2 W`` is computed:
    ``g' = max_i (T^2 W - W)(i) / 2``. ``+inf`` if ``T^2 W`` is finite where ``W`` is not.
    """
    if mat is None:
        a, b = seq[k], seq[k - 2]
    else:
        b = seq[k]
        a = maxplus_vec(maxplus_vec(b, mat), mat)
    fa = np.isfinite(a)
    if np.any(fa & ~np.isfinite(b)):
        return math.inf
    if not np.any(fa):
        return NEG
    return float(np.max(a[fa] - b[fa])) / 2.0


def growths(
    seq: list[NDArray[np.float64]], mat: NDArray[np.float64] | None = None
) -> dict[int, float]:
    """:func:`growth` at the last two steps (one per parity), for :func:`extend_powers`."""
    kmax = len(seq) - 1
    return {k: growth(seq, k, mat) for k in (kmax, kmax - 1) if k >= 2}


def extend_powers(
    seq: list[NDArray[np.float64]], n: int, growth: dict[int, float] | None = None
) -> NDArray[np.float64]:
    """Pointwise upper bound on ``V_n`` from ``V_0 .. V_K`` (``seq``) by the induction
    ``T^2 V_k <= V_k + 2 g'  =>  V_{k+2m} <= T^{2m} V_k <= V_k + 2 m g'`` (``T`` monotone,
    ``T(V + c) = T V + c``); ``growth`` from :func:`growths` (default: ``seq`` holds the
    exact powers)."""
    kmax = len(seq) - 1
    if n <= kmax:
        return seq[n]
    if growth is None:
        growth = growths(seq)
    best = np.full(seq[0].shape, np.inf)
    for k in (kmax, kmax - 1):
        if k < 2 or (n - k) % 2:
            continue
        g = growth[k]
        if g == NEG:
            return np.full(seq[0].shape, NEG)
        if math.isfinite(g):
            best = np.minimum(best, seq[k] + (n - k) * g)
    return best
