"""Budgets of the scheme ``optimal``: bytes and work of its big arrays, from the scenario alone.

Before anything is allocated, :func:`lattice_cost` and :func:`bound_cost` estimate
the peak bytes and the work (array elements touched) of a lattice DP (step 1 of
:mod:`ipsac.network.schemes.optimal`) and of the certificate (step 4,
:func:`ipsac.network.certificate.certify.certify` on faces), from the box's cells, ``2^J``
sets, the moves and the slots. :func:`fit_lattice` and :func:`fit_bound` then pick
the finest spacing (and for the bound the widest box, up to the reachable region)
whose estimate fits, or say that none does. Counting work rather than seconds gives
the same choice on every machine.

Estimates (``C`` cells of the box, ``S = 2^J``, ``N`` slots, ``N_L`` per frame, ``L``
frames):

- lattice DP: ``8 S C (L + N_L + 5)`` bytes (values per slot, a checkpoint per frame,
  one frame of values for the backtrack) plus the rewards ``8 C (L (J + 1) + 4 K J)``;
  work ``N S C (P + J)`` with ``P`` moves.
- bound on faces: ``F = 4.9 C`` faces (line spacing ``c``, 4 families), ``D = 34``
  neighbours each, ``H = ceil(V_max dt / c)`` hops a slot; per rotated copy
  ``700 + 8 (K J + K + J)`` bytes a face (geometry, neighbour table, rewards),
  and ``2600`` a face once (building a copy's neighbour table) and ``64 S F`` for the DP's values; with ``refine = r``
  also the reversed values ``2 S F N`` (half precision) and the fine faces'
  ``r^2`` times the geometry of those kept; the dual on cells of side
  ``max(c, V_max dt)`` (``C_d`` of them) stores ``4 N_L S C_d`` bytes for its
  backtrack. Work: ``4 N H F D S`` for the chains and ``45 N_L C_d 9 S`` for the dual.
"""

from __future__ import annotations

import math

import numpy as np

from ipsac.network.certificate.cells import reachable_box
from ipsac.network.scenario import Scenario

__all__ = [
    "box_cells",
    "lattice_cost",
    "bound_cost",
    "fit_lattice",
    "fit_bound",
    "widest_margin",
    "default_margin",
]

#: Faces per cell and neighbours per face of 4 families of lines (measured on lattices of any size).
FACES_PER_CELL = 4.9
NEIGHBORS = 34


def default_margin(sc: Scenario) -> float:
    """The bound's default margin [m] (:func:`ipsac.network.certificate.certify.cell_lattice`)."""
    radius = sc.sensing_radius
    return float(np.max(radius)) + 2.0 * sc.step if np.all(np.isfinite(radius)) else 200.0


def box_cells(sc: Scenario, spacing: float, margin: float, angle: float = 0.0) -> int:
    """Cells of side ``spacing`` [m] over the scene's box plus ``margin`` [m], cut to the reachable region."""
    c_, s_ = math.cos(angle), math.sin(angle)
    pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy[None], sc.end_xy[None]]) @ np.array(
        [[c_, -s_], [s_, c_]]
    )
    r_lo, r_hi = reachable_box(sc, angle)
    lo = np.maximum(pts.min(axis=0) - margin, r_lo - sc.step)
    hi = np.minimum(pts.max(axis=0) + margin, r_hi + sc.step)
    n = np.maximum(np.ceil((hi - lo) / spacing), 1.0) + 1.0
    return int(n[0] * n[1])


def lattice_cost(sc: Scenario, spacing: float, margin: float = 30.0) -> tuple[float, float]:
    """(bytes, work) of one lattice DP at ``spacing`` [m] (module docstring)."""
    C = box_cells(sc, spacing, margin, math.pi / 8)  # the widest of the rotations, near enough
    S, J, K = 1 << sc.num_targets, sc.num_targets, sc.num_users
    r = sc.step / spacing
    P = math.pi * r * r + 4.0 * r + 1.0
    mem = 8.0 * S * C * (sc.num_frames + sc.slots_per_frame + 5) + 8.0 * C * (
        sc.num_frames * (J + 1) + 4 * K * J
    )
    return mem, float(sc.num_slots) * S * C * (P + J)


def bound_cost(
    sc: Scenario, spacing: float, margin: float, rotations: int = 2, refine: int = 1
) -> tuple[float, float]:
    """(bytes, work) of the certificate on faces of line spacing ``spacing`` [m] (module docstring)."""
    C = box_cells(sc, spacing, margin, math.pi / 8)
    F = FACES_PER_CELL * C
    S, J, K, N = 1 << sc.num_targets, sc.num_targets, sc.num_users, sc.num_slots
    H = math.ceil(sc.step / spacing - 1e-9)
    mem = F * (2600.0 + rotations * (700.0 + 8.0 * (K * J + K + J))) + 64.0 * S * F
    if refine > 1:
        mem += 2.0 * S * F * N + 0.1 * refine**2 * F * 2600.0
    Cd = box_cells(
        sc, max(spacing, sc.step), margin
    )  # the dual's cells (dual_spacing, backtracked)
    mem += 4.0 * sc.slots_per_frame * S * Cd + 32.0 * S * Cd
    work = 2.0 * rotations * N * H * F * NEIGHBORS * S + 45.0 * sc.slots_per_frame * Cd * 9.0 * S
    if refine > 1:
        work *= 1.0 + 0.2 * refine**2
    return mem, work


def fit_lattice(sc: Scenario, spacing: float, memory: float, work: float) -> float | None:
    """The finest spacing >= ``spacing`` (at most ``V_max dt``) whose lattice DP fits; None if none does."""
    h = float(spacing)
    while True:
        mem, w = lattice_cost(sc, h)
        if mem <= memory and w <= work:
            return h
        if h >= sc.step:
            return None
        h = min(sc.step, h * max(1.1, math.sqrt(max(mem / memory, w / work))))


def fit_bound(
    sc: Scenario,
    spacing: float,
    margin: float,
    memory: float,
    work: float,
    rotations: int = 2,
    refine: int = 1,
) -> tuple[float, float, list[str]] | None:
    """Spacing and margin [m] of a certificate that fits ``memory`` bytes and ``work``, and what was given up.

    First the widest box (the reachable region, ``margin = inf``) at ``spacing``; if it
    does not fit, the asked ``margin``; then coarser lines (up to ``64 V_max dt``).
    Returns None if nothing fits; the notes name what was given up.
    """
    if _fits(sc, spacing, math.inf, memory, work, rotations, refine):
        return spacing, math.inf, []
    if _fits(sc, spacing, margin, memory, work, rotations, refine):
        return spacing, margin, []
    c = float(spacing)
    while c < 64.0 * sc.step:
        c *= 1.25
        if _fits(sc, c, margin, memory, work, rotations, refine):
            return (
                c,
                margin,
                [f"faces coarsened from {spacing:.4g} m to {c:.4g} m (memory or work budget)"],
            )
    return None


def widest_margin(
    sc: Scenario, spacing: float, margin: float, memory: float, work: float, rotations: int = 2
) -> float:
    """The largest margin [m] (at least ``margin``; inf: the reachable region) whose certificate fits."""
    if _fits(sc, spacing, math.inf, memory, work, rotations, 1):
        return math.inf
    lo, hi = float(margin), float(margin) + 2.0 * sc.num_slots * sc.step
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _fits(sc, spacing, mid, memory, work, rotations, 1) else (lo, mid)
    return lo


def _fits(
    sc: Scenario, c: float, m: float, memory: float, work: float, rotations: int, refine: int
) -> bool:
    mem, w = bound_cost(sc, c, m, rotations, refine)
    return mem <= memory and w <= work
