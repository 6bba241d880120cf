"""The relaxed DP of the network certificate on faces, one frame or a chain of frames.

Steps 9 and 10 of the certificate (derivation: ``docs/theory/network-certificate.md``,
with the journal's equation numbers (J-n)): the state is (face, targets sensed in the
frame), a slot's move is one relaxed move of
:mod:`ipsac.network.certificate.face_moves`, the rewards are those of
:func:`~ipsac.network.certificate.faces.face_rewards` weighted by ``1 + lambda``
(step 2). :func:`face_bound` gives the bound; :func:`face_slots` runs the same DP one
slot at a time, with the optional pruning of step 11
(:mod:`ipsac.network.certificate.refine`).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.certificate.cells import _NEG, CellRewards, sensing_step
from ipsac.network.certificate.face_moves import hop_values, reach_limits, relaxed_move, sparse_move
from ipsac.network.certificate.faces import FaceLattice, endpoint_state, face_rewards
from ipsac.network.scenario import Scenario

__all__ = ["face_bound", "face_slots", "run_slots"]


def face_bound(
    sc: Scenario,
    lat: FaceLattice,
    multipliers: ArrayLike,
    *,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
    rewards: CellRewards | None = None,
    frames: int = 1,
    reach: bool = True,
) -> float:
    """The relaxed DP on faces (step 9): state (face, targets sensed), moves of ``lat``.

    One frame by default; ``frames > 1`` chains that many consecutive frames (step 10
    of ``docs/theory/network-certificate.md``): the last slot of a frame and the first of the next
    are one relaxed move apart, and the set of targets sensed starts empty again.

    Parameters
    ----------
    sc : Scenario
    lat : FaceLattice
    multipliers : array_like, shape (K,) or (frames, K)
        QoS multipliers ``lambda_k >= 0`` (step 2), the same for every frame or one
        row per frame.
    start, end : array_like, shape (2,), optional
        Positions [m] the first frame's first slot / the last frame's last slot must
        take (None: free), i.e. ``q_I`` and ``q_F`` of (J-12f). With at least 3 slots
        per frame each is a state of its own, with the exact rates (J-19), (J-20) at
        the point and the faces one hop from it; otherwise the state is its face.
    rewards : CellRewards, optional
        Precomputed :func:`face_rewards` of ``lat``.
    frames : int
        Consecutive frames of the chain (default 1).
    reach : bool
        Drop, at each slot, the faces no trajectory from ``start`` / to ``end`` can
        occupy then (:func:`reach_limits`; False: keep every face).

    Returns
    -------
    float
        Upper bound on the mean over the ``frames`` frames of the average rate
        [bit/s/Hz] of every feasible run of consecutive frames with those endpoint
        constraints (the Lagrangian of step 2 at ``multipliers``, maximized over
        relaxed face paths).
    """
    if not isinstance(frames, int) or frames < 1:
        raise ParameterError(f"frames: must be an integer >= 1, got {frames!r}")
    lam = np.asarray(multipliers, dtype=float)
    K = sc.num_users
    if lam.shape == (K,):
        lam = np.broadcast_to(lam, (frames, K))
    if lam.shape != (frames, K) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(
            f"multipliers: need {K} (or {frames} x {K}) finite values >= 0, got {multipliers!r}"
        )
    rw = face_rewards(sc, lat) if rewards is None else rewards
    total = run_slots(
        face_slots(sc, lat, np.asarray(lam, dtype=float), rw, start, end, reach=reach)
    )
    if not np.isfinite(total):
        raise InfeasibleError(
            "bound: no relaxed face path senses every target within the frame"
            + ("" if start is None and end is None else " from the start / to the end")
            + "; since every feasible frame is a relaxed path, (J-12) is infeasible"
        )
    return float((total / sc.slots_per_frame - sc.min_rate * lam.sum()) / frames)


#: What :func:`face_slots` yields after each slot: ``(t, V, out)``; it returns the DP's total.
Slots = Generator[tuple[int, NDArray[np.float64], NDArray[np.float64]], None, float]


def run_slots(slots: Slots) -> float:
    """Exhaust a :func:`face_slots` generator and return its total."""
    while True:
        try:
            next(slots)
        except StopIteration as stop:
            return stop.value


#: ``scope(t)`` of :func:`face_slots`: None, or the faces (None: any) and sets (None: any) kept.
Scope = Callable[[int], "tuple[NDArray[np.intp] | None, NDArray[np.bool_] | None] | None"]

#: ``cut(t, W, Wo, rows)`` of :func:`face_slots`: the mask of the entering states kept.
Cut = Callable[
    [int, NDArray[np.float64], NDArray[np.float64], "NDArray[np.intp] | None"], NDArray[np.bool_]
]

#: A slot's weighted rewards: serve (F,), sense (J, F), the outside state's serve and sense (J,).
Rewards = tuple[NDArray[np.float64], NDArray[np.float64], float, NDArray[np.float64]]


class _FaceDP:
    """The pieces of :func:`face_slots`: its rewards, moves, pruning and the frames' ends."""

    def __init__(
        self,
        sc: Scenario,
        lat: FaceLattice,
        lam: NDArray[np.float64],
        rw: CellRewards,
        start: ArrayLike | None,
        end: ArrayLike | None,
        scope: Scope | None,
        cut: Cut | None,
        pool: ThreadPoolExecutor | None,
        reach: bool,
    ):
        self.sc, self.lat, self.lam, self.rw = sc, lat, lam, rw
        self.start, self.end = start, end
        self.scope, self.cut, self.pool = scope, cut, pool
        self.frames = lam.shape[0]
        self.J, self.n = sc.num_targets, sc.slots_per_frame
        self.S = 1 << self.J
        self.full = self.S - 1
        self.pruned = scope is not None or cut is not None
        self.nbr = np.ascontiguousarray(lat.neighbors.T)  # (D, F)
        self.within = reach_limits(sc, lat, start, end, self.frames * self.n) if reach else None
        # endpoints as points (step 9)
        self.exact = [q is not None and self.n >= 3 for q in (start, end)]
        self.ends = [
            endpoint_state(sc, lat, q, 1.0 + lam[i]) if ex and q is not None else None
            for q, ex, i in zip((start, end), self.exact, (0, self.frames - 1))
        ]

    def weighted(self, wgt: NDArray[np.float64]) -> Rewards:
        """Slot rewards at weights ``1 + lambda``: serve (F,), sense (J, F), and outside."""
        rw = self.rw
        comm = (wgt[:, None] * rw.comm).max(axis=0)
        sens = np.maximum(
            (wgt[:, None, None] * rw.isac).max(axis=0),  # serve nobody: 0
            np.where(np.isfinite(rw.isac[0]), 0.0, _NEG),
        )
        comm_o = (wgt * rw.comm_out).max()
        sens_o = np.maximum(
            (wgt[:, None] * rw.isac_out).max(axis=0),
            np.where(np.isfinite(rw.isac_out[0]), 0.0, _NEG),
        )
        return comm, sens, comm_o, sens_o

    def nothing_sensed(
        self, W0: NDArray[np.float64], Wo0: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Values (sets, faces) before a frame's first slot: ``W0`` with no target sensed."""
        W = np.full((self.S,) + np.shape(W0), _NEG)
        Wo = np.full(self.S, _NEG)
        W[0], Wo[0] = W0, Wo0
        return W, Wo

    def hops(self, V: NDArray[np.float64], k: int, rows=None) -> NDArray[np.float64]:
        """``k`` hops of the values ``V`` (sets, faces)."""
        return hop_values(self.nbr, V, k, rows)

    def move(self, V: NDArray[np.float64], out: NDArray[np.float64]):
        """One relaxed move of the values ``V`` (sets, faces) and ``out`` (outside state)."""
        return relaxed_move(self.lat, self.nbr, V, out)

    def reward(self, t: int, W, Wo, rows, rewards: Rewards):
        """Slot ``t``'s reward on the entering values ``W`` (sets, ``rows`` or every face), cut."""
        comm, sens, comm_o, sens_o = rewards
        if self.cut is not None:
            W = np.where(self.cut(t, W, Wo, rows), W, _NEG)
        if rows is None:
            return sensing_step(W, Wo, comm, sens, comm_o, sens_o, sparse=True)
        return sensing_step(W, Wo, comm[rows], sens[:, rows], comm_o, sens_o, sparse=True)

    def scoped(self, t: int):
        """``scope(t)`` as a pair (None, None: no pruning at ``t``)."""
        got = None if self.scope is None else self.scope(t)
        return (None, None) if got is None else got

    def entered(self, t: int, W, Wo, rewards: Rewards):
        """A slot whose entering values ``W`` (sets, faces) are already known (a frame's first)."""
        rows = self.scoped(t)[0]
        return (*self.reward(t, W if rows is None else W[:, rows], Wo, rows, rewards), rows)

    def slot(self, t: int, V, at, out, rewards: Rewards):
        """The move into slot ``t`` and its reward: the values (sets, faces ``at``) after it, and ``at``."""
        if not self.pruned:
            W, Wo = self.move(V, out)
            return (*sensing_step(W, Wo, *rewards), None)
        rows, want = self.scoped(t)
        sets = np.isfinite(V).any(axis=1)
        if want is not None:
            sets &= want
        W, Wo = sparse_move(self.lat, self.nbr, V, at, out, rows, np.flatnonzero(sets), self.pool)
        return (*self.reward(t, W, Wo, rows, rewards), rows)

    def spread(self, V, at):
        """Values on every face."""
        if at is None:
            return V
        out = np.full((self.S, self.lat.size), _NEG)
        out[:, at] = V
        return out

    def reachable(self, t: int, V, at):
        """``V`` (sets, faces ``at``) with the faces no trajectory can occupy at slot ``t`` set to ``-inf``."""
        if self.within is None:
            return V
        far = ~self.within(t) if at is None else ~self.within(t)[at]
        if far.any():
            V = V.copy()
            V[:, far] = _NEG
        return V

    def frame_entry(self, f: int, V, at, out):
        """The entering values (sets, faces) of frame ``f``'s first slot of faces.

        Returns them, the outside state's, the frame's first slot index within the
        frame that is computed by :meth:`slot` afterwards, and how many slots the
        entry took before it (1: the start point of step 9).
        """
        lat, S, full = self.lat, self.S, self.full
        if f > 0:  # a move, then the sensed set starts empty
            if self.pruned:
                W, Wo = sparse_move(lat, self.nbr, V, at, out, None, np.array([full]), self.pool)
                W, Wo = W[full:], Wo[full:]
            else:
                W, Wo = self.move(V[full:], out[full:])
            W, Wo = self.nothing_sensed(W[0], Wo[0])
            return W, Wo, 1, 0
        if self.exact[0] and self.ends[0] is not None:
            near, in_band, c_p, s_p = self.ends[0]
            Vp = sensing_step(
                *self.nothing_sensed(np.zeros(1), _NEG),
                np.array([c_p]),
                s_p[:, None],
                _NEG,
                np.full(self.J, _NEG),
            )[0][:, 0]  # (S,): the point's first slot
            V = np.full((S, lat.size), _NEG)
            V[:, near] = Vp[:, None]
            W = self.hops(V, lat.hops - 1)
            Wo = Vp if in_band else np.full(S, _NEG)
            return W, Wo, 2, 1  # slot 0 was the point
        W, Wo = self.nothing_sensed(np.zeros(lat.size), 0.0)
        if self.start is not None:
            W[:, np.arange(lat.size) != lat.face_of(self.start)] = _NEG
            Wo[:] = _NEG
        return W, Wo, 1, 0

    def total(self, V, at, out) -> float:
        """The DP's total after the last slot of faces: through the end point, at ``end``, or free."""
        lat, S, full = self.lat, self.S, self.full
        V = self.spread(V, at)
        if self.exact[1] and self.ends[1] is not None:
            near, in_band, c_p, s_p = self.ends[1]
            Wp = self.hops(V, lat.hops - 1, rows=near).max(axis=1)
            if in_band:  # from the outside state
                Wp = np.maximum(Wp, out)
            Vp, _ = sensing_step(
                Wp[:, None],
                np.full(S, _NEG),
                np.array([c_p]),
                s_p[:, None],
                _NEG,
                np.full(self.J, _NEG),
            )
            return Vp[full, 0]
        if self.end is not None:
            return V[full, lat.face_of(self.end)]
        return max(V[full].max(), out[full])


def face_slots(
    sc: Scenario,
    lat: FaceLattice,
    lam: NDArray[np.float64],
    rw: CellRewards,
    start: ArrayLike | None,
    end: ArrayLike | None,
    scope: Scope | None = None,
    cut: Cut | None = None,
    pool: ThreadPoolExecutor | None = None,
    reach: bool = True,
) -> Slots:
    """The DP of :func:`face_bound`, one slot at a time (a generator).

    ``lam`` has one row of multipliers per frame. After every slot whose states are
    faces (not the endpoint points of step 9) it yields ``(t, V, out)``: the values
    (sets, faces; with ``scope``, only on the faces it gave for the slot) and of the
    outside state after slot ``t``'s reward. It returns the DP's total (weighted
    rewards, before the constant ``- R_th sum lambda`` of step 2; ``-inf`` if no
    relaxed path senses every target).

    Pruning (both optional) drops states *entering* a slot (after the move into it,
    before its reward; the outside state is never dropped); step 11 of
    ``docs/theory/network-certificate.md`` says why the result still bounds what it
    needs to.

    - ``scope(t)``, called before slot ``t`` is computed, returns ``None`` or
      ``(rows, sets)``: only the faces ``rows`` may hold a state kept at ``t`` (None:
      any face), and only the sets where ``sets`` (bool, (sets,)) holds (None: any).
    - ``cut(t, W, Wo, rows)``, called once the entering values ``W`` (sets, ``rows``,
      or every face when ``rows`` is None) and ``Wo`` (outside) of slot ``t`` are known,
      returns the mask (shaped as ``W``) of the states kept.

    With either, every move is computed sparsely: from the faces and sets holding a
    finite value, onto the faces within reach
    (:func:`~ipsac.network.certificate.face_moves.hops_to`). ``pool`` (a thread pool,
    optional) shares those moves' hops.
    """
    dp = _FaceDP(sc, lat, lam, rw, start, end, scope, cut, pool, reach)
    n = dp.n
    V = out = np.empty(0)  # set by the first frame
    at = None  # the faces of V's columns (None: every face)
    t = 0
    for f in range(dp.frames):
        rewards = dp.weighted(1.0 + lam[f])
        last = n - 1 if dp.exact[1] and f == dp.frames - 1 else n
        W, Wo, first, before = dp.frame_entry(f, V, at, out)
        t += before
        V, out, at = dp.entered(t, W, Wo, rewards)
        V = dp.reachable(t, V, at)
        yield t, V, out
        t += 1
        for _ in range(first, last):
            V, out, at = dp.slot(t, V, at, out, rewards)
            V = dp.reachable(t, V, at)
            yield t, V, out
            t += 1
    return dp.total(V, at, out)
