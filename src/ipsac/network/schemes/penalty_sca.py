"""The journal's Algorithm 1 as corrected: penalty method + block coordinate ascent + SCA.

Meng et al., IEEE TWC 2023, Section III, with the 2025 correction; the model is
described in ``docs/network.md``, the decisions this module takes are listed below.
Equation numbers (J-n) are the journal's.

The problem (J-12) with every ISAC rate replaced by Lemma 2's lower bound (J-21)
``Rb_kj = log2(1 + gamma0 (M P_max - d_j^a Gamma_j) / d_k^2)`` is written with
``e_kj[n] = alpha_k[n] c_j[n]``: the rate of user k in slot n is
``alpha_k R^C_k + sum_j e_kj (Rb_kj - R^C_k)``. The binaries are relaxed to
``[0, 1]`` and penalized with slack copies ``xbar``::

    F = (1/N) sum_n sum_k rate_k[n] - (1/(2 eta)) sum_x (x (1 - xbar))^2 + (x - xbar)^2

over ``x`` in ``{alpha, e}`` (the corrected (J-31): no extra ``alpha`` factor). Block
coordinate ascent on ``F``:

a. slacks in closed form, ``xbar = (x + x^2) / (1 + x^2)`` (the maximizer of F in xbar);
b. association and sensing selection ``(alpha, e)``: a concave QP (assembled in numpy
   at every call and solved by Clarabel's own API; cvxpy is the reference);
c. trajectory: one SCA step. With ``z_c >= ||q - u_k||^2 + H^2`` and
   ``z_r >= ||q - v_j||^2 + H^2``, ``R^C_k = log2(1 + gamma0 M P_max / z_c)`` (convex in
   ``z_c``) is replaced by its tangent, and the bound by the correction's
   ``log2(u_kj) - log2(z_c)`` with ``u_kj <= z_c + gamma0 (M P_max - Gamma_j z_r^(a/2))``
   and ``log2(z_c)`` (concave) replaced by its tangent. The per-user per-frame QoS
   (J-12c) is kept in this step, written with the same minorant.

The outer loop shrinks ``eta <- z eta`` until every ``|x (1 - xbar)|`` and ``|x - xbar|``
is at most ``xi``; then ``c`` is recovered from ``e``, the precoders from Proposition 1,
and the rate is evaluated with the true Proposition 1 rates. The trajectory is what
the algorithm delivers: :func:`solve_penalty_sca` re-optimizes the scheduling for it
exactly (:meth:`NetworkSolution.from_trajectory`) and records the algorithm's own
rounded schedule and its true rate in ``info``.

Choices the paper leaves open (defaults in :class:`PenaltySCAOptions`)
-----------------------------------------------------------------------
- **Initial trajectory**: the fly-hover-fly benchmark's (``init``; also
  ``"straight-flight"``, ``"low-complexity"`` or an array). FHF's is feasible whenever
  FHF is, which SF's often is not. Where FHF is infeasible (no position senses every
  target: a large ``Gamma``, which a long frame can still meet by flying between the
  targets) the start is :func:`tour_trajectory` (over the targets in turn), else SF's,
  whichever has an exact schedule. The first ``(alpha, e)`` is the LP relaxation of the
  bound scheduling on it (``1/eta = 0``).
- **eta0, z, eta_min**: ``eta0 = 1e6`` (the public MATLAB reproduction's), so that the
  first inner loop optimizes the relaxed problem with a negligible penalty and the
  penalty then rises by ``1/z``; chosen by the scan of ``bench/network/bench_network_sca.py
  --scan`` (eta0 from ``N / R_ref`` to 1e6, ``z`` 0.3 and 0.5, two starts, over the
  defaults, two figure points and a random placement; ``docs/network.md``), where it
  was best or within 0.08 of the best on each of the four. ``eta0=None`` gives the
  former ``N / R_ref`` (``R_ref`` the largest communication rate on the initial
  trajectory: first penalty weight half the rate weight of a slot), 0.34 lower on
  the defaults. ``z = 0.3`` (0.5 gave the same rates with more sweeps); ``eta``
  stops shrinking at ``eta_min = 1e-2 N / R_ref`` (a penalty a hundred times the
  rate, which then no longer steers the association).
- **Inner loop**: at most ``max_inner = 10`` sweeps per ``eta``, fewer when ``F`` changes by
  less than ``eps1 = 1e-3`` bit/s/Hz between sweeps; the binary test of the outer loop
  is made only when an inner loop ends (binaries can be met by the start already,
  e.g. K = J = 1 from FHF, while the trajectory has not moved). Most of the trajectory's gain is
  made at the first, mildest penalty: on the defaults ``max_inner = 3`` ends 0.73
  bit/s/Hz lower (10.36 against 11.10, with the former eta0 = N / R_ref). **Outer loop**: until every
  ``|x (1 - xbar)|``, ``|x - xbar|`` is at most ``xi = 1e-3``, or ``F`` settles at
  ``eta_min`` (``converged`` False), or ``max_sweeps = 80``. On the defaults the
  binaries do *not* all converge: a target's sensing spread over a few slots is a
  local minimum of the penalty (``x^2 (1-x)^2 / (1+x^2)``, its minimum over ``xbar``,
  is convex near 0, so spreading is penalized less than moving through 1/2).
  The trajectory it leaves is still what the scheme reports, scheduled exactly.
- **Rounding** (``c`` from ``e``): per frame, each target goes to the slot with its
  largest ``sum_k e_kj`` not already taken, the slot's user to its largest ``e``; other
  slots to the largest ``alpha`` above 1/2. ``info["own_schedule_feasible"]`` says
  whether this meets (J-1) and (J-12c).
- **J-24 tightened** to ``alpha_k >= sum_j e_kj`` (equal for binaries, where at most
  one ``e`` per slot is 1): it keeps the coefficient of ``R^C_k`` in the trajectory step
  nonnegative, which the SCA minorant needs. (J-26) is then implied and dropped.
- **Trajectory step**: entries of ``e`` (and of ``alpha - sum_j e``) below ``1e-4`` carry no
  term. This matters: any ``e_kj[n] > 0`` imposes (J-27), sensing feasibility at
  ``q[n]``, whatever its size, and an interior-point QP leaves ~1e-6 on every slot
  where sensing is feasible; with a threshold of 1e-6 the step pinned FHF's hover
  slots inside the sensing disc (K = J = 1 on the defaults: 10.30 instead of 12.27)
  or failed in Clarabel. A failed step is retried once with ``1e-2``; each QoS row may not fall below ``R_th`` or below its current value if that is
  lower (the current point stays feasible); rows are scaled per slot (Clarabel fails
  on the unscaled rows); ``||q[n] - q[n-1]|| <= V_max dt (1 - 1e-6)``; a step whose
  minorant does not ascend (an inaccurate solve) is not taken. The solver meets the
  cone and the endpoints to its tolerance only (pinning the endpoints afterwards left
  first and last moves up to 9e-5 m too long), so every step's trajectory is repaired
  by :func:`ipsac.network.trajectory.project_trajectory`, and the scheme returns only
  a solution :func:`~ipsac.network.validate.validate_network` accepts (else
  ``SolverError``).
- **Association step**: the objective is divided by ``R_ref / N + 1/eta`` (its
  coefficients stay of order one); a fixed perturbation of relative size ``1e-4``
  breaks ties between identical slots (hovering), where an interior-point solver
  would return the centre of the tied face, a fractional point the penalty cannot
  leave; entries of ``e`` where sensing is infeasible are set to exactly 0.
- **Normalization**: lengths in units of ``H`` and ``u`` in units of ``gamma0 M P_max``.
- **Both convex steps are rebuilt at every call** (with constants) instead of with DPP
  parameters: cvxpy's DPP canonicalization is quadratic in the problem's size. For
  the trajectory step it took about 90 s at the default ``N = 320`` against 0.05 s
  to rebuild; for the association QP every product of a parameter and a variable of
  ``P = K J N`` entries is stored with ``P^2`` rows (8 (K J N)^2 bytes: 210 MB on
  the defaults, 50 GiB at K = J = 8, N = 1280), against a program linear in size.
- **Budgets**: ``memory_budget`` (2 GB, as the letter's) is checked against
  :func:`~ipsac.network.schemes.penalty_sca_loop.memory_estimate`
  (``4096 K N (J + 1)`` bytes, measured 3.3-3.5 KB per entry) before any work, a
  ``ParameterError`` naming what to change if over; ``max_solver_calls`` (400, above
  the 1 + 3 ``max_sweeps`` a run can make, so it binds only when asked for) counts
  every convex solve, and ``info["stopped"] == "max_solver_calls"``,
  ``info["budget_hit"]`` say it ended the run.
- **Statuses**: ``optimal`` is accepted; ``optimal_inaccurate`` is accepted and counted
  (``info["inaccurate_statuses"]``). A failed convex subproblem is recovered
  where a fallback exists (below), else raised; each one is recorded in
  ``info["failures"]`` (sweep, block, status, action) and counted in
  ``info["failed_steps"]``:

  * the initial LP, infeasible or failed (Lemma 2's rates are lower than the true
    ones, so the QoS can be out of its reach where the exact scheduling meets it):
    the start is the exact scheduling of the initial trajectory, binary;
  * an association step, infeasible or failed: the last ``(alpha, e)`` are kept and
    the sweep goes on with the trajectory step; a second failure in a row ends the
    iterations (``info["stopped"] == "association_failed"``);
  * a trajectory step that fails or reports infeasibility (numerically: its current
    point is feasible): retried once (above), else not taken; if no trajectory step
    of the run solved, ``SolverError`` (the result would be the start, unsolved);
  * an unknown or uninstalled ``solver`` is a ``ParameterError`` before any work;
  * if the final trajectory has no exact schedule (possible only after a fallback
    start), the initial trajectory is returned (``info["fallback"]``).

  An initial trajectory with no schedule at all raises ``InfeasibleError``.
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
from ipsac.network.schemes.penalty_sca_loop import (
    _INITS,
    PenaltySCAOptions,
    PenaltySCAResult,
    _check_memory,
    memory_estimate,
    penalty_sca,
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
) -> NetworkSolution:
    """Scheme ``"penalty-sca"``: the journal's Algorithm 1 as corrected (module docstring).

    Parameters
    ----------
    sc : Scenario
    init, eta0, shrink, eta_min, xi, eps1, max_inner, max_sweeps, solver, max_solver_calls, memory_budget
        See :class:`PenaltySCAOptions`.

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
