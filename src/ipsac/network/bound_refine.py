"""Finer faces where they matter: the face DP pruned by a coarser one (step 11 of the bound).

Step 11 of the argument in :mod:`ipsac.network.bound` (the journal's equation numbers
(J-n); model in ``docs/network.md``). The face DP of step 9 on faces ``r`` times
smaller is about ``2 r^3`` times dearer (``r^2`` faces, ``r`` hops a slot), and most
of its states cannot lie on a path worth anything: far from the users, or sensing
at the wrong time. A coarser DP proves which, and the finer DP skips them.

**The argument.** Let ``fine = refine_lattice(coarse, r)``: the same families of
lines, every ``r``-th one a line of ``coarse``, over the same box, so every fine
face ``a`` lies in one coarse face ``C(a)`` (:func:`~ipsac.network.bound_faces.parent_faces`)
and both have the same exterior. Let ``P`` be a relaxed path of the fine DP (step 9,
with the chain of step 10), and ``C(P)`` the same slots on the parents (the outside
state and the endpoints map to themselves).

1. *``C(P)`` is a relaxed path of the coarse DP with slack.* A slot of ``P`` is
   ``r' <= r`` fine hops (the coarse lattice has one hop a slot), each changing every
   fine index by at most 1, so every coarse index ``floor(k / r)`` changes by at most
   1. Each fine hop joins faces whose centres are within ``ell + rho_a + rho_b``
   (``rho``: the radius about the centre), so the first and last fine faces of the
   slot have centres within ``V_max dt + 2 r' rho_max``, and their parents, which
   hold those centres, within ``V_max dt + 2 r' rho_max + rho_C + rho_C'``: a hop of
   the coarse lattice given that much slack (:func:`slack_lattice`; the same for an
   endpoint's first and last slot). The fine faces are the coarse ones scaled by
   ``1 / r`` about the box's corner, so ``rho_max`` is the coarse one over ``r``
   (checked on the faces built). Outside-state moves join band faces, and the
   parent of a band face is a band face.
2. *``C(P)`` is worth at least ``P``.* A slot's reward is a supremum (or a proven
   bound) over its face; the fine DP takes the smaller of the fine face's and its
   parent's (both bound the fine face), the outside state and the endpoints are
   the same. So every reward of ``C(P)`` is at least that of ``P``, at the same
   multipliers.
3. *Pruning.* The coarse DP run forward gives ``F_t(s, C)``, the best value of the
   slots up to ``t`` over coarse relaxed paths in state ``(s, C)`` at ``t``; run on
   the time-reversed chain (moves are symmetric; frames, multipliers, start and end
   reversed) it gives the best value of the slots after ``t`` from ``(s, C)``,
   ``B_t(s, C)``: the reversed values at ``t + 1`` for the complementary set of
   targets (the full set across a frame boundary), moved one slot (before an exact
   end: the point's own rate from the faces one slot from it; at a free last slot:
   0 with every target sensed). Every value is rounded up (step 9; the reversed
   values are kept in half precision, rounded up again), so ``F_t + B_t`` is at
   least the value of every coarse path through ``(s, C)``. Given any ``theta``: if
   ``F_t(s, C(a)) + B_t(s, C(a)) < theta`` then every fine path through ``(s, a)``
   at ``t`` is worth less than ``theta`` (by 1 and 2), so the fine DP may drop that
   state (and the fine faces of a coarse face never kept are not built). Hence
   ``max(theta, fine DP over the states kept)`` is at least every fine path's
   value, which step 9 shows bounds every feasible run of frames.
4. *No loss when ``theta`` is a lower bound of the optimum* (e.g. the rate of a
   feasible solution): the fine DP's best path is worth at least the optimum, hence
   at least ``theta``, and so is each of its states' ``F_t + B_t``; the pruned DP
   then returns exactly the fine DP's value.

Cost: the coarse DP twice and the fine DP on the states kept; the reversed values
are kept for every slot (half precision, rounded up: ``2^J x faces`` a slot, 2 bytes
each).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InfeasibleError, ParameterError
from .bound_cells import _NEG, CellRewards
from .bound_faces import (FaceLattice, _face_slots, _hop_neighbors, _move, _point, _run, face_rewards, parent_faces,
                          refine_lattice)
from .scenario import Scenario

__all__ = ["RefinedBound", "refined_face_bound", "slack_lattice"]


@dataclass(frozen=True)
class RefinedBound:
    """Result of :func:`refined_face_bound`.

    Attributes
    ----------
    value : float
        The bound: ``max(floor, fine)`` [bit/s/Hz].
    fine : float
        The pruned fine DP's value (``-inf`` if it kept no complete path).
    floor : float
        ``theta`` of step 11.
    spacing : float
        The fine faces' line spacing [m].
    faces : int
        Fine faces built: those inside a coarse face kept at some slot.
    kept : float
        Mean fraction of the coarse (set, face) states kept per slot (the fine DP
        computes the fine states inside them).
    seconds : float
        Wall time [s].
    """

    value: float
    fine: float
    floor: float
    spacing: float
    faces: int
    kept: float
    seconds: float


def _pack_up(V: NDArray[np.float64]):
    """``V`` in half precision about its largest value, never below ``V`` (decoded by :func:`_unpack`).

    The reversed values only decide which states are kept; rounding them up keeps
    more, never fewer (a relative error of 2^-11 of the distance to the slot's best,
    values more than 6e4 below it raised to that).
    """
    top = float(V.max())
    if not np.isfinite(top):
        return top, np.full(V.shape, -np.inf, dtype=np.float16)
    d = np.where(np.isfinite(V), np.maximum(V - top, -6.0e4), -np.inf)
    h = d.astype(np.float16)
    low = h.astype(np.float64) < d
    h[low] = np.nextafter(h[low], np.float16(np.inf))
    return top, h


def _unpack(packed) -> NDArray[np.float64]:
    top, h = packed
    return h.astype(np.float64) + top


def slack_lattice(sc: Scenario, coarse: FaceLattice, slack: float) -> FaceLattice:
    """``coarse`` whose hops (and endpoint hops) reach ``slack`` [m] farther (step 11.1).

    Every relaxed path of ``coarse`` is one of the result, and so is the image of
    every fine relaxed path when ``slack = 2 H rho`` (``H`` fine hops a slot, ``rho``
    the largest fine face radius).
    """
    nbr = _hop_neighbors(coarse.local(coarse.centers), coarse.radius, coarse.index, sc.step / coarse.hops,
                         1, tol=1e-9 * coarse.spacing, slack=slack)
    return replace(coarse, neighbors=nbr, slack=coarse.slack + slack)


def refined_face_bound(sc: Scenario, coarse: FaceLattice, factor: int, multipliers: ArrayLike, floor: float, *,
                       start: ArrayLike | None = None, end: ArrayLike | None = None, frames: int = 1,
                       rewards: CellRewards | None = None, workers: int = 1) -> RefinedBound:
    """The face DP (steps 9-10) on faces ``factor`` times smaller, pruned by ``coarse`` (step 11).

    Parameters
    ----------
    sc : Scenario
    coarse : FaceLattice
        One hop a slot (line spacing at least ``V_max dt``).
    factor : int
        ``r``: the fine faces' spacing is ``coarse.spacing / r``.
    multipliers : array_like, shape (K,) or (frames, K)
        As in :func:`~ipsac.network.bound_faces.face_bound` (the same for both DPs).
    floor : float
        ``theta`` [bit/s/Hz]: states whose coarse bound is below it are dropped. Any
        value gives a bound; a lower bound of the optimum (a feasible rate) loses nothing.
    start, end, frames
        As in :func:`~ipsac.network.bound_faces.face_bound`.
    rewards : CellRewards, optional
        :func:`~ipsac.network.bound_faces.face_rewards` of ``coarse``.
    workers : int
        Threads sharing the fine DP's hops (the result does not depend on it).

    Returns
    -------
    RefinedBound
    """
    t0 = time.perf_counter()
    if coarse.hops != 1:
        raise ParameterError(f"coarse: needs one hop a slot (spacing >= V_max dt = {sc.step:g} m), "
                             f"got spacing {coarse.spacing:g} m")
    if not (isinstance(frames, int) and frames >= 1):
        raise ParameterError(f"frames: must be an integer >= 1, got {frames!r}")
    if not (isinstance(factor, int) and factor >= 1):
        raise ParameterError(f"factor: must be an integer >= 1, got {factor!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ParameterError(f"workers: must be an integer >= 1, got {workers!r}")
    if not np.isfinite(floor):
        raise ParameterError(f"floor: must be a finite rate, got {floor!r}")
    K = sc.num_users
    lam = np.asarray(multipliers, dtype=float)
    if lam.shape == (K,):
        lam = np.broadcast_to(lam, (frames, K))
    if lam.shape != (frames, K) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(f"multipliers: need {K} (or {frames} x {K}) finite values >= 0, got {multipliers!r}")
    lam = np.ascontiguousarray(lam)
    n = sc.slots_per_frame
    N = n * frames
    J = sc.num_targets
    S = 1 << J
    full = S - 1
    comp = full ^ np.arange(S)                        # the complementary set of targets
    # step 11.1: the fine faces are the coarse ones scaled by 1 / factor about the box's
    # corner, so their largest radius is the coarse one's over factor (checked below)
    hops = math.ceil(sc.step / (coarse.spacing / factor) - 1e-9)
    rho = float(coarse.radius.max()) / factor * (1 + 1e-9)
    prune = slack_lattice(sc, coarse, 2.0 * hops * rho)
    rw_c = face_rewards(sc, coarse) if rewards is None else rewards
    # step 11.3: the reversed coarse DP's values after every slot (rounded up)
    back = {}
    for t, V, out in _face_slots(sc, prune, lam[::-1], rw_c, end, start):
        back[N - 1 - t] = (_pack_up(V), out.copy())
    theta = n * (floor * frames + sc.min_rate * float(lam.sum()))
    theta -= 1e-9 * abs(theta)                         # keeps a little more: never fewer
    nbr = np.ascontiguousarray(prune.neighbors.T)
    exact_end = end is not None and n >= 3
    if exact_end:                                     # the last slot is the point q_F (step 9)
        near, in_band, c_p, s_p = _point(sc, prune, end, 1.0 + lam[-1])
        last = np.full(S, _NEG)                       # its reward, by the set sensed before it
        last[full] = c_p
        last[full ^ (1 << np.arange(J))] = s_p
    keep: dict[int, tuple] = {}                       # coarse states kept at every slot
    for t, F, _ in _face_slots(sc, prune, lam, rw_c, start, end):
        nxt = back.pop(t + 1, None)
        back.pop(t, None)                             # unused when no face slot came before t
        if nxt is not None:
            R, Ro = _unpack(nxt[0]), nxt[1]
            if (t + 1) % n == 0:                      # across a frame boundary: the full set
                P = np.full(R.shape, _NEG)
                P[full] = R[full]
                Po = np.full(Ro.shape, _NEG)
                Po[full] = Ro[full]
            else:
                P, Po = R[comp], Ro[comp]
            B, _ = _move(prune, nbr, P, Po)
        elif t == N - 2 and exact_end:                # the next slot is q_F: faces one slot from it
            B = np.full(F.shape, _NEG)
            B[:, near] = last[:, None]
        else:                                         # the last slot, free end: the frame must be done
            B = np.full(F.shape, _NEG)
            B[full] = 0.0
        ok = F + B >= theta
        rows = np.flatnonzero(ok.any(axis=0))
        keep[t] = (rows, ok[:, rows])                 # compact: the coarse faces with a state kept
    ever = np.zeros(coarse.size, dtype=bool)
    for rows, _ in keep.values():
        ever[rows] = True
    for q in (start, end):                            # the endpoints' own faces (the point's state)
        if q is not None:
            ever[coarse.face_of(q)] = True
    fine = refine_lattice(sc, coarse, factor, keep=ever)
    parent = parent_faces(coarse, fine)
    if fine.hops != hops or fine.radius.max() > rho:
        raise AssertionError("step 11.1: the fine faces must hop and extend as assumed")
    rw_f = face_rewards(sc, fine)
    rw_f = CellRewards(comm=np.minimum(rw_f.comm, rw_c.comm[:, parent]),       # step 11.2
                       isac=np.minimum(rw_f.isac, rw_c.isac[:, :, parent]),
                       comm_out=rw_f.comm_out, isac_out=rw_f.isac_out)
    kept = [float(m.sum()) / (S * coarse.size) for _, m in keep.values()]

    def alive(t: int):
        rows_c, m = keep.pop(t)
        ok = np.zeros((S, coarse.size), dtype=bool)
        ok[:, rows_c] = m
        rows = np.flatnonzero(ok.any(axis=0)[parent])
        return rows, ok[:, parent[rows]]

    if workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            total = _run(_face_slots(sc, fine, lam, rw_f, start, end, alive=alive, pool=pool))
    else:
        total = _run(_face_slots(sc, fine, lam, rw_f, start, end, alive=alive))
    value = (total / n - sc.min_rate * float(lam.sum())) / frames if np.isfinite(total) else -np.inf
    if not np.isfinite(value) and not np.isfinite(_run(_face_slots(sc, coarse, lam, rw_c, start, end))):
        raise InfeasibleError("bound: no relaxed face path senses every target within the frame; since every "
                              "feasible frame is a relaxed path, (J-12) is infeasible")
    return RefinedBound(value=float(max(floor, value)), fine=float(value), floor=float(floor),
                        spacing=fine.spacing, faces=fine.size, kept=float(np.mean(kept)) if kept else 1.0,
                        seconds=time.perf_counter() - t0)
