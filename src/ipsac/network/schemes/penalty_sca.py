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
b. association and sensing selection ``(alpha, e)``: a concave QP (cvxpy, built once
   with DPP parameters, re-solved);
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
  FHF is, which SF's often is not. The first ``(alpha, e)`` is the LP relaxation of the
  bound scheduling on it (``1/eta = 0``).
- **eta0, z, eta_min**: ``eta0 = N / R_ref`` with ``R_ref`` the largest communication
  rate on the initial trajectory, so that the first penalty weight ``1/(2 eta0)`` is
  ``R_ref / (2N)``, half the rate weight of a slot, whatever ``N`` is; ``z = 0.3``;
  ``eta`` stops shrinking at ``eta_min = 1e-2 N / R_ref`` (a penalty a hundred times
  the rate, which then no longer steers the association).
- **Inner loop**: at most ``max_inner = 10`` sweeps per ``eta``, fewer when ``F`` changes by
  less than ``eps1 = 1e-3`` bit/s/Hz between sweeps; the binary test of the outer loop
  is made only when an inner loop ends (binaries can be met by the start already,
  e.g. K = J = 1 from FHF, while the trajectory has not moved). Most of the trajectory's gain is
  made at the first, mildest penalty: on the defaults ``max_inner = 3`` ends 0.73
  bit/s/Hz lower (10.36 against 11.10). **Outer loop**: until every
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
  minorant does not ascend (an inaccurate solve) is not taken.
- **Association step**: the objective is divided by ``R_ref / N + 1/eta`` (its
  coefficients stay of order one); a fixed perturbation of relative size ``1e-4``
  breaks ties between identical slots (hovering), where an interior-point solver
  would return the centre of the tied face, a fractional point the penalty cannot
  leave; entries of ``e`` where sensing is infeasible are set to exactly 0.
- **Normalization**: lengths in units of ``H`` and ``u`` in units of ``gamma0 M P_max``.
- **The trajectory step is rebuilt at every call** (with constants) instead of with DPP
  parameters: cvxpy's DPP canonicalization of that cone program is quadratic in
  ``N`` (it reshapes a tensor of (variables + 1) x (parameters + 1) columns; measured
  about 90 s for the default ``N = 320``) against about 0.05 s to rebuild it, and a
  rebuilt program holds only the active ``u_kj[n]``. The association QP (linear
  constraints only) is built once with DPP parameters and re-solved.
- **Statuses**: ``optimal`` is accepted; ``optimal_inaccurate`` is accepted and counted
  (``info["inaccurate_statuses"]``). An association step that is infeasible raises
  ``InfeasibleError``, one that fails ``SolverError``. A trajectory step that fails or
  reports infeasibility (numerically: its current point is feasible) is not taken
  and is counted in the same number.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import InfeasibleError, ParameterError, SolverError
from .. import model
from ..scenario import Scenario

__all__ = ["PenaltySCAOptions", "PenaltySCAResult", "penalty_sca", "solve_penalty_sca"]

_LN2 = math.log(2.0)
_ACTIVE = 1e-4        # relaxed e (and alpha - sum e) below this carry no term in the SCA step
_RETRY_ACTIVE = 1e-2  # ... in a retry of a failed trajectory step
_SPEED_MARGIN = 1e-6  # relative margin on V_max dt inside the cone program
_TIE = 1e-4
_INITS = ("fly-hover-fly", "straight-flight", "low-complexity")


@dataclass(frozen=True)
class PenaltySCAOptions:
    """Settings of Algorithm 1 (none are given by the paper).

    Parameters
    ----------
    init : {"fly-hover-fly", "straight-flight", "low-complexity"} or array, shape (N, 2)
        Initial trajectory [m]. An array must meet (J-12e) and, with ``endpoints``, (J-12f).
    eta0 : float or None
        Initial penalty parameter ``eta`` (> 0); None: ``N / R_ref`` (module docstring).
    shrink : float
        The paper's ``z`` in ``eta <- z eta``, in (0, 1).
    eta_min : float or None
        Floor of ``eta`` (> 0); None: ``1e-2 N / R_ref``.
    xi : float
        Binary tolerance of the outer loop, in (0, 0.5).
    eps1 : float
        Inner-loop tolerance on the change of the penalized objective [bit/s/Hz], > 0.
    max_inner : int
        Block-ascent sweeps per value of ``eta`` at most, >= 1.
    max_sweeps : int
        Block-ascent sweeps in all at most, >= 1 (``converged`` is False if reached).
    solver : str
        cvxpy solver name for both blocks (default ``"CLARABEL"``).
    endpoints : bool
        Impose ``q[1] = q_I``, ``q[N] = q_F`` (J-12f); False is problem (J-44).
    """

    init: Any = "fly-hover-fly"
    eta0: float | None = None
    shrink: float = 0.3
    eta_min: float | None = None
    xi: float = 1e-3
    eps1: float = 1e-3
    max_inner: int = 10
    max_sweeps: int = 80
    solver: str = "CLARABEL"
    endpoints: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.init, str):
            if self.init not in _INITS:
                raise ParameterError(f"init: got {self.init!r}; must be one of {', '.join(_INITS)} "
                                     "or an array of shape (N, 2)")
        else:
            arr = np.asarray(self.init, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
                raise ParameterError(f"init: got an array of shape {arr.shape}; must be finite, shape (N, 2)")
        for name in ("eta0", "eta_min"):
            v = getattr(self, name)
            if v is not None and not (_finite(v) and v > 0):
                raise ParameterError(f"{name}: got {v!r}; must be > 0 or None")
        if not (_finite(self.shrink) and 0 < self.shrink < 1):
            raise ParameterError(f"shrink: got {self.shrink!r}; must be in (0, 1)")
        if not (_finite(self.xi) and 0 < self.xi < 0.5):
            raise ParameterError(f"xi: got {self.xi!r}; must be in (0, 0.5)")
        if not (_finite(self.eps1) and self.eps1 > 0):
            raise ParameterError(f"eps1: got {self.eps1!r}; must be > 0")
        for name in ("max_inner", "max_sweeps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParameterError(f"{name}: got {v!r}; must be an integer >= 1")
        if not isinstance(self.solver, str):
            raise ParameterError(f"solver: got {self.solver!r}; must be a cvxpy solver name")


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class PenaltySCAResult:
    """What Algorithm 1 delivers, before the exact re-scheduling.

    Attributes
    ----------
    q : ndarray, shape (N, 2)
        Trajectory [m].
    alpha : ndarray, shape (K, N)
        Relaxed association at the end (within ``xi`` of binary when ``converged``).
    e : ndarray, shape (K, J, N)
        Relaxed ``alpha_k c_j``.
    user, target : ndarray of int, shape (N,)
        The rounded schedule (-1 = none).
    bound_rate : float
        The Lemma 2 objective ``(1/N) sum rate`` of the relaxed variables [bit/s/Hz].
    history : tuple of dict
        One entry per block-ascent sweep: ``eta``, penalized objective, bound rate,
        largest binary violation.
    iterations : int
        Block-ascent sweeps in all.
    outer_iterations : int
    converged : bool
        Whether the binary tolerance ``xi`` was met.
    solver_calls : dict
        ``{"association": n, "trajectory": n}``.
    solver_seconds : dict
        Wall seconds in each block (build + solve).
    """

    q: NDArray[np.float64]
    alpha: NDArray[np.float64]
    e: NDArray[np.float64]
    user: NDArray[np.int_]
    target: NDArray[np.int_]
    bound_rate: float
    history: tuple[dict[str, float], ...]
    iterations: int
    outer_iterations: int
    converged: bool
    solver_calls: dict[str, int] = field(default_factory=dict)
    solver_seconds: dict[str, float] = field(default_factory=dict)


# ----------------------------------------------------------------------------- rates
def _slot_rates(sc: Scenario, q: NDArray[np.float64]):
    """``R^C`` (K, N), ``Rb - R^C`` (K, J, N) (0 where infeasible) and the mask (J, N)."""
    rc = model.comm_rate(sc, q).T                          # (K, N)
    feas = model.sensing_feasible(sc, q).T                 # (J, N)
    rb = np.transpose(model.isac_rate_bound(sc, q), (1, 2, 0))   # (K, J, N)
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
    """Step b: ``max lin . x - ||w o x||^2`` over the relaxed scheduling polytope (DPP)."""

    def __init__(self, sc: Scenario, frames: int, solver: str) -> None:
        import cvxpy as cp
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
        self.a = cp.Variable((k, n), nonneg=True)
        self.e = cp.Variable((k * j, n), nonneg=True)      # row k J + j
        self.lin_a = cp.Parameter((k, n))
        self.lin_e = cp.Parameter((k * j, n))
        self.w_a = cp.Parameter((k, n), nonneg=True)
        self.w_e = cp.Parameter((k * j, n), nonneg=True)
        self.rc = cp.Parameter((k, n))
        self.rd = cp.Parameter((k * j, n))
        self.mask = cp.Parameter((j, n), nonneg=True)
        self.qos = cp.Parameter(nonneg=True)
        sum_j = sp.csr_array(np.kron(np.eye(k), np.ones((1, j))))   # (K, KJ)
        sum_k = sp.csr_array(np.kron(np.ones((1, k)), np.eye(j)))   # (J, KJ)
        per_frame = sp.csr_array(np.kron(np.eye(frames), np.ones((nl, 1))))  # (N, L)
        sensed = sum_k @ self.e                                       # (J, N): c_j[n]
        rate = cp.multiply(self.rc, self.a) + sum_j @ cp.multiply(self.rd, self.e)
        cons = [
            cp.sum(self.a, axis=0) <= 1,          # (J-7)
            self.a >= sum_j @ self.e,             # (J-24), tightened: alpha_k >= sum_j e_kj
            sensed @ per_frame == 1,              # (J-25): each target once per frame
            sensed <= self.mask,                  # (J-27) for the current q
        ]
        if sc.min_rate > 0:
            cons.append(rate @ per_frame >= self.qos)           # (J-12c), rates / R_ref
        obj = (cp.sum(cp.multiply(self.lin_a, self.a)) + cp.sum(cp.multiply(self.lin_e, self.e))
               - cp.sum_squares(cp.multiply(self.w_a, self.a)) - cp.sum_squares(cp.multiply(self.w_e, self.e)))
        self.problem = cp.Problem(cp.Maximize(obj), cons)

    def solve(self, rc, rd, feas, abar, ebar, inv_eta: float, r_ref: float):
        """Return ``(alpha (K, N), e (K, J, N), seconds, accurate)``.

        The objective is F (rate and penalty) divided by ``R_ref / N + 1/eta`` so that its
        coefficients stay of order one however small ``eta`` gets.
        """
        import cvxpy as cp

        k, j, n = self.shape
        rdf = rd.reshape(k * j, n)
        scale = 1.0 / (r_ref / n + inv_eta)
        self.rc.value = rc / r_ref
        self.rd.value = rdf / r_ref
        self.mask.value = feas.astype(float)
        self.qos.value = self.shape[2] // self.frames * self.min_rate / r_ref
        # F = (1/N) rate - (1/(2 eta)) [x^2 ((1 - xbar)^2 + 1) - 2 x xbar + xbar^2]
        tie = self.tie * r_ref / n
        self.lin_a.value = scale * (rc / n + inv_eta * abar + tie[:k])
        self.lin_e.value = scale * (rdf / n + inv_eta * ebar.reshape(k * j, n) + tie[k:])
        self.w_a.value = np.sqrt(0.5 * scale * inv_eta * ((1.0 - abar) ** 2 + 1.0))
        self.w_e.value = np.sqrt(0.5 * scale * inv_eta * ((1.0 - ebar.reshape(k * j, n)) ** 2 + 1.0))
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():   # "may be inaccurate": counted by the caller
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver)
        except cp.error.SolverError as exc:
            raise SolverError(f"penalty-sca: the association step failed ({self.solver}): {exc}") from exc
        seconds = time.perf_counter() - t0
        accurate = _check_status(self.problem, "association")
        alpha = np.clip(self.a.value, 0.0, 1.0)
        e = np.clip(self.e.value, 0.0, 1.0).reshape(k, j, n)
        e = np.where(feas[None], e, 0.0)     # (J-27) exactly, not to the solver's tolerance
        return alpha, e, seconds, accurate


# ------------------------------------------------------------------ trajectory step
def _distance_cone(diff, z):
    """``z >= ||diff||^2 + 1`` row-wise, as one 4-D second-order cone per row.

    ``||d||^2 <= w`` with ``w = z - 1`` is ``||(2 d, w - 1)|| <= w + 1``.
    """
    import cvxpy as cp

    w = z - 1.0
    stacked = cp.hstack([2.0 * diff, cp.reshape(w - 1.0, (diff.shape[0], 1), order="C")])
    return cp.SOC(w + 1.0, stacked, axis=1)


def _trajectory_step(sc: Scenario, q0: NDArray[np.float64], alpha, e, frames: int,
                     endpoints: bool, solver: str, active: float = _ACTIVE):
    """Step c: one SCA step on q from ``q0`` with ``(alpha, e)`` fixed.

    Returns ``(q (N, 2), minorant value at q, minorant value at q0, seconds, accurate)``;
    the minorant is the (1/N) bound rate of the surrogate.
    """
    import cvxpy as cp
    import scipy.sparse as sp

    t0 = time.perf_counter()
    k_users, j_targets, n = e.shape
    nl = sc.slots_per_frame
    h = sc.altitude
    a_exp = sc.pathloss_exponent
    budget = sc.antennas * sc.max_power
    cn = sc.gamma0 * budget / h**2                              # gamma0 M P_max in units of H^2
    bn = sc.thresholds * h**a_exp / budget                      # Gamma d^a/(M P) = bn z^(a/2)
    qn0 = q0 / h
    un = sc.user_xy / h
    vn = sc.target_xy / h
    zc0 = 1.0 + np.sum((qn0[None] - un[:, None]) ** 2, axis=-1)      # (K, N)
    zr0 = 1.0 + np.sum((qn0[None] - vn[:, None]) ** 2, axis=-1)      # (J, N)

    e_used = np.where(e > active, e, 0.0)
    s = e_used.sum(axis=1)                                            # (K, N)
    comm = np.maximum(alpha - s, 0.0)
    comm = np.where(comm > active, comm, 0.0)
    slope = -cn / (_LN2 * zc0 * (zc0 + cn))                           # d R^C / d z_c
    rc0 = np.log2(1.0 + cn / zc0)
    gcoef = comm * slope - s / (zc0 * _LN2)                           # coefficient of z_c
    const = comm * (rc0 - slope * zc0) + s * (math.log2(cn) - np.log2(zc0) + 1.0 / _LN2)

    pc_k, pc_n = np.nonzero(gcoef < 0)                                # z_c variables
    ps_k, ps_j, ps_n = np.nonzero(e_used)                             # u variables
    sens = np.zeros((j_targets, n), dtype=bool)
    sens[ps_j, ps_n] = True
    sens &= (sc.thresholds > 0)[:, None]
    pr_j, pr_n = np.nonzero(sens)                                     # z_r variables
    n_c, n_s, n_r = pc_k.size, ps_k.size, pr_j.size
    idx_c = -np.ones((k_users, n), dtype=int)
    idx_c[pc_k, pc_n] = np.arange(n_c)
    idx_r = -np.ones((j_targets, n), dtype=int)
    idx_r[pr_j, pr_n] = np.arange(n_r)

    q = cp.Variable((n, 2))
    cons = []
    if n > 1:
        cons.append(cp.norm(q[1:] - q[:-1], 2, axis=1) <= sc.step / h * (1.0 - _SPEED_MARGIN))
    if endpoints:
        cons += [q[0] == sc.start_xy / h, q[n - 1] == sc.end_xy / h]
    terms = []
    qos_rows: list[Any] = []
    frame_kl_c = pc_k * frames + pc_n // nl
    value_kl0 = np.zeros(k_users * frames)
    np.add.at(value_kl0, (np.arange(k_users)[:, None] * frames + np.arange(n)[None] // nl).ravel(),
              (const + gcoef * zc0).ravel())
    if n_c:
        zc = cp.Variable(n_c)
        cons.append(_distance_cone(q[pc_n] - un[pc_k], zc))
        terms.append(gcoef[pc_k, pc_n] @ zc)
        qos_rows.append(sp.csr_array((gcoef[pc_k, pc_n], (frame_kl_c, np.arange(n_c))),
                                     shape=(k_users * frames, n_c)) @ (zc - zc0[pc_k, pc_n]))
    if n_s:
        un_var = cp.Variable(n_s)
        rhs = 1.0 + (zc[idx_c[ps_k, ps_n]] / cn if n_c else 0.0)
        if n_r:
            zr = cp.Variable(n_r)
            cons.append(_distance_cone(q[pr_n] - vn[pr_j], zr))
            cons.append(zr <= bn[pr_j] ** (-2.0 / a_exp))                 # (J-27)
            has_r = idx_r[ps_j, ps_n] >= 0
            which = np.flatnonzero(has_r)
            rsel = idx_r[ps_j[which], ps_n[which]]
            zr_s = zr[rsel]
            if a_exp >= 2.0:
                power = zr_s if a_exp == 2.0 else cp.power(zr_s, 0.5 * a_exp)
            else:   # z^(a/2) concave: its tangent is a conservative (inner) replacement
                z0 = zr0[ps_j[which], ps_n[which]]
                power = z0 ** (0.5 * a_exp) + 0.5 * a_exp * z0 ** (0.5 * a_exp - 1.0) * (zr_s - z0)
            sel = sp.csr_array((np.ones(which.size), (which, np.arange(which.size))), shape=(n_s, which.size))
            cons.append(un_var <= rhs - sel @ cp.multiply(bn[ps_j[which]], power))
        else:
            cons.append(un_var <= rhs)
        weights = e_used[ps_k, ps_j, ps_n] / _LN2
        logs = cp.log(un_var)
        terms.append(weights @ logs)
        # value at q0 of the log terms: u0 = z_c0 / cn + 1 - bn z_r0^(a/2)
        u0 = zc0[ps_k, ps_n] / cn + 1.0 - np.where(sc.thresholds[ps_j] > 0,
                                                    bn[ps_j] * zr0[ps_j, ps_n] ** (0.5 * a_exp), 0.0)
        log_u0 = np.log(np.maximum(u0, 1e-300))
        np.add.at(value_kl0, ps_k * frames + ps_n // nl, weights * log_u0)
        qos_rows.append(sp.csr_array((weights, (ps_k * frames + ps_n // nl, np.arange(n_s))),
                                     shape=(k_users * frames, n_s)) @ (logs - log_u0))
    if sc.min_rate > 0 and qos_rows:
        # centered at q0: the change of each user's frame sum may not push it below
        # R_th (or below its current value where that is already lower)
        need = np.minimum(nl * sc.min_rate - value_kl0, 0.0)
        cons.append(sum(qos_rows) / nl >= need / nl)   # per-slot scale: Clarabel needs it
    if not terms:
        return q0.copy(), 0.0, 0.0, time.perf_counter() - t0, True
    prob = cp.Problem(cp.Maximize(sum(terms)), cons)
    value_old = float(value_kl0.sum()) / n
    try:
        with warnings.catch_warnings():   # "may be inaccurate": counted by the caller
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
        accurate = _check_status(prob, "trajectory")
    except (cp.error.SolverError, InfeasibleError, SolverError):
        # The current point is feasible by construction, so a failed or "infeasible"
        # solve is numerical: the step is not taken (the caller counts it).
        return q0.copy(), -np.inf, value_old, time.perf_counter() - t0, False
    q_new = np.asarray(q.value) * h
    if endpoints:
        q_new[0], q_new[-1] = sc.start_xy, sc.end_xy
    value_new = (float(prob.value) + float(const.sum())) / n
    return q_new, value_new, value_old, time.perf_counter() - t0, accurate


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
    sensed = e.sum(axis=0)                                     # (J, N)
    target = -np.ones(n, dtype=int)
    for frame in range(frames):
        block = sensed[:, frame * nl:(frame + 1) * nl]
        for flat in np.argsort(-block, axis=None, kind="stable"):
            jj, slot = divmod(int(flat), nl)
            if block[jj, slot] <= 0:
                break
            if target[frame * nl + slot] < 0 and jj not in target[frame * nl:(frame + 1) * nl]:
                target[frame * nl + slot] = jj
    user = np.where(alpha.max(axis=0) > 0.5, np.argmax(alpha, axis=0), -1)
    sensing = target >= 0
    cols = np.flatnonzero(sensing)
    user[cols] = np.argmax(e[:, target[cols], cols], axis=0)
    return user.astype(int), target


def penalty_sca(sc: Scenario, q0: ArrayLike, *, frames: int | None = None,
                options: PenaltySCAOptions | None = None) -> PenaltySCAResult:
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
        If the initial trajectory admits no relaxed schedule (a target out of
        sensing range for a whole frame, or the QoS out of reach with Lemma 2's rates).
    SolverError
        If cvxpy's solver fails.
    """
    opts = options or PenaltySCAOptions()
    frames = sc.num_frames if frames is None else int(frames)
    n = frames * sc.slots_per_frame
    q = np.array(q0, dtype=float)
    if q.shape != (n, 2):
        raise ParameterError(f"q0: got shape {q.shape}; must be ({n}, 2)")
    qp = _AssociationQP(sc, frames, opts.solver)
    calls = {"association": 0, "trajectory": 0}
    secs = {"association": 0.0, "trajectory": 0.0}
    inaccurate = 0

    rc, rd, feas = _slot_rates(sc, q)
    k, j = sc.num_users, sc.num_targets
    r_ref = max(float(rc.max()), 1e-9)
    try:   # the LP relaxation of the bound scheduling on q0 (no penalty)
        alpha, e, dt, ok = qp.solve(rc, rd, feas, np.zeros((k, n)), np.zeros((k, j, n)), 0.0, r_ref)
    except InfeasibleError as exc:
        raise InfeasibleError("penalty-sca: the initial trajectory admits no schedule with Lemma 2's "
                              "rates (a target out of sensing range for a whole frame, or the QoS "
                              "out of reach); choose another init") from exc
    calls["association"] += 1
    secs["association"] += dt
    inaccurate += not ok
    eta = float(opts.eta0) if opts.eta0 is not None else n / r_ref
    eta_min = float(opts.eta_min) if opts.eta_min is not None else 1e-2 * n / r_ref
    eta = max(eta, eta_min)

    history: list[dict[str, float]] = []
    converged = False
    outer, inner = 1, 0
    f_old = -np.inf
    for sweep in range(1, opts.max_sweeps + 1):
        inv_eta = 1.0 / eta
        abar, ebar = _slack(alpha), _slack(e)                                   # step a
        alpha, e, dt, ok = qp.solve(rc, rd, feas, abar, ebar, inv_eta, r_ref)   # step b
        calls["association"] += 1
        secs["association"] += dt
        inaccurate += not ok
        q_new, val_new, val_old, dt, ok = _trajectory_step(
            sc, q, alpha, e, frames, opts.endpoints, opts.solver)               # step c
        calls["trajectory"] += 1
        if not np.isfinite(val_new):       # failed: once more without the smallest entries
            secs["trajectory"] += dt
            q_new, val_new, val_old, dt, ok = _trajectory_step(
                sc, q, alpha, e, frames, opts.endpoints, opts.solver, active=_RETRY_ACTIVE)
            calls["trajectory"] += 1
        secs["trajectory"] += dt
        inaccurate += not ok
        if val_new >= val_old - 1e-9:      # an inaccurate step that lost ground is not taken
            q = q_new
        rc, rd, feas = _slot_rates(sc, q)
        # (J-27) at the new q: only entries the step treated as zero can be affected.
        e = np.where(feas[None], e, 0.0)
        rate = float(_bound_objective(rc, rd, alpha, e).sum() / n)
        abar, ebar = _slack(alpha), _slack(e)
        f_new = rate - 0.5 * inv_eta * (_penalty(alpha, abar) + _penalty(e, ebar))
        viol = max(_violation(alpha, abar), _violation(e, ebar))
        history.append({"eta": eta, "objective": f_new, "bound_rate": rate, "violation": viol})
        inner += 1
        settled = abs(f_new - f_old) <= opts.eps1
        if viol <= opts.xi and (settled or inner >= opts.max_inner):
            converged = True                             # inner loop done, binaries met
            break
        if settled and eta <= eta_min:
            break                                        # stalled at the largest penalty
        if settled or inner >= opts.max_inner:
            eta = max(eta * opts.shrink, eta_min)        # outer loop: eta <- z eta
            outer += 1
            inner = 0
            f_old = -np.inf
        else:
            f_old = f_new
    user, target = _round(alpha, e, frames)
    rate = float(_bound_objective(rc, rd, alpha, e).sum() / n)
    secs["inaccurate_statuses"] = float(inaccurate)
    return PenaltySCAResult(q=q, alpha=alpha, e=e, user=user, target=target, bound_rate=rate,
                            history=tuple(history), iterations=sweep, outer_iterations=outer,
                            converged=converged, solver_calls=calls, solver_seconds=secs)


# ------------------------------------------------------------------------ the scheme
def initial_trajectory(sc: Scenario, init: Any) -> NDArray[np.float64]:
    """The initial trajectory of :func:`solve_penalty_sca`, shape (N, 2) [m].

    ``"fly-hover-fly"`` and ``"straight-flight"``: the benchmarks' trajectories;
    ``"low-complexity"``: the low-complexity design's; an array is checked against
    (J-12e) and (J-12f).
    """
    from . import benchmarks

    if isinstance(init, str):
        if init == "straight-flight":
            return benchmarks.straight_flight_trajectory(sc)
        if init == "fly-hover-fly":
            return np.asarray(benchmarks.solve_fly_hover_fly(sc).q, dtype=float)
        if init == "low-complexity":
            from .low_complexity import solve_low_complexity

            return np.asarray(solve_low_complexity(sc).q, dtype=float)
        raise ParameterError(f"init: got {init!r}; must be one of {', '.join(_INITS)} or an array")
    q = np.array(init, dtype=float)
    n = sc.num_slots
    if q.shape != (n, 2):
        raise ParameterError(f"init: got shape {q.shape}; must be ({n}, 2)")
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if steps.size and steps.max() > sc.step * (1.0 + 1e-9):
        raise ParameterError(f"init: a move of {steps.max():.6g} m exceeds V_max dt = {sc.step:.6g} m (J-12e)")
    if not (np.allclose(q[0], sc.start_xy, atol=1e-9) and np.allclose(q[-1], sc.end_xy, atol=1e-9)):
        raise ParameterError("init: must start at scenario.start and end at scenario.end (J-12f)")
    return q


def solve_penalty_sca(sc: Scenario, *, init: Any = "fly-hover-fly", eta0: float | None = None,
                      shrink: float = 0.3, eta_min: float | None = None, xi: float = 1e-3,
                      eps1: float = 1e-3, max_inner: int = 10, max_sweeps: int = 80,
                      solver: str = "CLARABEL") -> "NetworkSolution":
    """Scheme ``"penalty-sca"``: the journal's Algorithm 1 as corrected (module docstring).

    Parameters
    ----------
    sc : Scenario
    init, eta0, shrink, eta_min, xi, eps1, max_inner, max_sweeps, solver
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

    Raises
    ------
    InfeasibleError
        If the initial trajectory admits no schedule.
    SolverError
        If a cone program fails.
    """
    from ..schedule import evaluate_schedule
    from ..solution import NetworkSolution

    opts = PenaltySCAOptions(init=init, eta0=eta0, shrink=shrink, eta_min=eta_min, xi=xi, eps1=eps1,
                             max_inner=max_inner, max_sweeps=max_sweeps, solver=solver)
    start = time.perf_counter()
    q0 = initial_trajectory(sc, init)
    t_init = time.perf_counter() - start
    res = penalty_sca(sc, q0, options=opts)
    own = evaluate_schedule(sc, res.q, res.user, res.target)
    own_feasible = bool(_own_feasible(sc, res.user, res.target, own.user_frame_rates))
    calls = res.solver_calls
    secs = {k: v for k, v in res.solver_seconds.items() if k in calls}
    info: dict[str, Any] = {
        "init": init if isinstance(init, str) else "array",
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
        "options": {"eta0": eta0, "shrink": shrink, "eta_min": eta_min, "xi": xi, "eps1": eps1,
                    "max_inner": max_inner, "max_sweeps": max_sweeps, "solver": solver},
        "history": [dict(h) for h in res.history],
    }
    try:
        info["initial_rate"] = NetworkSolution.from_trajectory(sc, "init", q0).average_rate
    except InfeasibleError:
        info["initial_rate"] = None
    sol = NetworkSolution.from_trajectory(sc, "penalty-sca", res.q, info,
                                          own_schedule=(res.user, res.target))
    sol.info["seconds"] = time.perf_counter() - start
    return sol


def _own_feasible(sc: Scenario, user, target, frame_rates) -> bool:
    """(J-1) each target once per frame and (J-12c) QoS for the rounded schedule."""
    nl, frames = sc.slots_per_frame, sc.num_frames
    t = np.asarray(target).reshape(frames, nl)
    once = all(np.sum(t == j, axis=1).tolist() == [1] * frames for j in range(sc.num_targets))
    qos = bool(np.all(frame_rates >= sc.min_rate * (1.0 - 1e-9)))
    return once and qos
