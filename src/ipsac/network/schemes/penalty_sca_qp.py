"""Penalty-SCA, step b: the association QP, and the helpers every step of Algorithm 1 shares.

Holds the relaxed slot rates and Lemma 2 bound objective, the penalty terms and the
closed-form slacks (step a), the solver-status checks and :class:`AssociationQP` (the
concave association / sensing-selection QP, assembled in numpy and passed to
Clarabel's own API at every call). Its cvxpy formulation, the reference, is
:class:`~ipsac.network.schemes.penalty_sca_cvxpy.CvxpyAssociationQP`. The algorithm
and its choices are described in :mod:`ipsac.network.schemes.penalty_sca`.
Equation numbers (J-n) are the journal's (Meng et al., IEEE TWC 2023).
"""

from __future__ import annotations

import math
import time

import clarabel
import numpy as np
import scipy.sparse as sp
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


#: Clarabel's statuses by the names cvxpy gives them (its ``clarabel_conif`` map), so that
#: both routes report a failed step alike.
CLARABEL_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit",
    "MaxTime": "user_limit",
}


def clarabel_status(solution) -> str:
    """The cvxpy name of a Clarabel solution's status (``"solver_error"`` if unlisted)."""
    return CLARABEL_STATUS.get(str(solution.status), "solver_error")


def _check_status(status: str, block: str) -> bool:
    """True if ``status`` (a cvxpy status name) is optimal, False if optimal_inaccurate.

    Raises
    ------
    InfeasibleError
        ``infeasible`` or ``infeasible_inaccurate``.
    SolverError
        Any other status.
    """
    if status == "optimal":
        return True
    if status == "optimal_inaccurate":
        return False
    if status in ("infeasible", "infeasible_inaccurate"):
        raise InfeasibleError(f"penalty-sca: the {block} step is infeasible (status {status})")
    raise SolverError(f"penalty-sca: the {block} step ended with status {status!r}")


def clarabel_solve(P, c, A, b, cones):
    """Solve ``min x'Px/2 + c'x`` s.t. ``b - A x`` in ``cones`` with Clarabel's defaults.

    The settings are cvxpy's for Clarabel (the library's defaults, quiet), so both
    routes stop on the same tolerances.

    Raises
    ------
    SolverError
        If Clarabel raises (bad data or an internal failure).
    """
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    try:
        return clarabel.DefaultSolver(P, c, A, b, cones, settings).solve()
    except Exception as exc:  # Clarabel raises ValueError, TypeError, RuntimeError...
        raise SolverError(f"penalty-sca: Clarabel failed: {exc}") from exc


# ------------------------------------------------------------------ association QP
def association_terms(tie, rc, rd, abar, ebar, inv_eta: float, r_ref: float):
    """Objective terms of step b: ``(lin_a, lin_e, w_a, w_e)``, each (K, N) or (K J, N).

    The QP maximizes ``lin . x - ||w o x||^2``: F (rate and penalty) divided by
    ``R_ref / N + 1/eta`` so that its coefficients stay of order one however small
    ``eta`` gets; ``tie`` (K + K J, N) is the fixed tie-breaking perturbation.
    """
    k, n = rc.shape
    rdf = rd.reshape(-1, n)
    eb = ebar.reshape(-1, n)
    scale = 1.0 / (r_ref / n + inv_eta)
    # F = (1/N) rate - (1/(2 eta)) [x^2 ((1 - xbar)^2 + 1) - 2 x xbar + xbar^2]
    t = tie * r_ref / n
    lin_a = scale * (rc / n + inv_eta * abar + t[:k])
    lin_e = scale * (rdf / n + inv_eta * eb + t[k:])
    w_a = np.sqrt(0.5 * scale * inv_eta * ((1.0 - abar) ** 2 + 1.0))
    w_e = np.sqrt(0.5 * scale * inv_eta * ((1.0 - eb) ** 2 + 1.0))
    return lin_a, lin_e, w_a, w_e


def tie_perturbation(k: int, j: int, n: int) -> NDArray[np.float64]:
    """The fixed perturbation of relative size ``_TIE`` that breaks ties, shape (K + K J, N).

    An interior-point solver returns the centre of a tied optimal face (a target's
    sensing spread evenly over identical slots), which the penalty cannot resolve (a
    saddle of the penalized objective).
    """
    return _TIE * np.random.default_rng(20230101).random((k + k * j, n))


class AssociationQP:
    """Step b: ``max lin . x - ||w o x||^2`` over the relaxed scheduling polytope.

    Assembled as sparse ``P, c, A, b`` in numpy and solved by Clarabel's own API, with
    no modelling layer. Variables are ``alpha`` (K N) and the entries of ``e`` where
    sensing is feasible (the others are 0 by (J-27)); the constraints are those of
    :class:`~ipsac.network.schemes.penalty_sca_cvxpy.CvxpyAssociationQP`, in its
    order. (Its rows ``c_j <= 1`` where sensing is feasible are implied by (J-7) and
    (J-24), but they shape the interior-point path, and the penalty method's end point
    with it.)
    """

    def __init__(self, sc: Scenario, frames: int, solver: str = "CLARABEL") -> None:
        k, j, nl = sc.num_users, sc.num_targets, sc.slots_per_frame
        n = frames * nl
        self.shape = (k, j, n)
        self.frames = frames
        self.min_rate = sc.min_rate
        self.tie = tie_perturbation(k, j, n)
        self.solver = solver

    def _program(self, rc, rdf, feas, lin_a, lin_e, w_a, w_e, qos):
        """``(P, c, A, b, cones, kept)``: Clarabel's data; ``kept`` indexes ``e.ravel()``."""
        k, j, n = self.shape
        frames, nl = self.frames, n // self.frames
        na = k * n
        kept = np.flatnonzero(np.broadcast_to(feas[None], (k, j, n)).reshape(-1))
        ek, ej, en = np.unravel_index(kept, (k, j, n))
        nv = na + kept.size
        ak, an = np.divmod(np.arange(na), n)
        col_a, col_e = np.arange(na), na + np.arange(kept.size)
        ones_e = np.ones(kept.size)
        nz = j * frames  # (J-25): each target once per frame
        blocks = [  # (row, column, value) of A; b - A x >= 0 after the zero rows
            (ej * frames + en // nl, col_e, ones_e),
            (nz + an, col_a, np.ones(na)),  # (J-7)
            (nz + n + ak * n + an, col_a, -np.ones(na)),  # (J-24), tightened
            (nz + n + ek * n + en, col_e, ones_e),
            (nz + n + na + ej * n + en, col_e, ones_e),  # (J-27) for the current q
        ]
        b = [np.ones(nz), np.ones(n), np.zeros(na), feas.reshape(-1).astype(float)]
        rows = nz + n + na + j * n
        if self.min_rate > 0:  # (J-12c), rates / R_ref
            blocks.append((rows + ak * frames + an // nl, col_a, -rc.reshape(-1)))
            blocks.append((rows + ek * frames + en // nl, col_e, -rdf.reshape(-1)[kept]))
            b.append(np.full(k * frames, -qos))
            rows += k * frames
        blocks.append((rows + np.arange(nv), np.arange(nv), -np.ones(nv)))  # x >= 0
        b.append(np.zeros(nv))
        rows += nv
        r, col, val = (np.concatenate(parts) for parts in zip(*blocks))
        A = sp.csc_matrix((val, (r, col)), shape=(rows, nv))
        w2 = np.concatenate([w_a.reshape(-1) ** 2, (w_e.reshape(-1) ** 2)[kept]])
        P = sp.diags(2.0 * w2, format="csc")
        c = -np.concatenate([lin_a.reshape(-1), lin_e.reshape(-1)[kept]])
        cones = [clarabel.ZeroConeT(nz), clarabel.NonnegativeConeT(rows - nz)]
        return P, c, A, np.concatenate(b), cones, kept

    def solve(self, rc, rd, feas, abar, ebar, inv_eta: float, r_ref: float):
        """Return ``(alpha (K, N), e (K, J, N), seconds, accurate)``.

        ``rc`` (K, N), ``rd`` (K, J, N), ``feas`` (J, N) are the slot rates and the
        sensing mask (:func:`_slot_rates`), ``abar``, ``ebar`` the slacks. Solved by
        :meth:`_solve`, which the cvxpy route overrides (one ``solve`` for both).

        Raises
        ------
        InfeasibleError, SolverError
            The QP is infeasible, or the solver did not solve it.
        """
        return self._solve(rc, rd, feas, abar, ebar, inv_eta, r_ref)

    def _solve(self, rc, rd, feas, abar, ebar, inv_eta: float, r_ref: float):
        k, j, n = self.shape
        t0 = time.perf_counter()
        lin_a, lin_e, w_a, w_e = association_terms(self.tie, rc, rd, abar, ebar, inv_eta, r_ref)
        qos = n // self.frames * self.min_rate / r_ref
        P, c, A, b, cones, kept = self._program(
            rc / r_ref, rd.reshape(k * j, n) / r_ref, feas, lin_a, lin_e, w_a, w_e, qos
        )
        solution = clarabel_solve(P, c, A, b, cones)
        seconds = time.perf_counter() - t0
        accurate = _check_status(clarabel_status(solution), "association")
        x = np.asarray(solution.x)
        alpha = np.clip(x[: k * n], 0.0, 1.0).reshape(k, n)
        e = np.zeros(k * j * n)
        e[kept] = np.clip(x[k * n :], 0.0, 1.0)
        return alpha, e.reshape(k, j, n), seconds, accurate
