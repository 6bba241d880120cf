"""Penalty-SCA, step b: the association QP, and the helpers every step of Algorithm 1 shares.

Holds the relaxed slot rates and Lemma 2 bound objective, the penalty terms and the
closed-form slacks (step a), the solver-status check and :class:`_AssociationQP` (the
concave association / sensing-selection QP, rebuilt with constants at every call). The
algorithm and its choices are described in :mod:`ipsac.network.schemes.penalty_sca`.
Equation numbers (J-n) are the journal's (Meng et al., IEEE TWC 2023).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, SolverError
from ipsac.network import model
from ipsac.network.scenario import Scenario

_LN2 = math.log(2.0)
_ACTIVE = 1e-4  # relaxed e (and alpha - sum e) below this carry no term in the SCA step
_RETRY_ACTIVE = 1e-2  # ... in a retry of a failed trajectory step
_SPEED_MARGIN = 1e-6  # relative margin on V_max dt inside the cone program
_TIE = 1e-4


def _slot_rates(sc: Scenario, q: NDArray[np.float64]):
    """``R^C`` (K, N), ``Rb - R^C`` (K, J, N) (0 where infeasible) and the mask (J, N)."""
    rc = model.comm_rate(sc, q).T  # (K, N)
    feas = model.sensing_feasible(sc, q).T  # (J, N)
    rb = np.transpose(model.isac_rate_bound(sc, q), (1, 2, 0))  # (K, J, N)
    rd = np.where(feas[None], np.nan_to_num(rb) - rc[:, None, :], 0.0)
    return rc, rd, feas


def _bound_objective(rc, rd, alpha, e) -> NDArray[np.float64]:
    """Per-user per-slot rate ``alpha R^C + sum_j e (Rb - R^C)``, shape (K, N)."""
    return alpha * rc + np.sum(e * rd, axis=1)


def _violation(x: NDArray[np.float64], xbar: NDArray[np.float64]) -> float:
    return float(max(np.max(np.abs(x * (1.0 - xbar))), np.max(np.abs(x - xbar))))


def _penalty(x: NDArray[np.float64], xbar: NDArray[np.float64]) -> float:
    return float(np.sum((x * (1.0 - xbar)) ** 2 + (x - xbar) ** 2))


def _slack(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Maximizer of F over the slack copies: ``xbar = (x + x^2) / (1 + x^2)`` (step a)."""
    return (x + x * x) / (1.0 + x * x)


def _check_status(prob, block: str) -> bool:
    """True if optimal, False if optimal_inaccurate; raise otherwise."""
    import cvxpy as cp

    if prob.status == cp.OPTIMAL:
        return True
    if prob.status == cp.OPTIMAL_INACCURATE:
        return False
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError(f"penalty-sca: the {block} step is infeasible (status {prob.status})")
    raise SolverError(f"penalty-sca: the {block} step ended with status {prob.status!r}")


# ------------------------------------------------------------------ association QP
class _AssociationQP:
    """Step b: ``max lin . x - ||w o x||^2`` over the relaxed scheduling polytope.

    Rebuilt with constants at every call. With cvxpy parameters (DPP) every
    elementwise product of a parameter and a variable of ``P`` entries is stored as a
    stacked sparse tensor with ``P^2`` rows, so its memory grows with ``(K J N)^2``
    (50 GiB at K = J = 8, N = 1280); with constants the program is linear in
    ``K J N`` and costs about as much to build as to solve.
    """

    def __init__(self, sc: Scenario, frames: int, solver: str) -> None:
        import scipy.sparse as sp

        k, j, nl = sc.num_users, sc.num_targets, sc.slots_per_frame
        n = frames * nl
        self.shape = (k, j, n)
        self.frames = frames
        self.min_rate = sc.min_rate
        # A fixed perturbation of relative size _TIE breaks ties between equal slots:
        # an interior-point solver returns the centre of a tied optimal face (a
        # target's sensing spread evenly over identical slots), which the penalty
        # cannot resolve (a saddle of the penalized objective).
        self.tie = _TIE * np.random.default_rng(20230101).random((k + k * j, n))
        self.solver = solver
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

    def solve(self, rc, rd, feas, abar, ebar, inv_eta: float, r_ref: float):
        """Return ``(alpha (K, N), e (K, J, N), seconds, accurate)``.

        The objective is F (rate and penalty) divided by ``R_ref / N + 1/eta`` so that its
        coefficients stay of order one however small ``eta`` gets.
        """
        import cvxpy as cp

        k, j, n = self.shape
        rdf = rd.reshape(k * j, n)
        scale = 1.0 / (r_ref / n + inv_eta)
        qos = self.shape[2] // self.frames * self.min_rate / r_ref
        # F = (1/N) rate - (1/(2 eta)) [x^2 ((1 - xbar)^2 + 1) - 2 x xbar + xbar^2]
        tie = self.tie * r_ref / n
        lin_a = scale * (rc / n + inv_eta * abar + tie[:k])
        lin_e = scale * (rdf / n + inv_eta * ebar.reshape(k * j, n) + tie[k:])
        w_a = np.sqrt(0.5 * scale * inv_eta * ((1.0 - abar) ** 2 + 1.0))
        w_e = np.sqrt(0.5 * scale * inv_eta * ((1.0 - ebar.reshape(k * j, n)) ** 2 + 1.0))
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
        accurate = _check_status(problem, "association")
        alpha = np.clip(a_var.value, 0.0, 1.0)
        e = np.clip(e_var.value, 0.0, 1.0).reshape(k, j, n)
        e = np.where(feas[None], e, 0.0)  # (J-27) exactly, not to the solver's tolerance
        return alpha, e, seconds, accurate
