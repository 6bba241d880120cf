"""The relaxed dynamic programme of the network certificate, on cells and on triangles.

Steps 2, 5 and 8 of the certificate (derivation, with the journal's equation numbers
(J-n): ``docs/theory/network-certificate.md``): the one-frame DP over (cell, targets
already sensed) at fixed Lagrange multipliers (:func:`frame_dp`,
:func:`lagrangian_bound`), with a maximizing path for the dual method's subgradient,
and its refinement to the four triangles of a cell (:func:`triangle_index`,
:func:`triangle_moves`, :func:`triangle_bound`). The lattice and the rewards come from
:mod:`ipsac.network.certificate.cells`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import maximum_filter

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
class DPResult:
    """One cell DP's value and, when backtracked, a maximizing relaxed path.

    Attributes
    ----------
    value : float
        Relaxed objective ``(1/N_L) sum weighted rewards - R_th sum lambda`` [bit/s/Hz].
    served : ndarray, shape (K,)
        ``(1/N_L)`` sum of the optimistic ``R_k`` over the path's slots serving ``k``.
    path : ndarray, shape (N_L, 2), optional
        Cell indices, ``(-1, -1)`` for the outside state.
    users, targets : ndarray, shape (N_L,), optional
        Served user and sensed target of each slot (-1: none).
    uses_outside : bool
        Whether the path left the box.
    """

    value: float
    served: NDArray[np.float64]
    path: NDArray[np.int_] | None
    users: NDArray[np.int_] | None
    targets: NDArray[np.int_] | None
    uses_outside: bool


@dataclass(frozen=True)
class _SlotRewards:
    """A slot's rewards at weights ``1 + lambda`` (step 2), per cell and outside, with the users taking them."""

    comm: NDArray[np.float64]  # (nx, ny) best weighted serve-only reward
    comm_k: NDArray[np.intp]  # (nx, ny) its user
    sens: NDArray[np.float64]  # (J, nx, ny) best weighted sensing reward (serve nobody: 0)
    sens_k: NDArray[np.intp]  # (J, nx, ny) its user (-1: nobody)
    cwo: NDArray[np.float64]  # (K,) weighted serve-only rewards outside
    comm_o: float
    iwo: NDArray[np.float64]  # (K, J) weighted sensing rewards outside
    sens_o: NDArray[np.float64]  # (J,)


def _slot_rewards(rw: CellRewards, lam: NDArray[np.float64]) -> _SlotRewards:
    wgt = 1.0 + lam
    cw = wgt[:, None, None] * rw.comm
    iw = wgt[:, None, None, None] * rw.isac  # (K, J, nx, ny)
    cwo = wgt * rw.comm_out
    iwo = wgt[:, None] * rw.isac_out
    return _SlotRewards(
        comm=cw.max(axis=0),
        comm_k=cw.argmax(axis=0),
        sens=np.maximum(iw.max(axis=0), np.where(np.isfinite(rw.isac[0]), 0.0, _NEG)),
        sens_k=np.where(iw.max(axis=0) > 0, iw.argmax(axis=0), -1),
        cwo=cwo,
        comm_o=cwo.max(),
        iwo=iwo,
        sens_o=np.maximum(iwo.max(axis=0), np.where(np.isfinite(rw.isac_out[0]), 0.0, _NEG)),
    )


def _band(lat: CellLattice) -> NDArray[np.bool_]:
    """Cells within the largest relaxed move of the box's border (joined to the outside, step 6)."""
    b = lat.band
    band = np.zeros(lat.shape, dtype=bool)
    band[:b, :] = band[-b:, :] = band[:, :b] = band[:, -b:] = True
    return band


def _forward(
    sc: Scenario,
    lat: CellLattice,
    r: _SlotRewards,
    start: tuple[int, int] | None,
    end: tuple[int, int] | None,
    backtrack: bool,
):
    """Step 5 forward: the values (sets, cells) and outside (sets,) after the last slot.

    With ``backtrack`` also every slot's values (float32) and outside values.
    """
    J, n = sc.num_targets, sc.slots_per_frame
    S = 1 << J
    fp = lat.footprint[None]
    band = _band(lat)
    V = np.full((S,) + lat.shape, _NEG)
    out = np.full(S, _NEG)
    V[0] = r.comm
    out[0] = r.comm_o
    for j in range(J):
        V[1 << j] = r.sens[j]
        out[1 << j] = r.sens_o[j]
    if start is not None:
        keep = np.full(lat.shape, _NEG)
        keep[start] = 0.0
        V = V + keep[None]
        out[:] = _NEG
    stored: list[NDArray[np.float32]] = [V.astype(np.float32)] if backtrack else []
    stored_out: list[NDArray[np.float64]] = [out.copy()] if backtrack else []
    for _ in range(1, n):
        W = maximum_filter(V, footprint=fp, mode="constant", cval=_NEG)
        bandmax = np.where(band[None], V, _NEG).reshape(S, -1).max(axis=1)
        W = np.where(band[None], np.maximum(W, out[:, None, None]), W)
        Wo = np.maximum(out, bandmax)
        V, out = sensing_step(W, Wo, r.comm, r.sens, r.comm_o, r.sens_o)
        if backtrack:
            stored.append(V.astype(np.float32))
            stored_out.append(out.copy())
    if end is not None:
        endmask = np.full(lat.shape, _NEG)
        endmask[end] = 0.0
        V = V + endmask[None]
        out[:] = _NEG
    return V, out, stored, stored_out


def _predecessors(lat: CellLattice, band, cell, prev_values, prev_out):
    """(value, cell) of the best predecessors of ``cell`` (None: outside) in a set's stored values."""
    if cell is None:
        vals = np.where(band, prev_values, _NEG)
        idx = int(np.argmax(vals))
        return [(float(vals.flat[idx]), np.unravel_index(idx, lat.shape)), (prev_out, None)]
    nx, ny = lat.shape
    moves = lat.moves
    pi = cell[0] - moves[:, 0]
    pj = cell[1] - moves[:, 1]
    okm = (pi >= 0) & (pi < nx) & (pj >= 0) & (pj < ny)
    vals = prev_values[pi[okm], pj[okm]]
    k = int(np.argmax(vals)) if vals.size else -1
    cand: list[tuple[float, tuple[int, int] | None]] = (
        [(float(vals[k]), (int(pi[okm][k]), int(pj[okm][k])))] if vals.size else []
    )
    if band[cell]:
        cand.append((prev_out, None))
    return cand


def _step_back(t: int, cell, s: int, J: int, lat: CellLattice, r: _SlotRewards, band, stored, so):
    """The best (score, target sensed or -1, previous set, previous cell) into (``cell``, ``s``) at ``t``."""
    best = None
    cand_actions = [(-1, s)] + [(j, s ^ (1 << j)) for j in range(J) if s >> j & 1]
    for j, prev in cand_actions:
        if t == 0 and prev != 0:
            continue
        rew = (
            (r.comm_o if j < 0 else r.sens_o[j])
            if cell is None
            else (r.comm[cell] if j < 0 else r.sens[j][cell])
        )
        if t == 0:
            if best is None or rew > best[0]:
                best = (rew, j, prev, None)
            continue
        if not np.isfinite(rew):
            continue
        # predecessors: cells within a move (or the outside state on the band)
        for v, pc in _predecessors(lat, band, cell, stored[t - 1][prev], so[t - 1][prev]):
            score = v + rew
            if best is None or score > best[0]:
                best = (score, j, prev, pc)
    assert best is not None  # the state was reached, so some action led to it
    return best


def _backtrack(sc: Scenario, lat: CellLattice, r: _SlotRewards, V, out, stored, stored_out):
    """One maximizing path on the stored (float32) values: for the subgradient only."""
    J, n = sc.num_targets, sc.slots_per_frame
    full = (1 << J) - 1
    band = _band(lat)
    path = np.full((n, 2), -1)
    users = np.full(n, -1)
    targets = np.full(n, -1)
    s = full
    cell = None if out[full] > V[full].max() else np.unravel_index(np.argmax(V[full]), lat.shape)
    for t in range(n - 1, -1, -1):
        # the reward taken at slot t in state (cell, s), choose the action and predecessor
        _, j, prev, pc = _step_back(t, cell, s, J, lat, r, band, stored, stored_out)
        if cell is not None:
            path[t] = cell
            if j < 0:
                users[t] = r.comm_k[cell]
            else:
                targets[t] = j
                users[t] = r.sens_k[j][cell]
        else:
            users[t] = (
                int(np.argmax(r.cwo))
                if j < 0
                else (int(np.argmax(r.iwo[:, j])) if r.iwo[:, j].max() > 0 else -1)
            )
            targets[t] = j
        s, cell = prev, pc
    return path, users, targets


def _served(rw: CellRewards, path, users, targets) -> NDArray[np.float64]:
    """Sum over the path's slots of the optimistic rate of the user served, per user (K,)."""
    served = np.zeros(rw.comm.shape[0])
    for t in range(path.shape[0]):
        k = users[t]
        if k < 0:
            continue
        if path[t, 0] < 0:
            served[k] += rw.comm_out[k] if targets[t] < 0 else rw.isac_out[k, targets[t]]
        else:
            ij = tuple(path[t])
            served[k] += rw.comm[(k,) + ij] if targets[t] < 0 else rw.isac[(k, targets[t]) + ij]
    return served


def frame_dp(
    sc: Scenario,
    lat: CellLattice,
    rw: CellRewards,
    lam: NDArray[np.float64],
    backtrack: bool,
    start: tuple[int, int] | None = None,
    end: tuple[int, int] | None = None,
) -> DPResult:
    """Maximize the Lagrangian over relaxed one-frame paths (steps 2-6).

    ``start`` / ``end``: cell indices the first / last slot must be in (None: free).
    ``backtrack``: also find a maximizing path (its QoS slack is the dual's subgradient).
    """
    K, J, n = sc.num_users, sc.num_targets, sc.slots_per_frame
    full = (1 << J) - 1
    r = _slot_rewards(rw, lam)
    V, out, stored, stored_out = _forward(sc, lat, r, start, end, backtrack)
    total = max(V[full].max(), out[full])
    if not np.isfinite(total):
        # the relaxation has no feasible point, so neither has (J-12)
        raise InfeasibleError(
            "bound: no relaxed path senses every target within the frame"
            + ("" if start is None and end is None else " from the start / to the end")
            + "; since every feasible frame is a relaxed path, (J-12) is infeasible"
        )
    value = total / n - sc.min_rate * lam.sum()
    if not backtrack:
        return DPResult(
            value=float(value),
            served=np.zeros(K),
            path=None,
            users=None,
            targets=None,
            uses_outside=False,
        )
    path, users, targets = _backtrack(sc, lat, r, V, out, stored, stored_out)
    return DPResult(
        value=float(value),
        served=_served(rw, path, users, targets) / n,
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


def _triangle_footprints(sc: Scenario, lat: CellLattice):
    """Step 8's moves as footprints: those allowed between every pair of triangles, and
    per pair ``(a, b, a2, b2)`` the few extra ones (only the pairs that have some)."""
    tm = triangle_moves(sc.step, lat.spacing)
    r = int(np.abs(lat.moves).max())
    common = set.intersection(*[{tuple(v) for v in m} for m in tm.values()])
    fp_common = _footprint(np.array(sorted(common)).reshape(-1, 2), r)[None]
    fps = {}
    for key, m in tm.items():
        extra = np.array([v for v in map(tuple, m) if v not in common]).reshape(-1, 2)
        if len(extra):
            fps[key] = _footprint(extra, r)[None]
    return fp_common, fps


def _triangle_move(V, out, fp_common, fps, band):
    """One relaxed move of the triangle values ``V`` (4, sets, nx, ny) and ``out`` (sets,)."""
    S = out.shape[0]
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
    return W, np.maximum(out, bandmax)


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
    lam = np.asarray(multipliers, dtype=float)
    if lam.shape != (sc.num_users,) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(
            f"multipliers: need {sc.num_users} finite values >= 0, got {multipliers!r}"
        )
    rw = cell_rewards(sc, lat) if rewards is None else rewards
    J, n = sc.num_targets, sc.slots_per_frame
    r = _slot_rewards(rw, lam)
    comm, sens, comm_o, sens_o = r.comm, r.sens, r.comm_o, r.sens_o
    S = 1 << J
    full = S - 1
    fp_common, fps = _triangle_footprints(sc, lat)
    band = _band(lat)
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
        W, Wo = _triangle_move(V, out, fp_common, fps, band)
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
    """The relaxed one-frame DP's value at fixed multipliers (steps 2-6).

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
    return frame_dp(sc, lat, rw, lam, False, _cell(lat, start), _cell(lat, end)).value


def _cell(lat: CellLattice, q: ArrayLike | None) -> tuple[int, int] | None:
    if q is None:
        return None
    c = lat.cell_of(q)
    if not (0 <= c[0] < lat.shape[0] and 0 <= c[1] < lat.shape[1]):
        raise ParameterError(f"position {np.asarray(q).tolist()} lies outside the lattice's box")
    return (int(c[0]), int(c[1]))
