"""Step 1 of the scheme ``optimal``: the lattice DP with true moves.

:func:`true_moves` (the lattice vectors no longer than ``V_max dt``) and
:func:`lattice_trajectory` (the DP over (point, targets sensed in the frame) with
the true rates weighted by per-frame QoS multipliers), as described in
:mod:`ipsac.network.schemes.optimal`, which re-exports both.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import maximum_filter

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network import model
from ipsac.network.certificate.cells import reachable_box
from ipsac.network.scenario import Scenario

_NEG = -np.inf


def true_moves(step: float, spacing: float) -> NDArray[np.int_]:
    """Lattice vectors ``(di, dj)`` with ``h sqrt(di^2 + dj^2) <= V_max dt``, shape (P, 2)."""
    r = int(math.floor(step / spacing + 1e-12))
    g = np.arange(-r, r + 1)
    di, dj = np.meshgrid(g, g, indexing="ij")
    ok = spacing * np.hypot(di, dj) <= step * (1.0 + 1e-12)
    return np.stack([di[ok], dj[ok]], axis=-1)


class _Grid:
    """Lattice points ``q_I + h R(angle) (i - i0, j - j0)`` over a box (in the rotated frame).

    The box is the scene's plus ``margin``, cut to the reachable region
    (:func:`ipsac.network.certificate.cells.reachable_box`, plus a move).
    """

    def __init__(self, sc: Scenario, spacing: float, margin: float, angle: float = 0.0):
        q0 = sc.start_xy
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, -s], [s, c]])  # lattice frame -> plane
        pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy[None], sc.end_xy[None]])
        loc = (pts - q0) @ rot  # coordinates in the lattice frame
        r_lo, r_hi = reachable_box(sc, angle)  # no feasible path leaves it (J-12e, J-12f)
        shift = q0 @ rot
        lo = np.maximum(loc.min(axis=0) - margin, r_lo - shift - sc.step)
        hi = np.minimum(loc.max(axis=0) + margin, r_hi - shift + sc.step)
        self.h = spacing
        self.i0 = np.floor(-lo / spacing).astype(int)
        n = self.i0 + np.floor(hi / spacing).astype(int) + 1
        self.shape = (int(n[0]), int(n[1]))
        ii, jj = np.meshgrid(
            np.arange(self.shape[0]) - self.i0[0],
            np.arange(self.shape[1]) - self.i0[1],
            indexing="ij",
        )
        self.points = q0 + spacing * np.stack([ii, jj], axis=-1) @ rot.T
        self.moves = true_moves(sc.step, spacing)
        r = int(np.abs(self.moves).max())
        fp = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
        fp[self.moves[:, 0] + r, self.moves[:, 1] + r] = True
        self.footprint = fp


def _rewards(sc: Scenario, pts: NDArray[np.float64], lam: NDArray[np.float64]):
    """Weighted true rewards: comm (..., ), sense (J, ...) with -inf where infeasible."""
    wgt = 1.0 + lam
    rc = model.comm_rate(sc, pts) * wgt  # (..., K)
    ri = model.isac_rate(sc, pts)  # (..., K, J)
    feas = model.sensing_feasible(sc, pts)  # (..., J)
    ri = np.where(np.isnan(ri), 0.0, ri) * wgt[:, None]
    sens = np.where(feas, np.maximum(ri.max(axis=-2), 0.0), _NEG)
    return rc.max(axis=-1), np.moveaxis(sens, -1, 0)


def _best_pred(arr: NDArray[np.float64], cell, g: _Grid):
    """Cell within one move of ``cell`` maximizing ``arr`` (None if none is finite)."""
    pi = cell[0] - g.moves[:, 0]
    pj = cell[1] - g.moves[:, 1]
    ok = (pi >= 0) & (pi < g.shape[0]) & (pj >= 0) & (pj < g.shape[1])
    vals = arr[pi[ok], pj[ok]]
    if vals.size == 0 or not np.isfinite(vals.max()):
        return None
    k = int(np.argmax(vals))
    return (int(pi[ok][k]), int(pj[ok][k]))


def lattice_trajectory(
    sc: Scenario,
    spacing: float,
    multipliers: ArrayLike,
    *,
    margin: float = 30.0,
    angle: float = 0.0,
) -> tuple[NDArray[np.float64], float]:
    """Best lattice trajectory for the Lagrangian with per-frame multipliers (step 1).

    Parameters
    ----------
    sc : Scenario
    spacing : float
        Lattice spacing ``h`` [m] (at most ``V_max dt``).
    multipliers : array_like, shape (L, K)
        ``lambda_lk >= 0`` weighting user k's rate in frame l by ``1 + lambda_lk``.
    margin : float
        Box of the lattice: bounding box of the scene plus this [m], cut to the
        reachable region.
    angle : float
        Rotation of the lattice about ``q_I`` [rad]: lengths are unchanged, so its
        paths are feasible too; the directions it flies at full speed turn with it.

    Returns
    -------
    q : ndarray, shape (N, 2)
        A feasible trajectory (speed, start, end) [m].
    value : float
        Its weighted DP value (sum over slots, not averaged).

    Raises
    ------
    InfeasibleError
        If no lattice path senses every target in every frame and reaches ``q_F``.
    """
    lam = np.asarray(multipliers, dtype=float)
    L, K, N = sc.num_frames, sc.num_users, sc.num_slots
    if lam.shape != (L, K):
        raise ParameterError(f"multipliers: expected shape ({L}, {K}), got {lam.shape}")
    if spacing > sc.step:
        raise ParameterError(f"spacing: must not exceed V_max dt = {sc.step:g} m, got {spacing!r}")
    dp = _LatticeDP(sc, _Grid(sc, spacing, margin, angle), lam)
    V, checkpoints = dp.forward()
    value, cell, s = dp.best_end(V)
    path = dp.backtrack(checkpoints, cell, s)
    q = dp.g.points[path[:, 0], path[:, 1]]
    q[0] = sc.start_xy
    q[N - 1] = sc.end_xy
    return q, float(value)


class _LatticeDP:
    """The DP of :func:`lattice_trajectory` on the lattice ``g``: its step, the last slot, the backtrack."""

    def __init__(self, sc: Scenario, g: _Grid, lam: NDArray[np.float64]):
        L, J = sc.num_frames, sc.num_targets
        self.sc, self.g = sc, g
        self.S = 1 << J
        self.full = self.S - 1
        self.members = [[j for j in range(J) if s >> j & 1] for s in range(self.S)]
        self.rew = [_rewards(sc, g.points, lam[l]) for l in range(L)]
        self.end_c, self.end_s = zip(*[_rewards(sc, sc.end_xy, lam[l]) for l in range(L)])
        self.near_end = np.linalg.norm(g.points - sc.end_xy, axis=-1) <= sc.step * (1 + 1e-12)
        self.fp = g.footprint[None]

    def step(self, V, comm, sens, reset: bool):
        """One slot: a true move of the values ``V`` (sets, lattice), then the slot's reward."""
        g, S, full = self.g, self.S, self.full
        if reset:  # a new frame: only the full set carries over
            W0 = maximum_filter(V[full], footprint=g.footprint, mode="constant", cval=_NEG)
            W = np.full_like(V, _NEG)
            W[0] = W0
        else:
            W = maximum_filter(V, footprint=self.fp, mode="constant", cval=_NEG)
        new = W + comm[None]
        for s in range(1, S):
            for j in self.members[s]:
                np.maximum(new[s], W[s ^ (1 << j)] + sens[j], out=new[s])
        return new

    def forward(self):
        """Slots 0 (``q_I``, a lattice point) to ``N - 2``: the values, and each frame's first."""
        sc, g, rew = self.sc, self.g, self.rew
        nl = sc.slots_per_frame
        V = np.full((self.S,) + g.shape, _NEG)
        i0 = tuple(g.i0)
        comm0, sens0 = rew[0][0][i0], rew[0][1][(slice(None),) + i0]
        V[0][i0] = comm0
        for j in range(sc.num_targets):
            V[1 << j][i0] = sens0[j]
        checkpoints = {0: V.copy()}
        for n in range(1, sc.num_slots - 1):
            l = n // nl
            V = self.step(V, rew[l][0], rew[l][1], reset=(n % nl == 0))
            if n % nl == 0:
                checkpoints[n] = V.copy()
        return V, checkpoints

    def best_end(self, V):
        """The last slot, ``q_F``, from the lattice points within a move of it: (value, cell, set)."""
        J, S, full, g = self.sc.num_targets, self.S, self.full, self.g
        l = self.sc.num_frames - 1
        best: tuple[float, tuple | None, int | None] = (_NEG, None, None)
        for s_prev in range(S):
            cand = np.where(self.near_end, V[s_prev], _NEG)
            if not np.isfinite(cand.max()):
                continue
            idx = np.unravel_index(np.argmax(cand), g.shape)
            add = [(-1, s_prev)] + [(j, s_prev | (1 << j)) for j in range(J) if not s_prev >> j & 1]
            for j, s_new in add:
                if s_new != full:
                    continue
                r = self.end_c[l] if j < 0 else self.end_s[l][j]
                if np.isfinite(r) and cand[idx] + r > best[0]:
                    best = (cand[idx] + r, idx, s_prev)
        if not np.isfinite(best[0]):
            raise InfeasibleError(
                "optimal: no lattice trajectory senses every target in every frame "
                "and reaches the end; try a finer lattice"
            )
        return best

    def back_slot(self, prev, cell, s: int, comm, sens):
        """The predecessor (cell, set) of (``cell``, ``s``) on the values ``prev`` of the slot before."""
        g = self.g
        opts = [(prev[s], s, comm[cell])] + [
            (prev[s ^ (1 << j)], s ^ (1 << j), sens[j][cell]) for j in self.members[s]
        ]
        bv, bc, bs = _NEG, None, None
        for arr, sp, r in opts:
            c = _best_pred(arr, cell, g)
            if c is not None and arr[c] + r > bv:
                bv, bc, bs = arr[c] + r, c, sp
        return bc, bs

    def backtrack(self, checkpoints, cell, s):
        """The lattice path (N, 2), frame by frame, recomputing each frame's values from its checkpoint."""
        sc, g, rew, full = self.sc, self.g, self.rew, self.full
        N, nl = sc.num_slots, sc.slots_per_frame
        path = np.zeros((N, 2), dtype=int)
        starts = sorted(checkpoints)
        first_cell = None
        for f in range(len(starts) - 1, -1, -1):
            fs = starts[f]
            fe = (starts[f + 1] - 1) if f + 1 < len(starts) else N - 2
            store = [checkpoints[fs]]
            for n in range(fs + 1, fe + 1):
                store.append(self.step(store[-1], rew[n // nl][0], rew[n // nl][1], reset=False))
            if first_cell is not None:  # end of this frame: predecessor of the next frame's first
                cell, s = _best_pred(store[-1][full], first_cell, g), full
            for n in range(fe, fs, -1):
                path[n] = cell
                comm, sens = rew[n // nl]
                cell, s = self.back_slot(store[n - fs - 1], cell, s, comm, sens)
            path[fs] = cell
            first_cell = cell
        return path
