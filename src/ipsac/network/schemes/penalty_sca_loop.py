"""Penalty-SCA, the outer loop: Algorithm 1's sweeps, rounding and fallback start.

:func:`penalty_sca` runs the penalty method and block coordinate ascent from a given
trajectory (steps a and b from :mod:`~ipsac.network.schemes.penalty_sca_qp`, step c
from :mod:`~ipsac.network.schemes.penalty_sca_trajectory`), with the fallbacks on a
failed subproblem; :func:`_round` recovers the binary schedule and :func:`_exact_start`
is the start where the initial LP fails. The scheme built on it (initial trajectory,
exact re-scheduling) and every choice are described in
:mod:`ipsac.network.schemes.penalty_sca`; the options and the result are in
:mod:`~ipsac.network.schemes.penalty_sca_options`. Equation numbers (J-n) are the journal's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.core.progress import report
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import schedule
from ipsac.network.schemes.penalty_sca_cvxpy import CvxpyAssociationQP, cvxpy_trajectory_step
from ipsac.network.schemes.penalty_sca_options import (
    PenaltySCAOptions,
    PenaltySCAResult,
    _check_memory,
)
from ipsac.network.schemes.penalty_sca_qp import (
    _ACTIVE,
    _RETRY_ACTIVE,
    AssociationQP,
    _bound_objective,
    _penalty,
    _slack,
    _slot_rates,
    _violation,
)
from ipsac.network.schemes.penalty_sca_trajectory import trajectory_step

__all__ = ["PenaltySCAOptions", "PenaltySCAResult", "penalty_sca"]


# ----------------------------------------------------------------------- Algorithm 1
def _round(alpha, e, frames: int):
    """Binary schedule from the relaxed one: user and target per slot (-1 = none).

    Each target is sensed in the slot of its frame with the largest relaxed
    ``c_j = sum_k e_kj`` (a slot already taken by a larger value passes to the next
    best, so (J-1) and (J-2) hold whenever the frame has room); the user of a slot is
    its largest ``alpha`` if above 1/2, or the user of the sensing ``e`` in a sensing slot.
    """
    k, j, n = e.shape
    nl = n // frames
    sensed = e.sum(axis=0)  # (J, N)
    target = -np.ones(n, dtype=int)
    for frame in range(frames):
        block = sensed[:, frame * nl : (frame + 1) * nl]
        for flat in np.argsort(-block, axis=None, kind="stable"):
            jj, slot = divmod(int(flat), nl)
            if block[jj, slot] <= 0:
                break
            if target[frame * nl + slot] < 0 and jj not in target[frame * nl : (frame + 1) * nl]:
                target[frame * nl + slot] = jj
    user = np.where(alpha.max(axis=0) > 0.5, np.argmax(alpha, axis=0), -1)
    sensing = target >= 0
    cols = np.flatnonzero(sensing)
    user[cols] = np.argmax(e[:, target[cols], cols], axis=0)
    return user.astype(int), target


def _check_some_step_solved(tally: _Tally, opts: PenaltySCAOptions) -> None:
    """Raise :class:`SolverError` if trajectory steps failed and none solved: the
    result would be the initial trajectory, returned as if optimized."""
    failed_steps = [f for f in tally.failures if f["block"] == "trajectory"]
    if failed_steps and not tally.taken:
        raise SolverError(
            f"penalty-sca: no trajectory step solved ({len(failed_steps)} failed; first: "
            f"{failed_steps[0]['status']}); the result would be the initial trajectory: "
            f"try another solver (solver={opts.solver!r})"
        )


def penalty_sca(
    sc: Scenario,
    q0: ArrayLike,
    *,
    frames: int | None = None,
    options: PenaltySCAOptions | None = None,
) -> PenaltySCAResult:
    """Run Algorithm 1 from the trajectory ``q0``.

    Parameters
    ----------
    sc : Scenario
    q0 : array_like, shape (N, 2)
        Initial trajectory [m], ``N = frames * sc.slots_per_frame``; it must meet the
        speed limit (and the endpoints if ``options.endpoints``).
    frames : int, optional
        Number of frames ``L`` to optimize (default ``sc.num_frames``; 1 with
        ``endpoints=False`` is the one-frame problem (J-44) of the low-complexity design).
    options : PenaltySCAOptions, optional

    Returns
    -------
    PenaltySCAResult

    Raises
    ------
    InfeasibleError
        If the initial trajectory admits no schedule at all (a target out of sensing
        range for a whole frame, or the QoS out of reach). A convex subproblem that
        fails is recorded in ``failures`` and passed over (module docstring, "Statuses").
    ParameterError
        If :func:`~ipsac.network.schemes.penalty_sca_options.memory_estimate` exceeds
        ``options.memory_budget``.
    SolverError
        If trajectory steps failed and none solved: the result would be ``q0``.
    """
    opts = options or PenaltySCAOptions()
    frames = sc.num_frames if frames is None else int(frames)
    n = frames * sc.slots_per_frame
    q = np.array(q0, dtype=float)
    if q.shape != (n, 2):
        raise ParameterError(f"q0: got shape {q.shape}; must be ({n}, 2)")
    _check_memory(sc, n, opts.memory_budget)
    qp = _association_qp(sc, frames, opts)
    tally = _Tally()
    rc, rd, feas = _slot_rates(sc, q)
    r_ref = max(float(rc.max()), 1e-9)
    alpha, e = _start(sc, qp, q, frames, opts.endpoints, (rc, rd, feas), r_ref, tally)
    eta_min = float(opts.eta_min) if opts.eta_min is not None else 1e-2 * n / r_ref
    pen = _Penalty(float(opts.eta0) if opts.eta0 is not None else n / r_ref, eta_min)
    history: list[dict[str, float]] = []
    stopped = "max_sweeps"
    assoc_failed_last = False
    for sweep in range(1, opts.max_sweeps + 1):
        if sum(tally.calls.values()) + 2 > opts.max_solver_calls:
            stopped = "max_solver_calls"  # the work budget: no room for a sweep
            break
        inv_eta = 1.0 / pen.eta
        rates = (rc, rd, feas)
        alpha, e, failed = _association(
            qp, rates, alpha, e, inv_eta, r_ref, sweep, assoc_failed_last, tally
        )
        if failed and assoc_failed_last:
            stopped = "association_failed"
            break
        assoc_failed_last = failed
        q = _trajectory(sc, q, alpha, e, frames, opts, sweep, tally)
        rc, rd, feas = _slot_rates(sc, q)
        # (J-27) at the new q: only entries the step treated as zero can be affected.
        e = np.where(feas[None], e, 0.0)
        history.append(_measure(rc, rd, alpha, e, pen.eta, inv_eta))
        h = history[-1]
        report("penalty-sca sweep", sweep=sweep, rate=h["bound_rate"], violation=h["violation"])
        end = pen.update(history[-1], opts)
        if end:
            stopped = end
            break
    _check_some_step_solved(tally, opts)
    user, target = _round(alpha, e, frames)
    tally.secs["inaccurate_statuses"] = float(tally.inaccurate)
    return PenaltySCAResult(
        q=q,
        alpha=alpha,
        e=e,
        user=user,
        target=target,
        bound_rate=float(_bound_objective(rc, rd, alpha, e).sum() / n),
        history=tuple(history),
        iterations=len(history),
        outer_iterations=pen.outer,
        converged=stopped == "binaries",
        solver_calls=tally.calls,
        solver_seconds=tally.secs,
        failures=tuple(tally.failures),
        stopped=stopped,
        trajectory_steps=tally.taken,
    )


class _Penalty:
    """The penalty parameter ``eta`` and the inner / outer loop counts of Algorithm 1."""

    def __init__(self, eta0: float, eta_min: float) -> None:
        self.eta = max(eta0, eta_min)
        self.eta_min = eta_min
        self.outer, self.inner = 1, 0
        self.f_old = -np.inf

    def update(self, entry: dict[str, float], opts: PenaltySCAOptions) -> str:
        """After a sweep: why the iterations end (``"binaries"``, ``"eta_min"``) or ``""``.

        An inner loop ends when F settles (``eps1``) or after ``max_inner`` sweeps; the
        binary test (``xi``) is made only then; else ``eta <- z eta``, floored.
        """
        self.inner += 1
        settled = abs(entry["objective"] - self.f_old) <= opts.eps1
        if entry["violation"] <= opts.xi and (settled or self.inner >= opts.max_inner):
            return "binaries"  # inner loop done, binaries met
        if settled and self.eta <= self.eta_min:
            return "eta_min"  # stalled at the largest penalty
        if settled or self.inner >= opts.max_inner:
            self.eta = max(self.eta * opts.shrink, self.eta_min)  # outer loop: eta <- z eta
            self.outer += 1
            self.inner = 0
            self.f_old = -np.inf
        else:
            self.f_old = entry["objective"]
        return ""


@dataclass
class _Tally:
    """What a run of Algorithm 1 counts: solves and seconds per block, failures, steps taken."""

    calls: dict[str, int] = field(default_factory=lambda: {"association": 0, "trajectory": 0})
    secs: dict[str, float] = field(default_factory=lambda: {"association": 0.0, "trajectory": 0.0})
    inaccurate: int = 0
    failures: list[dict[str, Any]] = field(default_factory=list)
    taken: int = 0


def _start(sc: Scenario, qp, q, frames: int, endpoints: bool, rates, r_ref: float, tally):
    """The first ``(alpha, e)``: the LP relaxation of the bound scheduling on ``q``.

    Lemma 2's rates are below the true ones, so the LP can be infeasible (or fail
    numerically) where the exact scheduling of ``q`` is not: then the latter.
    """
    k, j, n = sc.num_users, sc.num_targets, q.shape[0]
    try:  # no penalty
        alpha, e, dt, ok = qp.solve(*rates, np.zeros((k, n)), np.zeros((k, j, n)), 0.0, r_ref)
        tally.secs["association"] += dt
        tally.inaccurate += not ok
    except (InfeasibleError, SolverError) as exc:
        alpha, e = _exact_start(sc, q, frames, endpoints)
        tally.failures.append(
            {
                "sweep": 0,
                "block": "association",
                "status": _status_of(exc),
                "action": "started from the exact scheduling of the initial trajectory",
            }
        )
    tally.calls["association"] += 1
    return alpha, e


def _association(qp, rates, alpha, e, inv_eta, r_ref, sweep, failed_last: bool, tally):
    """Steps a and b: ``(alpha, e, failed)``; a failed solve keeps ``(alpha, e)``.

    Not the end of the algorithm: the trajectory step keeps the last ``(alpha, e)``
    feasible; a second failure in a row stops it (the caller's test).
    """
    abar, ebar = _slack(alpha), _slack(e)  # step a
    tally.calls["association"] += 1
    try:  # step b
        alpha_b, e_b, dt, ok = qp.solve(*rates, abar, ebar, inv_eta, r_ref)
    except (InfeasibleError, SolverError) as exc:
        tally.failures.append(
            {
                "sweep": sweep,
                "block": "association",
                "status": _status_of(exc),
                "action": "stopped" if failed_last else "kept the last (alpha, e)",
            }
        )
        return alpha, e, True
    tally.secs["association"] += dt
    tally.inaccurate += not ok
    return alpha_b, e_b, False


def _trajectory(sc: Scenario, q, alpha, e, frames: int, opts, sweep: int, tally):
    """Step c: the new trajectory, or ``q`` where the step failed twice or lost ground.

    A failed step is retried once without the entries below ``_RETRY_ACTIVE``; an
    inaccurate step whose minorant does not ascend is not taken.
    """
    route = {"backend": opts.backend}
    q_new, val_new, val_old, dt, ok, status = _trajectory_step(
        sc, q, alpha, e, frames, opts.endpoints, opts.solver, **route
    )
    tally.calls["trajectory"] += 1
    if not np.isfinite(val_new):  # failed: once more without the smallest entries
        tally.secs["trajectory"] += dt
        first = status
        q_new, val_new, val_old, dt, ok, status = _trajectory_step(
            sc, q, alpha, e, frames, opts.endpoints, opts.solver, active=_RETRY_ACTIVE, **route
        )
        tally.calls["trajectory"] += 1
        tally.failures.append(
            {
                "sweep": sweep,
                "block": "trajectory",
                "status": first,
                "action": "retried with entries below 1e-2 dropped"
                + ("" if np.isfinite(val_new) else f" (failed: {status}); step not taken"),
            }
        )
    tally.secs["trajectory"] += dt
    tally.inaccurate += not ok
    if val_new >= val_old - 1e-9:
        tally.taken += 1
        return q_new
    return q


def _measure(rc, rd, alpha, e, eta: float, inv_eta: float) -> dict[str, float]:
    """One ``history`` entry: ``eta``, penalized objective F, bound rate, binary violation."""
    n = rc.shape[1]
    rate = float(_bound_objective(rc, rd, alpha, e).sum() / n)
    abar, ebar = _slack(alpha), _slack(e)
    f_new = rate - 0.5 * inv_eta * (_penalty(alpha, abar) + _penalty(e, ebar))
    viol = max(_violation(alpha, abar), _violation(e, ebar))
    return {"eta": eta, "objective": f_new, "bound_rate": rate, "violation": viol}


def _direct(solver: str, backend: str) -> bool:
    """Whether the blocks go to Clarabel's own API (else through cvxpy)."""
    return backend == "direct" and solver.upper() == "CLARABEL"


def _association_qp(sc: Scenario, frames: int, opts: PenaltySCAOptions) -> AssociationQP:
    """The association QP of ``opts.backend`` and ``opts.solver``."""
    if _direct(opts.solver, opts.backend):
        return AssociationQP(sc, frames, opts.solver)
    return CvxpyAssociationQP(sc, frames, opts.solver)


def _trajectory_step(sc, q0, alpha, e, frames, endpoints, solver, active=_ACTIVE, backend="direct"):
    """Step c by the route of ``backend`` and ``solver``; returns as ``trajectory_step``."""
    if _direct(solver, backend):
        return trajectory_step(sc, q0, alpha, e, frames, endpoints, solver, active)
    return cvxpy_trajectory_step(sc, q0, alpha, e, frames, endpoints, solver, active)


def _status_of(exc: Exception) -> str:
    """The solver status named in a step's error (its message), for ``failures``."""
    return f"{type(exc).__name__}: {exc}"


def _exact_start(sc: Scenario, q: NDArray[np.float64], frames: int, endpoints: bool):
    """Binary ``(alpha, e)`` of the exact scheduling of ``q`` (the fallback start).

    Raises
    ------
    InfeasibleError
        If ``q`` admits no schedule at all: there is no feasible start.
    """
    k, j, n = sc.num_users, sc.num_targets, q.shape[0]
    sub = (
        sc
        if frames == sc.num_frames and endpoints
        else sc.replace(duration=frames * sc.frame_length, start=tuple(q[0]), end=tuple(q[-1]))
    )
    try:
        sched = schedule(sub, q)
    except InfeasibleError as exc:
        raise InfeasibleError(
            f"penalty-sca: the initial trajectory admits no schedule ({exc}); choose another init"
        ) from exc
    user = np.asarray(sched.user, dtype=int)
    target = np.asarray(sched.target, dtype=int)
    user = np.where((user < 0) & (target >= 0), 0, user)  # a sensing slot needs a user (J-24)
    alpha = np.zeros((k, n))
    cols = np.flatnonzero(user >= 0)
    alpha[user[cols], cols] = 1.0
    e = np.zeros((k, j, n))
    cols = np.flatnonzero(target >= 0)
    e[user[cols], target[cols], cols] = 1.0
    return alpha, e
