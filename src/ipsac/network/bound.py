"""An upper bound on (J-12) that holds for every feasible solution: a relaxed lattice.

The bound is computed on the scenario at hand by dynamic programming over a
relaxation of (J-12) whose every ingredient is provably optimistic. The argument,
step by step (equation numbers (J-n) of Meng et al., IEEE TWC 2023; the model is
described in ``docs/network.md``):

1. **Frames decouple (Lemma 3's frame symmetry, used as a relaxation).** Let
   ``(q, alpha, c, w)`` be feasible for (J-12) with average sum rate ``V``. Its
   value is the mean ``V = (1/L) sum_l V_l`` of the frames' average rates, and the
   restriction to frame ``l`` is feasible for a *one-frame problem*: ``N_L`` slots,
   the speed limit between consecutive slots, each target sensed exactly once
   (J-1), the QoS ``(1/N_L) sum alpha_k R_k >= R_th`` of every user (J-12c), and
   of (J-12f) only what concerns that frame: (F_first) starts at ``q_I``, (F_last)
   ends at ``q_F``, (F) is free, (F_only) does both when ``L = 1``. Hence
   ``V <= (OPT(F_first) + (L - 2) OPT(F) + OPT(F_last)) / L``. (Lemma 3 says more:
   without (J-12f) repeating the best free frame, time-reversed every other frame,
   is optimal, so ``OPT(F)`` is the value of (J-44) and nothing is lost on the
   middle frames by dropping their coupling.) Three one-frame DPs with ``K``
   multipliers each replace one ``L``-frame DP with ``L K``.
2. **QoS into the objective (Lagrange).** For any ``lambda in R^K, lambda >= 0``
   and any frame feasible for (F),
   ``(1/N_L) sum_n R[n] <= (1/N_L) sum_n sum_k (1 + lambda_k) alpha_k[n] R_k[n]
   - R_th sum_k lambda_k`` because every bracket ``(1/N_L) sum alpha_k R_k - R_th``
   is >= 0. The right side no longer couples the users.
3. **Cells.** The plane is cut into square cells of side ``h``
   (half-open, ``floor((q - origin) / h)``); a trajectory becomes a cell path.
   Consecutive cells satisfy (a) their minimum distance is ``<= V_max dt``, (b) the
   index moves by at most ``ceil(V_max dt / h)`` along each axis (the floor of a
   coordinate that moves by at most ``V_max dt``), (c) ``|di| + |dj| <=
   ceil(sqrt(2) V_max dt / h + 2) - 1`` (the same for ``x + y`` and ``x - y``,
   which move by at most ``sqrt(2) V_max dt``). Every cell path that satisfies
   (a)-(c) is a *relaxed* path; each true trajectory gives one. The lattice may be
   rotated (``angle``): distances and speeds do not depend on the frame.
4. **Optimistic slot rewards (true maxima or proven upper bounds over a cell).**
   - ``R^C_k`` (J-19) decreases in the distance ``d_k``: its maximum over a cell
     is at the cell's point nearest ``u_k`` (exact).
   - Sensing ``j`` is possible somewhere in the cell iff it is at the point nearest
     ``v_j`` (``M P_max / d_j^a >= Gamma_j`` is monotone in ``d_j``).
   - ``R^I_kj = log2(1 + gamma0 M P_max G(rho, u) / d_k^2)`` (J-20) with the gain
     factor ``G`` of Proposition 1 (:func:`ipsac.beamforming.gain_factor`) and
     ``u = Gamma_j d_j^a / (M P_max)``. Writing ``rho = cos a``, ``sqrt(u) = cos b``,
     ``G = 1`` if ``a <= b`` and ``cos^2(a - b)`` otherwise, so ``G`` is
     nondecreasing in ``rho`` and nonincreasing in ``u``. Over a cell
     ``R^I_kj <= log2(1 + gamma0 M P_max G(rho_max, u_min) / d_k,min^2)``.
   - ``rho_max``: ``rho = D_{M_x}(dPhi) D_{M_y}(dOmega)`` (J-61). A direction
     cosine ``Phi(q, p) = (q_x - p_x)/d`` has gradient norm ``<= 1/d`` (its gradient
     is ``e_x/d - (q_x - p_x)(q - p)/d^3``, of squared norm
     ``(1 - s^2 (2 - |q-p|^2/d^2))/d^2 <= 1/d^2`` with ``s = (q_x-p_x)/d``), so over
     a cell of circumradius ``r`` around its centre ``c``, ``dPhi`` stays within
     ``r (1/d_j,min + 1/d_k,min)`` of its value at ``c``, likewise ``dOmega``.
     ``|D_M(t)|`` is even, 2-periodic, decreasing on the main lobe ``[0, 2/M]`` and
     below ``1 / (M sin(pi t / 2))`` on ``[0, 1]``; with ``t_min`` the distance of the
     interval to the nearest even integer its maximum over the interval is at most
     ``max(D_M(t_min), 1/(M sin(pi/M)))`` if ``t_min < 2/M``, else
     ``1/(M sin(pi t_min/2))``; and, being the modulus of
     ``(1/M) sum_i exp(j pi (i - (M-1)/2) t)``, ``|D_M|`` is Lipschitz with constant
     ``(pi/M) sum_i |i - (M-1)/2|``, so it is also at most its value at the
     interval's centre plus that constant times the half-width (this one makes the
     bound tight as cells shrink) (:func:`dirichlet_max`).
   A slot's optimistic reward is ``max_k (1 + lambda_k) R^C_k`` (serve only) or,
   sensing ``j``, ``max(0, max_k (1 + lambda_k) R^I_kj)``.
5. **The dynamic programme.** The state is (cell, set of targets already sensed in
   the frame), ``2^J`` sets; a slot either serves only or senses one target not yet
   sensed; the frame must end with every target sensed. The DP's value is the
   maximum of the relaxed objective over relaxed paths, hence ``>=`` the Lagrangian
   of every frame feasible for (F), hence ``>= V``.
6. **The plane outside the lattice's box.** Cells outside a box around the users,
   targets, start and end are merged into one *outside* state: its reward is the
   supremum of the optimistic rewards over the whole exterior (distances to the
   exterior's nearest point; ``R^I <= R^C`` there), and it connects to every cell
   within the largest relaxed move of the box's border. Merging states of a
   maximization only enlarges the feasible set. ``NetworkBound.uses_outside`` says
   whether the maximizing path used it (if it did, enlarge ``margin``).
7. **Minimize over lambda.** Any ``lambda >= 0`` gives a bound; a proximal
   cutting-plane method (the dual function is convex and piecewise linear, its
   subgradient is the relaxed path's QoS slack) picks a good one on a coarse
   lattice, and the bound is the relaxed DP on the requested lattice at the best
   multipliers found. Every number reported is a DP value at some ``lambda >= 0``,
   so no convergence claim is needed for validity.

8. **Triangles (optional, tighter).** Steps 3-6 again with the state refined to
   the four triangles into which a cell's diagonals cut it: with ``X = x + y``,
   ``Y = x - y`` (lattice frame) a triangle is ``(i, j, a, b)``,
   ``a = floor(X/h) - i - j``, ``b = floor(Y/h) - i + j + 1`` in {0, 1}. ``X`` and
   ``Y`` move by at most ``sqrt(2) V_max dt`` per slot, so ``floor(X/h)`` and
   ``floor(Y/h)`` move by at most ``ceil(sqrt(2) V_max dt / h)``: a constraint the
   cell state cannot express (a cell path may go ``(2, 2)`` cells per slot at
   ``h = V_max dt / 2``, 41% faster than the UAV along a diagonal; on triangles at
   that ``h`` the long-run relaxed speed is at most 12% above ``V_max`` in any
   direction, since ``|di|, |dj| <= 2`` and ``|di +- dj| <= 3`` per slot on average).
   Rewards stay those of the cell. :func:`triangle_bound`, ``upper_bound(...,
   triangles=True)``; about 5 times the cost of the cell DP.

What the relaxation gives away: the coupling of consecutive frames (step 1: the
first frame may end, and the next start, anywhere); per step up to about one cell
of extra travel (a relaxed path may move ``(2, 2)`` cells where a true step moves
``2`` cells: 41% faster diagonally at ``h = V_max dt / 2``, 25% at ``V_max dt / 4``),
which dominates when the optimum spends much of a frame flying; the slot rewards'
slack over a cell; and the Lagrangian duality gap of a discrete schedule (on the
defaults the QoS moves the bound by 0.006 and the best solution found by 0.05
bit/s/Hz). It decreases as the lattice refines (``bench/bench_network_bound.py``),
but only as ``O(h / (V_max dt))``; rotating the lattice changed the defaults' bound
by less than 0.1%.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import beamforming
from ..errors import InfeasibleError, ParameterError
from .scenario import Scenario

__all__ = ["CellLattice", "NetworkBound", "FrameBound", "cell_lattice", "relaxed_moves", "dirichlet_max",
           "cell_rewards", "lagrangian_bound", "triangle_index", "triangle_moves", "triangle_bound",
           "upper_bound"]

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
        Relaxed index moves ``(di, dj)`` (step 3 of the module docstring).
    band : int
        Cells within this many indices of the border connect to the outside state.
    angle : float
        Rotation of the lattice's axes from the scene's [rad]: a scene point ``p`` has
        lattice-frame coordinates ``R(angle)^T p``. Every step of the module
        docstring holds in any frame (distances and speeds do not depend on it).
    """

    spacing: float
    origin: tuple[float, float]
    shape: tuple[int, int]
    moves: NDArray[np.int_] = field(repr=False)
    band: int
    angle: float = 0.0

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
        return (self.origin[0], self.origin[0] + h * self.shape[0],
                self.origin[1], self.origin[1] + h * self.shape[1])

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


def cell_lattice(sc: Scenario, spacing: float | None = None, margin: float | None = None,
                 angle: float = 0.0) -> CellLattice:
    """The lattice of the bound: cells over the box of the scene plus ``margin``.

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        Cell side ``h`` [m]; default ``V_max dt / 2``.
    margin : float, optional
        Box = bounding box of users, targets, start and end, enlarged by this [m].
        Default: the largest sensing radius plus two moves, so that no target can
        be sensed from outside the box (the outside state then only serves).
    angle : float
        Rotation of the lattice's axes [rad] (see :class:`CellLattice`).
    """
    step = sc.step
    if margin is None:
        radius = sc.sensing_radius
        margin = float(np.max(radius)) + 2.0 * step if np.all(np.isfinite(radius)) else 200.0
    h = step / 2.0 if spacing is None else float(spacing)
    if not (h > 0 and math.isfinite(h)):
        raise ParameterError(f"spacing: must be a positive length [m], got {spacing!r}")
    if not (margin >= 0 and math.isfinite(margin)):
        raise ParameterError(f"margin: must be a nonnegative length [m], got {margin!r}")
    c_, s_ = math.cos(angle), math.sin(angle)
    pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy[None], sc.end_xy[None]]) @ np.array([[c_, -s_], [s_, c_]])
    lo = pts.min(axis=0) - margin
    hi = pts.max(axis=0) + margin
    shape = tuple(int(v) for v in np.maximum(np.ceil((hi - lo) / h), 1))
    if shape[0] * shape[1] > 4_000_000:
        raise ParameterError(f"spacing: {h:g} m gives {shape[0]} x {shape[1]} cells; use a coarser lattice")
    moves = relaxed_moves(step, h)
    band = int(np.abs(moves).max())
    return CellLattice(spacing=h, origin=(float(lo[0]), float(lo[1])), shape=shape, moves=moves, band=band,
                       angle=float(angle))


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
        ``>= max |D_m|`` over the interval, in ``[0, 1]`` (argument in step 4 of the
        module docstring).
    """
    center = np.asarray(center, dtype=float)
    radius = np.asarray(radius, dtype=float)
    if m == 1:
        return np.ones(np.broadcast(center, radius).shape)
    t0 = np.abs(center - 2.0 * np.round(center / 2.0))          # distance to nearest even integer
    tmin = np.clip(t0 - radius, 0.0, 1.0)
    side = 1.0 / (m * math.sin(math.pi / m))                     # envelope at the first null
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


def cell_rewards(sc: Scenario, lat: CellLattice) -> CellRewards:
    """Optimistic rates of step 4 of the module docstring on every cell of ``lat``.

    Parameters
    ----------
    sc : Scenario
    lat : CellLattice

    Returns
    -------
    CellRewards
    """
    cf = lat.frame_centers                            # (nx, ny, 2), lattice frame
    c = lat.centers                                   # the same in the scene
    a = 0.5 * lat.spacing
    r = a * math.sqrt(2.0)
    H2 = sc.altitude**2

    def geometry(points: NDArray[np.float64]):
        pf = lat.to_frame(points)[:, None, None, :]
        near = np.clip(pf, cf - a, cf + a)                          # (P, nx, ny, 2)
        dmin2 = H2 + np.sum((near - pf) ** 2, axis=-1)
        diff = c[None] - points[:, None, None, :]                   # direction cosines in the scene
        d = np.sqrt(H2 + np.sum(diff**2, axis=-1))
        return dmin2, diff[..., 0] / d, diff[..., 1] / d

    du2, phu, omu = geometry(sc.user_xy)              # (K, nx, ny)
    dt2, pht, omt = geometry(sc.target_xy)            # (J, nx, ny)
    comm = _rate(sc, du2)
    rad = r * (1.0 / np.sqrt(dt2)[None] + 1.0 / np.sqrt(du2)[:, None])       # (K, J, nx, ny)
    rho = (dirichlet_max(pht[None] - phu[:, None], rad, sc.antennas_x)
           * dirichlet_max(omt[None] - omu[:, None], rad, sc.antennas_y))
    umin = sc.thresholds[:, None, None] * dt2 ** (0.5 * sc.pathloss_exponent) / (sc.antennas * sc.max_power)
    gain = beamforming.gain_factor(np.minimum(rho, 1.0), umin[None])         # NaN if infeasible
    isac = np.where(np.isnan(gain), _NEG, _rate(sc, du2[:, None], np.nan_to_num(gain)))

    x0, x1, y0, y1 = lat.box

    def exterior(points: NDArray[np.float64]) -> NDArray[np.float64]:
        points = lat.to_frame(points)
        inside = np.minimum.reduce([points[:, 0] - x0, x1 - points[:, 0], points[:, 1] - y0, y1 - points[:, 1]])
        return H2 + np.maximum(inside, 0.0) ** 2

    comm_out = _rate(sc, exterior(sc.user_xy))
    u_out = sc.thresholds * exterior(sc.target_xy) ** (0.5 * sc.pathloss_exponent) / (sc.antennas * sc.max_power)
    isac_out = np.where(beamforming.sensing_feasible(u_out)[None, :], comm_out[:, None], _NEG)
    return CellRewards(comm=comm, isac=isac, comm_out=comm_out, isac_out=isac_out)


# ----------------------------------------------------------------------- the DP
@dataclass(frozen=True)
class _DPResult:
    value: float                      # relaxed objective (1/N_L) sum weighted rewards - R_th sum lambda
    served: NDArray[np.float64]       # (K,) (1/N_L) sum of optimistic R_k over slots serving k (path)
    path: NDArray[np.int_] | None     # (N_L, 2) cell indices, (-1, -1) = outside
    users: NDArray[np.int_] | None    # (N_L,) served user (-1 none)
    targets: NDArray[np.int_] | None  # (N_L,) sensed target (-1 none)
    uses_outside: bool


def _frame_dp(sc: Scenario, lat: CellLattice, rw: CellRewards, lam: NDArray[np.float64],
              backtrack: bool, start: tuple[int, int] | None = None,
              end: tuple[int, int] | None = None) -> _DPResult:
    """Maximize the Lagrangian over relaxed one-frame paths (steps 2-6).

    ``start`` / ``end``: cell indices the first / last slot must be in (None: free).
    """
    from scipy.ndimage import maximum_filter

    K, J, n = sc.num_users, sc.num_targets, sc.slots_per_frame
    wgt = 1.0 + lam
    cw = wgt[:, None, None] * rw.comm
    comm = cw.max(axis=0)
    comm_k = cw.argmax(axis=0)
    iw = wgt[:, None, None, None] * rw.isac                        # (K, J, nx, ny)
    sens = np.maximum(iw.max(axis=0), np.where(np.isfinite(rw.isac[0]), 0.0, _NEG))   # serve nobody: 0
    sens_k = np.where(iw.max(axis=0) > 0, iw.argmax(axis=0), -1)
    cwo = wgt * rw.comm_out
    comm_o = cwo.max()
    iwo = wgt[:, None] * rw.isac_out
    sens_o = np.maximum(iwo.max(axis=0), np.where(np.isfinite(rw.isac_out[0]), 0.0, _NEG))

    S = 1 << J
    full = S - 1
    members = [[j for j in range(J) if s >> j & 1] for s in range(S)]
    fp = lat.footprint[None]
    b = lat.band
    band = np.zeros(lat.shape, dtype=bool)
    band[:b, :] = band[-b:, :] = band[:, :b] = band[:, -b:] = True

    V = np.full((S,) + lat.shape, _NEG)
    out = np.full(S, _NEG)
    V[0] = comm
    out[0] = comm_o
    for j in range(J):
        V[1 << j] = sens[j]
        out[1 << j] = sens_o[j]
    if start is not None:
        keep = np.full(lat.shape, _NEG)
        keep[start] = 0.0
        V = V + keep[None]
        out[:] = _NEG
    endmask = None
    if end is not None:
        endmask = np.full(lat.shape, _NEG)
        endmask[end] = 0.0
    stored = [V.astype(np.float32)] if backtrack else None
    stored_out = [out.copy()] if backtrack else None
    for _ in range(1, n):
        W = maximum_filter(V, footprint=fp, mode="constant", cval=_NEG)
        bandmax = np.where(band[None], V, _NEG).reshape(S, -1).max(axis=1)
        W = np.where(band[None], np.maximum(W, out[:, None, None]), W)
        Wo = np.maximum(out, bandmax)
        newV = W + comm[None]
        newo = Wo + comm_o
        for s in range(1, S):
            for j in members[s]:
                prev = s ^ (1 << j)
                np.maximum(newV[s], W[prev] + sens[j], out=newV[s])
                newo[s] = max(newo[s], Wo[prev] + sens_o[j])
        V, out = newV, newo
        if backtrack:
            stored.append(V.astype(np.float32))
            stored_out.append(out.copy())
    if endmask is not None:
        V = V + endmask[None]
        out[:] = _NEG
    best_in = V[full].max()
    total = max(best_in, out[full])
    if not np.isfinite(total):
        # the relaxation has no feasible point, so neither has (J-12)
        raise InfeasibleError("bound: no relaxed path senses every target within the frame"
                              + ("" if start is None and end is None else " from the start / to the end")
                              + "; since every feasible frame is a relaxed path, (J-12) is infeasible")
    value = total / n - sc.min_rate * lam.sum()
    if not backtrack:
        return _DPResult(value=float(value), served=np.zeros(K), path=None, users=None, targets=None,
                         uses_outside=False)

    # Backtrack one maximizing path on the stored (float32) values: for the subgradient only.
    moves = lat.moves
    nx, ny = lat.shape
    path = np.full((n, 2), -1)
    users = np.full(n, -1)
    targets = np.full(n, -1)
    s = full
    cell = None if out[full] > best_in else np.unravel_index(np.argmax(V[full]), lat.shape)
    for t in range(n - 1, -1, -1):
        # the reward taken at slot t in state (cell, s), choose the action and predecessor
        best = None
        cand_actions = [(-1, s)] + [(j, s ^ (1 << j)) for j in members[s]]
        for j, prev in cand_actions:
            if t == 0:
                if (prev != 0):
                    continue
                rew = (comm_o if j < 0 else sens_o[j]) if cell is None else (comm[cell] if j < 0 else sens[j][cell])
                score = rew
                pred = None
                if best is None or score > best[0]:
                    best = (score, j, prev, pred)
                continue
            rew = (comm_o if j < 0 else sens_o[j]) if cell is None else (comm[cell] if j < 0 else sens[j][cell])
            if not np.isfinite(rew):
                continue
            # predecessors: cells within a move (or the outside state on the band)
            if cell is None:
                vals = np.where(band, stored[t - 1][prev], _NEG)
                idx = int(np.argmax(vals))
                cand = [(float(vals.flat[idx]), np.unravel_index(idx, lat.shape)), (stored_out[t - 1][prev], None)]
            else:
                pi = cell[0] - moves[:, 0]
                pj = cell[1] - moves[:, 1]
                okm = (pi >= 0) & (pi < nx) & (pj >= 0) & (pj < ny)
                vals = stored[t - 1][prev][pi[okm], pj[okm]]
                k = int(np.argmax(vals)) if vals.size else -1
                cand = [(float(vals[k]), (int(pi[okm][k]), int(pj[okm][k])))] if vals.size else []
                if band[cell]:
                    cand.append((stored_out[t - 1][prev], None))
            for v, pc in cand:
                score = v + rew
                if best is None or score > best[0]:
                    best = (score, j, prev, pc)
        _, j, prev, pc = best
        if cell is not None:
            path[t] = cell
            if j < 0:
                users[t] = comm_k[cell]
            else:
                targets[t] = j
                users[t] = sens_k[j][cell]
        else:
            users[t] = int(np.argmax(cwo)) if j < 0 else (int(np.argmax(iwo[:, j])) if iwo[:, j].max() > 0 else -1)
            targets[t] = j
        s, cell = prev, pc
    served = np.zeros(K)
    for t in range(n):
        k = users[t]
        if k < 0:
            continue
        if path[t, 0] < 0:
            served[k] += rw.comm_out[k] if targets[t] < 0 else rw.isac_out[k, targets[t]]
        else:
            ij = tuple(path[t])
            served[k] += rw.comm[(k,) + ij] if targets[t] < 0 else rw.isac[(k, targets[t]) + ij]
    return _DPResult(value=float(value), served=served / n, path=path, users=users, targets=targets,
                     uses_outside=bool((path[:, 0] < 0).any()))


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


def triangle_moves(step: float, spacing: float) -> dict[tuple[int, int, int, int], NDArray[np.int_]]:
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


def triangle_bound(sc: Scenario, lat: CellLattice, multipliers: ArrayLike, *,
                   start: ArrayLike | None = None, end: ArrayLike | None = None,
                   rewards: CellRewards | None = None) -> float:
    """The one-frame relaxed DP on triangles (step 8): tighter than :func:`lagrangian_bound`.

    Same arguments and meaning as :func:`lagrangian_bound`; about 5 times its cost.
    """
    from scipy.ndimage import maximum_filter

    lam = np.asarray(multipliers, dtype=float)
    if lam.shape != (sc.num_users,) or not np.all(lam >= 0) or not np.all(np.isfinite(lam)):
        raise ParameterError(f"multipliers: need {sc.num_users} finite values >= 0, got {multipliers!r}")
    rw = cell_rewards(sc, lat) if rewards is None else rewards
    J, n = sc.num_targets, sc.slots_per_frame
    wgt = 1.0 + lam
    comm = (wgt[:, None, None] * rw.comm).max(axis=0)
    iw = (wgt[:, None, None, None] * rw.isac).max(axis=0)
    sens = np.maximum(iw, np.where(np.isfinite(rw.isac[0]), 0.0, _NEG))
    comm_o = (wgt * rw.comm_out).max()
    sens_o = np.maximum((wgt[:, None] * rw.isac_out).max(axis=0), np.where(np.isfinite(rw.isac_out[0]), 0.0, _NEG))
    S = 1 << J
    full = S - 1
    members = [[j for j in range(J) if s >> j & 1] for s in range(S)]
    tm = triangle_moves(sc.step, lat.spacing)
    r = int(np.abs(lat.moves).max())
    # moves allowed between every pair of triangles, and the few extra ones per pair
    common = set.intersection(*[{tuple(v) for v in m} for m in tm.values()])
    fp_common = _footprint(np.array(sorted(common)).reshape(-1, 2), r)[None]
    fps = {}
    for key, m in tm.items():
        extra = np.array([v for v in map(tuple, m) if v not in common]).reshape(-1, 2)
        if len(extra):
            fps[key] = _footprint(extra, r)[None]
    b = lat.band
    band = np.zeros(lat.shape, dtype=bool)
    band[:b, :] = band[-b:, :] = band[:, :b] = band[:, -b:] = True
    T = 4                                                 # triangles (a, b) -> 2 a + b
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
        W = np.broadcast_to(maximum_filter(V.max(axis=0), footprint=fp_common, mode="constant", cval=_NEG),
                            V.shape).copy()
        for (a, bb, a2, b2), fp in fps.items():
            np.maximum(W[2 * a2 + b2], maximum_filter(V[2 * a + bb], footprint=fp, mode="constant", cval=_NEG),
                       out=W[2 * a2 + b2])
        Vmax = V.max(axis=0)                               # (S, nx, ny)
        bandmax = np.where(band[None], Vmax, _NEG).reshape(S, -1).max(axis=1)
        W = np.where(band[None, None], np.maximum(W, out[None, :, None, None]), W)
        Wo = np.maximum(out, bandmax)
        newV = W + comm
        newo = Wo + comm_o
        for s_ in range(1, S):
            for j in members[s_]:
                prev = s_ ^ (1 << j)
                np.maximum(newV[:, s_], W[:, prev] + sens[j], out=newV[:, s_])
                newo[s_] = max(newo[s_], Wo[prev] + sens_o[j])
        V, out = newV, newo
    if end is not None:
        i1, j1, a1, b1 = triangle_index(lat, end)
        total = V[2 * a1 + b1, full, i1, j1]
    else:
        total = max(V[:, full].max(), out[full])
    if not np.isfinite(total):
        raise InfeasibleError("bound: no relaxed triangle path senses every target within the frame; "
                              "(J-12) is infeasible")
    return float(total / n - sc.min_rate * lam.sum())


def lagrangian_bound(sc: Scenario, lat: CellLattice, multipliers: ArrayLike, *,
                     start: ArrayLike | None = None, end: ArrayLike | None = None,
                     rewards: CellRewards | None = None) -> float:
    """The relaxed one-frame DP's value at fixed multipliers (steps 2-6 of the module docstring).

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
        raise ParameterError(f"multipliers: need {sc.num_users} finite values >= 0, got {multipliers!r}")
    rw = cell_rewards(sc, lat) if rewards is None else rewards
    return _frame_dp(sc, lat, rw, lam, False, _cell(lat, start), _cell(lat, end)).value


def _cell(lat: CellLattice, q: ArrayLike | None) -> tuple[int, int] | None:
    if q is None:
        return None
    c = lat.cell_of(q)
    if not (0 <= c[0] < lat.shape[0] and 0 <= c[1] < lat.shape[1]):
        raise ParameterError(f"position {np.asarray(q).tolist()} lies outside the lattice's box")
    return (int(c[0]), int(c[1]))


# ----------------------------------------------------------------------- result and driver
@dataclass(frozen=True)
class FrameBound:
    """Bound on one kind of frame: free, from the start, to the end, or both.

    Attributes
    ----------
    kind : str
        ``"first"`` (starts at ``q_I``), ``"last"`` (ends at ``q_F``), ``"middle"``
        (free), ``"only"`` (L = 1: both).
    weight : int
        How many frames it bounds.
    value : float
        Bound on the frame's average rate [bit/s/Hz].
    multipliers : ndarray, shape (K,)
    dual_values : tuple of float
        Bounds at the successive multipliers of the dual method (each one valid).
    uses_outside : bool
        Whether the maximizing relaxed path (dual lattice) left the box.
    path : ndarray, shape (N_L, 2)
        Centres [m] of the maximizing relaxed cells on the dual lattice (NaN outside).
    """

    kind: str
    weight: int
    value: float
    multipliers: NDArray[np.float64]
    dual_values: tuple[float, ...]
    uses_outside: bool
    path: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True)
class NetworkBound:
    """Upper bound on the average sum rate of (J-12), with what produced it.

    ``value = sum(part.weight * part.value) / L``: frame 1 starts at ``q_I``, frame L
    ends at ``q_F``, frames in between are free (step 1 of the module docstring).

    Attributes
    ----------
    value : float
        The bound [bit/s/Hz]: no feasible solution of (J-12) has a larger average sum rate.
    parts : tuple of FrameBound
    spacing : float
        Cell side of the final lattice [m].
    shape : tuple of int
        Cells of the final lattice.
    triangles : bool
        Whether the final lattice was evaluated on triangles.
    dual_spacing : float
        Cell side of the lattice on which the multipliers were chosen [m].
    seconds : float
        Wall time [s].
    """

    value: float
    parts: tuple[FrameBound, ...]
    spacing: float
    shape: tuple[int, int]
    dual_spacing: float
    seconds: float
    triangles: bool = False

    @property
    def uses_outside(self) -> bool:
        """Whether any maximizing relaxed path left the lattice's box."""
        return any(p.uses_outside for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {"upper_bound": self.value, "spacing": self.spacing, "cells": list(self.shape),
                "triangles": self.triangles,
                "dual_spacing": self.dual_spacing, "seconds": self.seconds,
                "parts": [{"kind": p.kind, "weight": p.weight, "value": p.value,
                           "multipliers": p.multipliers.tolist(), "dual_iterations": len(p.dual_values),
                           "uses_outside": p.uses_outside} for p in self.parts]}


def _dual(sc: Scenario, lat: CellLattice, rw: CellRewards, iterations: int, tol: float,
          start, end):
    """Proximal cutting-plane minimization of the dual function over ``lambda >= 0``."""
    from scipy.optimize import linprog

    K = sc.num_users
    lam = np.zeros(K)
    cuts: list[tuple[NDArray[np.float64], float, NDArray[np.float64]]] = []
    history: list[float] = []
    best = None
    radius = 0.05
    for _ in range(iterations):
        res = _frame_dp(sc, lat, rw, lam, True, start, end)
        g = res.value
        sub = res.served - sc.min_rate              # a subgradient d g / d lambda
        history.append(g)
        cuts.append((lam.copy(), g, sub))
        if best is None or g < best[0] - 1e-12:
            best = (g, lam.copy(), res)
            radius = min(radius * 2.0, 64.0)
        else:
            radius *= 0.5
        c = np.r_[np.zeros(K), 1.0]
        A = np.array([np.r_[sv, -1.0] for (_, _, sv) in cuts])
        bvec = np.array([float(sv @ lv) - gv for (lv, gv, sv) in cuts])
        lo = np.maximum(best[1] - radius, 0.0)
        hi = best[1] + radius
        lp = linprog(c, A_ub=A, b_ub=bvec, bounds=list(zip(lo, hi)) + [(None, None)], method="highs")
        if lp.status != 0:
            break
        if best[0] - lp.x[-1] <= tol * max(abs(best[0]), 1.0):
            if radius < 1e-4:
                break
            radius *= 0.25
        lam = np.maximum(lp.x[:K], 0.0)
    return best, history


def upper_bound(sc: Scenario, spacing: float | None = None, *, dual_spacing: float | None = None,
                margin: float | None = None, iterations: int = 15, tol: float = 1e-4,
                triangles: bool = False) -> NetworkBound:
    """Upper bound on (J-12): relaxed-lattice DPs at multipliers chosen by a dual method.

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        Cell side of the final lattice [m]; default ``V_max dt / 2``.
    dual_spacing : float, optional
        Cell side of the lattice on which the multipliers are optimized [m];
        default ``V_max dt`` (coarse and fast: any multipliers give a valid bound).
    margin : float, optional
        Box around users, targets, start and end [m] (the exterior is one state);
        default as in :func:`cell_lattice`.
    iterations : int
        Most dual iterations per kind of frame (each one DP on the dual lattice).
    tol : float
        Relative stopping tolerance of the dual method.
    triangles : bool
        Evaluate the final lattice on triangles (step 8 of the module docstring):
        tighter, about 5 times slower.

    Returns
    -------
    NetworkBound
    """
    t0 = time.perf_counter()
    if not isinstance(iterations, int) or iterations < 1:
        raise ParameterError(f"iterations: must be an integer >= 1, got {iterations!r}")
    step = sc.step
    fine = cell_lattice(sc, step / 2.0 if spacing is None else spacing, margin)
    coarse = cell_lattice(sc, step if dual_spacing is None else dual_spacing, margin)
    L = sc.num_frames
    qi, qf = sc.start_xy, sc.end_xy
    kinds = [("only", 1, qi, qf)] if L == 1 else \
        [("first", 1, qi, None), ("middle", L - 2, None, None), ("last", 1, None, qf)]
    rw_c = cell_rewards(sc, coarse)
    rw_f = rw_c if fine.spacing == coarse.spacing else cell_rewards(sc, fine)
    parts = []
    for kind, weight, a, b in kinds:
        if weight == 0:
            continue
        (gc, lam, res), history = _dual(sc, coarse, rw_c, iterations, tol, _cell(coarse, a), _cell(coarse, b))
        if triangles:
            value = triangle_bound(sc, fine, lam, start=a, end=b, rewards=rw_f)
        elif rw_f is rw_c:
            value = min(history)
        else:
            value = _frame_dp(sc, fine, rw_f, lam, False, _cell(fine, a), _cell(fine, b)).value
        inside = res.path[:, 0] >= 0
        path = np.full((sc.slots_per_frame, 2), np.nan)
        path[inside] = coarse.centers[res.path[inside, 0], res.path[inside, 1]]
        parts.append(FrameBound(kind=kind, weight=weight, value=float(value), multipliers=lam,
                                dual_values=tuple(history), uses_outside=res.uses_outside, path=path))
    value = sum(p.weight * p.value for p in parts) / L
    return NetworkBound(value=float(value), parts=tuple(parts), spacing=fine.spacing, shape=fine.shape,
                        dual_spacing=coarse.spacing, seconds=time.perf_counter() - t0, triangles=triangles)
