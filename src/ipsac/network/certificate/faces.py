"""The relaxed DP of the network upper bound on faces: speed exact along several directions.

Step 9 of the argument in :mod:`ipsac.network.certificate.certify` (written out there with the
journal's equation numbers (J-n); model in ``docs/network.md``). The plane is cut by
``m`` families of parallel lines, family ``i`` normal to ``e_i`` (angle ``i pi / m``
in the lattice's frame) with spacing ``c``; a *face* is the set of points with the
same ``m`` indices ``k_i = floor(z . e_i / c)`` (``z`` = lattice-frame position
minus the box's corner). Families ``0`` and ``m / 2`` are the cells of side ``c``.
A true step (``|dq| <= V_max dt``) changes every ``z . e_i`` by at most ``V_max dt``
(Cauchy-Schwarz), hence every index by at most ``n = ceil(V_max dt / c)``; and these
index bounds *telescope*: over ``s`` slots ``k_i`` moves by at most ``s n`` while
``z . e_i`` moves by at most ``s V_max dt``, so with ``c = V_max dt / n`` a relaxed
face path is no faster than the UAV along every ``e_i`` in the long run (the cell
DP of step 5 bounds each step separately, with an error of up to a cell *per
step*). The faces, their geometry and the moves between them are in
:class:`FaceLattice` (:func:`face_lattice`); rewards (step 4 over a face) in
:func:`face_rewards`; the DP in :func:`face_bound`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.certificate.cells import (
    _NEG,
    CellLattice,
    CellRewards,
    cell_lattice,
    exterior_rewards,
    region_rewards,
    relaxed_moves,
    sensing_step,
)
from ipsac.network.scenario import Scenario

__all__ = ["FaceLattice", "face_lattice", "face_rewards", "face_bound"]


@dataclass(frozen=True)
class FaceLattice:
    """Faces of ``m`` families of lines over the box of a :class:`CellLattice`, with the moves.

    Attributes
    ----------
    base : CellLattice
        Cells of side ``c`` (families ``0`` and ``m/2``); gives the box and the frame.
    normals : ndarray, shape (m, 2)
        ``e_i`` in the lattice's frame.
    index : ndarray, shape (F, m), int
        ``k_i`` of every face.
    centers : ndarray, shape (F, 2)
        A point of each face, in the scene [m].
    radius : ndarray, shape (F,)
        Every point of the face lies within this of its centre [m].
    local_vertices : ndarray, shape (F, V, 2)
        Vertices in ``z`` coordinates [m] (repeated to a fixed count).
    neighbors : ndarray, shape (F, D), int
        Face ``f`` is reachable in one *hop* from the faces ``neighbors[f]`` (itself
        included; rows padded with ``f``).
    band : ndarray, shape (F,), bool
        Faces within ``V_max dt`` of the exterior of the box (joined to the outside state).
    hops : int
        ``H``: a slot's move is ``H`` hops of at most ``V_max dt / H`` each.
    slack : float
        An endpoint's first hop reaches faces up to this much [m] farther than a true
        hop (0; :mod:`ipsac.network.certificate.refine` needs more).
    """

    base: CellLattice
    normals: NDArray[np.float64] = field(repr=False)
    index: NDArray[np.int_] = field(repr=False)
    centers: NDArray[np.float64] = field(repr=False)
    radius: NDArray[np.float64] = field(repr=False)
    local_vertices: NDArray[np.float64] = field(repr=False)
    neighbors: NDArray[np.intp] = field(repr=False)
    band: NDArray[np.bool_] = field(repr=False)
    hops: int
    slack: float = 0.0

    @property
    def spacing(self) -> float:
        """Line spacing ``c`` [m]."""
        return self.base.spacing

    @property
    def size(self) -> int:
        """Number of faces."""
        return int(self.index.shape[0])

    def local(self, q: ArrayLike) -> NDArray[np.float64]:
        """``z``: scene positions (..., 2) in the lattice's frame, from the box's corner."""
        return self.base.to_frame(q) - np.asarray(self.base.origin)

    def lookup(self, index: ArrayLike) -> NDArray[np.intp]:
        """Faces with the given index tuples (..., m); -1 where a tuple is not a face."""
        k = np.asarray(index, dtype=np.int64)
        lo = self.index.min(axis=0)
        span = self.index.max(axis=0) - lo + 1
        radix = np.cumprod(np.r_[1, span[:-1]]).astype(np.int64)
        keys = (self.index - lo) @ radix
        order = np.argsort(keys)
        flat = k.reshape(-1, k.shape[-1])
        inside = np.all((flat >= lo) & (flat < lo + span), axis=1)
        want = np.where(inside, (np.clip(flat, lo, lo + span - 1) - lo) @ radix, -1)
        pos = np.clip(np.searchsorted(keys[order], want), 0, keys.size - 1)
        hit = inside & (keys[order][pos] == want)
        return np.where(hit, order[pos], -1).reshape(k.shape[:-1])

    def faces_of(self, q: ArrayLike) -> NDArray[np.intp]:
        """Index of the face holding each scene position (..., 2); ParameterError if one is outside the box."""
        q = np.asarray(q, dtype=float)
        k = np.floor(self.local(q.reshape(-1, 2)) @ self.normals.T / self.spacing).astype(np.int64)
        got = self.lookup(k)
        if np.any(got < 0):
            bad = q.reshape(-1, 2)[np.flatnonzero(got < 0)[0]]
            raise ParameterError(f"position {bad.tolist()} lies outside the lattice's box")
        return got.reshape(q.shape[:-1])

    def face_of(self, q: ArrayLike) -> int:
        """Index of the face holding the scene position ``q`` (ParameterError outside the box)."""
        return int(self.faces_of(np.asarray(q, dtype=float).reshape(2)))


def _normals(m: int) -> NDArray[np.float64]:
    t = np.pi * np.arange(m) / m
    e = np.stack([np.cos(t), np.sin(t)], axis=1)
    e[m // 2] = (0.0, 1.0)  # exactly the y axis (and e[0] = x)
    return e


def _face_vertices(index: NDArray[np.int_], e: NDArray[np.float64], c: float, tol: float):
    """Vertices of the closed faces ``{k_i c <= z . e_i <= (k_i + 1) c}`` of the candidate tuples.

    Returns the mask of nonempty candidates, their vertices sorted by angle about
    their mean and padded with the first (shape (F, V, 2), a closed polygon), and
    that mean (a point of the face).
    """
    m = e.shape[0]
    lo = index * c
    verts = []
    for a in range(m):  # the vertices are pairwise intersections of boundary lines
        for b in range(a + 1, m):
            inv = np.linalg.inv(np.stack([e[a], e[b]]))
            for sa in (0, 1):
                for sb in (0, 1):
                    verts.append(np.stack([lo[:, a] + sa * c, lo[:, b] + sb * c], 1) @ inv.T)
    verts = np.stack(verts, 1)  # (N, P, 2)
    proj = verts @ e.T  # (N, P, m)
    valid = np.all((proj >= lo[:, None] - tol) & (proj <= lo[:, None] + c + tol), axis=2)
    keep = valid.any(axis=1)
    verts, valid = verts[keep], valid[keep]
    center = np.sum(np.where(valid[..., None], verts, 0.0), axis=1) / valid.sum(axis=1)[:, None]
    ang = np.where(
        valid,
        np.arctan2(verts[..., 1] - center[:, None, 1], verts[..., 0] - center[:, None, 0]),
        np.inf,
    )
    srt = np.argsort(ang, axis=1)
    verts = np.take_along_axis(verts, srt[..., None], axis=1)
    valid = np.take_along_axis(valid, srt, axis=1)
    verts = np.where(valid[..., None], verts, verts[:, :1])[
        :, : max(int(valid.sum(axis=1).max(initial=1)), 1)
    ]
    return keep, verts, center


def face_lattice(
    sc: Scenario,
    spacing: float | None = None,
    directions: int = 4,
    margin: float | None = None,
    angle: float = 0.0,
    reach: bool = True,
) -> FaceLattice:
    """The faces of step 9 over the box of :func:`cell_lattice`, their geometry and moves.

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        Line spacing ``c`` [m]; default ``V_max dt`` (then ``n = 1``: exact in the long run).
    directions : int
        ``m``, even, >= 2 (2: cells of side ``c``; 4: also the diagonals).
    margin, angle, reach : optional
        As in :func:`cell_lattice`.
    """
    if not (isinstance(directions, int) and directions >= 2 and directions % 2 == 0):
        raise ParameterError(f"directions: must be an even integer >= 2, got {directions!r}")
    return _faces_over(
        sc,
        cell_lattice(sc, sc.step if spacing is None else spacing, margin, angle, reach),
        directions,
    )


def refine_lattice(
    sc: Scenario, lat: FaceLattice, factor: int, keep: NDArray[np.bool_] | None = None
) -> FaceLattice:
    """The faces of ``lat``'s families at ``1 / factor`` of its spacing, over the same box.

    Every line of ``lat`` is a line of the result (same corner, same normals), so each
    face of the result lies in one face of ``lat`` (:func:`parent_faces`), and the
    exterior of the box is the same region. ``keep`` (bool, one per face of ``lat``):
    only the faces inside those (hops then join only faces kept).
    """
    if not (isinstance(factor, int) and factor >= 1):
        raise ParameterError(f"factor: must be an integer >= 1, got {factor!r}")
    b = lat.base
    h = b.spacing / factor
    moves = relaxed_moves(sc.step, h)
    base = CellLattice(
        spacing=h,
        origin=b.origin,
        shape=(b.shape[0] * factor, b.shape[1] * factor),
        moves=moves,
        band=int(np.abs(moves).max()),
        angle=b.angle,
        closed=b.closed,
    )
    m = lat.normals.shape[0]
    if keep is None:
        return _faces_over(sc, base, m)
    keep = np.asarray(keep, dtype=bool)
    coarse_cells = np.zeros(b.shape, dtype=bool)
    coarse_cells[lat.index[keep, 0], lat.index[keep, m // 2]] = True
    cells = np.repeat(np.repeat(coarse_cells, factor, axis=0), factor, axis=1)

    def select(index: NDArray[np.int_]) -> NDArray[np.bool_]:
        got = lat.lookup(np.floor_divide(index, factor))
        return (got >= 0) & keep[np.maximum(got, 0)]

    return _faces_over(sc, base, m, cells, select)


def parent_faces(coarse: FaceLattice, fine: FaceLattice) -> NDArray[np.intp]:
    """The face of ``coarse`` that holds each face of ``fine = refine_lattice(sc, coarse, r)``."""
    r = round(coarse.spacing / fine.spacing)
    return coarse.lookup(np.floor_divide(fine.index, r))


def _faces_over(
    sc: Scenario, base: CellLattice, directions: int, cells=None, select=None
) -> FaceLattice:
    """The faces of ``directions`` families of lines over ``base``'s box (body of :func:`face_lattice`).

    ``cells`` (bool, ``base.shape``) and ``select`` (index tuples (N, m) -> bool) keep
    only some faces: those in the cells given, and of those the ones selected.
    """
    step = sc.step
    c = base.spacing
    m = directions
    e = _normals(m)
    others = [i for i in range(m) if i not in (0, m // 2)]
    nx, ny = base.shape
    ci, cj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ci, cj = ci.ravel(), cj.ravel()
    if cells is not None:
        inside = cells[ci, cj]
        ci, cj = ci[inside], cj[inside]
    corners = (
        np.stack([np.stack([ci + a, cj + b], -1) for a in (0, 1) for b in (0, 1)], 1) * c
    )  # (C, 4, 2)
    # candidate index tuples: every k_i that the closed cell's projection reaches
    cand = [np.stack([ci, cj], 1)]
    for i in others:
        proj = corners @ e[i]
        lo = np.floor(proj.min(axis=1) / c).astype(int)
        hi = np.floor(proj.max(axis=1) / c).astype(int)
        width = int((hi - lo).max()) + 1
        rep = [np.repeat(t, width, axis=0) for t in cand]
        kk = (np.repeat(lo, width) + np.tile(np.arange(width), lo.size)).reshape(-1, 1)
        ok = kk[:, 0] <= np.repeat(hi, width)
        cand = [t[ok] for t in rep] + [kk[ok]]
        ci = np.repeat(ci, width)[ok]
        cj = np.repeat(cj, width)[ok]
        corners = np.repeat(corners, width, axis=0)[ok]
    idx = np.concatenate(cand, axis=1)  # (N, m) in the order [x, y, others...]
    order = [0, m // 2] + others
    index = np.empty_like(idx)
    index[:, order] = idx
    if select is not None:
        index = index[select(index)]
    tol = 1e-9 * c
    parts = [
        _face_vertices(index[a : a + 20000], e, c, tol) for a in range(0, index.shape[0], 20000)
    ]
    keep = np.concatenate(
        [p[0] for p in parts]
    )  # nonempty (closed) faces: a superset of those needed
    width = max(p[1].shape[1] for p in parts)
    verts = np.concatenate(
        [
            np.concatenate([p[1], np.repeat(p[1][:, :1], width - p[1].shape[1], axis=1)], axis=1)
            for p in parts
        ]
    )
    center_z = np.concatenate([p[2] for p in parts])
    index = index[keep]
    radius = np.sqrt(np.max(np.sum((verts - center_z[:, None]) ** 2, axis=-1), axis=1)) + tol
    centers = (center_z + np.asarray(base.origin)) @ base.rotation.T
    # hops of length <= ell = V_max dt / H: every index within ceil(ell / c), centres within ell + r + r'
    H = math.ceil(step / c - 1e-9)
    neighbors = _hop_neighbors(
        center_z, radius, index, step / H, math.ceil(step / H / c - 1e-12), tol=tol
    )
    W, Hh = c * nx, c * ny
    edge = np.minimum.reduce(
        [verts[..., 0], W - verts[..., 0], verts[..., 1], Hh - verts[..., 1]]
    ).min(axis=1)
    band = edge <= step * (1 + 1e-12)
    return FaceLattice(
        base=base,
        normals=e,
        index=index,
        centers=centers,
        radius=radius,
        local_vertices=verts,
        neighbors=neighbors,
        band=band,
        hops=H,
    )


def _hop_neighbors(
    center_z: NDArray[np.float64],
    radius: NDArray[np.float64],
    index: NDArray[np.int_],
    ell: float,
    n: int,
    tol: float = 0.0,
    slack: float = 0.0,
) -> NDArray[np.intp]:
    """Rows of faces one hop away: every index within ``n``, centres within ``ell + slack + r + r'``."""
    from scipy.spatial import cKDTree

    reach = ell + slack
    pairs = cKDTree(center_z).query_pairs(
        reach + 2.0 * float(radius.max()) + tol, output_type="ndarray"
    )
    if pairs.size:
        pairs = pairs.astype(np.int32)
        ok = np.empty(pairs.shape[0], dtype=bool)
        for s0 in range(0, pairs.shape[0], 2**18):
            a, b = pairs[s0 : s0 + 2**18, 0], pairs[s0 : s0 + 2**18, 1]
            gap = np.linalg.norm(center_z[a] - center_z[b], axis=1) - radius[a] - radius[b]
            ok[s0 : s0 + 2**18] = np.all(np.abs(index[a] - index[b]) <= n, axis=1) & (
                gap <= reach * (1 + 1e-12)
            )
        pairs = pairs[ok]
    F = index.shape[0]
    src = np.concatenate([pairs[:, 0], pairs[:, 1]]) if pairs.size else np.zeros(0, dtype=int)
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]]) if pairs.size else np.zeros(0, dtype=int)
    o = np.lexsort((src, dst))
    src, dst = src[o], dst[o]
    deg = np.bincount(dst, minlength=F)
    neighbors = np.repeat(np.arange(F)[:, None], deg.max(initial=0) + 1, axis=1)
    first = np.cumsum(deg) - deg
    neighbors[dst, 1 + np.arange(dst.size) - first[dst]] = src
    return neighbors.astype(np.intp)


def _polygon_dist2(lat: FaceLattice, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Squared ground distance from each point (P, 2, scene) to each face (closed), shape (P, F)."""
    z = lat.local(points)  # (P, 2)
    c = lat.spacing
    proj = z @ lat.normals.T  # (P, m)
    lo = lat.index * c
    inside = np.all((proj[:, None] >= lo[None]) & (proj[:, None] <= lo[None] + c), axis=2)
    a = lat.local_vertices  # (F, V, 2)
    b = np.roll(a, -1, axis=1)
    ab = b - a
    L2 = np.maximum(np.sum(ab**2, axis=-1), 1e-300)
    out = np.empty((z.shape[0], a.shape[0]))
    for p in range(z.shape[0]):  # P is K or J: a handful
        ap = z[p] - a
        t = np.clip(np.sum(ap * ab, axis=-1) / L2, 0.0, 1.0)
        d2 = np.sum((ap - t[..., None] * ab) ** 2, axis=-1).min(axis=1)
        out[p] = np.where(inside[p], 0.0, d2)
    return out


def face_rewards(sc: Scenario, lat: FaceLattice) -> CellRewards:
    """Optimistic rates of step 4 over every face (nearest points exact, correlation by the radius).

    Returns a :class:`CellRewards` whose grid axes are one axis of faces: ``comm``
    (K, F), ``isac`` (K, J, F); the exterior is that of the box, as for cells.
    """
    H2 = sc.altitude**2
    comm, isac = region_rewards(
        sc,
        lat.centers,
        lat.radius,
        H2 + _polygon_dist2(lat, sc.user_xy),
        H2 + _polygon_dist2(lat, sc.target_xy),
    )
    comm_out, isac_out = exterior_rewards(sc, lat.base)
    return CellRewards(comm=comm, isac=isac, comm_out=comm_out, isac_out=isac_out)


def _round_up(x: NDArray[np.float64]) -> NDArray[np.float32]:
    """``x >= 0`` (or ``-inf``) in float32, C-contiguous, never below ``x``.

    ``x (1 + 2^-22)`` rounded to the nearest float32 is at least
    ``x (1 + 2^-22)(1 - 2^-24) >= x``, so a max-plus DP on these stays an upper bound
    (every value of the DP is a sum of rewards ``>= 0``); the inflation is at most
    ``2^-22`` per slot, below ``2e-5`` relative over 80 slots.
    """
    return np.multiply(x, 1.0 + 2.0**-22).astype(np.float32, order="C")


def _point(sc: Scenario, lat: FaceLattice, q: ArrayLike, wgt: NDArray[np.float64]):
    """An endpoint as a state of its own (step 9): the faces one hop away, and its exact slot values.

    Returns the faces ``g`` with every index within ``ceil(ell / c)`` of the point's
    and ``|c_g - q| <= ell + r_g`` (``ell = V_max dt / H``: those a true hop from
    ``q`` can reach), whether ``q`` is within ``V_max dt`` of the box's exterior, and
    the weighted rates at ``q`` itself (serve; sense each target, ``-inf`` if not feasible).
    """
    q = np.asarray(q, dtype=float).reshape(2)
    lat.face_of(q)  # inside the box, or ParameterError
    z = lat.local(q)
    k = np.floor(z @ lat.normals.T / lat.spacing)
    ell = sc.step / lat.hops
    n_i = math.ceil(ell / lat.spacing - 1e-12)
    d = np.linalg.norm(lat.centers - q, axis=1)
    near = np.flatnonzero(
        np.all(np.abs(lat.index - k) <= n_i, axis=1)
        & (d <= ell + lat.slack + lat.radius + 1e-9 * ell)
    )
    W, Hh = lat.spacing * np.array(lat.base.shape)
    in_band = min(z[0], W - z[0], z[1], Hh - z[1]) <= sc.step * (1 + 1e-12)
    H2 = sc.altitude**2
    comm, isac = region_rewards(
        sc,
        q[None],
        np.zeros(1),
        H2 + np.sum((sc.user_xy - q) ** 2, axis=1)[:, None],
        H2 + np.sum((sc.target_xy - q) ** 2, axis=1)[:, None],
    )
    c_p = float((wgt * comm[:, 0]).max())
    s_p = np.where(
        np.isfinite(isac[0, :, 0]),
        np.maximum((wgt[:, None] * isac[:, :, 0]).max(axis=0), 0.0),
        _NEG,
    )
    return near, in_band, c_p, s_p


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
    of :mod:`ipsac.network.certificate.certify`): the last slot of a frame and the first of the next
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
        occupy then (:func:`_reach_limits`; False: keep every face).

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
    total = _run(_face_slots(sc, lat, np.asarray(lam, dtype=float), rw, start, end, reach=reach))
    if not np.isfinite(total):
        raise InfeasibleError(
            "bound: no relaxed face path senses every target within the frame"
            + ("" if start is None and end is None else " from the start / to the end")
            + "; since every feasible frame is a relaxed path, (J-12) is infeasible"
        )
    return float((total / sc.slots_per_frame - sc.min_rate * lam.sum()) / frames)


def _hops(nbr: NDArray[np.intp], V: NDArray[np.float64], k: int, rows=None) -> NDArray[np.float64]:
    """``k`` hops on (sets, faces) values, gathering face rows of float32 (a max is exact).

    ``nbr``: the lattice's neighbours transposed, (D, F); ``rows``: return only these faces.
    """
    W32 = _round_up(V.T)  # (F, S'), every value rounded up
    for _ in range(k):
        W32 = _gather_max(W32, nbr)
    if rows is not None:
        W32 = W32[rows]
    return W32.T.astype(np.float64, order="C")


#: Fewest faces a hop must fill before :func:`_gather_max` shares it between threads.
_THREAD_ROWS = 8192


def _gather_max(W32: NDArray[np.float32], idx: NDArray[np.intp], pool=None) -> NDArray[np.float32]:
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


def _hops_to(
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
        acc = _gather_max(W32, sub, pool)
        if i < k - 1:
            W32 = np.full_like(W32, -np.inf)
            W32[r] = acc
    out = np.full((W32.shape[1], F if rows is None else rows.size), _NEG)
    out[:, pos] = acc.T
    return out


def _move(
    lat: FaceLattice, nbr: NDArray[np.intp], V: NDArray[np.float64], out: NDArray[np.float64]
):
    """One relaxed move between slots (``lat.hops`` hops), through the outside state too."""
    band = lat.band
    W = _hops(nbr, V, lat.hops)
    bandmax = V[:, band].max(axis=1) if band.any() else np.full(len(out), _NEG)
    W[:, band] = np.maximum(W[:, band], out[:, None])
    return W, np.maximum(out, bandmax)


def _sparse_move(
    lat: FaceLattice,
    nbr: NDArray[np.intp],
    V: NDArray[np.float64],
    at: NDArray[np.intp] | None,
    out: NDArray[np.float64],
    rows: NDArray[np.intp] | None,
    sets: NDArray[np.intp],
    pool=None,
):
    """:func:`_move` from values ``V`` (sets, faces ``at``; None: every face; ``-inf`` elsewhere) onto ``rows``.

    Computes the faces' values of ``sets`` only (the others ``-inf`` but for what the
    outside state brings; the outside state's own values are computed for all), and
    only where they can be finite (:func:`_hops_to`). Returns (sets, rows) values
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
        W32[have] = _round_up(Vs[:, fin].T)
        W[sets] = _hops_to(nbr, W32, have, lat.hops, rows, pool)
    inb = lat.band if rows is None else lat.band[rows]
    src = lat.band if at is None else lat.band[at]
    bandmax = V[:, src].max(axis=1) if src.any() else np.full(len(out), _NEG)
    W[:, inb] = np.maximum(W[:, inb], out[:, None])
    return W, np.maximum(out, bandmax)


def _reach_limits(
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
    dist = [(np.sqrt(_polygon_dist2(lat, q)[0]), k) for q, k in ends]
    tol = 1e-9 * sc.step + 1e-9

    def within(t: int) -> NDArray[np.bool_]:
        ok = np.ones(lat.size, dtype=bool)
        for d, k in dist:
            ok &= d <= (t if k == 0 else slots - 1 - t) * sc.step * (1 + 1e-12) + tol
        return ok

    return within


def _run(slots) -> float:
    """Exhaust a :func:`_face_slots` generator and return its total."""
    while True:
        try:
            next(slots)
        except StopIteration as stop:
            return stop.value


def _face_slots(
    sc: Scenario,
    lat: FaceLattice,
    lam: NDArray[np.float64],
    rw: CellRewards,
    start: ArrayLike | None,
    end: ArrayLike | None,
    scope=None,
    cut=None,
    pool=None,
    reach: bool = True,
):
    """The DP of :func:`face_bound`, one slot at a time (a generator).

    ``lam`` has one row of multipliers per frame. After every slot whose states are
    faces (not the endpoint points of step 9) it yields ``(t, V, out)``: the values
    (sets, faces; with ``scope``, only on the faces it gave for the slot) and of the
    outside state after slot ``t``'s reward. It returns the
    DP's total (weighted rewards, before the constant ``- R_th sum lambda`` of step 2;
    ``-inf`` if no relaxed path senses every target).

    Pruning (both optional) drops states *entering* a slot (after the move into it,
    before its reward; the outside state is never dropped).
    :mod:`ipsac.network.certificate.refine` says why the result still bounds what it needs to.

    - ``scope(t)``, called before slot ``t`` is computed, returns ``None`` or
      ``(rows, sets)``: only the faces ``rows`` may hold a state kept at ``t`` (None:
      any face), and only the sets where ``sets`` (bool, (sets,)) holds (None: any).
    - ``cut(t, W, Wo, rows)``, called once the entering values ``W`` (sets, ``rows``,
      or every face when ``rows`` is None) and ``Wo`` (outside) of slot ``t`` are known,
      returns the mask (shaped as ``W``) of the states kept.

    With either, every move is computed sparsely: from the faces and sets holding a
    finite value, onto the faces within reach (:func:`_hops_to`). Pruned values are
    sparse, and so is their cost. ``pool`` (a thread pool, optional) shares those
    moves' hops.
    """
    frames = lam.shape[0]
    J, n = sc.num_targets, sc.slots_per_frame
    S = 1 << J
    full = S - 1
    pruned = scope is not None or cut is not None

    def weighted(wgt: NDArray[np.float64]):
        """Slot rewards at weights ``1 + lambda``: serve (F,), sense (J, F), and outside."""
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

    def nothing_sensed(W0: NDArray[np.float64], Wo0: float):
        """Values (sets, faces) before a frame's first slot: ``W0`` with no target sensed."""
        W = np.full((S,) + np.shape(W0), _NEG)
        Wo = np.full(S, _NEG)
        W[0], Wo[0] = W0, Wo0
        return W, Wo

    nbr = np.ascontiguousarray(lat.neighbors.T)  # (D, F)

    def hops(V: NDArray[np.float64], k: int, rows=None) -> NDArray[np.float64]:
        return _hops(nbr, V, k, rows)

    def move(V: NDArray[np.float64], out: NDArray[np.float64]):
        return _move(lat, nbr, V, out)

    def reward(t, W, Wo, rows, rewards):
        """Slot ``t``'s reward on the entering values ``W`` (sets, ``rows`` or every face), cut."""
        comm, sens, comm_o, sens_o = rewards
        if cut is not None:
            W = np.where(cut(t, W, Wo, rows), W, _NEG)
        if rows is None:
            return sensing_step(W, Wo, comm, sens, comm_o, sens_o, sparse=True)
        return sensing_step(W, Wo, comm[rows], sens[:, rows], comm_o, sens_o, sparse=True)

    def entered(t, W, Wo, rewards):
        """A slot whose entering values ``W`` (sets, faces) are already known (a frame's first)."""
        rows = None if scope is None else (scope(t) or (None, None))[0]
        return (*reward(t, W if rows is None else W[:, rows], Wo, rows, rewards), rows)

    def slot(t, V, at, out, rewards):
        """The move into slot ``t`` and its reward: the values (sets, faces ``at``) after it, and ``at``."""
        if not pruned:
            W, Wo = move(V, out)
            return (*sensing_step(W, Wo, *rewards), None)
        rows, want = (None, None) if scope is None else (scope(t) or (None, None))
        sets = np.isfinite(V).any(axis=1)
        if want is not None:
            sets &= want
        W, Wo = _sparse_move(lat, nbr, V, at, out, rows, np.flatnonzero(sets), pool)
        return (*reward(t, W, Wo, rows, rewards), rows)

    def spread(V, at):
        """Values on every face."""
        if at is None:
            return V
        out = np.full((S, lat.size), _NEG)
        out[:, at] = V
        return out

    within = _reach_limits(sc, lat, start, end, frames * n) if reach else None

    def reachable(t, V, at):
        """``V`` (sets, faces ``at``) with the faces no trajectory can occupy at slot ``t`` set to ``-inf``."""
        if within is None:
            return V
        far = ~within(t) if at is None else ~within(t)[at]
        if far.any():
            V = V.copy()
            V[:, far] = _NEG
        return V

    exact = [q is not None and n >= 3 for q in (start, end)]  # endpoints as points (step 9)
    ends = [
        _point(sc, lat, q, 1.0 + lam[i]) if ex else None
        for q, ex, i in zip((start, end), exact, (0, frames - 1))
    ]
    V = out = np.empty(0)  # set by the first frame
    at = None  # the faces of V's columns (None: every face)
    t = 0
    for f in range(frames):
        rewards = weighted(1.0 + lam[f])
        last = n - 1 if exact[1] and f == frames - 1 else n
        if f > 0:  # a move, then the sensed set starts empty
            if pruned:
                W, Wo = _sparse_move(lat, nbr, V, at, out, None, np.array([full]), pool)
                W, Wo = W[full:], Wo[full:]
            else:
                W, Wo = move(V[full:], out[full:])
            W, Wo = nothing_sensed(W[0], Wo[0])
            first = 1
        elif exact[0]:
            near, in_band, c_p, s_p = ends[0]
            Vp = sensing_step(
                *nothing_sensed(np.zeros(1), _NEG),
                np.array([c_p]),
                s_p[:, None],
                _NEG,
                np.full(J, _NEG),
            )[0][:, 0]  # (S,): the point's first slot
            V = np.full((S, lat.size), _NEG)
            V[:, near] = Vp[:, None]
            W = hops(V, lat.hops - 1)
            Wo = Vp if in_band else np.full(S, _NEG)
            t += 1  # slot 0 was the point
            first = 2
        else:
            W, Wo = nothing_sensed(np.zeros(lat.size), 0.0)
            if start is not None:
                W[:, np.arange(lat.size) != lat.face_of(start)] = _NEG
                Wo[:] = _NEG
            first = 1
        V, out, at = entered(t, W, Wo, rewards)
        V = reachable(t, V, at)
        yield t, V, out
        t += 1
        for _ in range(first, last):
            V, out, at = slot(t, V, at, out, rewards)
            V = reachable(t, V, at)
            yield t, V, out
            t += 1
    V = spread(V, at)
    if exact[1]:
        near, in_band, c_p, s_p = ends[1]
        Wp = hops(V, lat.hops - 1, rows=near).max(axis=1)
        if in_band:  # from the outside state
            Wp = np.maximum(Wp, out)
        Vp, _ = sensing_step(
            Wp[:, None], np.full(S, _NEG), np.array([c_p]), s_p[:, None], _NEG, np.full(J, _NEG)
        )
        return Vp[full, 0]
    if end is not None:
        return V[full, lat.face_of(end)]
    return max(V[full].max(), out[full])
