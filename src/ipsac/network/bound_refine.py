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
   the coarse lattice given that much slack
   (:func:`~ipsac.network.bound_faces.with_slack`; the same for an endpoint's first
   and last slot). Outside-state moves join band faces, and the parent of a band
   face is a band face.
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
   targets (the full set across a frame boundary), moved one slot. Every value is
   rounded up (step 9), so ``F_t + B_t`` is at least the value of every coarse
   path through ``(s, C)``. Given any ``theta``: if ``F_t(s, C(a)) + B_t(s, C(a)) <
   theta`` then every fine path through ``(s, a)`` at ``t`` is worth less than
   ``theta`` (by 1 and 2), so the fine DP may drop that state. Hence
   ``max(theta, fine DP over the states kept)`` is at least every fine path's
   value, which step 9 shows bounds every feasible run of frames.
4. *No loss when ``theta`` is a lower bound of the optimum* (e.g. the rate of a
   feasible solution): the fine DP's best path is worth at least the optimum, hence
   at least ``theta``, and so is each of its states' ``F_t + B_t``; the pruned DP
   then returns exactly the fine DP's value.

Cost: the coarse DP twice and the fine DP on the states kept; the reversed values
are kept for every slot (float32, ``2^J x faces`` a slot).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InfeasibleError, ParameterError
from .bound_cells import _NEG, CellRewards
from .bound_faces import FaceLattice, _face_slots, _move, _round_up, _run, face_rewards, parent_faces, refine_lattice
from .scenario import Scenario

__all__ = ["RefinedBound", "refined_face_bound"]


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
        Fine faces.
    kept : float
        Mean fraction of the fine DP's (set, face) states kept per slot.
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


def image_lattice(coarse: FaceLattice, fine: FaceLattice, parent: NDArray[np.intp]) -> FaceLattice:
    """``coarse`` with the moves and endpoint hops that hold the parents of every fine slot (step 11.1).

    A coarse move joins ``C`` to ``C'`` iff some fine slot (``fine.hops`` hops) goes
    from a face in ``C`` to one in ``C'``; an endpoint reaches the coarse faces whose
    centres are within ``V_max dt + 2 H rho_max`` more than the point's own hop.
    """
    import scipy.sparse as sp

    Ff, Fc = fine.size, coarse.size
    D = fine.neighbors.shape[1]
    A = sp.csr_matrix((np.ones(Ff * D, dtype=np.float32), (np.repeat(np.arange(Ff), D), fine.neighbors.ravel())),
                      shape=(Ff, Ff))
    M = A
    for _ in range(fine.hops - 1):
        M = M @ A
    P = sp.csr_matrix((np.ones(Ff, dtype=np.float32), (np.arange(Ff), parent)), shape=(Ff, Fc))
    C = (P.T @ (M @ P)).tocsr()
    C.setdiag(1.0)                                    # staying is a move
    C.eliminate_zeros()
    deg = np.diff(C.indptr)
    nbr = np.repeat(np.arange(Fc)[:, None], int(deg.max()), axis=1)
    pos = np.arange(C.indices.size) - np.repeat(C.indptr[:-1], deg)
    nbr[np.repeat(np.arange(Fc), deg), pos] = C.indices
    slack = 2.0 * fine.hops * float(fine.radius.max())
    return replace(coarse, neighbors=nbr.astype(np.intp), slack=coarse.slack + slack)


def refined_face_bound(sc: Scenario, coarse: FaceLattice, factor: int, multipliers: ArrayLike, floor: float, *,
                       start: ArrayLike | None = None, end: ArrayLike | None = None, frames: int = 1,
                       rewards: CellRewards | None = None) -> RefinedBound:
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
    if not np.isfinite(floor):
        raise ParameterError(f"floor: must be a finite rate, got {floor!r}")
    K = sc.num_users
    lam = np.asarray(multipliers, dtype=float)
    if lam.shape == (K,):
        lam = np.broadcast_to(lam, (frames, K))
    if lam.shape != (frames, K) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(f"multipliers: need {K} (or {frames} x {K}) finite values >= 0, got {multipliers!r}")
    lam = np.ascontiguousarray(lam)
    fine = refine_lattice(sc, coarse, factor)
    parent = parent_faces(coarse, fine)
    prune = image_lattice(coarse, fine, parent)                                  # step 11.1
    rw_c = face_rewards(sc, coarse) if rewards is None else rewards
    rw_f = face_rewards(sc, fine)
    rw_f = CellRewards(comm=np.minimum(rw_f.comm, rw_c.comm[:, parent]),       # step 11.2
                       isac=np.minimum(rw_f.isac, rw_c.isac[:, :, parent]),
                       comm_out=rw_f.comm_out, isac_out=rw_f.isac_out)
    n = sc.slots_per_frame
    N = n * frames
    J = sc.num_targets
    full = (1 << J) - 1
    comp = full ^ np.arange(full + 1)                 # the complementary set of targets
    # step 11.3: the reversed coarse DP's values after every slot (rounded up)
    back = {}
    gen = _face_slots(sc, prune, lam[::-1], rw_c, end, start)
    while True:
        try:
            t, V, out = next(gen)
        except StopIteration:
            break
        back[N - 1 - t] = (_round_up(V), out.copy())
    theta = n * (floor * frames + sc.min_rate * float(lam.sum()))
    theta -= 1e-9 * abs(theta)                         # keeps a little more: never fewer
    nbr = np.ascontiguousarray(prune.neighbors.T)
    ahead = _face_slots(sc, prune, lam, rw_c, start, end)
    kept: list[float] = []

    def alive(t: int):
        tc, F, _ = next(ahead)
        assert tc == t, (tc, t)                       # both DPs have the same face slots
        nxt = back.pop(t + 1, None)
        back.pop(t, None)
        if nxt is None:                               # the slot after t is an endpoint: keep all
            return None
        R, Ro = nxt
        if (t + 1) % n == 0:                          # across a frame boundary: the full set
            P = np.full(R.shape, -np.inf)
            P[full] = R[full]
            Po = np.full(Ro.shape, _NEG)
            Po[full] = Ro[full]
        else:
            P, Po = R[comp].astype(np.float64), Ro[comp]
        B, _ = _move(prune, nbr, P, Po)
        ok = F + B >= theta
        rows = np.flatnonzero(ok.any(axis=0)[parent])
        mask = ok[:, parent[rows]]
        kept.append(mask.sum() / (ok.shape[0] * fine.size))
        return rows, mask

    total = _run(_face_slots(sc, fine, lam, rw_f, start, end, alive=alive))
    value = (total / n - sc.min_rate * float(lam.sum())) / frames if np.isfinite(total) else -np.inf
    if not np.isfinite(value) and not np.isfinite(_run(_face_slots(sc, coarse, lam, rw_c, start, end))):
        raise InfeasibleError("bound: no relaxed face path senses every target within the frame; since every "
                              "feasible frame is a relaxed path, (J-12) is infeasible")
    return RefinedBound(value=float(max(floor, value)), fine=float(value), floor=float(floor),
                        spacing=fine.spacing, faces=fine.size, kept=float(np.mean(kept)) if kept else 1.0,
                        seconds=time.perf_counter() - t0)
