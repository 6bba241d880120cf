"""Scheme ``optimal``: a global search on a lattice, exact scheduling, a continuous polish, a certificate.

1. **Lattice DPs with true moves** (:mod:`ipsac.network.schemes.optimal_lattice`).
   Lattice points anchored at ``q_I``, possibly rotated about it; a move is any
   lattice vector no longer than ``V_max dt``, so every lattice path is feasible for
   (J-12e), and the last slot is ``q_F`` (J-12f). The state is (point, targets sensed
   in the frame); rewards are the true rates (J-19), (J-20) weighted by
   ``1 + lambda_lk`` (a Lagrangian heuristic for the QoS (J-12c), raised for all users
   while the path admits no schedule that meets it). Several lattices
   (:data:`DEFAULT_LATTICES`) fly at full speed in different directions, so they
   give different routes, each a start of steps 2-3.
2. **Exact scheduling** of the trajectory (:func:`ipsac.network.schedule.schedule`):
   association and sensing slots are then optimal for it, QoS included.
3. **Polish** (:func:`polish`, :mod:`ipsac.network.schemes.optimal_polish`):
   sequential convex programming with the schedule fixed. ``R^C_k`` is convex in
   ``z = ||q - u_k||^2 + H^2``, so its tangent in ``z`` is a global lower bound, concave
   in ``q``; the ISAC slots are linearized in a trust region inside their sensing
   discs; QoS, speed and endpoints exact. Every start within
   :data:`PRE_POLISH_RTOL` of the best is polished briefly.
3b. **Splice** (:func:`splice`, :mod:`ipsac.network.schemes.optimal_splice`): a DP over
   (slot, start) follows the best polished start on each stretch, switching only
   where the speed limit allows it and, inside a frame, where both have sensed the
   same targets; the result is scheduled exactly, and the better of it and the best
   start is polished fully.
4. **Certificate** (:mod:`ipsac.network.schemes.optimal_certify`):
   :func:`ipsac.network.certificate.certify.certify` (one chain over all frames), run
   beside steps 1-3; with ``refine``, its step 11 instead
   (:func:`~ipsac.network.certificate.refine_chain.prepare_refinement` beside steps
   1-3, then the refined chain pruned by ``theta`` = the plan's rate times
   ``1 + gap_tol``). ``certificate = {"upper_bound": U, "gap": (U - R) / R}`` with
   ``R`` the reported rate. Proof: ``docs/theory/network-certificate.md``.

Budgets: every lattice DP and the bound are sized from the scenario before anything is
allocated (:mod:`ipsac.network.schemes.optimal_budget`) within ``memory_budget`` bytes
and ``work_budget`` array elements: a lattice is coarsened or dropped, the bound takes
the reachable region's box if it fits, else coarser faces, else no certificate. The
result is never below a start scheme's own valid solution.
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
from ipsac.core.progress import report
from ipsac.network.certificate.refine_chain import prepare_refinement
from ipsac.network.certificate.result import NetworkCertificate
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import schedule
from ipsac.network.schemes.optimal_budget import fit_lattice
from ipsac.network.schemes.optimal_certify import (
    CertificatePlan,
    certify_plan,
    plan_certificate,
)
from ipsac.network.schemes.optimal_lattice import lattice_trajectory, true_moves
from ipsac.network.schemes.optimal_polish import _Polisher, polish
from ipsac.network.schemes.optimal_splice import splice
from ipsac.network.schemes.optimal_starts import DEFAULT_STARTS as DEFAULT_STARTS
from ipsac.network.schemes.optimal_starts import PENALTY_SCA_WORK as PENALTY_SCA_WORK
from ipsac.network.schemes.optimal_starts import (
    checked_starts,
    gather_candidates,
    not_below_starts,
    own_start,
)
from ipsac.network.solution import NetworkSolution

__all__ = ["solve_optimal", "lattice_trajectory", "polish", "splice", "true_moves"]


# ----------------------------------------------------------------------- the scheme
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

#: A fourth lattice (``V_max dt / 3``, not rotated): a little more rate for the costliest DP,
#: ``lattices=[(f * sc.step, a) for f, a in EXTRA_LATTICES]``.
EXTRA_LATTICES = ((1 / 3, 0.0),) + DEFAULT_LATTICES


#: Starts whose exactly scheduled rate is within this fraction of the best start's are
#: polished before the splice (the others join the splice as they are).
PRE_POLISH_RTOL = 0.05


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
            report("polish", start=name, rate=rate)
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
                report("splice", rate=ss.average_rate, best=best_rate)
                info["splice_rate"] = ss.average_rate
                if ss.average_rate > best_rate:
                    best_rate, best_name, best_q, best_s = ss.average_rate, "splice", qs, ss
    steps = 0
    if pol is not None:
        report("polish", start=best_name, rate=best_rate)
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
        Line spacing of the bound's faces [m] (:func:`ipsac.network.certificate.certify.certify`;
        default ``V_max dt``).
    starts : sequence of str, optional
        Other schemes whose trajectories are polished too (through
        :func:`ipsac.network.dispatch.solve`); default: those of
        :data:`~ipsac.network.schemes.optimal_starts.DEFAULT_STARTS` that are
        registered (``penalty-sca`` while ``N (K + J) <= PENALTY_SCA_WORK``). ``()`` for none. The result's rate is never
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
        ``refine=2``: a tighter certificate, at more cost.
    refine : int, optional
        Step 11 of the certificate (step 4 above): the chain of all
        ``L >= 2`` frames again on faces ``refine`` times smaller, pruned by the
        coarse chain with ``theta`` = the plan's rate times ``1 + gap_tol``. Default 1
        (off), 2 with ``tight_bound``. With ``L = 1`` there is no chain and the
        coarse bound stays.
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
    _check_options(
        polish_iterations, start_iterations, polish_best, workers, memory_budget, work_budget
    )
    refine = _checked_refine(refine, tight_bound, gap_tol, bound_spacing)
    if sc.num_slots < 2:
        raise ParameterError("duration: the optimal scheme needs at least two slots (N >= 2)")
    info: dict[str, Any] = {}
    grids = _fit_lattices(sc, _lattices(sc, spacing, lattices), memory_budget, work_budget, info)
    starts = checked_starts(sc, starts)
    info.update(spacing=grids[0][0] if grids else None, lattices=[list(g) for g in grids])
    plan = None
    if certify:
        plan = _plan(sc, bound_spacing, memory_budget, work_budget, refine, info)
    polishing = (polish_iterations, start_iterations, polish_best)
    best_q, best_s, best_name, steps, nb, notes = _search(
        sc, grids, starts, plan, refine, gap_tol, workers, polishing, info
    )
    info.update(polished_from=best_name, polish_steps=steps)
    certificate = _certificate(nb, notes, best_s.average_rate, info)
    bound = None if certificate is None else certificate["upper_bound"]
    gap = None if certificate is None else certificate["gap"]
    report("done", rate=best_s.average_rate, bound=bound, gap=gap)
    info["seconds"] = time.perf_counter() - t0
    return NetworkSolution.from_schedule(sc, "optimal", best_q, best_s, info, certificate)


def _search(
    sc: Scenario,
    grids: tuple[tuple[float, float], ...],
    starts: tuple[str, ...],
    plan: CertificatePlan | None,
    refine: int,
    gap_tol: float,
    workers: int,
    polishing: tuple[int, int, int | None],
    info: dict[str, Any],
):
    """Steps 1-4 on ``workers`` threads: the best trajectory, its schedule, and its certificate.

    Returns the trajectory (N, 2), its schedule, the start it was polished from, the
    polish steps, the certificate (None: none) and the notes of what made it looser.
    """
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
        prep_job = bound_job = None
        if plan is not None and refine > 1 and sc.num_frames > 1:
            # step 11 up to theta now, beside the plan search
            prep_job = pool.submit(
                prepare_refinement, sc, refine, spacing=plan.spacing, margin=plan.margin
            )
        elif plan is not None:
            bound_job = pool.submit(certify_plan, sc, plan, **whole)
        dp_jobs = [pool.submit(_lattice_start, sc, h, angle, lam) for h, angle in grids]
        others = [_reported_start(sc, name) for name in starts]
        found = []
        for i, job in enumerate(dp_jobs):
            found.append(job.result())
            got = found[-1]
            rate = None if got is None else got[1].average_rate
            report("lattice DP", lattice=f"{i + 1}/{len(dp_jobs)}", rate=rate)
        info["lattice_seconds"] = time.perf_counter() - t1
        candidates = gather_candidates(grids, found, others, info)
        best_q, best_s, best_name, steps = _polish_and_splice(sc, candidates, info, *polishing)
        best_q, best_s, best_name = not_below_starts(sc, best_q, best_s, best_name, others)
        notes = [] if plan is None else list(plan.notes)
        nb: NetworkCertificate | None = None
        if plan is not None:
            report("certificate", rate=best_s.average_rate)
        if prep_job is not None:  # the refined chain is the certificate (with the chains at 0)
            prep = prep_job.result()
            nb = prep.bound(prep.run(best_s.average_rate * (1.0 + gap_tol)))  # one thread: faster
        elif bound_job is not None:
            nb, notes = bound_job.result()
    return best_q, best_s, best_name, steps, nb, notes


def _reported_start(sc: Scenario, name: str):
    """:func:`~ipsac.network.schemes.optimal_starts.own_start`, reported as phase ``starts``."""
    report("starts", scheme=name)
    got = own_start(sc, name)
    report("starts", scheme=name, rate=None if got[2] is None else got[2].average_rate)
    return got


def _check_options(
    polish_iterations: int,
    start_iterations: int,
    polish_best: int | None,
    workers: int,
    memory_budget: float,
    work_budget: float,
) -> None:
    """ParameterError for a bad count, thread count or budget of :func:`solve_optimal`."""
    for name, value in (
        ("polish_iterations", polish_iterations),
        ("start_iterations", start_iterations),
        ("polish_best", 0 if polish_best is None else polish_best),
    ):
        if not isinstance(value, int) or value < 0:
            raise ParameterError(f"{name}: must be an integer >= 0, got {value!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers: must be an integer >= 1, got {workers!r}")
    for name, budget in (("memory_budget", memory_budget), ("work_budget", work_budget)):
        if not (isinstance(budget, (int, float)) and math.isfinite(budget) and budget > 0):
            raise ParameterError(f"{name}: must be a positive number, got {budget!r}")


def _checked_refine(
    refine: int | None, tight_bound: bool, gap_tol: float, bound_spacing: float | None
) -> int:
    """The certificate's ``refine`` factor, after checking it, ``gap_tol`` and ``bound_spacing``."""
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
    return refine


def _plan(
    sc: Scenario,
    bound_spacing: float | None,
    memory_budget: float,
    work_budget: float,
    refine: int,
    info: dict[str, Any],
) -> CertificatePlan | None:
    """Step 4's plan within the bound's shares of the budgets (None: no certificate, and why)."""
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
    return plan


def _certificate(
    nb: NetworkCertificate | None, notes: list[str], rate: float, info: dict[str, Any]
) -> dict[str, Any] | None:
    """``certificate = {"upper_bound", "gap", "loose_because"}`` of the rate ``rate`` (None: none)."""
    if nb is None and notes:
        info["bound_skipped"] = "; ".join(notes)
    if nb is None:
        return None
    info["bound"] = nb.to_dict()
    certificate: dict[str, Any] = {"upper_bound": nb.value, "gap": (nb.value - rate) / rate}
    if notes:
        certificate["loose_because"] = "; ".join(notes)
    return certificate
