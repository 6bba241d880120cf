"""Finer faces where they matter: the face DP pruned by a coarser one (step 11 of the certificate).

The face DP of steps 9-10 on faces ``r`` times smaller costs about ``2 r^3`` times
more (``r^2`` faces, ``r`` hops a slot), and most of its states cannot lie on a path
worth anything. With ``fine = refine_lattice(coarse, r)`` (every fine face inside one
coarse face, :func:`~ipsac.network.certificate.faces.parent_faces`):

1. a fine relaxed path maps to a relaxed path of the coarse faces given a slack
   (:func:`slack_lattice`),
2. worth at least as much (the fine rewards are capped by their parents');
3. the reversed coarse DP (:class:`ReversedPass`) bounds the rest of every path from
   each state, so the coarse DP forward and then the fine DP drop every state whose
   value so far plus that rest is below ``theta``; every path worth ``theta`` keeps
   all its states, so ``max(theta, pruned fine DP)`` is a bound
   (:func:`refined_face_bound`);
4. with ``theta`` a feasible rate (J-12), nothing is lost: it is the fine DP's value.

The proof in full: step 11 of ``docs/theory/network-certificate.md``. Only the states
kept are computed; the reversed values are kept in half precision, rounded up
(:func:`pack_up`).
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
from ipsac.network.certificate.face_dp import face_slots, run_slots
from ipsac.network.certificate.faces import (
    FaceLattice,
    face_rewards,
    hop_neighbors,
    parent_faces,
    refine_lattice,
)
from ipsac.network.scenario import Scenario

__all__ = [
    "RefinedBound",
    "ReversedPass",
    "refined_face_bound",
    "slack_lattice",
    "pack_up",
    "unpack",
]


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


def pack_up(V: NDArray[np.float64]):
    """``V`` in half precision about its largest value, never below ``V`` (decoded by :func:`unpack`).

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


def unpack(packed) -> NDArray[np.float64]:
    """The float64 values of :func:`pack_up`'s ``(top, half)`` (never below those packed)."""
    top, h = packed
    return h.astype(np.float64) + top


def slack_lattice(sc: Scenario, coarse: FaceLattice, slack: float) -> FaceLattice:
    """``coarse`` whose hops (and endpoint hops) reach ``slack`` [m] farther (step 11.1).

    Every relaxed path of ``coarse`` is one of the result, and so is the image of
    every fine relaxed path when ``slack = 2 H rho`` (``H`` fine hops a slot, ``rho``
    the largest fine face radius).
    """
    nbr = hop_neighbors(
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
        self.values: dict[int, tuple] | None = {}
        values = self.values
        slots = face_slots(sc, self.lattice, self.multipliers[::-1], self.rewards, end, start)
        while True:
            try:
                t, V, _ = next(slots)
            except StopIteration as stop:  # its total: -inf if no relaxed path at all
                feasible = bool(np.isfinite(stop.value))
                break
            values[N - 1 - t] = pack_up(V)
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
    back = prepared.values
    if back is None:
        raise ParameterError("prepared: this reversed pass was used already")
    if prepared.scenario is not sc or prepared.coarse is not coarse or prepared.factor != factor:
        raise ParameterError("prepared: was run on another scenario, lattice or factor")
    prepared.values = None
    lam, frames, n = prepared.multipliers, prepared.frames, sc.slots_per_frame
    S = 1 << sc.num_targets
    with ThreadPoolExecutor(max_workers=workers) if workers > 1 else nullcontext() as pool:
        theta = n * (floor * frames + sc.min_rate * float(lam.sum()))
        theta -= 1e-9 * abs(theta)  # keeps a little more: never fewer
        keep = _coarse_forward(sc, prepared, back, theta, pool)
        fine, parent, rw_f = _fine_faces(sc, prepared, keep)
        kept = [
            float(np.isfinite(g).sum()) / (S * prepared.coarse.size) for _, _, g in keep.values()
        ]
        total = _fine_forward(sc, prepared, fine, parent, rw_f, keep, theta, pool)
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


#: The coarse states kept entering a slot: the faces with one, the reversed values' offset,
#: and the values to go (sets, those faces; ``-inf`` where a state was dropped).
Kept = dict[int, tuple[NDArray[np.intp], float, NDArray[np.float16]]]


def _coarse_forward(
    sc: Scenario, rp: ReversedPass, back: dict[int, tuple], theta: float, pool
) -> Kept:
    """Step 11.3, the coarse DP forward: keeps the states with ``E_t + R_t(full - s) >= theta``."""
    S = 1 << sc.num_targets
    comp = (S - 1) ^ np.arange(S)  # the complementary set of targets
    keep: Kept = {}  # coarse states kept entering every slot

    def cut(t: int, W: NDArray[np.float64], Wo: NDArray[np.float64], rows) -> NDArray[np.bool_]:
        top, h = back.pop(t)
        ok = W + unpack((top, h[comp])) >= theta
        r = np.flatnonzero(ok.any(axis=0))  # compact: the faces with a state kept, and
        keep[t] = (r, top, np.where(ok[:, r], h[comp][:, r], -np.inf))  # their values to go
        return ok

    run_slots(
        face_slots(sc, rp.lattice, rp.multipliers, rp.rewards, rp.start, rp.end, cut=cut, pool=pool)
    )
    return keep


def _fine_faces(sc: Scenario, rp: ReversedPass, keep: Kept):
    """The fine faces inside the coarse faces kept, their parents, and their rewards (step 11.2)."""
    coarse, rw_c = rp.coarse, rp.rewards
    ever = np.zeros(coarse.size, dtype=bool)
    for r, _, _ in keep.values():
        ever[r] = True
    for q in (rp.start, rp.end):  # the endpoints' own faces (the point's state)
        if q is not None:
            ever[coarse.face_of(q)] = True
    fine = refine_lattice(sc, coarse, rp.factor, keep=ever)
    parent = parent_faces(coarse, fine)
    if fine.hops != rp.hops or fine.radius.max() > rp.rho:
        raise AssertionError("step 11.1: the fine faces must hop and extend as assumed")
    rw_f = face_rewards(sc, fine)
    rw_f = CellRewards(
        comm=np.minimum(rw_f.comm, rw_c.comm[:, parent]),  # step 11.2
        isac=np.minimum(rw_f.isac, rw_c.isac[:, :, parent]),
        comm_out=rw_f.comm_out,
        isac_out=rw_f.isac_out,
    )
    return fine, parent, rw_f


def _fine_forward(
    sc: Scenario,
    rp: ReversedPass,
    fine: FaceLattice,
    parent: NDArray[np.intp],
    rw_f: CellRewards,
    keep: Kept,
    theta: float,
    pool,
) -> float:
    """Step 11.3, the fine DP: only inside coarse states kept, and worth ``theta`` with their rest."""
    where = np.full(rp.coarse.size, -1)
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
        return W + unpack((top, g[:, at.pop(t)])) >= theta

    return run_slots(
        face_slots(
            sc, fine, rp.multipliers, rw_f, rp.start, rp.end, scope=scope, cut=cut_fine, pool=pool
        )
    )
