"""Scheme ``optimal``: a global search on a lattice, exact scheduling, a continuous polish, a certificate.

1. **Lattice DP with true moves.** Lattice points of spacing ``h`` anchored at the
   start ``q_I``; a move is any lattice vector of length ``<= V_max dt``, so every
   lattice path is a feasible trajectory. The last slot is ``q_F`` itself, joined
   from the lattice points within ``V_max dt`` of it. The state is (point, set of
   targets sensed in the current frame); rewards are the *true* rates at the points
   (``R^C_k``, Proposition 1's ``R^I_kj`` with the true correlation), weighted by
   ``1 + lambda_lk`` to price each user's QoS in each frame (a Lagrangian
   heuristic: the QoS itself is enforced by the exact scheduling of step 2). The
   DP runs over all ``N`` slots and all frames with the start and end constraints.
   Multipliers start at the bound's (``ipsac.network.bound``: frame 1 takes the
   first frame's, frame L the last's, the others the free frame's) and are raised,
   for all users alike, while the path admits no schedule that meets the QoS.
2. **Exact scheduling** of the trajectory (``ipsac.network.schedule.schedule``):
   association and sensing slots are then optimal for it, QoS included.
3. **Polish** (:func:`polish`): sequential convex programming on the trajectory with
   the schedule fixed. ``R^C_k`` is convex in ``z = ||q - u_k||^2 + H^2``, so its
   tangent in ``z``, ``R(z0) - s (z - z0)`` with ``s = -dR/dz(z0) > 0``, is a global
   lower bound and concave in ``q``; the few ISAC slots are linearized (true
   Proposition 1 rate) with a proximal term in a trust region, inside their sensing
   discs; QoS per user and frame on the same models; speed and endpoints exact.
   A step is kept only if the true rate rises with QoS and sensing intact; when
   the steps stall the trajectory is re-scheduled exactly and the loop continues
   while that helps. It starts from the lattice path and from other schemes'
   trajectories (``starts``); the best polished result is returned.
4. **Certificate.** :func:`ipsac.network.bound.upper_bound` on the same scenario;
   ``certificate = {"upper_bound": U, "gap": (U - R) / R}`` with ``R`` the reported rate.

Layout: step 1 is in :mod:`ipsac.network.schemes.optimal_lattice`, step 3 in
:mod:`ipsac.network.schemes.optimal_polish`; this module runs the scheme
(:func:`solve_optimal`) and re-exports :func:`lattice_trajectory`, :func:`true_moves`
and :func:`polish`.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ...errors import InfeasibleError, ParameterError
from ..bound import NetworkBound, upper_bound
from ..scenario import Scenario
from ..schedule import schedule
from ..solution import NetworkSolution
from .optimal_lattice import lattice_trajectory, true_moves
from .optimal_polish import _Polisher, polish
from .registry import START_SCHEMES as SCHEMES  # every scheme but this one
from .registry import run_scheme

__all__ = ["solve_optimal", "lattice_trajectory", "polish", "true_moves"]


# ----------------------------------------------------------------------- the scheme
#: Schemes whose trajectories serve as extra starts by default (those registered).
DEFAULT_STARTS = ("fly-hover-fly",)


def _frame_multipliers(sc: Scenario, nb: NetworkBound | None) -> NDArray[np.float64]:
    """Per-frame multipliers (L, K) from the bound's parts (zeros without a bound)."""
    L, K = sc.num_frames, sc.num_users
    lam = np.zeros((L, K))
    if nb is None:
        return lam
    by_kind = {p.kind: p.multipliers for p in nb.parts}
    for l in range(L):
        kind = "only" if L == 1 else ("first" if l == 0 else "last" if l == L - 1 else "middle")
        lam[l] = by_kind.get(kind, 0.0)
    return lam


def solve_optimal(sc: Scenario, *, spacing: float | None = None, bound_spacing: float | None = None,
                  starts: Sequence[str] | None = None, polish_iterations: int = 40,
                  polish_best: int = 1, certify: bool = True, tight_bound: bool = False) -> NetworkSolution:
    """Scheme ``optimal``: lattice DP, exact scheduling, polish, certificate (module docstring).

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        Spacing of the search lattice [m]; default ``V_max dt / 2``.
    bound_spacing : float, optional
        Cell side of the bound's final lattice [m] (:func:`ipsac.network.bound.upper_bound`).
    starts : sequence of str, optional
        Other schemes whose trajectories are polished too (through
        :func:`ipsac.network.dispatch.solve`); default: those of
        :data:`DEFAULT_STARTS` that are registered. ``()`` for none.
    polish_iterations : int
        Most convex steps per polished start.
    polish_best : int
        How many of the best starts (by exactly scheduled rate) are polished.
    certify : bool
        Compute the bound and attach ``certificate = {"upper_bound", "gap"}``.
    tight_bound : bool
        Evaluate the bound on triangles (``upper_bound(..., triangles=True)``):
        tighter certificate, several times slower.

    Returns
    -------
    NetworkSolution
        ``info``: ``lattice_rate`` (the DP path, exactly scheduled), ``start_rates``
        (every start), ``polished_from`` (the start of the returned solution),
        ``polish_steps``, ``bound`` (the bound's summary), timings.

    Raises
    ------
    InfeasibleError
        If no start admits a feasible schedule.
    """
    t0 = time.perf_counter()
    for name, value in (("polish_iterations", polish_iterations), ("polish_best", polish_best)):
        if not isinstance(value, int) or value < 0:
            raise ParameterError(f"{name}: must be an integer >= 0, got {value!r}")
    if sc.num_slots < 2:
        raise ParameterError("duration: the optimal scheme needs at least two slots (N >= 2)")
    h = sc.step / 2.0 if spacing is None else float(spacing)
    if not (0 < h <= sc.step):
        raise ParameterError(f"spacing: must be in (0, V_max dt = {sc.step:g}] m, got {spacing!r}")
    if starts is None:
        starts = tuple(s for s in DEFAULT_STARTS if s in SCHEMES)
    else:
        starts = tuple(starts)
        bad = [s for s in starts if s not in SCHEMES or s == "optimal"]
        if bad:
            raise ParameterError(f"starts: unknown scheme {bad[0]!r}; choose among "
                                 f"{', '.join(s for s in SCHEMES if s != 'optimal')}")
    info: dict[str, Any] = {"spacing": h}
    nb = None
    if certify:
        nb = upper_bound(sc, bound_spacing, triangles=tight_bound)
        info["bound"] = nb.to_dict()
    lam = _frame_multipliers(sc, nb)

    candidates: list[tuple[float, str, NDArray[np.float64]]] = []
    t1 = time.perf_counter()
    lattice_rate = None
    for attempt in range(5):
        try:
            q_lat, _ = lattice_trajectory(sc, h, lam)
        except InfeasibleError:
            break
        try:
            s = schedule(sc, q_lat)
        except InfeasibleError:
            lam = lam + 0.05 * 2**attempt       # QoS missed: price every user's rate more
            continue
        lattice_rate = s.average_rate
        candidates.append((s.average_rate, "lattice", q_lat))
        break
    info["lattice_seconds"] = time.perf_counter() - t1
    info["lattice_rate"] = lattice_rate
    start_rates = {"lattice": lattice_rate}
    for name in starts:
        try:
            other = run_scheme(SCHEMES, sc, name)
            s = schedule(sc, other.q)
        except InfeasibleError:
            start_rates[name] = None
            continue
        start_rates[name] = s.average_rate
        candidates.append((s.average_rate, name, np.array(other.q)))
    info["start_rates"] = start_rates
    if not candidates:
        raise InfeasibleError("optimal: neither the lattice nor any start scheme gives a feasible trajectory")
    candidates.sort(key=lambda c: -c[0])
    t2 = time.perf_counter()
    best = None
    pol = _Polisher(sc) if polish_iterations > 0 and polish_best > 0 else None
    for rate, name, q in candidates[:max(polish_best, 1)]:
        if pol is not None:
            qp, sp, steps = polish(sc, q, iterations=polish_iterations, polisher=pol)
        else:
            qp, sp, steps = q, schedule(sc, q), 0
        if best is None or sp.average_rate > best[1].average_rate:
            best = (qp, sp, name, steps)
    info["polish_seconds"] = time.perf_counter() - t2
    q, sched, name, steps = best
    info.update(polished_from=name, polish_steps=steps)
    certificate = None
    if nb is not None:
        r = sched.average_rate
        certificate = {"upper_bound": nb.value, "gap": (nb.value - r) / r}
    info["seconds"] = time.perf_counter() - t0
    return NetworkSolution.from_schedule(sc, "optimal", q, sched, info, certificate)
