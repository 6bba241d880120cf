"""Finer faces where they matter: the face DP pruned by a coarser one (step 11 of the bound).

Step 11 of the argument in :mod:`ipsac.network.certificate.certify` (the journal's equation numbers
(J-n); model in ``docs/network.md``). The face DP of step 9 on faces ``r`` times
smaller is about ``2 r^3`` times dearer (``r^2`` faces, ``r`` hops a slot), and most
of its states cannot lie on a path worth anything: far from the users, or sensing
at the wrong time. A coarser DP proves which, and the finer DP skips them.

**The argument.** Let ``fine = refine_lattice(coarse, r)``: the same families of
lines, every ``r``-th one a line of ``coarse``, over the same box, so every fine
face ``a`` lies in one coarse face ``C(a)`` (:func:`~ipsac.network.certificate.faces.parent_faces`)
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
3. *Pruning.* Call a state *entering* slot ``t`` the (set sensed so far in the
   frame, face) after the move into ``t`` and before ``t``'s reward. Run on the
   time-reversed chain (moves are symmetric; frames, multipliers, start and end
   reversed), the coarse DP with the slack of 1 (*the coarse DP* from here on)
   gives ``R_t(s', C)``: the best value of the slots ``t, t + 1, ...`` over coarse
   relaxed paths at ``C`` in slot ``t`` that sense the targets ``s'`` in the rest of
   that frame. A path entering ``t`` in ``(s, C)`` must
   sense the complementary set there, so ``R_t(full - s, C)`` bounds the rest of its
   value (across a frame boundary ``s`` is empty and the set is full; the endpoints
   are the reversed chain's start and end). Every value is rounded up (step 9; the
   reversed values are kept in half precision, rounded up again).
   - *The coarse DP forward*, with ``E_t(s, C)`` its value entering ``t`` (the slots
     before ``t``), drops every state with ``E_t + R_t(full - s) < theta``. A coarse
     path worth at least ``theta`` keeps all its states: by induction over ``t``,
     each one's ``E_t`` is at least the path's value before ``t`` (its earlier states
     were kept), so ``E_t + R_t`` is at least the path's value.
   - *The fine DP* computes only the faces inside a coarse face with a state kept
     (the others are not even built), and drops a state ``(s, a)`` entering ``t``
     unless ``(s, C(a))`` was kept and ``E^fine_t(s, a) + R_t(full - s, C(a)) >=
     theta``. By 1 and 2 the rest of a fine path is worth at most the rest of its
     coarse image, which ``R_t`` bounds, and the image of a fine path worth at least
     ``theta`` is a coarse path worth at least ``theta``, whose states were kept;
     by the same induction, a fine path worth at least ``theta`` keeps all its
     states.

   Hence the pruned fine DP's value is at least that of every fine path worth at
   least ``theta``, and ``max(theta, pruned fine DP)`` is at least every fine
   path's value, which step 9 shows bounds every feasible run of frames. The
   outside state is never dropped.
4. *No loss when ``theta`` is a lower bound of the optimum* (e.g. the rate of a
   feasible solution): the fine DP's best path is worth at least the optimum, hence
   at least ``theta``, so it keeps all its states and the pruned DP returns exactly
   the fine DP's value. Above the fine DP's value, nothing survives (``fine`` is
   ``-inf``) and the bound is ``theta`` itself.

Cost: the reversed coarse DP in full; the forward coarse DP and the fine DP only on
the states kept, their moves gathering only the faces and sets that hold a finite
value. The reversed values are kept for every slot (half precision, rounded up:
``2^J x faces`` a slot, 2 bytes each) until the forward coarse DP has used them, and
then for the states kept only.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.certificate.cells import CellRewards
from ipsac.network.certificate.faces import (
    FaceLattice,
    _face_slots,
    _hop_neighbors,
    _run,
    face_rewards,
    parent_faces,
    refine_lattice,
)
from ipsac.network.scenario import Scenario

__all__ = ["RefinedBound", "ReversedPass", "refined_face_bound", "slack_lattice"]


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
        Mean fraction of the coarse (set, face) states kept entering a slot (the fine
        DP computes only the fine states inside them).
    seconds : float
        Wall time [s], the reversed pass's included.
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
    more, never fewer. With ``d = V - max V`` in ``[-6e4, 0]`` (lower values raised to
    ``-6e4``), ``d' = d (1 - 2^-10) + 2^-24`` rounds to the nearest half ``h`` with
    ``|h - d'| <= max(|d'| 2^-11, 2^-25)``, so ``h >= d + |d| 2^-11 >= d`` (normal)
    or ``h >= d + 2^-25`` (subnormal): at most 1.5 half-precision steps above ``d``.
    """
    top = float(V.max())
    if not np.isfinite(top):
        return top, np.full(V.shape, -np.inf, dtype=np.float16)
    d = V - top
    np.maximum(d, -6.0e4, out=d, where=np.isfinite(d))
    d *= 1.0 - 2.0**-10
    d += 2.0**-24
    return top, d.astype(np.float16)


def _unpack(packed) -> NDArray[np.float64]:
    top, h = packed
    return h.astype(np.float64) + top


def slack_lattice(sc: Scenario, coarse: FaceLattice, slack: float) -> FaceLattice:
    """``coarse`` whose hops (and endpoint hops) reach ``slack`` [m] farther (step 11.1).

    Every relaxed path of ``coarse`` is one of the result, and so is the image of
    every fine relaxed path when ``slack = 2 H rho`` (``H`` fine hops a slot, ``rho``
    the largest fine face radius).
    """
    nbr = _hop_neighbors(
        coarse.local(coarse.centers),
        coarse.radius,
        coarse.index,
        sc.step / coarse.hops,
        1,
        tol=1e-9 * coarse.spacing,
        slack=slack,
    )
    return replace(coarse, neighbors=nbr, slack=coarse.slack + slack)


class ReversedPass:
    """The reversed coarse DP of step 11.3, run before ``theta`` is known.

    Holds the values ``R_t`` of every slot (half precision, rounded up) for one
    :func:`refined_face_bound`, which consumes them. Parameters as in
    :func:`refined_face_bound`; raises ``InfeasibleError`` if no relaxed path exists
    (then neither does a feasible solution).

    Attributes
    ----------
    coarse, factor, multipliers, start, end, frames, rewards
        What it was run on (``multipliers`` (frames, K)).
    seconds : float
        Wall time [s].
    """

    def __init__(
        self,
        sc: Scenario,
        coarse: FaceLattice,
        factor: int,
        multipliers: ArrayLike,
        *,
        start: ArrayLike | None = None,
        end: ArrayLike | None = None,
        frames: int = 1,
        rewards: CellRewards | None = None,
    ):
        t0 = time.perf_counter()
        if coarse.hops != 1:
            raise ParameterError(
                f"coarse: needs one hop a slot (spacing >= V_max dt = {sc.step:g} m), "
                f"got spacing {coarse.spacing:g} m"
            )
        if not (isinstance(frames, int) and frames >= 1):
            raise ParameterError(f"frames: must be an integer >= 1, got {frames!r}")
        if not (isinstance(factor, int) and factor >= 1):
            raise ParameterError(f"factor: must be an integer >= 1, got {factor!r}")
        K = sc.num_users
        lam = np.asarray(multipliers, dtype=float)
        if lam.shape == (K,):
            lam = np.broadcast_to(lam, (frames, K))
        if lam.shape != (frames, K) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
            raise ParameterError(
                f"multipliers: need {K} (or {frames} x {K}) finite values >= 0, got {multipliers!r}"
            )
        self.scenario, self.coarse, self.factor, self.frames = sc, coarse, factor, frames
        self.multipliers = np.ascontiguousarray(lam)
        self.start, self.end = start, end
        self.rewards = face_rewards(sc, coarse) if rewards is None else rewards
        # step 11.1: the fine faces are the coarse ones scaled by 1 / factor about the box's
        # corner, so their largest radius is the coarse one's over factor (checked when built)
        self.hops = math.ceil(sc.step / (coarse.spacing / factor) - 1e-9)
        self.rho = float(coarse.radius.max()) / factor * (1 + 1e-9)
        self.lattice = slack_lattice(sc, coarse, 2.0 * self.hops * self.rho)
        # step 11.3: the reversed coarse DP's values from every slot on (rounded up)
        N = sc.slots_per_frame * frames
        self.values: dict[int, tuple] = {}
        slots = _face_slots(sc, self.lattice, self.multipliers[::-1], self.rewards, end, start)
        while True:
            try:
                t, V, _ = next(slots)
            except StopIteration as stop:  # its total: -inf if no relaxed path at all
                feasible = bool(np.isfinite(stop.value))
                break
            self.values[N - 1 - t] = _pack_up(V)
        if not feasible:  # the slack lattice relaxes the coarse one
            raise InfeasibleError(
                "bound: no relaxed face path senses every target within the frame; since "
                "every feasible frame is a relaxed path, (J-12) is infeasible"
            )
        self.seconds = time.perf_counter() - t0


def refined_face_bound(
    sc: Scenario,
    coarse: FaceLattice,
    factor: int,
    multipliers: ArrayLike,
    floor: float,
    *,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
    frames: int = 1,
    rewards: CellRewards | None = None,
    workers: int = 1,
    prepared: ReversedPass | None = None,
) -> RefinedBound:
    """The face DP (steps 9-10) on faces ``factor`` times smaller, pruned by ``coarse`` (step 11).

    Parameters
    ----------
    sc : Scenario
    coarse : FaceLattice
        One hop a slot (line spacing at least ``V_max dt``).
    factor : int
        ``r``: the fine faces' spacing is ``coarse.spacing / r``.
    multipliers : array_like, shape (K,) or (frames, K)
        As in :func:`~ipsac.network.certificate.faces.face_bound` (the same for both DPs).
    floor : float
        ``theta`` [bit/s/Hz]: states whose coarse bound is below it are dropped. Any
        value gives a bound; a lower bound of the optimum (a feasible rate) loses nothing.
    start, end, frames
        As in :func:`~ipsac.network.certificate.faces.face_bound`.
    rewards : CellRewards, optional
        :func:`~ipsac.network.certificate.faces.face_rewards` of ``coarse``.
    workers : int
        Threads sharing the DPs' moves (the result does not depend on it).
    prepared : ReversedPass, optional
        The reversed DP, already run on ``coarse`` and ``factor`` (consumed); its
        ``multipliers``, ``start``, ``end``, ``frames`` and ``rewards`` are then used.

    Returns
    -------
    RefinedBound
    """
    t0 = time.perf_counter()
    if not (isinstance(workers, int) and workers >= 1):
        raise ParameterError(f"workers: must be an integer >= 1, got {workers!r}")
    if not np.isfinite(floor):
        raise ParameterError(f"floor: must be a finite rate, got {floor!r}")
    earlier = 0.0 if prepared is None else prepared.seconds
    if prepared is None:
        prepared = ReversedPass(
            sc, coarse, factor, multipliers, start=start, end=end, frames=frames, rewards=rewards
        )
    elif prepared.values is None:
        raise ParameterError("prepared: this reversed pass was used already")
    elif prepared.scenario is not sc or prepared.coarse is not coarse or prepared.factor != factor:
        raise ParameterError("prepared: was run on another scenario, lattice or factor")
    coarse, factor, lam, frames = (
        prepared.coarse,
        prepared.factor,
        prepared.multipliers,
        prepared.frames,
    )
    start, end, rw_c, prune, hops, rho = (
        prepared.start,
        prepared.end,
        prepared.rewards,
        prepared.lattice,
        prepared.hops,
        prepared.rho,
    )
    back, prepared.values = prepared.values, None
    n = sc.slots_per_frame
    J = sc.num_targets
    S = 1 << J
    full = S - 1
    comp = full ^ np.arange(S)  # the complementary set of targets
    with ThreadPoolExecutor(max_workers=workers) if workers > 1 else nullcontext() as pool:
        theta = n * (floor * frames + sc.min_rate * float(lam.sum()))
        theta -= 1e-9 * abs(theta)  # keeps a little more: never fewer
        keep: dict[int, tuple] = {}  # coarse states kept entering every slot

        def cut(t: int, W: NDArray[np.float64], Wo: NDArray[np.float64], rows) -> NDArray[np.bool_]:
            top, h = back.pop(t)
            ok = W + _unpack((top, h[comp])) >= theta
            r = np.flatnonzero(ok.any(axis=0))  # compact: the faces with a state kept, and
            keep[t] = (r, top, np.where(ok[:, r], h[comp][:, r], -np.inf))  # their values to go
            return ok

        _run(_face_slots(sc, prune, lam, rw_c, start, end, cut=cut, pool=pool))
        ever = np.zeros(coarse.size, dtype=bool)
        for r, _, _ in keep.values():
            ever[r] = True
        for q in (start, end):  # the endpoints' own faces (the point's state)
            if q is not None:
                ever[coarse.face_of(q)] = True
        fine = refine_lattice(sc, coarse, factor, keep=ever)
        parent = parent_faces(coarse, fine)
        if fine.hops != hops or fine.radius.max() > rho:
            raise AssertionError("step 11.1: the fine faces must hop and extend as assumed")
        rw_f = face_rewards(sc, fine)
        rw_f = CellRewards(
            comm=np.minimum(rw_f.comm, rw_c.comm[:, parent]),  # step 11.2
            isac=np.minimum(rw_f.isac, rw_c.isac[:, :, parent]),
            comm_out=rw_f.comm_out,
            isac_out=rw_f.isac_out,
        )
        kept = [float(np.isfinite(g).sum()) / (S * coarse.size) for _, _, g in keep.values()]
        where = np.full(coarse.size, -1)
        at: dict[int, NDArray[np.intp]] = {}

        def scope(t: int):
            r, _, g = keep[t]
            where[:] = -1
            where[r] = np.arange(r.size)
            rows = np.flatnonzero(where[parent] >= 0)  # the fine faces of the coarse faces kept
            at[t] = where[parent[rows]]
            return rows, np.isfinite(g).any(axis=1)

        def cut_fine(
            t: int, W: NDArray[np.float64], Wo: NDArray[np.float64], rows
        ) -> NDArray[np.bool_]:
            _, top, g = keep.pop(t)
            return W + _unpack((top, g[:, at.pop(t)])) >= theta

        total = _run(
            _face_slots(sc, fine, lam, rw_f, start, end, scope=scope, cut=cut_fine, pool=pool)
        )
    value = (total / n - sc.min_rate * float(lam.sum())) / frames if np.isfinite(total) else -np.inf
    return RefinedBound(
        value=float(max(floor, value)),
        fine=float(value),
        floor=float(floor),
        spacing=fine.spacing,
        faces=fine.size,
        kept=float(np.mean(kept)) if kept else 1.0,
        seconds=earlier + time.perf_counter() - t0,
    )
