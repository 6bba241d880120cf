"""The relaxed lattice of the network certificate: cells, relaxed moves, optimistic rewards.

Steps 3, 4 and 6 of the certificate (derivation, with the journal's equation numbers
(J-n): ``docs/theory/network-certificate.md``): the square cells of side ``h`` and the
relaxed moves between them (:class:`CellLattice`, :func:`cell_lattice`,
:func:`relaxed_moves`), the bound :func:`dirichlet_max` on the correlation (J-61) over
a cell, the optimistic slot rewards (J-19), (J-20) of every cell and of the merged
outside state (:class:`CellRewards`, :func:`cell_rewards`), and the Bellman step
:func:`sensing_step` that every relaxed DP shares. The DP over cells is in
:mod:`ipsac.network.certificate.dp`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core import beamforming
from ipsac.core.errors import ParameterError
from ipsac.network.scenario import Scenario

_LN2 = math.log(2.0)
_NEG = -np.inf


# ----------------------------------------------------------------------- lattice
@dataclass(frozen=True)
class CellLattice:
    """Square cells of side ``spacing`` covering a box, with the relaxed moves.

    Attributes
    ----------
    spacing : float
        Cell side ``h`` [m].
    origin : tuple of float
        Lower-left corner of the box in the lattice's frame [m]; cell ``(i, j)`` is
        ``[x0 + i h, x0 + (i+1) h) x [y0 + j h, y0 + (j+1) h)`` there.
    shape : tuple of int
        ``(nx, ny)`` cells.
    moves : ndarray, shape (P, 2), int
        Relaxed index moves ``(di, dj)`` (step 3).
    band : int
        Cells within this many indices of the border connect to the outside state.
    angle : float
        Rotation of the lattice's axes from the scene's [rad]: a scene point ``p`` has
        lattice-frame coordinates ``R(angle)^T p``. Every step of the module
        docstring holds in any frame (distances and speeds do not depend on it).
    closed : bool
        The box holds the whole reachable region (:func:`reachable_box`): no feasible
        trajectory leaves it, so the outside state of step 6 is dropped (its rewards
        are ``-inf``).
    """

    spacing: float
    origin: tuple[float, float]
    shape: tuple[int, int]
    moves: NDArray[np.int_] = field(repr=False)
    band: int
    angle: float = 0.0
    closed: bool = False

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``R(angle)``, shape (2, 2): scene = R @ lattice frame."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.array([[c, -s], [s, c]])

    def to_frame(self, p: ArrayLike) -> NDArray[np.float64]:
        """Scene positions (..., 2) in the lattice's frame."""
        return np.asarray(p, dtype=float) @ self.rotation

    @property
    def frame_centers(self) -> NDArray[np.float64]:
        """Cell centres in the lattice's frame, shape (nx, ny, 2) [m]."""
        h = self.spacing
        xs = self.origin[0] + h * (np.arange(self.shape[0]) + 0.5)
        ys = self.origin[1] + h * (np.arange(self.shape[1]) + 0.5)
        return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)

    @property
    def centers(self) -> NDArray[np.float64]:
        """Cell centres in the scene, shape (nx, ny, 2) [m]."""
        return self.frame_centers @ self.rotation.T

    @property
    def box(self) -> tuple[float, float, float, float]:
        """``(x0, x1, y0, y1)`` [m] covered by the cells."""
        h = self.spacing
        return (
            self.origin[0],
            self.origin[0] + h * self.shape[0],
            self.origin[1],
            self.origin[1] + h * self.shape[1],
        )

    @property
    def footprint(self) -> NDArray[np.bool_]:
        """Boolean footprint of the moves, shape (2R+1, 2R+1), centred."""
        r = int(np.abs(self.moves).max())
        fp = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
        fp[self.moves[:, 0] + r, self.moves[:, 1] + r] = True
        return fp

    def cell_of(self, q: ArrayLike) -> NDArray[np.int_]:
        """Index ``floor((R^T q - origin) / h)`` of the cell holding each scene position, shape (..., 2)."""
        return np.floor((self.to_frame(q) - np.asarray(self.origin)) / self.spacing).astype(int)


def relaxed_moves(step: float, spacing: float) -> NDArray[np.int_]:
    """Index moves a trajectory with steps ``<= step`` can make between cells of side ``spacing``.

    Parameters
    ----------
    step : float
        Largest move per slot ``V_max dt`` [m].
    spacing : float
        Cell side ``h`` [m].

    Returns
    -------
    ndarray, shape (P, 2), int
        Moves ``(di, dj)`` meeting conditions (a)-(c) of step 3 of the module
        docstring (a superset of the moves of every true trajectory).
    """
    s = step / spacing
    axis = math.ceil(s - 1e-12)
    diag = math.ceil(math.sqrt(2.0) * s + 2.0 - 1e-12) - 1
    r = np.arange(-axis, axis + 1)
    di, dj = np.meshgrid(r, r, indexing="ij")
    gap = np.hypot(np.maximum(np.abs(di) - 1, 0), np.maximum(np.abs(dj) - 1, 0))
    ok = (gap <= s * (1 + 1e-12)) & (np.abs(di) + np.abs(dj) <= diag)
    return np.stack([di[ok], dj[ok]], axis=-1)


def sensing_step(
    W: NDArray[np.float64],
    Wo: NDArray[np.float64],
    comm: Any,
    sens: Any,
    comm_o: Any,
    sens_o: Any,
    axis: int = 0,
    sparse: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bellman step of the relaxed DPs (step 5): one slot's reward.

    The slot serves only (the set of targets sensed stays) or senses a target ``j``
    not yet in the set (the set gains ``j``).

    Parameters
    ----------
    W : ndarray
        Best values after the move into the slot, the sets along ``axis`` (``2^J`` of
        them, set ``s`` holding target ``j`` iff bit ``j`` of ``s`` is set).
    Wo : ndarray, shape (2^J,)
        The same for the outside state.
    comm, sens : array_like
        Serve-only rewards (broadcast against ``W``, from its last axes) and sensing
        rewards, one row per target (each broadcast against a set's values).
    comm_o, sens_o : float, array_like of shape (J,)
        The outside state's.
    axis : int
        Axis of ``W`` that holds the sets.
    sparse : bool
        Skip the sets whose values are all ``-inf`` (the same result, faster when
        few sets hold a value).

    Returns
    -------
    V, Vo : ndarray
        Values after the slot, shaped as ``W`` and ``Wo``.
    """
    S = Wo.shape[0]
    Wv = np.moveaxis(W, axis, 0)
    newV = np.moveaxis(W + comm, axis, 0).copy()
    newo = Wo + comm_o
    live = cast(
        "NDArray[np.bool_]",
        np.isfinite(Wv.reshape(S, -1)).any(axis=1) if sparse else np.ones(S, dtype=bool),
    )
    for s in range(1, S):
        for j in range(S.bit_length() - 1):
            if s >> j & 1:
                prev = s ^ (1 << j)
                if live[prev]:
                    np.maximum(newV[s], Wv[prev] + sens[j], out=newV[s])
                newo[s] = max(newo[s], Wo[prev] + sens_o[j])
    return np.moveaxis(newV, 0, axis), newo


def reachable_box(
    sc: Scenario, angle: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bounding box, in the frame turned by ``angle``, of every point a feasible trajectory visits.

    Slot ``n`` lies within ``n V_max dt`` of ``q_I`` and ``(N - 1 - n) V_max dt`` of
    ``q_F`` (J-12e, J-12f), so every position lies in the ellipse
    ``|q - q_I| + |q - q_F| <= (N - 1) V_max dt``; its support in a unit direction
    ``e`` is ``c . e + sqrt(a^2 (u . e)^2 + b^2 (1 - (u . e)^2))`` (centre ``c``,
    semi-axes ``a``, ``b``, major axis ``u``).

    Returns
    -------
    lo, hi : ndarray, shape (2,)
        Corners [m] in the turned frame (coordinates ``R(angle)^T p``).
    """
    qi, qf = sc.start_xy, sc.end_xy
    a = 0.5 * (sc.num_slots - 1) * sc.step
    d = qf - qi
    f = 0.5 * float(np.hypot(*d))
    b = math.sqrt(max(a * a - f * f, 0.0))
    u = d / (2.0 * f) if f > 0 else np.array([1.0, 0.0])
    c_, s_ = math.cos(angle), math.sin(angle)
    axes = np.array([[c_, s_], [-s_, c_]])  # the frame's axes in the scene
    centre = axes @ (0.5 * (qi + qf))
    cu = axes @ u
    half = np.sqrt(a * a * cu**2 + b * b * (1.0 - cu**2))
    return centre - half, centre + half


def cell_lattice(
    sc: Scenario,
    spacing: float | None = None,
    margin: float | None = None,
    angle: float = 0.0,
    reach: bool = True,
) -> CellLattice:
    """The lattice of the bound: cells over the box of the scene plus ``margin``.

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        Cell side ``h`` [m]; default ``V_max dt / 2``.
    margin : float, optional
        Box = bounding box of users, targets, start and end, enlarged by this [m],
        cut to the reachable region (:func:`reachable_box`, plus a move); when that
        region fits in the box the lattice is ``closed``. ``math.inf``: the reachable
        region's box. Default: the largest sensing radius plus two moves, so that no
        target can be sensed from outside the box (the outside state then only serves).
    angle : float
        Rotation of the lattice's axes [rad] (see :class:`CellLattice`).
    reach : bool
        Cut the box to the reachable region (False: the scene's box plus ``margin``).
    """
    step = sc.step
    if margin is None:
        radius = sc.sensing_radius
        margin = float(np.max(radius)) + 2.0 * step if np.all(np.isfinite(radius)) else 200.0
    h = step / 2.0 if spacing is None else float(spacing)
    if not (h > 0 and math.isfinite(h)):
        raise ParameterError(f"spacing: must be a positive length [m], got {spacing!r}")
    if not (margin >= 0 and not math.isnan(margin)):
        raise ParameterError(f"margin: must be a nonnegative length [m], got {margin!r}")
    c_, s_ = math.cos(angle), math.sin(angle)
    pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy[None], sc.end_xy[None]]) @ np.array(
        [[c_, -s_], [s_, c_]]
    )
    r_lo, r_hi = reachable_box(sc, angle)
    r_lo, r_hi = r_lo - step, r_hi + step  # a move of room: every reachable point strictly inside
    if not reach:
        r_lo, r_hi = np.full(2, -np.inf), np.full(2, np.inf)
    lo = np.maximum(pts.min(axis=0) - margin, r_lo)
    hi = np.minimum(pts.max(axis=0) + margin, r_hi)
    closed = bool(np.all(lo <= r_lo) and np.all(hi >= r_hi))
    nx, ny = (int(v) for v in np.maximum(np.ceil((hi - lo) / h), 1))
    shape = (nx, ny)
    if shape[0] * shape[1] > 4_000_000:
        raise ParameterError(
            f"spacing: {h:g} m gives {shape[0]} x {shape[1]} cells; use a coarser lattice"
        )
    moves = relaxed_moves(step, h)
    band = int(np.abs(moves).max())
    return CellLattice(
        spacing=h,
        origin=(float(lo[0]), float(lo[1])),
        shape=shape,
        moves=moves,
        band=band,
        angle=float(angle),
        closed=closed,
    )


# ----------------------------------------------------------------------- rewards
def _dirichlet(t: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    return np.abs(np.sinc(0.5 * m * t) / np.sinc(0.5 * t))


def dirichlet_max(center: ArrayLike, radius: ArrayLike, m: int) -> NDArray[np.float64]:
    """Upper bound of ``|D_m(t)| = |sin(m pi t/2) / (m sin(pi t/2))|`` over ``[center +- radius]``.

    Parameters
    ----------
    center, radius : array_like, broadcastable
        The interval (``radius >= 0``).
    m : int
        Array size along the axis (``m = 1``: the kernel is 1).

    Returns
    -------
    ndarray
        ``>= max |D_m|`` over the interval, in ``[0, 1]`` (argument in step 4 of
        ``docs/theory/network-certificate.md``).
    """
    center = np.asarray(center, dtype=float)
    radius = np.asarray(radius, dtype=float)
    if m == 1:
        return np.ones(np.broadcast(center, radius).shape)
    t0 = np.abs(center - 2.0 * np.round(center / 2.0))  # distance to nearest even integer
    tmin = np.clip(t0 - radius, 0.0, 1.0)
    side = 1.0 / (m * math.sin(math.pi / m))  # envelope at the first null
    with np.errstate(divide="ignore"):
        env = 1.0 / (m * np.sin(0.5 * math.pi * tmin))
    bound = np.where(tmin < 2.0 / m, np.maximum(_dirichlet(tmin, m), side), env)
    # Lipschitz bound (tight for short intervals): D_m is the modulus of
    # (1/m) sum_i exp(j pi (i - (m-1)/2) t), whose derivative is at most
    # (pi/m) sum_i |i - (m-1)/2|.
    lip = math.pi / m * sum(abs(i - 0.5 * (m - 1)) for i in range(m))
    bound = np.minimum(bound, _dirichlet(center, m) + lip * radius)
    return np.minimum(bound, 1.0)


@dataclass(frozen=True)
class CellRewards:
    """Optimistic slot rates over the cells and over the exterior of the box.

    Attributes
    ----------
    comm : ndarray, shape (K, nx, ny)
        Maximum of ``R^C_k`` over each cell [bit/s/Hz].
    isac : ndarray, shape (K, J, nx, ny)
        Upper bound of ``R^I_kj`` over each cell; ``-inf`` where no point of the cell
        can sense ``j``.
    comm_out : ndarray, shape (K,)
        Supremum of ``R^C_k`` outside the box.
    isac_out : ndarray, shape (K, J)
        Upper bound of ``R^I_kj`` outside the box (``R^C_k`` there; ``-inf`` if no
        exterior point can sense ``j``).
    """

    comm: NDArray[np.float64]
    isac: NDArray[np.float64]
    comm_out: NDArray[np.float64]
    isac_out: NDArray[np.float64]


def _rate(sc: Scenario, d2: NDArray[np.float64], factor: Any = 1.0) -> NDArray[np.float64]:
    return np.log1p(sc.gamma0 * sc.antennas * sc.max_power * factor / d2) / _LN2


def region_rewards(
    sc: Scenario,
    centers: NDArray[np.float64],
    radius: NDArray[np.float64],
    du2: NDArray[np.float64],
    dt2: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Optimistic rates of step 4 over regions of any shape.

    Parameters
    ----------
    sc : Scenario
    centers : ndarray, shape (*G, 2)
        A point ``c`` of each region, in the scene [m].
    radius : ndarray, shape (*G,)
        ``r`` with every point of the region within ``r`` of ``c`` [m].
    du2, dt2 : ndarray, shape (K, *G) and (J, *G)
        Squared 3-D distances from the region's nearest point to each user / target
        (``H^2`` plus the squared ground distance) [m^2].

    Returns
    -------
    comm : ndarray, shape (K, *G)
        ``max R^C_k`` over the region (J-19).
    isac : ndarray, shape (K, J, *G)
        Upper bound of ``R^I_kj`` (J-20) over the region; ``-inf`` where no point of
        it can sense ``j``.
    """
    H2 = sc.altitude**2

    def cosines(points: NDArray[np.float64]):
        diff = centers[None] - points.reshape((-1,) + (1,) * (centers.ndim - 1) + (2,))
        d = np.sqrt(H2 + np.sum(diff**2, axis=-1))
        return diff[..., 0] / d, diff[..., 1] / d

    phu, omu = cosines(sc.user_xy)  # (K, *G)
    pht, omt = cosines(sc.target_xy)  # (J, *G)
    comm = _rate(sc, du2)
    rad = radius * (1.0 / np.sqrt(dt2)[None] + 1.0 / np.sqrt(du2)[:, None])  # (K, J, *G)
    rho = dirichlet_max(pht[None] - phu[:, None], rad, sc.antennas_x) * dirichlet_max(
        omt[None] - omu[:, None], rad, sc.antennas_y
    )
    ext = (slice(None),) + (None,) * (centers.ndim - 1)
    umin = sc.thresholds[ext] * dt2 ** (0.5 * sc.pathloss_exponent) / (sc.antennas * sc.max_power)
    gain = beamforming.gain_factor(np.minimum(rho, 1.0), umin[None])  # NaN if infeasible
    isac = np.where(np.isnan(gain), _NEG, _rate(sc, du2[:, None], np.nan_to_num(gain)))
    return comm, isac


def cell_rewards(sc: Scenario, lat: CellLattice) -> CellRewards:
    """Optimistic rates of step 4 on every cell of ``lat``.

    Parameters
    ----------
    sc : Scenario
    lat : CellLattice

    Returns
    -------
    CellRewards
    """
    cf = lat.frame_centers  # (nx, ny, 2), lattice frame
    a = 0.5 * lat.spacing
    H2 = sc.altitude**2

    def dmin2(points: NDArray[np.float64]) -> NDArray[np.float64]:
        pf = lat.to_frame(points)[:, None, None, :]
        near = np.clip(pf, cf - a, cf + a)  # (P, nx, ny, 2)
        return H2 + np.sum((near - pf) ** 2, axis=-1)

    comm, isac = region_rewards(
        sc,
        lat.centers,
        np.full(lat.shape, a * math.sqrt(2.0)),
        dmin2(sc.user_xy),
        dmin2(sc.target_xy),
    )

    comm_out, isac_out = exterior_rewards(sc, lat)
    return CellRewards(comm=comm, isac=isac, comm_out=comm_out, isac_out=isac_out)


def exterior_rewards(
    sc: Scenario, lat: CellLattice
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``comm_out`` (K,) and ``isac_out`` (K, J) of :class:`CellRewards`: the exterior of ``lat``'s box (step 6).

    ``-inf`` when ``lat.closed`` (no feasible trajectory reaches the exterior).
    """
    if lat.closed:
        return np.full(sc.num_users, _NEG), np.full((sc.num_users, sc.num_targets), _NEG)
    H2 = sc.altitude**2
    x0, x1, y0, y1 = lat.box

    def exterior(points: NDArray[np.float64]) -> NDArray[np.float64]:
        points = lat.to_frame(points)
        inside = np.minimum.reduce(
            [points[:, 0] - x0, x1 - points[:, 0], points[:, 1] - y0, y1 - points[:, 1]]
        )
        return H2 + np.maximum(inside, 0.0) ** 2

    comm_out = _rate(sc, exterior(sc.user_xy))
    u_out = (
        sc.thresholds
        * exterior(sc.target_xy) ** (0.5 * sc.pathloss_exponent)
        / (sc.antennas * sc.max_power)
    )
    isac_out = np.where(beamforming.sensing_feasible(u_out)[None, :], comm_out[:, None], _NEG)
    return comm_out, isac_out
