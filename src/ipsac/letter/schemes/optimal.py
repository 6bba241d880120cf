"""Optimum of (P3): lattice dynamic programming, continuous refinement, certificate.

The best plan found comes with the letter's certificate
(:mod:`ipsac.letter.certificate.certify`, ``Solution.certificate``): the optimum lies
in ``[average_rate, certificate.upper_bound]``. A time-position lattice (sized from a
memory and time budget by :func:`lattice_for`) is solved by a max-plus DP over the
frame transfer matrix; its sensing plan is then refined in the continuum
(:func:`refine_plan`). Feasibility of (P3) is decided exactly
(:func:`ipsac.letter.plans.sensing_windows`) before the lattice is built.

The lattice and its DP (:class:`Lattice`, :func:`lattice_for`, :func:`lattice_cost`,
:func:`dp_solve`, :class:`DPResult`) live in :mod:`ipsac.letter.schemes.optimal_lattice`
and are re-exported here; this module holds the refinement and the certified entry
point :func:`optimal`. The method is described in ``docs/theory/letter-schemes.md``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.core.progress import report
from ipsac.letter.certificate.certify import CERTIFY_ROUNDS, CERTIFY_WORK, certify_solution
from ipsac.letter.model import optimal_precoder, sensing_snr
from ipsac.letter.params import SystemParams
from ipsac.letter.plans import (
    plan_solution,
    plan_terms,
    plan_throughput,
    proposed_plan,
    sensing_windows,
    viterbi,
)
from ipsac.letter.schemes.optimal_lattice import (
    DPResult,
    Lattice,
    dp_solve,
    lattice_cost,
    lattice_for,
)
from ipsac.letter.solution import SensingInterval, Solution

__all__ = [
    "Lattice",
    "lattice_for",
    "lattice_cost",
    "optimal",
    "dp_solve",
    "DPResult",
    "refine_plan",
]


def _lattice_solution(
    params: SystemParams, dp: DPResult, free_endpoints: bool, info: dict[str, Any]
) -> Solution:
    w = optimal_precoder(params, dp.sensing_positions)
    snr = sensing_snr(params, dp.sensing_positions)
    sensing = [
        SensingInterval(
            frame=l + 1,
            start=float(t),
            end=float(t + params.sensing_time),
            position=float(x),
            precoder=w[l],
            snr=float(snr[l]),
        )
        for l, (t, x) in enumerate(zip(dp.sensing_starts, dp.sensing_positions))
    ]
    return Solution.build(
        params, "optimal", dp.times, dp.positions, sensing, free_endpoints=free_endpoints, info=info
    )


def refine_plan(
    params: SystemParams,
    xs: NDArray[np.float64],
    ts: NDArray[np.float64],
    start: float,
    end: float,
    *,
    step: float,
    tol: float = 1e-8,
    max_rounds: int = 400,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, int]:
    """Improve a feasible sensing plan in the continuum by Viterbi pattern search.

    Each round offers every sensing point the 9 joint moves ``(x + i h, t + j h / V)``,
    ``i, j in {-1, 0, 1}`` (projected onto its frame and the sensing-feasible
    interval) and the jumps to its frame's start and end (Lemma 3), and picks the
    best combination over all frames at once by a Viterbi pass (flights between
    points are the optimal ones). The step ``h`` starts at
    ``step``, grows after a success and halves after a failure, until it is below
    ``tol`` times the span of the scenario. Moves along ``x +- V t`` keep points on
    the max-speed lines that bind them, and joint moves keep back-to-back hovers
    together.

    Returns
    -------
    xs, ts, value, rounds
        The refined plan, its throughput [bit/Hz] and the number of rounds.
    """
    lo_s, hi_s = params.sensing_interval
    v, tf, tau0 = params.max_speed, params.frame_length, params.sensing_time
    L = xs.size
    l = np.arange(L)
    t_min = l * tf
    t_max = (l + 1) * tf - tau0
    di = np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1], dtype=float)
    dj = np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1], dtype=float)
    node, edge, first, last = plan_terms(params, xs[:, None], ts[:, None], start, end)
    value, _ = viterbi(node, edge, first, last)
    if not np.isfinite(value):
        raise ValueError("refine_plan: the initial plan is not feasible")
    h = step
    floor = tol * max(params.target_distance, params.altitude, abs(start), abs(end), 1.0)
    rounds = 0
    while h > floor and rounds < max_rounds:
        rounds += 1
        cx = np.clip(xs[:, None] + h * di, lo_s, hi_s)
        ct = np.clip(ts[:, None] + (h / v) * dj, t_min[:, None], t_max[:, None])
        # Lemma 3's instants as two more candidates: sensing at the frame's start or
        # end, where it stands. The joint choice can then flip which frames of a
        # back-to-back pair sense first, which no small move reaches.
        cx = np.concatenate([cx, xs[:, None], xs[:, None]], axis=1)
        ct = np.concatenate([ct, t_min[:, None], t_max[:, None]], axis=1)
        node, edge, first, last = plan_terms(params, cx, ct, start, end)
        new, choice = viterbi(node, edge, first, last)
        if new > value * (1 + 1e-15) and np.isfinite(new):
            xs, ts, value = cx[l, choice], ct[l, choice], new
            h *= 2.0
        else:
            h *= 0.5
    return xs, ts, value, rounds


def optimal(
    params: SystemParams,
    *,
    time_step: float | None = None,
    refine: bool = True,
    free_endpoints: bool = False,
    certify: bool = True,
    gap_tol: float = 1e-6,
    certify_rounds: int = CERTIFY_ROUNDS,
    certify_work: int = CERTIFY_WORK,
    certify_time: float | None = None,
    memory_budget: float = 2e9,
    time_budget: float = 60.0,
) -> Solution:
    """Optimum of (P3), bracketed: lattice DP, continuous refinement, certificate.

    Parameters
    ----------
    time_step : float, optional
        Lattice time step [s] (see :func:`lattice_for`); the position spacing is
        ``V_max * dt``. Smaller is finer and slower (time grows like ``1/dt^3``).
    refine : bool
        Refine the DP's sensing plan in the continuum (:func:`refine_plan`). With
        ``False`` the lattice trajectory itself is returned (and not certified).
    free_endpoints : bool
        Drop (P1d), solving (SP2): the result then reproduces the upper bound of
        Lemmas 2-3 within lattice error, an independent check of them (not certified).
    certify : bool
        Compute the certificate (:mod:`ipsac.letter.certificate.certify`) and attach it as
        ``Solution.certificate`` (``upper_bound``, ``gap`` relative to the rate).
    gap_tol : float
        Relative gap at which the bound stops improving (default 1e-6); if
        the work budgets are spent first, the certificate reports the gap it reached.
    certify_rounds, certify_work : int
        Work budgets of the bound: rounds of the head/chain route (default 7) and cells
        of the boundary chain (state x sensing intervals summed over its rounds, default
        200000; each round costs about twice the last), see
        :func:`~ipsac.letter.certificate.certify.certify_solution`. Counted in work, not
        seconds, so the same inputs give the same certificate on any machine. The gap
        they reach is measured by ``bench/letter/bench_certificate.py``.
    certify_time : float, optional
        Safety stop only [s] (default None: off; ``time_budget`` still caps the whole
        solve). If it or ``time_budget`` is passed, the bound stops early, the
        certificate is not ``converged`` and ``info["certificate_stop"]`` is
        ``"deadline"``; the result then depends on the machine.
    memory_budget, time_budget : float
        Bytes (default 2e9) and seconds (default 60) the lattice DP may use by its cost
        model (the lattice is coarsened to fit); ``time_budget`` is also the whole
        solve's safety stop (see ``certify_time``). A scenario
        the lattice cannot resolve (no lattice trajectory, or not even one step per
        frame within budget) still gets an answer: the Proposed plan, refined.

    Returns
    -------
    Solution
        ``info`` holds ``lattice_rate`` (the DP's value / T, NaN without DP),
        ``time_step``, ``dx``, ``cells``, ``refined``, ``refine_rounds``, ``refined_from``
        and ``lattice`` (``"ok"``, ``"over budget"`` or ``"infeasible"``).

    Raises
    ------
    InfeasibleError
        Exactly when (P3) is infeasible (:func:`ipsac.letter.plans.sensing_windows`); the
        lattice never overrules that verdict.
    """
    t_start = time.perf_counter()
    if not free_endpoints:
        sensing_windows(params)  # raises InfeasibleError with the reason
    report("lattice DP")
    dp, status = _run_lattice(params, time_step, free_endpoints, memory_budget, time_budget)
    if dp is None and (free_endpoints or not refine):
        raise InfeasibleError(
            f"optimal: the lattice cannot resolve this scenario ({status}); "
            "use refine=True and free_endpoints=False for the Proposed-based answer"
        )
    info: dict[str, Any] = {
        "lattice_rate": math.nan,
        "time_step": math.nan,
        "dx": math.nan,
        "cells": 0,
        "refined": False,
        "refine_rounds": 0,
        "lattice": status,
    }
    lattice = None
    if dp is not None:
        lat = dp.lattice
        info.update(
            lattice_rate=dp.throughput / params.duration,
            time_step=lat.dt,
            dx=lat.dx,
            cells=lat.size,
        )
        lattice = _lattice_solution(params, dp, free_endpoints, dict(info))
        if not refine or free_endpoints:
            return lattice
    span = max(params.target_distance, params.altitude, 1.0)
    step = 0.5 * dp.lattice.dx if dp is not None else 0.01 * span
    xs, ts, name, rounds = _multi_start(params, dp, step)
    info.update(refined=True, refine_rounds=rounds, refined_from=name)
    sol = plan_solution(
        params, "optimal", xs, ts, start=params.x_start, end=params.x_end, info=info
    )
    if lattice is not None and lattice.throughput > sol.throughput:
        sol = lattice
    if not certify:
        return sol

    deadline = t_start + time_budget
    if certify_time is not None:
        deadline = min(deadline, time.perf_counter() + certify_time)
    return _certified(sol, step, gap_tol, certify_rounds, certify_work, deadline)


def _certified(
    sol: Solution, step: float, gap_tol: float, rounds: int, work: int, deadline: float
) -> Solution:
    """The last step: certify ``sol``, polishing plans on the refinement ``step`` [m],
    within the work budgets (``deadline`` only a safety stop)."""
    params = sol.params

    def polish(xs: NDArray[np.float64], ts: NDArray[np.float64]):
        return refine_plan(params, xs, ts, params.x_start, params.x_end, step=step)[:3]

    report("certificate", rate=sol.average_rate)
    sol = certify_solution(
        sol, gap_tol=gap_tol, rounds=rounds, work=work, deadline=deadline, refine=polish
    )
    cert = sol.certificate
    bound, gap = (None, None) if cert is None else (cert.upper_bound, cert.gap)
    report("done", rate=sol.average_rate, bound=bound, gap=gap)
    return sol


def _run_lattice(
    params: SystemParams,
    time_step: float | None,
    free_endpoints: bool,
    memory_budget: float,
    time_budget: float,
) -> tuple[DPResult | None, str]:
    """The lattice DP with half of the time budget, and its status (``"ok"``,
    ``"over budget"``, ``"infeasible"``: (P3) feasible but not on this lattice)."""
    try:
        dp = dp_solve(
            params,
            time_step,
            free_endpoints=free_endpoints,
            memory_budget=memory_budget,
            time_budget=0.5 * time_budget,
        )
    except ParameterError as exc:
        if "budget" not in str(exc):
            raise
        return None, "over budget"
    except InfeasibleError:
        return None, "infeasible"
    return dp, "ok"


def _multi_start(
    params: SystemParams, dp: DPResult | None, step: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], str, int]:
    """The best refined plan from the lattice's and the Proposed plan: positions, starts,
    the start's name and the refinement rounds spent."""
    starts: list[tuple[str, NDArray[np.float64], NDArray[np.float64]]] = []
    if dp is not None:
        starts.append(("lattice", dp.sensing_positions, dp.sensing_starts))
    p_xs, p_ts = proposed_plan(params)
    starts.append(("proposed", p_xs, p_ts))
    best: tuple[NDArray[np.float64], NDArray[np.float64], float, str] | None = None
    rounds = 0
    for name, xs0, ts0 in starts:
        # Multi-start: the pattern search is local; refine the Proposed plan too when
        # it starts better than the refined lattice plan (or when there is no lattice).
        v0 = plan_throughput(params, xs0, ts0, params.x_start, params.x_end)
        if best is not None and v0 <= best[2]:
            continue
        report("refine", start=name, rate=v0 / params.duration)
        xs, ts, value, r = refine_plan(params, xs0, ts0, params.x_start, params.x_end, step=step)
        rounds += r
        if best is None or value > best[2]:
            best = (xs, ts, value, name)
    assert best is not None  # the Proposed start is always refined when nothing is better
    return best[0], best[1], best[3], rounds
