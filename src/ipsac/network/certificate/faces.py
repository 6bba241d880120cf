"""The faces of the network certificate: lines in several directions, their faces and hops.

Step 9 of the certificate (derivation: ``docs/theory/network-certificate.md``, with
the journal's equation numbers (J-n)). The plane is cut by ``m`` families of parallel
lines with spacing ``c``, family ``i`` normal to ``e_i`` (angle ``i pi / m`` in the
lattice's frame); a *face* is the set of points with the same ``m`` indices
``k_i = floor(z . e_i / c)``, ``z`` the lattice-frame position minus the box's corner.
Families ``0`` and ``m / 2`` are the cells of side ``c``. Here: the faces, their
geometry and the hops between them (:class:`FaceLattice`, :func:`face_lattice`,
:func:`refine_lattice`), and the optimistic rewards of step 4 over a face and at an
endpoint (:func:`face_rewards`, :func:`endpoint_state`). The moves of the DP are in
:mod:`ipsac.network.certificate.face_moves`, the DP in
:mod:`ipsac.network.certificate.face_dp`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ipsac.core.errors import ParameterError
from ipsac.network.certificate.cells import (
    _NEG,
    CellLattice,
    CellRewards,
    cell_lattice,
    exterior_rewards,
    region_rewards,
    relaxed_moves,
)
from ipsac.network.scenario import Scenario

__all__ = [
    "FaceLattice",
    "face_lattice",
    "refine_lattice",
    "parent_faces",
    "hop_neighbors",
    "polygon_dist2",
    "face_rewards",
    "endpoint_state",
]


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
    pts = []
    for a in range(m):  # the vertices are pairwise intersections of boundary lines
        for b in range(a + 1, m):
            inv = np.linalg.inv(np.stack([e[a], e[b]]))
            for sa in (0, 1):
                for sb in (0, 1):
                    pts.append(np.stack([lo[:, a] + sa * c, lo[:, b] + sb * c], 1) @ inv.T)
    verts = np.stack(pts, 1)  # (N, P, 2)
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


def _candidates(
    base: CellLattice, e: NDArray[np.float64], cells: NDArray[np.bool_] | None
) -> NDArray[np.int_]:
    """Candidate index tuples (N, m): every ``k_i`` that a closed cell's projection reaches.

    ``cells`` (bool, ``base.shape``): only those cells' (None: every cell of the box).
    """
    c = base.spacing
    m = e.shape[0]
    others = [i for i in range(m) if i not in (0, m // 2)]
    nx, ny = base.shape
    gi, gj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ci, cj = gi.ravel(), gj.ravel()
    if cells is not None:
        inside = cells[ci, cj]
        ci, cj = ci[inside], cj[inside]
    corners = (
        np.stack([np.stack([ci + a, cj + b], -1) for a in (0, 1) for b in (0, 1)], 1) * c
    )  # (C, 4, 2)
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
    return index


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
    nx, ny = base.shape
    index = _candidates(base, e, cells)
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
    neighbors = hop_neighbors(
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


def hop_neighbors(
    center_z: NDArray[np.float64],
    radius: NDArray[np.float64],
    index: NDArray[np.int_],
    ell: float,
    n: int,
    tol: float = 0.0,
    slack: float = 0.0,
) -> NDArray[np.intp]:
    """Rows of faces one hop away: every index within ``n``, centres within ``ell + slack + r + r'``."""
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


def polygon_dist2(lat: FaceLattice, points: NDArray[np.float64]) -> NDArray[np.float64]:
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
        H2 + polygon_dist2(lat, sc.user_xy),
        H2 + polygon_dist2(lat, sc.target_xy),
    )
    comm_out, isac_out = exterior_rewards(sc, lat.base)
    return CellRewards(comm=comm, isac=isac, comm_out=comm_out, isac_out=isac_out)


def endpoint_state(sc: Scenario, lat: FaceLattice, q: ArrayLike, wgt: NDArray[np.float64]):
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
