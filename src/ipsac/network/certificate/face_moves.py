"""The relaxed moves of the face DP: hops between faces, through the outside state.

Step 9 of the certificate (derivation: ``docs/theory/network-certificate.md``). A slot's
move is ``H`` hops of :class:`~ipsac.network.certificate.faces.FaceLattice`; each hop
gathers the largest value over a face's neighbours, in float32 rounded up
(:func:`round_up`: a max is exact, so the DP stays an upper bound). The sparse variant
computes only the faces a finite value can reach (the pruned DPs of step 11), and
:func:`reach_limits` drops the faces no trajectory from ``q_I`` / to ``q_F`` can
occupy at a slot ((J-12e), (J-12f)).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.network.certificate.cells import _NEG
from ipsac.network.certificate.faces import FaceLattice, polygon_dist2
from ipsac.network.scenario import Scenario

__all__ = [
    "round_up",
    "hop_values",
    "gather_max",
    "hops_to",
    "relaxed_move",
    "sparse_move",
    "reach_limits",
]


def round_up(x: NDArray[np.float64]) -> NDArray[np.float32]:
    """``x >= 0`` (or ``-inf``) in float32, C-contiguous, never below ``x``.

    ``x (1 + 2^-22)`` rounded to the nearest float32 is at least
    ``x (1 + 2^-22)(1 - 2^-24) >= x``, so a max-plus DP on these stays an upper bound
    (every value of the DP is a sum of rewards ``>= 0``); the inflation is at most
    ``2^-22`` per slot, below ``2e-5`` relative over 80 slots.
    """
    return np.multiply(x, 1.0 + 2.0**-22).astype(np.float32, order="C")


def hop_values(
    nbr: NDArray[np.intp], V: NDArray[np.float64], k: int, rows=None
) -> NDArray[np.float64]:
    """``k`` hops on (sets, faces) values, gathering face rows of float32 (a max is exact).

    ``nbr``: the lattice's neighbours transposed, (D, F); ``rows``: return only these faces.
    """
    W32 = round_up(V.T)  # (F, S'), every value rounded up
    for _ in range(k):
        W32 = gather_max(W32, nbr)
    if rows is not None:
        W32 = W32[rows]
    return W32.T.astype(np.float64, order="C")


#: Fewest faces a hop must fill before :func:`gather_max` shares it between threads.
_THREAD_ROWS = 8192


def gather_max(W32: NDArray[np.float32], idx: NDArray[np.intp], pool=None) -> NDArray[np.float32]:
    """``max_d W32[idx[d]]`` (rows of float32), on the threads of ``pool`` if given (numpy releases the GIL)."""

    def part(cols: NDArray[np.intp]) -> NDArray[np.float32]:
        acc = np.take(W32, cols[0], axis=0)
        buf = np.empty_like(acc)
        for row in cols[1:]:
            np.take(W32, row, axis=0, out=buf)
            np.maximum(acc, buf, out=acc)
        return acc

    if pool is None or idx.shape[1] < _THREAD_ROWS:
        return part(idx)
    chunks = np.array_split(np.arange(idx.shape[1]), pool._max_workers)
    return np.concatenate(list(pool.map(lambda c: part(idx[:, c]), chunks)))


def hops_to(
    nbr: NDArray[np.intp],
    W32: NDArray[np.float32],
    have: NDArray[np.intp],
    k: int,
    rows: NDArray[np.intp] | None = None,
    pool=None,
) -> NDArray[np.float64]:
    """``k >= 1`` hops on rows of float32 (faces, sets), each computed only where a value can be finite.

    ``have``: the faces where ``W32`` is finite. After hop ``i`` a face can hold a
    finite value only within ``i`` hops of those: each hop fills those faces (the
    others stay ``-inf``), the last one only those of ``rows`` (None: every face).
    Returns (sets, rows) values.
    """
    F = nbr.shape[1]
    sub = nbr[:, have]  # the neighbours of the faces filled
    for i in range(k):
        reach = np.zeros(F, dtype=bool)  # (moves are symmetric)
        reach[sub] = True
        if i == k - 1 and rows is not None:
            pos = np.flatnonzero(reach[rows])
            r = rows[pos]
        else:
            r = pos = np.flatnonzero(reach)
        sub = nbr[:, r]
        acc = gather_max(W32, sub, pool)
        if i < k - 1:
            W32 = np.full_like(W32, -np.inf)
            W32[r] = acc
    out = np.full((W32.shape[1], F if rows is None else rows.size), _NEG)
    out[:, pos] = acc.T
    return out


def relaxed_move(
    lat: FaceLattice, nbr: NDArray[np.intp], V: NDArray[np.float64], out: NDArray[np.float64]
):
    """One relaxed move between slots (``lat.hops`` hops), through the outside state too."""
    band = lat.band
    W = hop_values(nbr, V, lat.hops)
    bandmax = V[:, band].max(axis=1) if band.any() else np.full(len(out), _NEG)
    W[:, band] = np.maximum(W[:, band], out[:, None])
    return W, np.maximum(out, bandmax)


def sparse_move(
    lat: FaceLattice,
    nbr: NDArray[np.intp],
    V: NDArray[np.float64],
    at: NDArray[np.intp] | None,
    out: NDArray[np.float64],
    rows: NDArray[np.intp] | None,
    sets: NDArray[np.intp],
    pool=None,
):
    """:func:`relaxed_move` from values ``V`` (sets, faces ``at``; None: every face; ``-inf`` elsewhere) onto ``rows``.

    Computes the faces' values of ``sets`` only (the others ``-inf`` but for what the
    outside state brings; the outside state's own values are computed for all), and
    only where they can be finite (:func:`hops_to`). Returns (sets, rows) values
    (``rows`` None: every face) and the outside state's.
    """
    F = lat.size
    if sets.size & (sets.size - 1):  # rows of 1, 2, 4, 8, ... floats gather fastest
        sets = np.r_[sets, np.full((1 << sets.size.bit_length()) - sets.size, sets[-1])]
    Vs = V[sets]
    fin = np.isfinite(Vs).any(axis=0)
    have = np.flatnonzero(fin) if at is None else at[fin]
    W = np.full((V.shape[0], F if rows is None else rows.size), _NEG)
    if have.size:
        W32 = np.full((F, sets.size), -np.inf, dtype=np.float32)
        W32[have] = round_up(Vs[:, fin].T)
        W[sets] = hops_to(nbr, W32, have, lat.hops, rows, pool)
    inb = lat.band if rows is None else lat.band[rows]
    src = lat.band if at is None else lat.band[at]
    bandmax = V[:, src].max(axis=1) if src.any() else np.full(len(out), _NEG)
    W[:, inb] = np.maximum(W[:, inb], out[:, None])
    return W, np.maximum(out, bandmax)


def reach_limits(
    sc: Scenario, lat: FaceLattice, start: ArrayLike | None, end: ArrayLike | None, slots: int
):
    """Which faces a trajectory of ``slots`` slots from ``start`` to ``end`` can occupy at slot ``t``.

    Slot ``t`` lies within ``t V_max dt`` of ``start`` and ``(slots - 1 - t) V_max dt``
    of ``end`` (J-12e, J-12f), so its face's nearest point does too: a face farther
    holds no slot of any feasible trajectory, and dropping it removes no relaxed path
    that a feasible one maps to. Returns ``t -> bool (F,)``, or None with neither end given.
    """
    ends = [
        (np.asarray(q, dtype=float).reshape(1, 2), k)
        for q, k in ((start, 0), (end, 1))
        if q is not None
    ]
    if not ends:
        return None
    dist = [(np.sqrt(polygon_dist2(lat, q)[0]), k) for q, k in ends]
    tol = 1e-9 * sc.step + 1e-9

    def within(t: int) -> NDArray[np.bool_]:
        ok = np.ones(lat.size, dtype=bool)
        for d, k in dist:
            ok &= d <= (t if k == 0 else slots - 1 - t) * sc.step * (1 + 1e-12) + tol
        return ok

    return within
