"""Scheme ``optimal``: a global search on a lattice, exact scheduling, a continuous polish, a certificate.

1. **Lattice DPs with true moves.** Lattice points of spacing ``h`` anchored at the
   start ``q_I``, possibly rotated about it; a move is any lattice vector of length
   ``<= V_max dt``, so every lattice path is a feasible trajectory. The last slot is
   ``q_F`` itself, joined from the lattice points within ``V_max dt`` of it. The state is (point, set of
   targets sensed in the current frame); rewards are the *true* rates at the points
   (``R^C_k``, Proposition 1's ``R^I_kj`` with the true correlation), weighted by
   ``1 + lambda_lk`` to price each user's QoS in each frame (a Lagrangian
   heuristic: the QoS itself is enforced by the exact scheduling of step 2). The
   DP runs over all ``N`` slots and all frames with the start and end constraints.
   The weights start at zero and are raised, for all users alike, while the path
   admits no schedule that meets the QoS. (Starting from the bound's multipliers
   gave no better rate on the defaults, a worse one at Fig. 3's ``Gamma = 6e-5``,
   and made the DPs wait for the bound; now the bound and the DPs run side by side.)
   A lattice flies at full speed only along its longest moves (over several slots:
   at the radius of the convex hull of its moves, direction by direction), so its
   DP favours routes in those directions; several lattices
   (:data:`DEFAULT_LATTICES`: spacing ``V_max dt / sqrt(5)`` at 0 and 22.5 deg,
   ``V_max dt / 2`` at 45 deg) give several routes (which user to hover over in
   which frame, where to sense), each a start of steps 2-3.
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
   while that helps. Every start within :data:`PRE_POLISH_RTOL` of the best (the
   lattice paths and other schemes' trajectories, ``starts``) is polished briefly
   (``start_iterations``).
3b. **Splice** (:func:`splice`): the polished starts end in different local optima,
   each better on some stretches (the first frame's climb, an excursion to the
   targets, the last frame's descent). A DP over (slot, start) picks which one to
   follow in each slot, switching only where the speed limit allows it and, inside
   a frame, where both have sensed the same targets so far; the result is
   scheduled exactly, and the better of it and the best start is polished fully
   (``polish_iterations``).
4. **Certificate.** :func:`ipsac.network.certificate.certify.upper_bound` on the same scenario
   (one chain over all frames), run beside steps 1-3. With ``refine`` (and ``L >= 2``) instead its step 11:
   :func:`ipsac.network.certificate.certify.prepare_refinement` beside steps 1-3 (the chain of all
   frames at ``lambda = 0`` on each rotated copy, and the reversed coarse DP on the
   better one: nothing there needs the plan), then, once the plan is polished, the
   refined chain pruned by ``theta`` = the plan's rate times ``1 + gap_tol``; the
   certificate is the smaller of it and the chains at 0
   (:meth:`~ipsac.network.certificate.certify.PreparedRefinement.bound`; no frame-by-frame bound or
   dual multipliers, which never came near the refined chain and took half a core
   from it). ``certificate = {"upper_bound": U, "gap": (U - R) / R}`` with ``R`` the
   reported rate.

Budgets: before anything is allocated, every lattice DP and the bound are sized
from the scenario (:mod:`ipsac.network.schemes.optimal_budget`) within
``memory_budget`` bytes and ``work_budget`` array elements: a lattice is coarsened
or dropped, the bound takes the reachable region's box (no exterior state) if it
fits, else the scene's box plus the margin (widened once if the relaxed paths used
the exterior), else coarser faces, else no certificate
(:mod:`ipsac.network.schemes.optimal_certify`). The result is never below a start
scheme's own valid solution (the final max after the polish).

Layout: step 1 is in :mod:`ipsac.network.schemes.optimal_lattice`, step 3 in
:mod:`ipsac.network.schemes.optimal_polish`, step 3b in
:mod:`ipsac.network.schemes.optimal_splice`; this module runs the scheme
(:func:`solve_optimal`) and re-exports :func:`lattice_trajectory`, :func:`true_moves`,
:func:`polish` and :func:`splice`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.certificate.certify import prepare_refinement
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import Schedule, evaluate_schedule, schedule
from ipsac.network.schemes.optimal_budget import fit_lattice
from ipsac.network.schemes.optimal_certify import certify, plan_certificate
from ipsac.network.schemes.optimal_lattice import lattice_trajectory, true_moves
from ipsac.network.schemes.optimal_polish import _Polisher, polish
from ipsac.network.schemes.optimal_splice import splice
from ipsac.network.schemes.registry import START_SCHEMES as SCHEMES  # every scheme but this one
from ipsac.network.schemes.registry import run_scheme
from ipsac.network.solution import NetworkSolution
from ipsac.network.validate import validate_network

certify_ = certify  # the module-level step 4 (``certify`` is also an option's name)

__all__ = ["solve_optimal", "lattice_trajectory", "polish", "splice", "true_moves"]


# ----------------------------------------------------------------------- the scheme
#: Schemes whose trajectories serve as extra starts by default (those registered); the
#: result is never below any of them. ``penalty-sca`` only while
#: ``N (K + J) <= PENALTY_SCA_WORK`` (its cost grows with the slots; the defaults skip it).
DEFAULT_STARTS = ("straight-flight", "fly-hover-fly", "low-complexity", "penalty-sca")

#: Largest ``N (K + J)`` at which ``penalty-sca`` is a default start.
PENALTY_SCA_WORK = 2000

#: Shares of ``memory_budget``: each lattice DP (one runs beside the bound), the bound.
LATTICE_MEMORY_SHARE, BOUND_MEMORY_SHARE = 0.2, 0.65

#: Shares of ``work_budget``: each lattice DP, the bound.
LATTICE_WORK_SHARE, BOUND_WORK_SHARE = 0.1, 0.5

#: Search lattices by default: (spacing / ``V_max dt``, rotation [deg]). On a lattice
#: the UAV flies at full speed only along its longest moves, and over several slots
#: at the speed of the convex hull of its moves: 89-100% of ``V_max dt`` in every
#: direction with ``h = V_max dt / 3`` (moves ``(3, 0)``, ``(2, 2)``) or
#: ``V_max dt / sqrt(5)`` (moves ``(2, 1)``, exactly ``V_max dt`` long), 71-100% with
#: ``V_max dt / 2`` (moves ``(2, 0)``, ``(1, 1)``: full along the axes, 71% along the
#: diagonals). Each lattice thus prefers other routes, and the splice takes the best
#: stretches of each.
DEFAULT_LATTICES = ((1 / math.sqrt(5.0), 0.0), (1 / math.sqrt(5.0), 22.5), (0.5, 45.0))

#: A fourth lattice (``V_max dt / 3``, not rotated) adds 0.004 bit/s/Hz on the defaults
#: (12.030 -> 12.034) for about 8 s of CPU (its DP is the costliest):
#: ``lattices=[(f * sc.step, a) for f, a in EXTRA_LATTICES]``.
EXTRA_LATTICES = ((1 / 3, 0.0),) + DEFAULT_LATTICES


#: Starts whose exactly scheduled rate is within this fraction of the best start's are
#: polished before the splice (the others join the splice as they are).
PRE_POLISH_RTOL = 0.05


def _default_starts(sc: Scenario) -> tuple[str, ...]:
    cheap = sc.num_slots * (sc.num_users + sc.num_targets) <= PENALTY_SCA_WORK
    return tuple(s for s in DEFAULT_STARTS if s in SCHEMES and (s != "penalty-sca" or cheap))


def _fit_lattices(sc: Scenario, grids, memory: float, work: float, info: dict[str, Any]):
    """The lattices within the budgets: each at the finest spacing that fits, or dropped."""
    kept, coarsened, dropped = [], [], []
    for h, a in grids:
        h2 = fit_lattice(sc, h, LATTICE_MEMORY_SHARE * memory, LATTICE_WORK_SHARE * work)
        if h2 is None:
            dropped.append([h, a])
        else:
            kept.append((h2, a))
            if h2 > h:
                coarsened.append([h, a, h2])
    info["lattices_coarsened"], info["lattices_dropped"] = coarsened, dropped
    return tuple(kept)


def _own_start(sc: Scenario, name: str):
    """A start scheme's trajectory, its exact schedule, and its own solution (None if infeasible)."""
    try:
        other = run_scheme(SCHEMES, sc, name)
    except InfeasibleError:
        return name, None, None, None
    try:
        s = schedule(sc, other.q)
    except InfeasibleError:
        s = None
    return name, np.array(other.q), s, other


def _not_below_starts(sc: Scenario, best_q, best_s, best_name, others):
    """The final max: a start scheme's own valid solution if it beats the result."""
    for name, q, _, sol in others:
        if sol is None or sol.average_rate <= best_s.average_rate:
            continue
        if validate_network(sol).ok:
            best_q, best_name = q, name
            best_s = evaluate_schedule(sc, q, sol.user, sol.target)
    return best_q, best_s, best_name


def _lattice_start(sc: Scenario, h: float, angle: float, lam: NDArray[np.float64]):
    """Step 1 on one lattice: the DP path and its exact schedule, raising the
    multipliers while the path misses the QoS; None if no lattice path is feasible."""
    for attempt in range(5):
        try:
            q, _ = lattice_trajectory(sc, h, lam, angle=math.radians(angle))
        except (
            InfeasibleError,
            MemoryError,
        ):  # MemoryError: a safety net, the budget's estimate fits
            return None
        try:
            return q, schedule(sc, q)
        except InfeasibleError:
            lam = lam + 0.05 * 2**attempt  # QoS missed: price every user's rate more
    return None


def _lattices(sc: Scenario, spacing, lattices) -> tuple[tuple[float, float], ...]:
    if lattices is None:
        if spacing is not None:
            lattices = ((float(spacing), 0.0),)
        else:
            lattices = tuple((f * sc.step, a) for f, a in DEFAULT_LATTICES)
    lattices = tuple((float(h), float(a)) for h, a in lattices)
    if not lattices:
        raise ParameterError("lattices: give at least one (spacing, angle) pair")
    for h, _ in lattices:
        if not (0 < h <= sc.step):
            raise ParameterError(f"spacing: must be in (0, V_max dt = {sc.step:g}] m, got {h!r}")
    return lattices


def _polish_and_splice(
    sc: Scenario,
    candidates,
    info: dict[str, Any],
    polish_iterations: int,
    start_iterations: int,
    polish_best: int | None,
):
    """Steps 3 and 3b: polish the starts briefly, splice them, polish the best fully."""
    candidates = sorted(candidates, key=lambda c: -c[0])
    t2 = time.perf_counter()
    pol = _Polisher(sc) if polish_iterations > 0 else None
    top = candidates[0][0]
    first = min(start_iterations, polish_iterations)
    polished = []
    for i, (rate, name, q, s) in enumerate(candidates):
        chosen = rate >= (1 - PRE_POLISH_RTOL) * top if polish_best is None else i < polish_best
        if pol is not None and chosen and first > 0:
            q, s, _ = polish(sc, q, iterations=first, polisher=pol)
        polished.append((s.average_rate, name, q, s))
    info["polished_rates"] = {name: r for r, name, _, _ in polished}
    polished.sort(key=lambda c: -c[0])
    best_rate, best_name, best_q, best_s = polished[0]
    info["splice_rate"] = None
    if len(polished) > 1:
        qs, _, pieces = splice(sc, [c[2] for c in polished], [c[3] for c in polished])
        if np.any(pieces != pieces[0]):
            try:
                ss = schedule(sc, qs)
            except InfeasibleError:  # the pieces' association may miss a QoS that no
                ss = None  # schedule of the spliced path can meet
            if ss is not None:
                info["splice_rate"] = ss.average_rate
                if ss.average_rate > best_rate:
                    best_rate, best_name, best_q, best_s = ss.average_rate, "splice", qs, ss
    steps = 0
    if pol is not None:
        best_q, best_s, steps = polish(sc, best_q, iterations=polish_iterations, polisher=pol)
    info["polish_seconds"] = time.perf_counter() - t2
    return best_q, best_s, best_name, steps


def solve_optimal(
    sc: Scenario,
    *,
    spacing: float | None = None,
    lattices: Sequence[tuple[float, float]] | None = None,
    bound_spacing: float | None = None,
    starts: Sequence[str] | None = None,
    polish_iterations: int = 40,
    start_iterations: int = 8,
    polish_best: int | None = None,
    certify: bool = True,
    tight_bound: bool = False,
    refine: int | None = None,
    gap_tol: float = 0.0,
    workers: int = 2,
    memory_budget: float = 2e9,
    work_budget: float = 2e11,
) -> NetworkSolution:
    """Scheme ``optimal``: lattice DPs, exact scheduling, polish, splice, certificate (module docstring).

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        One search lattice of this spacing [m] (not rotated) instead of :data:`DEFAULT_LATTICES`.
    lattices : sequence of (float, float), optional
        The search lattices as (spacing [m], rotation [deg]) pairs; default
        :data:`DEFAULT_LATTICES` (spacings in units of ``V_max dt``).
    bound_spacing : float, optional
        Line spacing of the bound's faces [m] (:func:`ipsac.network.certificate.certify.upper_bound`;
        default ``V_max dt``).
    starts : sequence of str, optional
        Other schemes whose trajectories are polished too (through
        :func:`ipsac.network.dispatch.solve`); default: those of
        :data:`DEFAULT_STARTS` that are registered (``penalty-sca`` while
        ``N (K + J) <= PENALTY_SCA_WORK``). ``()`` for none. The result's rate is never
        below a start's own valid solution.
    polish_iterations : int
        Most convex steps of the final polish (of the splice or of the best start).
    start_iterations : int
        Most convex steps per start before the splice (at most ``polish_iterations``).
    polish_best : int, optional
        How many of the best starts (by exactly scheduled rate) are polished before
        the splice; default those within :data:`PRE_POLISH_RTOL` of the best.
    certify : bool
        Compute the bound and attach ``certificate = {"upper_bound", "gap"}``.
    tight_bound : bool
        ``refine=2``: a tighter certificate (12.1736 instead of 12.2183 on the
        defaults).
    refine : int, optional
        Step 11 of :mod:`ipsac.network.certificate.certify` (step 4 above): the chain of all
        ``L >= 2`` frames again on faces ``refine`` times smaller, pruned by the
        coarse chain with ``theta`` = the plan's rate times ``1 + gap_tol``. Default 1
        (off), 2 with ``tight_bound``. With ``L = 1`` there is no chain and the
        coarse bound stays. On the defaults ``refine=4, gap_tol=0.0099`` certifies
        0.99% in about 55 s on two cores.
    gap_tol : float
        With ``refine``: ``theta`` is the plan's rate times ``1 + gap_tol``. The
        refined bound is then exact where the gap is larger than ``gap_tol`` and
        ``rate (1 + gap_tol)`` where it is smaller; the larger ``theta``, the fewer
        states are kept (0: exact, and slowest).
    workers : int
        Threads running the bound and the lattice DPs side by side (1: one after
        the other); the polish runs in the calling thread meanwhile.
    memory_budget : float
        Bytes for the big arrays, estimated from the scenario before any is allocated
        (:mod:`~ipsac.network.schemes.optimal_budget`): each lattice DP gets
        :data:`LATTICE_MEMORY_SHARE` of it (a coarser lattice, or none, if it does not
        fit), the bound :data:`BOUND_MEMORY_SHARE` (the reachable region's box if it
        fits, else the scene's plus the margin, else coarser faces; else no certificate).
    work_budget : float
        Array elements the DPs may touch, shared likewise (:data:`LATTICE_WORK_SHARE`,
        :data:`BOUND_WORK_SHARE`): results are shaped by work, not seconds.

    Returns
    -------
    NetworkSolution
        ``info``: ``lattice_rate`` (the first lattice's DP path, exactly scheduled),
        ``start_rates`` (every start, exactly scheduled), ``polished_rates`` (after
        their own polish), ``splice_rate`` (the splice, exactly scheduled; None if
        it is one start's trajectory), ``polished_from`` (``"splice"`` or the start
        of the returned solution), ``polish_steps``, ``bound`` (the bound's summary),
        ``lattices_coarsened`` / ``lattices_dropped`` (by the budgets), ``bound_margin``
        (None: the reachable region), ``bound_skipped`` (why there is no certificate), timings.
        ``certificate``: ``upper_bound``, ``gap``, and ``loose_because`` when a budget
        made the bound looser.

    Raises
    ------
    InfeasibleError
        If no start admits a feasible schedule.
    """
    t0 = time.perf_counter()
    for name, value in (
        ("polish_iterations", polish_iterations),
        ("start_iterations", start_iterations),
        ("polish_best", 0 if polish_best is None else polish_best),
    ):
        if not isinstance(value, int) or value < 0:
            raise ParameterError(f"{name}: must be an integer >= 0, got {value!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers: must be an integer >= 1, got {workers!r}")
    for name, value in (("memory_budget", memory_budget), ("work_budget", work_budget)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ParameterError(f"{name}: must be a positive number, got {value!r}")
    if refine is None:
        refine = 2 if tight_bound else 1
    if not isinstance(refine, int) or refine < 1:
        raise ParameterError(f"refine: must be an integer >= 1, got {refine!r}")
    if not (isinstance(gap_tol, (int, float)) and 0 <= gap_tol < 1):
        raise ParameterError(f"gap_tol: must be a number in [0, 1), got {gap_tol!r}")
    if bound_spacing is not None and (
        isinstance(bound_spacing, bool)
        or not isinstance(bound_spacing, (int, float))
        or not 0 < bound_spacing < math.inf
    ):
        raise ParameterError(f"bound_spacing: must be a positive length [m], got {bound_spacing!r}")
    if sc.num_slots < 2:
        raise ParameterError("duration: the optimal scheme needs at least two slots (N >= 2)")
    info: dict[str, Any] = {}
    grids = _fit_lattices(sc, _lattices(sc, spacing, lattices), memory_budget, work_budget, info)
    if starts is None:
        starts = _default_starts(sc)
    else:
        starts = tuple(starts)
        bad = [s for s in starts if s not in SCHEMES or s == "optimal"]
        if bad:
            raise ParameterError(
                f"starts: unknown scheme {bad[0]!r}; choose among "
                f"{', '.join(s for s in SCHEMES if s != 'optimal')}"
            )
    info.update(spacing=grids[0][0] if grids else None, lattices=[list(g) for g in grids])
    plan = None
    if certify:
        plan = plan_certificate(
            sc,
            bound_spacing,
            BOUND_MEMORY_SHARE * memory_budget,
            BOUND_WORK_SHARE * work_budget,
            refine,
        )
        if plan is None:
            info["bound_skipped"] = (
                "the bound's faces do not fit memory_budget / work_budget even 64 times "
                "coarser; raise them for a certificate"
            )
        else:
            info["bound_margin"] = plan.margin if math.isfinite(plan.margin) else None
    # The bound and the lattice DPs are independent (the DPs price the QoS only by
    # raising zero weights, step 1) and spend their time in numpy/scipy kernels that
    # release the GIL: threads run them side by side while this thread runs the
    # other starts; the results do not depend on the order.
    lam = np.zeros((sc.num_frames, sc.num_users))
    t1 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        # one chain over all frames (step 10): the endpoints' reach then limits every slot, and
        # refining needs it (step 11); its work is that of the budget's estimate (all N slots)
        whole = dict(chain_frames=max(3, -(-sc.num_frames // 2)))
        refining = plan is not None and refine > 1 and sc.num_frames > 1
        if refining:  # step 11 up to theta now, beside the plan search
            prep_job = pool.submit(
                prepare_refinement, sc, refine, spacing=plan.spacing, margin=plan.margin
            )
            bound_job = None
        else:
            bound_job = pool.submit(certify_, sc, plan, **whole) if plan is not None else None
        dp_jobs = [pool.submit(_lattice_start, sc, h, angle, lam) for h, angle in grids]
        others = [_own_start(sc, name) for name in starts]
        found = [job.result() for job in dp_jobs]
        info["lattice_seconds"] = time.perf_counter() - t1
        candidates: list[tuple[float, str, NDArray[np.float64], Schedule]] = []
        start_rates: dict[str, float | None] = {}
        for i, ((h, angle), got) in enumerate(zip(grids, found)):
            name = "lattice" if i == 0 else f"lattice {h:g} m {angle:g} deg"
            start_rates[name] = None if got is None else got[1].average_rate
            if got is not None:
                candidates.append((got[1].average_rate, name, got[0], got[1]))
        info["lattice_rate"] = start_rates.get("lattice")
        for name, q, s, _ in others:
            start_rates[name] = None if s is None else s.average_rate
            if s is not None:
                candidates.append((s.average_rate, name, q, s))
        info["start_rates"] = start_rates
        if not candidates:
            if not grids:
                raise ParameterError(
                    "memory_budget: no search lattice fits memory_budget / work_budget and no "
                    "start scheme is feasible; raise memory_budget or work_budget"
                )
            raise InfeasibleError(
                "optimal: neither the lattice nor any start scheme gives a feasible trajectory"
            )
        best_q, best_s, best_name, steps = _polish_and_splice(
            sc, candidates, info, polish_iterations, start_iterations, polish_best
        )
        best_q, best_s, best_name = _not_below_starts(sc, best_q, best_s, best_name, others)
        notes = [] if plan is None else list(plan.notes)
        if refining:  # the refined chain is the certificate (with the chains at 0 it refines)
            prep = prep_job.result()
            nb = prep.bound(prep.run(best_s.average_rate * (1.0 + gap_tol)))  # one thread: faster
        else:
            nb, notes = (None, notes) if bound_job is None else bound_job.result()
    info.update(polished_from=best_name, polish_steps=steps)
    if nb is None and notes:
        info["bound_skipped"] = "; ".join(notes)
    certificate = None
    if nb is not None:
        info["bound"] = nb.to_dict()
        r = best_s.average_rate
        certificate = {"upper_bound": nb.value, "gap": (nb.value - r) / r}
        if notes:
            certificate["loose_because"] = "; ".join(notes)
    info["seconds"] = time.perf_counter() - t0
    return NetworkSolution.from_schedule(sc, "optimal", best_q, best_s, info, certificate)
