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
     factor ``G`` of Proposition 1 (:func:`ipsac.core.beamforming.gain_factor`) and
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
   multipliers found (on faces, step 9, the smallest of its values there and at
   ``lambda = 0`` on every rotated copy). Every number reported is a DP value at some ``lambda >= 0``,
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

9. **Faces: speed exact in the long run (the default).** Cut the plane by
   ``m`` (even) families of parallel lines with spacing ``c``, family ``i`` normal to
   ``e_i = (cos(i pi/m), sin(i pi/m))`` in the lattice's frame; with ``z`` the
   lattice-frame position minus the box's corner, a point's *face* is its index
   tuple ``k_i = floor(z . e_i / c)`` (families ``0`` and ``m/2`` give the cells of
   side ``c``). A true step changes every ``z . e_i`` by at most
   ``|dq| <= V_max dt`` (Cauchy-Schwarz, ``|e_i| = 1``), hence every ``k_i`` by at
   most ``n = ceil(V_max dt / c)`` (``floor(t + d) <= floor(t) + n`` for
   ``d <= n``), and the two faces' centres lie within ``V_max dt + r + r'`` of each
   other (``r``: a radius about the centre holding the face); consecutive faces of a
   true trajectory satisfy both, which define the relaxed moves. The state is (face,
   targets sensed), the rewards are step 4's over the face (nearest points: the
   distance to a convex polygon; correlation: the face's centre and radius), the
   exterior is step 6's (faces within ``V_max dt`` of it connect to it); a face is
   every index tuple whose *closed* polygon is nonempty (a superset of the tuples
   points take). Why tighter: the index bounds telescope. Over ``s`` slots ``k_i``
   moves by at most ``s n`` while ``z . e_i`` of the UAV moves by at most
   ``s V_max dt = s n c`` when ``c = V_max dt / n``, so a relaxed path is, over any
   stretch of slots, at most one face ahead of the UAV's speed limit along every
   ``e_i``: its long-run speed lies in the ``2m``-gon ``|v . e_i| <= V_max``
   (8% above ``V_max`` at worst for ``m = 4``, exact along the axes and diagonals),
   where the cell DP gains up to a cell *per slot* (41% along a diagonal).
   The endpoints ``q_I``, ``q_F`` are states of their own (a point is a region of
   radius 0: its rates are exact, and it joins the faces a true hop from it can
   reach). A slot may be ``H`` hops of ``V_max dt / H`` (``c = V_max dt / H``; a
   true step is ``H`` true hops along its segment, each one a relaxed hop). The DP
   gathers float32 copies: a max is exact, and each copy is rounded up (see
   :func:`ipsac.network.certificate.faces._round_up`). Rotating the families
   (``rotations``) gives other bounds; each frame takes the smallest.
   :func:`face_bound`, ``upper_bound(..., method="faces")``.

10. **Chained frames (faces).** Step 1 lets the first frame end, and the next start,
    anywhere; on short horizons that is much of the slack (on ``T = 2 T_L`` the first
    frame may end over one user and the last start over another, and nobody pays for
    the flight between them). The face DP of step 9 runs through consecutive frames
    as well: the last slot of a frame and the first of the next are one relaxed move
    apart (they are consecutive slots of the same trajectory, (J-12e)), the set of
    targets sensed starts empty again, and each frame has its own multipliers (its
    own QoS, step 2). A run of frames of a feasible solution is a relaxed path of the
    chain, so the chain's value bounds the run's mean rate. ``L <= 2 k``
    (``k = chain_frames``, default 3): one chain of all ``L`` frames from ``q_I`` to
    ``q_F``; otherwise a chain of ``k`` frames from ``q_I``, one of ``k`` frames to
    ``q_F``, and step 1's free-frame bound for the ``L - 2 k`` frames between (Lemma
    3: without endpoints the free frame repeated, time-reversed every other frame, is
    optimal, so chaining frames far from the endpoints gains little). Each chain is
    evaluated on every rotated copy at its frames' multipliers and at 0; the bound is
    the smaller of the chain's and step 1's (``NetworkBound.chain_value``,
    ``frames_value``). When one chain covers all ``L`` frames, step 1 keeps the
    coarse dual's frame bounds (its faces are not solved a second time); otherwise
    it is evaluated on faces as in step 9, so that the chained head and tail, which
    take one multiplier vector and one rotation each, are never looser than it.
    ``face_bound(..., frames=...)``.

11. **Finer faces where they matter (optional).** The chain of step 10 again on faces
    ``r`` times smaller (every ``r``-th line one of the coarse faces', so each fine
    face lies in one coarse face), skipping every state through which no coarse
    relaxed path is worth a given ``theta``: each fine relaxed path maps to a coarse
    one worth at least as much, so the result ``max(theta, pruned fine DP)`` is a
    bound for any ``theta``, and with ``theta`` a feasible rate it is exactly the
    fine DP's value. The argument in full is in :mod:`ipsac.network.certificate.refine`.
    On the defaults (``theta`` = ``optimal``'s rate) about 4% of the coarse states
    are kept. Nothing but the fine chain needs ``theta``: :func:`prepare_refinement`
    runs the chain at ``lambda = 0`` and the reversed coarse DP before it is known,
    :meth:`PreparedRefinement.run` the rest. :func:`refine_bound`; ``optimal``'s
    ``refine`` / ``tight_bound``.

What the relaxation gives away: the coupling of consecutive frames (step 1: the
first frame may end, and the next start, anywhere; step 10 restores it on faces,
except around the free frames when ``L > 2 k``); on cells, per step up to about one
cell of extra travel (a relaxed path may move ``(2, 2)`` cells where a true step
moves ``2`` cells: 41% faster diagonally at ``h = V_max dt / 2``, 25% at
``V_max dt / 4``), which dominates when the optimum spends much of a frame flying,
and shrinks only as ``O(h / (V_max dt))``; on faces (step 9) one face per leg of the
flight (and per sensing slot, where a path turns) and the polygon's excess between
the families (up to 8% for the octagon; the copy turned by ``pi/8`` is a separate
bound, better for a frame whose legs lie between the first copy's families); the slot
rewards' slack over a cell or face; and the Lagrangian duality gap of a discrete
schedule (on the defaults the QoS moves the cell bound by 0.006 and the best
solution found by 0.05 bit/s/Hz, the face bound by nothing). Measured in
``bench/network/bench_network_bound.py`` (``resolution``, ``gap``).

Layout: the lattice and the rewards (steps 3, 4, 6) are in
:mod:`ipsac.network.certificate.cells`, the relaxed DP on cells and triangles (steps 2, 5,
8) in :mod:`ipsac.network.certificate.dp`, the faces (steps 9, 10) in
:mod:`ipsac.network.certificate.faces`, the pruned finer faces (step 11) in
:mod:`ipsac.network.certificate.refine`; this module holds the result objects, the
minimization over ``lambda`` (step 7) and :func:`upper_bound`, and re-exports the
public names of both.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.network.certificate.cells import (
    CellLattice,
    CellRewards,
    cell_lattice,
    cell_rewards,
    dirichlet_max,
    reachable_box,
    relaxed_moves,
)
from ipsac.network.certificate.dp import (
    _cell,
    _frame_dp,
    lagrangian_bound,
    triangle_bound,
    triangle_index,
    triangle_moves,
)
from ipsac.network.certificate.faces import FaceLattice, face_bound, face_lattice, face_rewards
from ipsac.network.certificate.refine import RefinedBound, ReversedPass, refined_face_bound
from ipsac.network.scenario import Scenario

__all__ = [
    "CellLattice",
    "NetworkBound",
    "FrameBound",
    "cell_lattice",
    "reachable_box",
    "relaxed_moves",
    "dirichlet_max",
    "cell_rewards",
    "lagrangian_bound",
    "triangle_index",
    "triangle_moves",
    "triangle_bound",
    "FaceLattice",
    "face_lattice",
    "face_rewards",
    "face_bound",
    "upper_bound",
    "refine_bound",
    "PreparedRefinement",
    "prepare_refinement",
    "attach_refinement",
    "METHODS",
]

#: Final evaluations of :func:`upper_bound`: steps 5 (cells), 8 (triangles), 9 (faces).
METHODS = ("cells", "triangles", "faces")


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
        Bound on the frame's average rate [bit/s/Hz]. On faces with one chain over
        all frames (step 10, ``L <= 2 chain_frames``), the coarse lattice's bound:
        the chain bounds them on faces.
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

    ``frames_value = sum(part.weight * part.value) / L``: frame 1 starts at ``q_I``,
    frame L ends at ``q_F``, frames in between are free (step 1 of the module
    docstring); ``value`` is the smaller of that and ``chain_value`` (step 10).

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
    method : str
        The final evaluation, one of :data:`METHODS`; for ``"faces"``, ``spacing``
        is the lines' spacing and ``shape`` that of its cells.
    dual_spacing : float
        Cell side of the lattice on which the multipliers were chosen [m].
    seconds : float
        Wall time [s].
    frames_value : float
        ``sum(part.weight * part.value) / L``, the frame-by-frame bound (step 1;
        ``inf`` when not computed).
    chain_value : float
        The bound with the first and last frames chained to their neighbours (step
        10; ``inf`` when not computed). ``value`` is the smaller of the two.
    chain_angle : float
        When one chain covers all frames: the rotation [rad] of the faces that gave
        ``chain_value`` (NaN otherwise).
    chain_multipliers : ndarray, shape (L, K), optional
        The multipliers that gave ``chain_value`` (one row per frame).
    directions : int
        Families of lines of the faces.
    margin : float, optional
        The box's margin as given to :func:`upper_bound` (None: the default).
    refined : dict, optional
        Step 11 (:func:`refine_bound`): ``factor``, ``spacing``, ``faces``, ``floor``,
        ``value`` (the refined chain), ``kept`` (fraction of states kept), ``seconds``.
    """

    value: float
    parts: tuple[FrameBound, ...]
    spacing: float
    shape: tuple[int, int]
    dual_spacing: float
    seconds: float
    triangles: bool = False
    method: str = "cells"
    frames_value: float = math.nan
    chain_value: float = math.inf
    chain_angle: float = math.nan
    chain_multipliers: NDArray[np.float64] | None = field(default=None, repr=False)
    directions: int = 4
    margin: float | None = None
    refined: dict[str, Any] | None = None

    @property
    def uses_outside(self) -> bool:
        """Whether any maximizing relaxed path left the lattice's box."""
        return any(p.uses_outside for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "upper_bound": self.value,
            "spacing": self.spacing,
            "cells": list(self.shape),
            "triangles": self.triangles,
            "method": self.method,
            "dual_spacing": self.dual_spacing if math.isfinite(self.dual_spacing) else None,
            "seconds": self.seconds,
            "frames_value": self.frames_value if math.isfinite(self.frames_value) else None,
            "chain_value": None if math.isinf(self.chain_value) else self.chain_value,
            "refined": self.refined,
            "parts": [
                {
                    "kind": p.kind,
                    "weight": p.weight,
                    "value": p.value,
                    "multipliers": p.multipliers.tolist(),
                    "dual_iterations": len(p.dual_values),
                    "uses_outside": p.uses_outside,
                }
                for p in self.parts
            ],
        }


def _dual(sc: Scenario, lat: CellLattice, rw: CellRewards, iterations: int, tol: float, start, end):
    """Proximal cutting-plane minimization of the dual function over ``lambda >= 0``."""
    from scipy.optimize import linprog

    from ipsac.core.quiet import native_quiet

    K = sc.num_users
    lam = np.zeros(K)
    cuts: list[tuple[NDArray[np.float64], float, NDArray[np.float64]]] = []
    history: list[float] = []
    best = None
    radius = 0.05
    for _ in range(iterations):
        res = _frame_dp(sc, lat, rw, lam, True, start, end)
        g = res.value
        sub = res.served - sc.min_rate  # a subgradient d g / d lambda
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
        with native_quiet():  # HiGHS's C++ may print to fd 1 whatever its options say
            lp = linprog(
                c, A_ub=A, b_ub=bvec, bounds=list(zip(lo, hi)) + [(None, None)], method="highs"
            )
        if lp.status != 0:
            break
        if best[0] - lp.x[-1] <= tol * max(abs(best[0]), 1.0):
            if radius < 1e-4:
                break
            radius *= 0.25
        lam = np.maximum(lp.x[:K], 0.0)
    return best, history


def upper_bound(
    sc: Scenario,
    spacing: float | None = None,
    *,
    dual_spacing: float | None = None,
    margin: float | None = None,
    iterations: int = 15,
    tol: float = 1e-4,
    triangles: bool = False,
    method: str | None = None,
    directions: int = 4,
    rotations: int = 2,
    chain_frames: int = 3,
) -> NetworkBound:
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
        tighter, about 5 times slower. Same as ``method="triangles"``.
    method : str, optional
        Final evaluation, one of :data:`METHODS`: ``"cells"`` (step 5), ``"triangles"``
        (step 8), ``"faces"`` (step 9: speed exact along ``directions`` directions in
        the long run; ``spacing`` is then the lines' spacing, default ``V_max dt``).
        Default ``"faces"`` (``"triangles"`` if ``triangles``).
    directions : int
        Families of lines of ``method="faces"`` (even; 4: axes and diagonals).
    rotations : int
        ``method="faces"``: the families are laid ``rotations`` times, turned by
        ``k pi / (directions rotations)``, and each frame's bound is the smallest
        (each one is a bound; 2 puts the second octagon's normals between the
        first's). Each copy is evaluated at the coarse dual's multipliers and at 0.
    chain_frames : int
        ``method="faces"``: step 10, the first and last ``chain_frames`` frames are
        chained (all ``L`` frames when ``L <= 2 chain_frames``); the bound is the
        smaller of that and the frame-by-frame one. 0 turns it off.

    Returns
    -------
    NetworkBound
    """
    t0 = time.perf_counter()
    if not isinstance(iterations, int) or iterations < 1:
        raise ParameterError(f"iterations: must be an integer >= 1, got {iterations!r}")
    if method is None:
        method = "triangles" if triangles else "faces"
    if method not in METHODS or (triangles and method != "triangles"):
        raise ParameterError(
            f"method: one of {', '.join(METHODS)} (triangles=True means 'triangles'), "
            f"got {method!r}"
        )
    step = sc.step
    if not isinstance(rotations, int) or rotations < 1:
        raise ParameterError(f"rotations: must be an integer >= 1, got {rotations!r}")
    if not isinstance(chain_frames, int) or chain_frames < 0:
        raise ParameterError(f"chain_frames: must be an integer >= 0, got {chain_frames!r}")
    faces = None
    if method == "faces":
        faces = [
            face_lattice(
                sc, spacing, directions, margin, angle=k * math.pi / (directions * rotations)
            )
            for k in range(rotations)
        ]
    fine = (
        faces[0].base
        if faces is not None
        else cell_lattice(sc, step / 2.0 if spacing is None else spacing, margin)
    )
    coarse = cell_lattice(sc, step if dual_spacing is None else dual_spacing, margin)
    L = sc.num_frames
    qi, qf = sc.start_xy, sc.end_xy
    kinds = (
        [("only", 1, qi, qf)]
        if L == 1
        else [("first", 1, qi, None), ("middle", L - 2, None, None), ("last", 1, None, qf)]
    )
    rw_c = cell_rewards(sc, coarse)
    if faces is not None:
        rw_f = [face_rewards(sc, f) for f in faces]
    else:
        rw_f = rw_c if fine.spacing == coarse.spacing else cell_rewards(sc, fine)
    chained = faces is not None and L > 1 and chain_frames > 0
    whole = chained and L <= 2 * chain_frames
    parts = []
    for kind, weight, a, b in kinds:
        if weight == 0:
            continue
        (gc, lam, res), history = _dual(
            sc, coarse, rw_c, iterations, tol, _cell(coarse, a), _cell(coarse, b)
        )
        if whole:
            value = min(history)  # the chain (step 10) bounds every frame on faces
        elif faces is not None:
            # the coarse lattice's multipliers or none (the faces' relaxed paths often meet the
            # QoS at 0), on every rotated copy: the smallest of these bounds
            cands = [lam] + ([np.zeros_like(lam)] if np.any(lam > 0) else [])
            value, _, lam = min(
                (
                    (face_bound(sc, f, m, start=a, end=b, rewards=r), i, m)
                    for f, r in zip(faces, rw_f)
                    for i, m in enumerate(cands)
                ),
                key=lambda t: t[0],
            )
        elif method == "triangles":
            value = triangle_bound(sc, fine, lam, start=a, end=b, rewards=rw_f)
        elif rw_f is rw_c:
            value = min(history)
        else:
            value = _frame_dp(sc, fine, rw_f, lam, False, _cell(fine, a), _cell(fine, b)).value
        inside = res.path[:, 0] >= 0
        path = np.full((sc.slots_per_frame, 2), np.nan)
        path[inside] = coarse.centers[res.path[inside, 0], res.path[inside, 1]]
        parts.append(
            FrameBound(
                kind=kind,
                weight=weight,
                value=float(value),
                multipliers=lam,
                dual_values=tuple(history),
                uses_outside=res.uses_outside,
                path=path,
            )
        )
    value = sum(p.weight * p.value for p in parts) / L
    chain, angle, rows = (
        _chain_bound(sc, faces, rw_f, parts, chain_frames)
        if chained
        else (math.inf, math.nan, None)
    )
    return NetworkBound(
        value=float(min(value, chain)),
        parts=tuple(parts),
        spacing=fine.spacing,
        shape=fine.shape,
        dual_spacing=coarse.spacing,
        seconds=time.perf_counter() - t0,
        triangles=method == "triangles",
        method=method,
        frames_value=float(value),
        chain_value=float(chain),
        chain_angle=angle,
        chain_multipliers=rows,
        directions=directions,
        margin=margin,
    )


def _chain_bound(sc: Scenario, faces, rewards, parts, chain_frames: int):
    """Step 10: the first and last frames chained to their neighbours on faces.

    ``L <= 2 chain_frames``: one chain of all ``L`` frames from ``q_I`` to ``q_F``.
    Otherwise a chain of ``chain_frames`` frames from ``q_I`` (free end), one of as many
    frames to ``q_F`` (free start), and the free frames' bound for those in between.
    Each chain is evaluated on every rotated copy at its frames' multipliers (the
    dual's, or those step 9 chose when the frames were solved on faces) and at 0, and
    the smallest value kept. Returns it, and when one chain covers all frames the
    rotation [rad] and the multipliers (L, K) that gave it (NaN and None otherwise).
    """
    L = sc.num_frames
    lam = {p.kind: p.multipliers for p in parts}
    middle = next((p.value for p in parts if p.kind == "middle"), 0.0)
    zero = np.zeros(sc.num_users)

    def best(frames: int, start, end, rows):
        cands = [np.array(rows)]
        if np.any(cands[0] > 0):
            cands.append(np.zeros_like(cands[0]))
        return min(
            (
                (
                    face_bound(sc, f, m, start=start, end=end, rewards=r, frames=frames),
                    f.base.angle,
                    i,
                    m,
                )
                for f, r in zip(faces, rewards)
                for i, m in enumerate(cands)
            ),
            key=lambda t: t[:3],
        )

    if L <= 2 * chain_frames:
        rows = [lam["first"]] + [lam.get("middle", zero)] * (L - 2) + [lam["last"]]
        value, angle, _, m = best(L, sc.start_xy, sc.end_xy, rows)
        return value, angle, m
    k = chain_frames
    head = best(k, sc.start_xy, None, [lam["first"]] + [lam["middle"]] * (k - 1))[0]
    tail = best(k, None, sc.end_xy, [lam["middle"]] * (k - 1) + [lam["last"]])[0]
    return (k * head + (L - 2 * k) * middle + k * tail) / L, math.nan, None


@dataclass
class PreparedRefinement:
    """What step 11 can do before ``theta`` is known (:func:`prepare_refinement`).

    Attributes
    ----------
    reversed : ReversedPass
        The reversed coarse DP (consumed by :meth:`run`): its faces, factor and
        multipliers are the refinement's.
    zero : tuple of float, optional
        The whole chain's values at ``lambda = 0`` on each rotated copy.
    margin : float, optional
        The box's margin as given (None: the default).
    seconds : float
        Wall time of the chains at ``lambda = 0`` [s] (the reversed pass has its own).
    """

    reversed: ReversedPass
    zero: tuple[float, ...] | None = None
    margin: float | None = None
    seconds: float = 0.0

    @property
    def factor(self) -> int:
        """The finer faces' spacing is the coarse one's over ``factor``."""
        return self.reversed.factor

    @property
    def angle(self) -> float:
        """Rotation [rad] of the faces refined."""
        return self.reversed.coarse.base.angle

    @property
    def multipliers(self) -> NDArray[np.float64]:
        """The chain's multipliers, shape (L, K)."""
        return self.reversed.multipliers

    def run(self, floor: float, workers: int = 1) -> RefinedBound:
        """The rest of step 11 at ``theta = floor`` (once: the reversed pass is consumed)."""
        rp = self.reversed
        return refined_face_bound(
            rp.scenario,
            rp.coarse,
            rp.factor,
            rp.multipliers,
            float(floor),
            workers=workers,
            prepared=rp,
        )

    def bound(self, got: RefinedBound) -> NetworkBound:
        """The bound of these chains alone: the smallest of the chains at ``lambda = 0`` and ``got``.

        No frame-by-frame bound (``parts`` empty) and no other multipliers: where
        step 11 pays, its chain is far below every coarse one (:func:`upper_bound` and
        :func:`attach_refinement` give those too).
        """
        if self.zero is None:
            raise ParameterError("bound: needs the chains at lambda = 0 (from prepare_refinement)")
        lat = self.reversed.coarse
        nb = NetworkBound(
            value=float(min(self.zero)),
            parts=(),
            spacing=lat.spacing,
            shape=lat.base.shape,
            dual_spacing=math.nan,
            seconds=self.seconds,
            method="faces",
            frames_value=math.inf,
            chain_value=float(min(self.zero)),
            chain_angle=self.angle,
            chain_multipliers=self.multipliers,
            directions=lat.normals.shape[0],
            margin=self.margin,
        )
        return attach_refinement(nb, self, got)


def _check_factor(factor) -> None:
    if not (isinstance(factor, int) and factor >= 2):
        raise ParameterError(f"factor: must be an integer >= 2, got {factor!r}")


def prepare_refinement(
    sc: Scenario,
    factor: int = 2,
    *,
    spacing: float | None = None,
    directions: int = 4,
    margin: float | None = None,
    rotations: int = 2,
) -> PreparedRefinement:
    """Step 11 up to ``theta``, at ``lambda = 0``: for running it beside the search for a feasible rate.

    Evaluates the chain of all ``L`` frames from ``q_I`` to ``q_F`` (step 10) at
    ``lambda = 0`` on each rotated copy of the faces, as :func:`upper_bound` lays them,
    and runs the reversed coarse DP of step 11 on the copy with the smallest value.
    Any multipliers give a bound; on faces the relaxed paths tend to meet the QoS at
    0, which gave the smallest chain of :func:`upper_bound`'s candidates at the
    defaults and at every point of the journal's figures with ``L >= 2`` but one
    (Fig. 5 at ``T_L = 5`` s, where the dual's multipliers gave a chain 0.015% lower).

    Parameters
    ----------
    sc : Scenario
        With ``L >= 2`` frames.
    factor : int
        The finer faces' spacing is the coarse one's over ``factor``.
    spacing, directions, margin, rotations
        As in :func:`upper_bound` (faces).

    Returns
    -------
    PreparedRefinement
        Its :meth:`~PreparedRefinement.run` gives the refined chain at a ``theta``;
        :func:`attach_refinement` joins that to :func:`upper_bound`'s result.
    """
    _check_factor(factor)
    if not isinstance(rotations, int) or rotations < 1:
        raise ParameterError(f"rotations: must be an integer >= 1, got {rotations!r}")
    L = sc.num_frames
    if L < 2:
        raise ParameterError("refine: needs a chain of at least two frames (L >= 2)")
    t0 = time.perf_counter()
    none = np.zeros((L, sc.num_users))
    faces = [
        face_lattice(sc, spacing, directions, margin, angle=k * math.pi / (directions * rotations))
        for k in range(rotations)
    ]
    rewards = [face_rewards(sc, f) for f in faces]
    zero = tuple(
        face_bound(sc, f, none, start=sc.start_xy, end=sc.end_xy, rewards=r, frames=L)
        for f, r in zip(faces, rewards)
    )
    k = int(np.argmin(zero))
    seconds = time.perf_counter() - t0
    rp = ReversedPass(
        sc, faces[k], factor, none, start=sc.start_xy, end=sc.end_xy, frames=L, rewards=rewards[k]
    )
    return PreparedRefinement(reversed=rp, zero=zero, margin=margin, seconds=seconds)


def attach_refinement(
    nb: NetworkBound, prepared: PreparedRefinement, got: RefinedBound
) -> NetworkBound:
    """``nb`` with the refined chain ``got`` (of ``prepared``): ``value = min(nb.value, got.value)``."""
    refined = {
        "factor": prepared.factor,
        "spacing": got.spacing,
        "angle": prepared.angle,
        "multipliers": np.asarray(prepared.multipliers).tolist(),
        "faces": got.faces,
        "floor": got.floor,
        "value": got.value,
        "kept": got.kept,
        "seconds": got.seconds,
    }
    return replace(
        nb, value=float(min(nb.value, got.value)), refined=refined, seconds=nb.seconds + got.seconds
    )


def refine_bound(
    sc: Scenario, nb: NetworkBound, floor: float, factor: int = 2, workers: int = 1
) -> NetworkBound:
    """Step 11: the chain of ``nb`` again on faces ``factor`` times smaller, pruned by its own faces.

    Parameters
    ----------
    sc : Scenario
        The scenario ``nb`` bounds.
    nb : NetworkBound
        From :func:`upper_bound` on faces with one chain over all frames (``L <= 2
        chain_frames``), at the default line spacing ``V_max dt`` or coarser.
    floor : float
        ``theta`` of step 11 [bit/s/Hz]: any value gives a bound (never below it);
        the average rate of a feasible solution loses nothing and prunes the most.
    factor : int
        The finer faces' spacing is ``nb.spacing / factor``.

    Returns
    -------
    NetworkBound
        ``nb`` with ``value = min(nb.value, refined chain)`` and ``refined`` filled in.
    """
    if nb.chain_multipliers is None or nb.method != "faces":
        raise ParameterError(
            "refine: needs a bound on faces with one chain over all frames "
            "(upper_bound(..., method='faces') with L <= 2 chain_frames)"
        )
    _check_factor(factor)
    lat = face_lattice(sc, nb.spacing, nb.directions, nb.margin, angle=nb.chain_angle)
    rp = ReversedPass(
        sc,
        lat,
        factor,
        nb.chain_multipliers,
        start=sc.start_xy,
        end=sc.end_xy,
        frames=sc.num_frames,
    )
    prepared = PreparedRefinement(reversed=rp)
    return attach_refinement(nb, prepared, prepared.run(float(floor), workers))
