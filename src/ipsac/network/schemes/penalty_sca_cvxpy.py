"""Penalty-SCA's two convex steps written in cvxpy: the reference of the direct route.

:class:`CvxpyAssociationQP` (step b) and :func:`cvxpy_trajectory_step` (step c) state
the programs that :class:`~ipsac.network.schemes.penalty_sca_qp.AssociationQP` and
:func:`~ipsac.network.schemes.penalty_sca_trajectory.trajectory_step` pass to
Clarabel directly. They run when ``PenaltySCAOptions(backend="cvxpy")`` is asked for
(the speed bench and the tests that compare both routes) or a solver other than
Clarabel is chosen. Both are rebuilt with constants at every call: with cvxpy
parameters (DPP) every elementwise product of a parameter and a variable of ``P``
entries is stored as a stacked sparse tensor with ``P^2`` rows (50 GiB at K = J = 8,
N = 1280). Equation numbers (J-n) are the journal's (Meng et al., IEEE TWC 2023).
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, SolverError
from ipsac.network.scenario import Scenario
from ipsac.network.schemes.penalty_sca_qp import (
    _ACTIVE,
    _SPEED_MARGIN,
    AssociationQP,
    _check_status,
    association_terms,
)
from ipsac.network.schemes.penalty_sca_trajectory import step_terms
from ipsac.network.trajectory import project_trajectory

__all__ = ["CvxpyAssociationQP", "cvxpy_trajectory_step"]


class CvxpyAssociationQP(AssociationQP):
    """Step b in cvxpy: ``max lin . x - ||w o x||^2`` over the relaxed scheduling polytope."""

    def __init__(self, sc: Scenario, frames: int, solver: str = "CLARABEL") -> None:
        super().__init__(sc, frames, solver)
        k, j, nl = sc.num_users, sc.num_targets, sc.slots_per_frame
        self.sum_j = sp.csr_array(np.kron(np.eye(k), np.ones((1, j))))  # (K, KJ)
        self.sum_k = sp.csr_array(np.kron(np.ones((1, k)), np.eye(j)))  # (J, KJ)
        self.per_frame = sp.csr_array(np.kron(np.eye(frames), np.ones((nl, 1))))  # (N, L)

    def _problem(self, rc, rdf, mask, lin_a, lin_e, w_a, w_e, qos):
        import cvxpy as cp

        k, j, n = self.shape
        a = cp.Variable((k, n), nonneg=True)
        e = cp.Variable((k * j, n), nonneg=True)  # row k J + j
        sensed = self.sum_k @ e  # (J, N): c_j[n]
        cons = [
            cp.sum(a, axis=0) <= 1,  # (J-7)
            a >= self.sum_j @ e,  # (J-24), tightened: alpha_k >= sum_j e_kj
            sensed @ self.per_frame == 1,  # (J-25): each target once per frame
            sensed <= mask,  # (J-27) for the current q
        ]
        if self.min_rate > 0:
            rate = cp.multiply(rc, a) + self.sum_j @ cp.multiply(rdf, e)
            cons.append(rate @ self.per_frame >= qos)  # (J-12c), rates / R_ref
        obj = (
            cp.sum(cp.multiply(lin_a, a))
            + cp.sum(cp.multiply(lin_e, e))
            - cp.sum_squares(cp.multiply(w_a, a))
            - cp.sum_squares(cp.multiply(w_e, e))
        )
        return cp.Problem(cp.Maximize(obj), cons), a, e

    def _solve(self, rc, rd, feas, abar, ebar, inv_eta: float, r_ref: float):
        """``AssociationQP.solve`` by cvxpy with ``self.solver``."""
        import cvxpy as cp

        k, j, n = self.shape
        rdf = rd.reshape(k * j, n)
        qos = self.shape[2] // self.frames * self.min_rate / r_ref
        lin_a, lin_e, w_a, w_e = association_terms(self.tie, rc, rd, abar, ebar, inv_eta, r_ref)
        t0 = time.perf_counter()
        problem, a_var, e_var = self._problem(
            rc / r_ref, rdf / r_ref, feas.astype(float), lin_a, lin_e, w_a, w_e, qos
        )
        try:
            with warnings.catch_warnings():  # "may be inaccurate": counted by the caller
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=self.solver)
        except cp.error.SolverError as exc:
            raise SolverError(
                f"penalty-sca: the association step failed ({self.solver}): {exc}"
            ) from exc
        seconds = time.perf_counter() - t0
        accurate = _check_status(str(problem.status), "association")
        alpha = np.clip(a_var.value, 0.0, 1.0)
        e = np.clip(e_var.value, 0.0, 1.0).reshape(k, j, n)
        e = np.where(feas[None], e, 0.0)  # (J-27) exactly, not to the solver's tolerance
        return alpha, e, seconds, accurate


def _distance_cone(diff, z):
    """``z >= ||diff||^2 + 1`` row-wise, as one 4-D second-order cone per row.

    ``||d||^2 <= w`` with ``w = z - 1`` is ``||(2 d, w - 1)|| <= w + 1``.
    """
    import cvxpy as cp

    w = z - 1.0
    stacked = cp.hstack([2.0 * diff, cp.reshape(w - 1.0, (diff.shape[0], 1), order="C")])
    return cp.SOC(w + 1.0, stacked, axis=1)


def _log_terms(t, q, zc, cons: list, a_exp: float):
    """The ``u`` variables of step c, their constraints (appended to ``cons``) and ``log u``."""
    import cvxpy as cp

    n_s, n_r = t.ps_k.size, t.pr_j.size
    un_var = cp.Variable(n_s)
    rhs = 1.0 + (zc[t.idx_c[t.ps_k, t.ps_n]] / t.cn if t.pc_k.size else 0.0)
    if n_r:
        zr = cp.Variable(n_r)
        cons.append(_distance_cone(q[t.pr_n] - t.vn[t.pr_j], zr))
        cons.append(zr <= t.bn[t.pr_j] ** (-2.0 / a_exp))  # (J-27)
        which = np.flatnonzero(t.idx_r[t.ps_j, t.ps_n] >= 0)
        zr_s = zr[t.idx_r[t.ps_j[which], t.ps_n[which]]]
        if a_exp >= 2.0:
            power = zr_s if a_exp == 2.0 else cp.power(zr_s, 0.5 * a_exp)
        else:  # z^(a/2) concave: its tangent is a conservative (inner) replacement
            z0 = t.zr0[t.ps_j[which], t.ps_n[which]]
            slope = 0.5 * a_exp * z0 ** (0.5 * a_exp - 1.0)
            power = z0 ** (0.5 * a_exp) + cp.multiply(slope, zr_s - z0)  # elementwise
        sel = sp.csr_array(
            (np.ones(which.size), (which, np.arange(which.size))), shape=(n_s, which.size)
        )
        cons.append(un_var <= rhs - sel @ cp.multiply(t.bn[t.ps_j[which]], power))
    else:
        cons.append(un_var <= rhs)
    return cp.log(un_var)


def _objective_terms(t, q, cons: list, k_users: int):
    """Step c's objective terms and QoS rows (per user and frame); constraints to ``cons``."""
    import cvxpy as cp

    frames, nl = t.frames, t.nl
    n_c, n_s = t.pc_k.size, t.ps_k.size
    terms: list[Any] = []
    qos_rows: list[Any] = []
    zc = None
    if n_c:
        zc = cp.Variable(n_c)
        g = t.gcoef[t.pc_k, t.pc_n]
        cons.append(_distance_cone(q[t.pc_n] - t.un[t.pc_k], zc))
        terms.append(g @ zc)
        rows = sp.csr_array(
            (g, (t.pc_k * frames + t.pc_n // nl, np.arange(n_c))), shape=(k_users * frames, n_c)
        )
        qos_rows.append(rows @ (zc - t.zc0[t.pc_k, t.pc_n]))
    if n_s:
        logs = _log_terms(t, q, zc, cons, t.a_exp)
        terms.append(t.weights @ logs)
        rows = sp.csr_array(
            (t.weights, (t.ps_k * frames + t.ps_n // nl, np.arange(n_s))),
            shape=(k_users * frames, n_s),
        )
        qos_rows.append(rows @ (logs - t.log_u0))
    return terms, qos_rows


def cvxpy_trajectory_step(
    sc: Scenario,
    q0: NDArray[np.float64],
    alpha,
    e,
    frames: int,
    endpoints: bool,
    solver: str,
    active: float = _ACTIVE,
):
    """Step c in cvxpy with ``solver``; returns as ``penalty_sca_trajectory.trajectory_step``."""
    import cvxpy as cp

    t0 = time.perf_counter()
    t = step_terms(sc, q0, alpha, e, frames, active)
    n, nl, h = t.n, t.nl, sc.altitude
    k_users = e.shape[0]
    q = cp.Variable((n, 2))
    cons: list[Any] = []
    if n > 1:
        cons.append(cp.norm(q[1:] - q[:-1], 2, axis=1) <= sc.step / h * (1.0 - _SPEED_MARGIN))
    if endpoints:
        cons += [q[0] == sc.start_xy / h, q[n - 1] == sc.end_xy / h]
    terms, qos_rows = _objective_terms(t, q, cons, k_users)
    if sc.min_rate > 0 and qos_rows:
        # centered at q0: the change of each user's frame sum may not push it below
        # R_th (or below its current value where that is already lower)
        need = np.minimum(nl * sc.min_rate - t.value_kl0, 0.0)
        cons.append(sum(qos_rows) / nl >= need / nl)  # per-slot scale: Clarabel needs it
    if not terms:
        return q0.copy(), 0.0, 0.0, time.perf_counter() - t0, True, "empty"
    prob = cp.Problem(cp.Maximize(sum(terms)), cons)
    value_old = float(t.value_kl0.sum()) / n
    try:
        with warnings.catch_warnings():  # "may be inaccurate": counted by the caller
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
        accurate = _check_status(str(prob.status), "trajectory")
    except (cp.error.SolverError, InfeasibleError, SolverError) as exc:
        # The current point is feasible by construction, so a failed or "infeasible"
        # solve is numerical: the step is not taken (the caller counts it).
        status = prob.status or f"{type(exc).__name__}: {exc}"
        return q0.copy(), -np.inf, value_old, time.perf_counter() - t0, False, str(status)
    if q.value is None or prob.value is None or not np.all(np.isfinite(q.value)):
        seconds = time.perf_counter() - t0
        return q0.copy(), -np.inf, value_old, seconds, False, f"{prob.status} (no value)"
    # the solver meets the speed cone and the endpoints to its tolerance only: repair both
    q_new = project_trajectory(sc, np.asarray(q.value) * h, endpoints=endpoints)
    value_new = (float(prob.value) + float(t.const.sum())) / n
    return q_new, value_new, value_old, time.perf_counter() - t0, accurate, str(prob.status)
