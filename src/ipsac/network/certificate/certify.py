"""The network certificate: an upper bound on (J-12) that holds for every feasible solution.

:func:`certify` bounds the average sum rate of (J-12) on the scenario at hand by
dynamic programming over a relaxation of it whose every ingredient is provably
optimistic (equation numbers (J-n) of Meng et al., IEEE TWC 2023). The proof, step by
step, is in ``docs/theory/network-certificate.md``; in short:

1. frames decouple (Lemma 3's frame symmetry, used as a relaxation);
2. the QoS (J-12c) enters the objective with Lagrange multipliers ``lambda >= 0``;
3. the plane is cut into cells (or, step 9, faces) and a trajectory becomes a
   relaxed path whose moves contain every true step of (J-12e);
4. each slot's reward is a proven upper bound of (J-19), (J-20) over its cell;
5. the DP over (cell, targets sensed) bounds every feasible frame;
6. the plane outside a box is one merged state;
7. the multipliers are chosen by a dual method on a coarse lattice (any give a bound);
8. triangles, 9. faces (speed exact in the long run, the default), 10. chained
   frames and 11. finer faces pruned by coarse ones tighten it.

Layout: cells and rewards (steps 3, 4, 6) in :mod:`ipsac.network.certificate.cells`,
the cell and triangle DPs (steps 2, 5, 8) in :mod:`ipsac.network.certificate.dp`, the
faces (step 9) in :mod:`ipsac.network.certificate.faces`,
:mod:`~ipsac.network.certificate.face_moves` and
:mod:`~ipsac.network.certificate.face_dp`, the chain (step 10) in
:mod:`ipsac.network.certificate.chain`, step 11 in :mod:`ipsac.network.certificate.refine`
and :mod:`ipsac.network.certificate.refine_chain`, the result objects in
:mod:`ipsac.network.certificate.result`. This module holds the dual method (step 7)
and :func:`certify`, and re-exports the public names of the others.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog

from ipsac.core.errors import ParameterError
from ipsac.core.quiet import native_quiet
from ipsac.network.certificate.cells import (
    CellLattice,
    CellRewards,
    cell_lattice,
    cell_rewards,
    dirichlet_max,
    reachable_box,
    relaxed_moves,
)
from ipsac.network.certificate.chain import chain_bound
from ipsac.network.certificate.dp import (
    DPResult,
    _cell,
    frame_dp,
    lagrangian_bound,
    triangle_bound,
    triangle_index,
    triangle_moves,
)
from ipsac.network.certificate.face_dp import face_bound
from ipsac.network.certificate.faces import FaceLattice, face_lattice, face_rewards
from ipsac.network.certificate.refine_chain import (
    PreparedRefinement,
    attach_refinement,
    prepare_refinement,
    refine_bound,
)
from ipsac.network.certificate.result import FrameBound, NetworkCertificate
from ipsac.network.scenario import Scenario

__all__ = [
    "CellLattice",
    "NetworkCertificate",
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
    "dual_multipliers",
    "certify",
    "refine_bound",
    "PreparedRefinement",
    "prepare_refinement",
    "attach_refinement",
    "METHODS",
]

#: Final evaluations of :func:`certify`: steps 5 (cells), 8 (triangles), 9 (faces).
METHODS = ("cells", "triangles", "faces")


def dual_multipliers(
    sc: Scenario,
    lat: CellLattice,
    rw: CellRewards,
    iterations: int,
    tol: float,
    start: tuple[int, int] | None,
    end: tuple[int, int] | None,
) -> tuple[tuple[float, NDArray[np.float64], DPResult], list[float]]:
    """Step 7: proximal cutting-plane minimization of the dual function over ``lambda >= 0``.

    The dual function (the cell DP's value at ``lambda``) is convex and piecewise
    linear, with the relaxed path's QoS slack as a subgradient. Returns the best
    ``(value, lambda (K,), DP result)`` found and every value computed (each a bound).
    """
    K = sc.num_users
    lam = np.zeros(K)
    cuts: list[tuple[NDArray[np.float64], float, NDArray[np.float64]]] = []
    history: list[float] = []
    best = None
    radius = 0.05
    for _ in range(iterations):
        res = frame_dp(sc, lat, rw, lam, True, start, end)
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
    assert best is not None  # iterations >= 1
    return best, history


def _checked_method(
    iterations: int, triangles: bool, method: str | None, rotations: int, chain_frames: int
) -> str:
    """The final evaluation :func:`certify` runs, after checking its integer options."""
    if not isinstance(iterations, int) or iterations < 1:
        raise ParameterError(f"iterations: must be an integer >= 1, got {iterations!r}")
    if method is None:
        method = "triangles" if triangles else "faces"
    if method not in METHODS or (triangles and method != "triangles"):
        raise ParameterError(
            f"method: one of {', '.join(METHODS)} (triangles=True means 'triangles'), "
            f"got {method!r}"
        )
    if not isinstance(rotations, int) or rotations < 1:
        raise ParameterError(f"rotations: must be an integer >= 1, got {rotations!r}")
    if not isinstance(chain_frames, int) or chain_frames < 0:
        raise ParameterError(f"chain_frames: must be an integer >= 0, got {chain_frames!r}")
    return method


@dataclass(frozen=True)
class _Lattices:
    """The lattices of one :func:`certify` call and their rewards.

    ``faces``: the rotated copies of step 9 and ``rw_faces`` their rewards (None unless
    ``method="faces"``); ``fine``: the final cells (the faces' base cells on faces) and
    ``rw_f`` their rewards; ``coarse``: the dual's cells and ``rw_c`` their rewards.
    """

    faces: list[FaceLattice] | None
    rw_faces: list[CellRewards] | None
    fine: CellLattice
    coarse: CellLattice
    rw_c: CellRewards
    rw_f: CellRewards


def _lay_lattices(
    sc: Scenario,
    method: str,
    spacing: float | None,
    dual_spacing: float | None,
    margin: float | None,
    directions: int,
    rotations: int,
) -> _Lattices:
    """Steps 3 and 9: the final lattice (cells, or faces on ``rotations`` copies), the dual's, rewards."""
    step = sc.step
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
    rw_c = cell_rewards(sc, coarse)
    rw_faces = None if faces is None else [face_rewards(sc, f) for f in faces]
    # on faces the final cells' rewards are not needed: those of the dual's cells stand in
    rw_f = rw_c if faces is not None or fine.spacing == coarse.spacing else cell_rewards(sc, fine)
    return _Lattices(faces=faces, rw_faces=rw_faces, fine=fine, coarse=coarse, rw_c=rw_c, rw_f=rw_f)


def _frame_value(
    sc: Scenario,
    lats: _Lattices,
    method: str,
    whole: bool,
    lam: NDArray[np.float64],
    history: list[float],
    a: ArrayLike | None,
    b: ArrayLike | None,
) -> tuple[float, NDArray[np.float64]]:
    """One kind of frame's bound on the final lattice (steps 5, 8, 9), and its multipliers."""
    fine, rw_f = lats.fine, lats.rw_f
    if whole:
        return min(history), lam  # the chain (step 10) bounds every frame on faces
    if lats.faces is not None and lats.rw_faces is not None:
        # the coarse lattice's multipliers or none (the faces' relaxed paths often meet the
        # QoS at 0), on every rotated copy: the smallest of these bounds
        cands = [lam] + ([np.zeros_like(lam)] if np.any(lam > 0) else [])
        value, _, lam = min(
            (
                (face_bound(sc, f, m, start=a, end=b, rewards=r), i, m)
                for f, r in zip(lats.faces, lats.rw_faces)
                for i, m in enumerate(cands)
            ),
            key=lambda t: t[0],
        )
        return value, lam
    if method == "triangles":
        return triangle_bound(sc, fine, lam, start=a, end=b, rewards=rw_f), lam
    if rw_f is lats.rw_c:
        return min(history), lam
    return frame_dp(sc, fine, rw_f, lam, False, _cell(fine, a), _cell(fine, b)).value, lam


def _frame_part(
    sc: Scenario,
    lats: _Lattices,
    method: str,
    whole: bool,
    kind: str,
    weight: int,
    a: ArrayLike | None,
    b: ArrayLike | None,
    iterations: int,
    tol: float,
) -> FrameBound:
    """Steps 7 then 5, 8 or 9 for one kind of frame: multipliers on the dual lattice, its bound."""
    coarse = lats.coarse
    (_, lam, res), history = dual_multipliers(
        sc, coarse, lats.rw_c, iterations, tol, _cell(coarse, a), _cell(coarse, b)
    )
    value, lam = _frame_value(sc, lats, method, whole, lam, history, a, b)
    cells = res.path
    assert cells is not None  # the dual backtracks every DP
    inside = cells[:, 0] >= 0
    path = np.full((sc.slots_per_frame, 2), np.nan)
    path[inside] = coarse.centers[cells[inside, 0], cells[inside, 1]]
    return FrameBound(
        kind=kind,
        weight=weight,
        value=float(value),
        multipliers=lam,
        dual_values=tuple(history),
        uses_outside=res.uses_outside,
        path=path,
    )


def certify(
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
) -> NetworkCertificate:
    """Certificate of (J-12): relaxed-lattice DPs at multipliers chosen by a dual method.

    Steps 1-10 of ``docs/theory/network-certificate.md``.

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
        Evaluate the final lattice on triangles (step 8): tighter and dearer. Same
        as ``method="triangles"``.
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
    NetworkCertificate
    """
    t0 = time.perf_counter()
    method = _checked_method(iterations, triangles, method, rotations, chain_frames)
    lats = _lay_lattices(sc, method, spacing, dual_spacing, margin, directions, rotations)
    L = sc.num_frames
    qi, qf = sc.start_xy, sc.end_xy
    kinds = (
        [("only", 1, qi, qf)]
        if L == 1
        else [("first", 1, qi, None), ("middle", L - 2, None, None), ("last", 1, None, qf)]
    )
    chained = lats.faces is not None and L > 1 and chain_frames > 0
    whole = chained and L <= 2 * chain_frames
    parts = [
        _frame_part(sc, lats, method, whole, kind, weight, a, b, iterations, tol)
        for kind, weight, a, b in kinds
        if weight != 0
    ]
    value = sum(p.weight * p.value for p in parts) / L
    chain, angle, rows = math.inf, math.nan, None
    if chained and lats.faces is not None and lats.rw_faces is not None:
        chain, angle, rows = chain_bound(sc, lats.faces, lats.rw_faces, parts, chain_frames)
    fine = lats.fine
    return NetworkCertificate(
        value=float(min(value, chain)),
        parts=tuple(parts),
        spacing=fine.spacing,
        shape=fine.shape,
        dual_spacing=lats.coarse.spacing,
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
