"""The journal's Algorithm 1 as corrected: penalty method + block coordinate ascent + SCA.

Meng et al., IEEE TWC 2023, Section III, with the 2025 correction. The problem (J-12)
with every ISAC rate replaced by Lemma 2's bound (J-21) is written with
``e_kj[n] = alpha_k[n] c_j[n]``; the binaries are relaxed to ``[0, 1]`` and penalized
with slack copies ``xbar`` (the corrected (J-31)), and block coordinate ascent on the
penalized objective ``F`` runs

a. the slacks in closed form (:func:`~ipsac.network.schemes.penalty_sca_qp._slack`);
b. the association and sensing selection ``(alpha, e)``, a concave QP
   (:class:`~ipsac.network.schemes.penalty_sca_qp.AssociationQP`);
c. one SCA step on the trajectory, a cone program with the rates' tangents
   (:mod:`~ipsac.network.schemes.penalty_sca_trajectory`);

with ``eta <- z eta`` until the binaries are met
(:mod:`~ipsac.network.schemes.penalty_sca_loop`). Both convex steps are assembled in
numpy and solved by Clarabel's own API; their cvxpy formulation
(:mod:`~ipsac.network.schemes.penalty_sca_cvxpy`) is the reference
(``PenaltySCAOptions(backend="cvxpy")``). The trajectory is what the algorithm
delivers: :func:`solve_penalty_sca` schedules it exactly
(:meth:`NetworkSolution.from_trajectory`) and records the algorithm's own rounded
schedule and its true rate in ``info``.

The objective, the SCA minorants and every choice the paper leaves open (start,
``eta0``, ``z``, ``eta_min``, loops, rounding, the tightened (J-24), thresholds of the
trajectory step, scaling, the solver route, budgets, statuses and fallbacks) are
described in ``docs/theory/penalty-sca.md``. Equation numbers (J-n) are the journal's.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import evaluate_schedule, schedule
from ipsac.network.schemes import benchmarks
from ipsac.network.schemes.low_complexity import solve_low_complexity
from ipsac.network.schemes.penalty_sca_loop import penalty_sca
from ipsac.network.schemes.penalty_sca_options import (
    _INITS,
    PenaltySCAOptions,
    PenaltySCAResult,
    _check_memory,
    memory_estimate,
)
from ipsac.network.schemes.penalty_sca_trajectory import tour_trajectory
from ipsac.network.solution import NetworkSolution
from ipsac.network.trajectory import ensure_valid, project_trajectory

__all__ = [
    "PenaltySCAOptions",
    "PenaltySCAResult",
    "initial_trajectory",
    "penalty_sca",
    "run_penalty_sca",
    "solve_penalty_sca",
    "tour_trajectory",
]

#: The options of :func:`solve_penalty_sca` recorded in ``info["options"]``.
_RECORDED = (
    "eta0",
    "shrink",
    "eta_min",
    "xi",
    "eps1",
    "max_inner",
    "max_sweeps",
    "solver",
    "max_solver_calls",
    "memory_budget",
)


# ------------------------------------------------------------------------ the scheme
def initial_trajectory(sc: Scenario, init: Any) -> NDArray[np.float64]:
    """The initial trajectory of :func:`solve_penalty_sca`, shape (N, 2) [m].

    ``"fly-hover-fly"`` and ``"straight-flight"``: the benchmarks' trajectories
    (where fly-hover-fly is infeasible: :func:`tour_trajectory` if its exact
    scheduling is feasible, else straight flight's if that is, else the error);
    ``"low-complexity"``: the low-complexity design's; an array is checked against
    (J-12e) and (J-12f).
    """
    if isinstance(init, str):
        if init == "straight-flight":
            return benchmarks.straight_flight_trajectory(sc)
        if init == "fly-hover-fly":
            return _fly_hover_fly_start(sc)
        if init == "low-complexity":
            return np.asarray(solve_low_complexity(sc).q, dtype=float)
        raise ParameterError(f"init: got {init!r}; must be one of {', '.join(_INITS)} or an array")
    q = np.array(init, dtype=float)
    n = sc.num_slots
    if q.shape != (n, 2):
        raise ParameterError(f"init: got shape {q.shape}; must be ({n}, 2)")
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if steps.size and steps.max() > sc.step * (1.0 + 1e-9):
        raise ParameterError(
            f"init: a move of {steps.max():.6g} m exceeds V_max dt = {sc.step:.6g} m (J-12e)"
        )
    if not (np.allclose(q[0], sc.start_xy, atol=1e-9) and np.allclose(q[-1], sc.end_xy, atol=1e-9)):
        raise ParameterError("init: must start at scenario.start and end at scenario.end (J-12f)")
    return project_trajectory(sc, q)  # exact, not to the 1e-9 accepted here


def _fly_hover_fly_start(sc: Scenario) -> NDArray[np.float64]:
    """Fly-hover-fly's trajectory, else the tour's or straight flight's, whichever schedules."""
    try:
        return np.asarray(benchmarks.solve_fly_hover_fly(sc).q, dtype=float)
    except InfeasibleError as exc:
        for q in (tour_trajectory(sc), benchmarks.straight_flight_trajectory(sc)):
            try:
                schedule(sc, q)
            except InfeasibleError:
                continue
            return q
        raise InfeasibleError(
            f"{exc}; nor does a tour over the targets or the straight flight give a feasible start"
        ) from exc


def solve_penalty_sca(
    sc: Scenario,
    *,
    init: Any = "fly-hover-fly",
    eta0: float | None = 1e6,
    shrink: float = 0.3,
    eta_min: float | None = None,
    xi: float = 1e-3,
    eps1: float = 1e-3,
    max_inner: int = 10,
    max_sweeps: int = 80,
    solver: str = "CLARABEL",
    max_solver_calls: int = 400,
    memory_budget: float = 2e9,
    backend: str = "cvxpy",
) -> NetworkSolution:
    """Scheme ``"penalty-sca"``: the journal's Algorithm 1 as corrected (module docstring).

    Parameters
    ----------
    sc : Scenario
    init, eta0, shrink, eta_min, xi, eps1, max_inner, max_sweeps, solver, max_solver_calls, memory_budget
        See :class:`PenaltySCAOptions`.
    backend : {"cvxpy", "direct"}
        The convex steps through cvxpy (the default, which the committed figures
        used) or assembled in numpy and passed to Clarabel directly (faster; its
        rates differ in the last digits, which the penalty method can amplify).

    Returns
    -------
    NetworkSolution
        The exact scheduling of the algorithm's trajectory. ``info`` holds
        ``own_schedule_rate`` (the algorithm's rounded schedule with the true
        Proposition 1 rates), ``own_schedule_feasible`` (its (J-1), (J-12c)),
        ``scheduling_gain`` (exact - own), ``bound_rate`` (the algorithm's Lemma 2
        objective), ``initial_rate`` (the exact rate of the initial trajectory),
        ``iterations`` (block-ascent sweeps), ``outer_iterations``, ``converged``,
        ``solver_calls``, ``solver_seconds``, ``seconds_per_call``, ``history``.

        ``failures`` (every failed convex subproblem: sweep, block, status, action),
        ``failed_steps`` (their count per block), ``stopped`` (why the iterations
        ended; ``"max_solver_calls"`` if the work budget ended them),
        ``budget_hit`` (bool), ``memory_estimate`` [B], ``fallback`` (None, or why
        the initial trajectory is returned).

    Raises
    ------
    InfeasibleError
        If the initial trajectory admits no schedule.
    ParameterError
        Bad options, or the memory estimate over ``memory_budget``.
    SolverError
        No trajectory step solved, or the solution fails validation (module
        docstring, "Statuses").
    """
    opts = PenaltySCAOptions(
        init=init,
        eta0=eta0,
        shrink=shrink,
        eta_min=eta_min,
        xi=xi,
        eps1=eps1,
        max_inner=max_inner,
        max_sweeps=max_sweeps,
        solver=solver,
        max_solver_calls=max_solver_calls,
        memory_budget=memory_budget,
        backend=backend,
    )
    return run_penalty_sca(sc, opts)


def run_penalty_sca(sc: Scenario, opts: PenaltySCAOptions) -> NetworkSolution:
    """:func:`solve_penalty_sca` with its options as a :class:`PenaltySCAOptions`.

    The route to ``opts.backend`` (the speed bench runs ``"cvxpy"``, the reference,
    and ``"direct"`` side by side). Returns and raises as :func:`solve_penalty_sca`.
    """
    _check_memory(sc, sc.num_slots, opts.memory_budget)  # before the start is searched
    start = time.perf_counter()
    q0 = project_trajectory(sc, initial_trajectory(sc, opts.init))
    t_init = time.perf_counter() - start
    res = penalty_sca(sc, q0, options=opts)
    q = project_trajectory(sc, res.q)  # every step's is repaired already: a no-op check
    info = _info(sc, opts, res, q, t_init)
    try:
        info["initial_rate"] = NetworkSolution.from_trajectory(sc, "init", q0).average_rate
    except InfeasibleError:
        info["initial_rate"] = None
    try:
        sol = NetworkSolution.from_trajectory(
            sc, "penalty-sca", q, info, own_schedule=(res.user, res.target)
        )
    except InfeasibleError as exc:
        if info["initial_rate"] is None:
            raise
        info["fallback"] = (
            f"the final trajectory has no schedule ({exc}); the initial one is returned"
        )
        sol = NetworkSolution.from_trajectory(sc, "penalty-sca", q0, info)
    sol.info["seconds"] = time.perf_counter() - start
    return ensure_valid(sol)


def _info(
    sc: Scenario, opts: PenaltySCAOptions, res: PenaltySCAResult, q, t_init: float
) -> dict[str, Any]:
    """The scheme's ``info`` from Algorithm 1's result (:func:`solve_penalty_sca`)."""
    own = evaluate_schedule(sc, q, res.user, res.target)
    own_feasible = bool(_own_feasible(sc, res.user, res.target, own.user_frame_rates))
    calls = res.solver_calls
    secs = {k: v for k, v in res.solver_seconds.items() if k in calls}
    options = {name: getattr(opts, name) for name in _RECORDED}
    return {
        "init": opts.init if isinstance(opts.init, str) else "array",
        "initial_seconds": t_init,
        "bound_rate": res.bound_rate,
        "own_schedule_feasible": own_feasible,
        "iterations": res.iterations,
        "outer_iterations": res.outer_iterations,
        "converged": res.converged,
        "solver_calls": dict(calls),
        "solver_seconds": secs,
        "seconds_per_call": {k: secs[k] / max(calls[k], 1) for k in calls},
        "inaccurate_statuses": int(res.solver_seconds.get("inaccurate_statuses", 0)),
        "options": options,
        "history": [dict(h) for h in res.history],
        "failures": [dict(f) for f in res.failures],
        "failed_steps": {
            b: sum(f["block"] == b for f in res.failures) for b in ("association", "trajectory")
        },
        "stopped": res.stopped,
        "budget_hit": res.stopped == "max_solver_calls",
        "memory_estimate": memory_estimate(sc, sc.num_slots),
        "fallback": None,
    }


def _own_feasible(sc: Scenario, user, target, frame_rates) -> bool:
    """(J-1) each target once per frame and (J-12c) QoS for the rounded schedule."""
    nl, frames = sc.slots_per_frame, sc.num_frames
    t = np.asarray(target).reshape(frames, nl)
    once = all(np.sum(t == j, axis=1).tolist() == [1] * frames for j in range(sc.num_targets))
    qos = bool(np.all(frame_rates >= sc.min_rate * (1.0 - 1e-9)))
    return once and qos
