"""The relaxed dynamic programme of the network upper bound, on cells and on triangles.

Steps 2, 5 and 8 of the argument in :mod:`ipsac.network.certificate.certify` (written out there with
the journal's equation numbers (J-n); model in ``docs/network.md``): the one-frame DP
over (cell, targets already sensed) at fixed Lagrange multipliers (``_frame_dp``,
:func:`lagrangian_bound`) and its refinement to the four triangles of a cell
(:func:`triangle_index`, :func:`triangle_moves`, :func:`triangle_bound`). The
lattice and the rewards come from :mod:`ipsac.network.certificate.cells`; the dual
minimization and the driver :func:`ipsac.network.certificate.certify.upper_bound` use these. Every
public name is re-exported by :mod:`ipsac.network.certificate.certify`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.certificate.cells import (
    _NEG,
    CellLattice,
    CellRewards,
    cell_rewards,
    relaxed_moves,
    sensing_step,
)
from ipsac.network.scenario import Scenario


# ----------------------------------------------------------------------- the DP
@dataclass(frozen=True)
class _DPResult:
    value: float  # relaxed objective (1/N_L) sum weighted rewards - R_th sum lambda
    served: NDArray[np.float64]  # (K,) (1/N_L) sum of optimistic R_k over slots serving k (path)
    path: NDArray[np.int_] | None  # (N_L, 2) cell indices, (-1, -1) = outside
    users: NDArray[np.int_] | None  # (N_L,) served user (-1 none)
    targets: NDArray[np.int_] | None  # (N_L,) sensed target (-1 none)
    uses_outside: bool


def _frame_dp(
    sc: Scenario,
    lat: CellLattice,
    rw: CellRewards,
    lam: NDArray[np.float64],
    backtrack: bool,
    start: tuple[int, int] | None = None,
    end: tuple[int, int] | None = None,
) -> _DPResult:
    """Maximize the Lagrangian over relaxed one-frame paths (steps 2-6).

    ``start`` / ``end``: cell indices the first / last slot must be in (None: free).
    """
    from scipy.ndimage import maximum_filter

    K, J, n = sc.num_users, sc.num_targets, sc.slots_per_frame
    wgt = 1.0 + lam
    cw = wgt[:, None, None] * rw.comm
    comm = cw.max(axis=0)
    comm_k = cw.argmax(axis=0)
    iw = wgt[:, None, None, None] * rw.isac  # (K, J, nx, ny)
    sens = np.maximum(
        iw.max(axis=0), np.where(np.isfinite(rw.isac[0]), 0.0, _NEG)
    )  # serve nobody: 0
    sens_k = np.where(iw.max(axis=0) > 0, iw.argmax(axis=0), -1)
    cwo = wgt * rw.comm_out
    comm_o = cwo.max()
    iwo = wgt[:, None] * rw.isac_out
    sens_o = np.maximum(iwo.max(axis=0), np.where(np.isfinite(rw.isac_out[0]), 0.0, _NEG))

    S = 1 << J
    full = S - 1
    members = [[j for j in range(J) if s >> j & 1] for s in range(S)]
    fp = lat.footprint[None]
    b = lat.band
    band = np.zeros(lat.shape, dtype=bool)
    band[:b, :] = band[-b:, :] = band[:, :b] = band[:, -b:] = True

    V = np.full((S,) + lat.shape, _NEG)
    out = np.full(S, _NEG)
    V[0] = comm
    out[0] = comm_o
    for j in range(J):
        V[1 << j] = sens[j]
        out[1 << j] = sens_o[j]
    if start is not None:
        keep = np.full(lat.shape, _NEG)
        keep[start] = 0.0
        V = V + keep[None]
        out[:] = _NEG
    endmask = None
    if end is not None:
        endmask = np.full(lat.shape, _NEG)
        endmask[end] = 0.0
    stored = [V.astype(np.float32)] if backtrack else None
    stored_out = [out.copy()] if backtrack else None
    for _ in range(1, n):
        W = maximum_filter(V, footprint=fp, mode="constant", cval=_NEG)
        bandmax = np.where(band[None], V, _NEG).reshape(S, -1).max(axis=1)
        W = np.where(band[None], np.maximum(W, out[:, None, None]), W)
        Wo = np.maximum(out, bandmax)
        V, out = sensing_step(W, Wo, comm, sens, comm_o, sens_o)
        if backtrack:
            stored.append(V.astype(np.float32))
            stored_out.append(out.copy())
    if endmask is not None:
        V = V + endmask[None]
        out[:] = _NEG
    best_in = V[full].max()
    total = max(best_in, out[full])
    if not np.isfinite(total):
        # the relaxation has no feasible point, so neither has (J-12)
        raise InfeasibleError(
            "bound: no relaxed path senses every target within the frame"
            + ("" if start is None and end is None else " from the start / to the end")
            + "; since every feasible frame is a relaxed path, (J-12) is infeasible"
        )
    value = total / n - sc.min_rate * lam.sum()
    if not backtrack:
        return _DPResult(
            value=float(value),
            served=np.zeros(K),
            path=None,
            users=None,
            targets=None,
            uses_outside=False,
        )

    # Backtrack one maximizing path on the stored (float32) values: for the subgradient only.
    moves = lat.moves
    nx, ny = lat.shape
    path = np.full((n, 2), -1)
    users = np.full(n, -1)
    targets = np.full(n, -1)
    s = full
    cell = None if out[full] > best_in else np.unravel_index(np.argmax(V[full]), lat.shape)
    for t in range(n - 1, -1, -1):
        # the reward taken at slot t in state (cell, s), choose the action and predecessor
        best = None
        cand_actions = [(-1, s)] + [(j, s ^ (1 << j)) for j in members[s]]
        for j, prev in cand_actions:
            if t == 0:
                if prev != 0:
                    continue
                rew = (
                    (comm_o if j < 0 else sens_o[j])
                    if cell is None
                    else (comm[cell] if j < 0 else sens[j][cell])
                )
                score = rew
                pred = None
                if best is None or score > best[0]:
                    best = (score, j, prev, pred)
                continue
            rew = (
                (comm_o if j < 0 else sens_o[j])
                if cell is None
                else (comm[cell] if j < 0 else sens[j][cell])
            )
            if not np.isfinite(rew):
                continue
            # predecessors: cells within a move (or the outside state on the band)
            if cell is None:
                vals = np.where(band, stored[t - 1][prev], _NEG)
                idx = int(np.argmax(vals))
                cand = [
                    (float(vals.flat[idx]), np.unravel_index(idx, lat.shape)),
                    (stored_out[t - 1][prev], None),
                ]
            else:
                pi = cell[0] - moves[:, 0]
                pj = cell[1] - moves[:, 1]
                okm = (pi >= 0) & (pi < nx) & (pj >= 0) & (pj < ny)
                vals = stored[t - 1][prev][pi[okm], pj[okm]]
                k = int(np.argmax(vals)) if vals.size else -1
                cand = [(float(vals[k]), (int(pi[okm][k]), int(pj[okm][k])))] if vals.size else []
                if band[cell]:
                    cand.append((stored_out[t - 1][prev], None))
            for v, pc in cand:
                score = v + rew
                if best is None or score > best[0]:
                    best = (score, j, prev, pc)
        _, j, prev, pc = best
        if cell is not None:
            path[t] = cell
            if j < 0:
                users[t] = comm_k[cell]
            else:
                targets[t] = j
                users[t] = sens_k[j][cell]
        else:
            users[t] = (
                int(np.argmax(cwo))
                if j < 0
                else (int(np.argmax(iwo[:, j])) if iwo[:, j].max() > 0 else -1)
            )
            targets[t] = j
        s, cell = prev, pc
    served = np.zeros(K)
    for t in range(n):
        k = users[t]
        if k < 0:
            continue
        if path[t, 0] < 0:
            served[k] += rw.comm_out[k] if targets[t] < 0 else rw.isac_out[k, targets[t]]
        else:
            ij = tuple(path[t])
            served[k] += rw.comm[(k,) + ij] if targets[t] < 0 else rw.isac[(k, targets[t]) + ij]
    return _DPResult(
        value=float(value),
        served=served / n,
        path=path,
        users=users,
        targets=targets,
        uses_outside=bool((path[:, 0] < 0).any()),
    )


# ----------------------------------------------------------------------- triangle refinement
def triangle_index(lat: CellLattice, q: ArrayLike) -> NDArray[np.int_]:
    """``(i, j, a, b)`` of scene positions (..., 2): cell and the triangle of it (step 8).

    ``a = floor((x + y)/h) - i - j`` and ``b = floor((x - y)/h) - i + j + 1``, both
    in {0, 1}, in the lattice's frame: the cell's two diagonals cut it into four
    triangles.
    """
    p = (lat.to_frame(q) - np.asarray(lat.origin)) / lat.spacing
    i = np.floor(p[..., 0]).astype(int)
    j = np.floor(p[..., 1]).astype(int)
    a = np.floor(p[..., 0] + p[..., 1]).astype(int) - i - j
    b = np.floor(p[..., 0] - p[..., 1]).astype(int) - i + j + 1
    return np.stack([i, j, np.clip(a, 0, 1), np.clip(b, 0, 1)], axis=-1)


def triangle_moves(
    step: float, spacing: float
) -> dict[tuple[int, int, int, int], NDArray[np.int_]]:
    """Cell moves ``(di, dj)`` allowed from triangle ``(a, b)`` to triangle ``(a2, b2)`` (step 8).

    Returns
    -------
    dict
        ``(a, b, a2, b2) -> ndarray (P, 2)``: the moves of :func:`relaxed_moves`
        that also keep ``floor((x +- y)/h)`` within ``ceil(sqrt(2) V_max dt / h)``.
    """
    base = relaxed_moves(step, spacing)
    lim = math.ceil(math.sqrt(2.0) * step / spacing - 1e-12)
    out = {}
    for a, b, a2, b2 in itertools.product((0, 1), repeat=4):
        dk = base[:, 0] + base[:, 1] + a2 - a
        dl = base[:, 0] - base[:, 1] + b2 - b
        out[(a, b, a2, b2)] = base[(np.abs(dk) <= lim) & (np.abs(dl) <= lim)]
    return out


def _footprint(moves: NDArray[np.int_], r: int) -> NDArray[np.bool_]:
    fp = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
    fp[moves[:, 0] + r, moves[:, 1] + r] = True
    return fp


def triangle_bound(
    sc: Scenario,
    lat: CellLattice,
    multipliers: ArrayLike,
    *,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
    rewards: CellRewards | None = None,
) -> float:
    """The one-frame relaxed DP on triangles (step 8): tighter than :func:`lagrangian_bound`.

    Same arguments and meaning as :func:`lagrangian_bound`; about 5 times its cost.
    """
    from scipy.ndimage import maximum_filter

    lam = np.asarray(multipliers, dtype=float)
    if lam.shape != (sc.num_users,) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(
            f"multipliers: need {sc.num_users} finite values >= 0, got {multipliers!r}"
        )
    rw = cell_rewards(sc, lat) if rewards is None else rewards
    J, n = sc.num_targets, sc.slots_per_frame
    wgt = 1.0 + lam
    comm = (wgt[:, None, None] * rw.comm).max(axis=0)
    iw = (wgt[:, None, None, None] * rw.isac).max(axis=0)
    sens = np.maximum(iw, np.where(np.isfinite(rw.isac[0]), 0.0, _NEG))
    comm_o = (wgt * rw.comm_out).max()
    sens_o = np.maximum(
        (wgt[:, None] * rw.isac_out).max(axis=0), np.where(np.isfinite(rw.isac_out[0]), 0.0, _NEG)
    )
    S = 1 << J
    full = S - 1
    tm = triangle_moves(sc.step, lat.spacing)
    r = int(np.abs(lat.moves).max())
    # moves allowed between every pair of triangles, and the few extra ones per pair
    common = set.intersection(*[{tuple(v) for v in m} for m in tm.values()])
    fp_common = _footprint(np.array(sorted(common)).reshape(-1, 2), r)[None]
    fps = {}
    for key, m in tm.items():
        extra = np.array([v for v in map(tuple, m) if v not in common]).reshape(-1, 2)
        if len(extra):
            fps[key] = _footprint(extra, r)[None]
    b = lat.band
    band = np.zeros(lat.shape, dtype=bool)
    band[:b, :] = band[-b:, :] = band[:, :b] = band[:, -b:] = True
    T = 4  # triangles (a, b) -> 2 a + b
    V = np.full((T, S) + lat.shape, _NEG)
    out = np.full(S, _NEG)
    V[:, 0] = comm
    out[0] = comm_o
    for j in range(J):
        V[:, 1 << j] = sens[j]
        out[1 << j] = sens_o[j]
    if start is not None:
        i0, j0, a0, b0 = triangle_index(lat, start)
        keep = np.full((T,) + lat.shape, _NEG)
        keep[2 * a0 + b0, i0, j0] = 0.0
        V = V + keep[:, None]
        out[:] = _NEG
    for _ in range(1, n):
        W = np.broadcast_to(
            maximum_filter(V.max(axis=0), footprint=fp_common, mode="constant", cval=_NEG), V.shape
        ).copy()
        for (a, bb, a2, b2), fp in fps.items():
            np.maximum(
                W[2 * a2 + b2],
                maximum_filter(V[2 * a + bb], footprint=fp, mode="constant", cval=_NEG),
                out=W[2 * a2 + b2],
            )
        Vmax = V.max(axis=0)  # (S, nx, ny)
        bandmax = np.where(band[None], Vmax, _NEG).reshape(S, -1).max(axis=1)
        W = np.where(band[None, None], np.maximum(W, out[None, :, None, None]), W)
        Wo = np.maximum(out, bandmax)
        V, out = sensing_step(W, Wo, comm, sens, comm_o, sens_o, axis=1)
    if end is not None:
        i1, j1, a1, b1 = triangle_index(lat, end)
        total = V[2 * a1 + b1, full, i1, j1]
    else:
        total = max(V[:, full].max(), out[full])
    if not np.isfinite(total):
        raise InfeasibleError(
            "bound: no relaxed triangle path senses every target within the frame; "
            "(J-12) is infeasible"
        )
    return float(total / n - sc.min_rate * lam.sum())


def lagrangian_bound(
    sc: Scenario,
    lat: CellLattice,
    multipliers: ArrayLike,
    *,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
    rewards: CellRewards | None = None,
) -> float:
    """The relaxed one-frame DP's value at fixed multipliers (steps 2-6 of the module docstring).

    Parameters
    ----------
    sc : Scenario
    lat : CellLattice
    multipliers : array_like, shape (K,)
        QoS multipliers ``lambda_k >= 0``.
    start, end : array_like, shape (2,), optional
        Positions [m] the frame's first / last slot must take (None: free).
    rewards : CellRewards, optional
        Precomputed :func:`cell_rewards` of ``lat``.

    Returns
    -------
    float
        Upper bound on the average rate [bit/s/Hz] of every frame feasible for the
        one-frame problem (F) with those endpoint constraints.
    """
    lam = np.asarray(multipliers, dtype=float)
    if lam.shape != (sc.num_users,) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(
            f"multipliers: need {sc.num_users} finite values >= 0, got {multipliers!r}"
        )
    rw = cell_rewards(sc, lat) if rewards is None else rewards
    return _frame_dp(sc, lat, rw, lam, False, _cell(lat, start), _cell(lat, end)).value


def _cell(lat: CellLattice, q: ArrayLike | None) -> tuple[int, int] | None:
    if q is None:
        return None
    c = lat.cell_of(q)
    if not (0 <= c[0] < lat.shape[0] and 0 <= c[1] < lat.shape[1]):
        raise ParameterError(f"position {np.asarray(q).tolist()} lies outside the lattice's box")
    return (int(c[0]), int(c[1]))
