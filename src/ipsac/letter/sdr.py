"""Semidefinite relaxation (SDR2.1) of the sensing precoder problem (P2).

The letter's own route to the precoder (Section III-A): lift (P2) to (P2.1) with
``W = w w^H``, drop the rank constraint to obtain the convex (SDR2.1), solve it
numerically (a well-scaled equivalent with unit steering directions), and recover a
rank-one precoder (Remark 1; :func:`reduce_rank`, after Huang & Palomar, 2010). It
exists to check the closed form of Proposition 1, eq. (6), in
:mod:`ipsac.letter.model`, not to replace it.

cvxpy is imported lazily inside :func:`sdr_precoder`, so ``import ipsac.letter.sdr``
does not load cvxpy. The scaling, the rank-one recovery and the accuracy limits are
in the docs, ``docs/theory/letter-schemes.md``.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import ParameterError, SolverError
from ipsac.letter.model import power_fraction, require_sensing_feasible, steering_vector
from ipsac.letter.params import SystemParams

__all__ = ["SdrResult", "sdr_precoder", "reduce_rank", "SOLVERS", "RANK_RTOL", "BOUNDARY_RTOL"]

#: Solvers understood by :func:`sdr_precoder` (case-insensitive names).
SOLVERS = ("CLARABEL", "SCS")

#: ``W`` counts as rank one when ``lambda_2 <= RANK_RTOL * lambda_1``.
RANK_RTOL = 1e-6

#: Positions with ``u_s >= 1 - BOUNDARY_RTOL`` are on the edge of the feasible
#: interval: there the only feasible point of (SDR2.1) is ``W = P_max E_r``
#: (returned without a solve). Same width as the feasibility tolerance of
#: :mod:`ipsac.letter.model` (``u_s <= 1 + 1e-12`` counts as feasible).
BOUNDARY_RTOL = 1e-12

# Eigen-components of the solver's W below this fraction of the largest one are
# treated as numerical noise (dropped before the rank reduction).
_NOISE_RTOL = 1e-12

# Solver settings, in the order they are tried. Clarabel's default static and
# dynamic KKT regularisation makes it stall just above its 1e-8 tolerances on
# these rank-one SDPs (status "optimal_inaccurate" in about half the cases for
# M >= 10); without regularisation it converges to full accuracy. The second
# and third attempts (tolerances 1e-7, with and without regularisation) are
# fallbacks for the rare cases where the first one fails.
_CLARABEL_ATTEMPTS: tuple[dict, ...] = (
    {"static_regularization_enable": False, "dynamic_regularization_enable": False},
    {"tol_feas": 1e-7, "tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7},
    {
        "static_regularization_enable": False,
        "dynamic_regularization_enable": False,
        "tol_feas": 1e-7,
        "tol_gap_abs": 1e-7,
        "tol_gap_rel": 1e-7,
    },
)
_SCS_ATTEMPTS: tuple[dict, ...] = ({"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200_000},)


@dataclass(frozen=True)
class SdrResult:
    """Result of :func:`sdr_precoder` (one SDP solve per position).

    Attributes
    ----------
    precoder : ndarray, shape x.shape + (M,), complex
        Rank-one precoder ``w`` recovered from the (SDR2.1) solution ``W``
        (``W`` units: sqrt(W)); ``w w^H`` has the objective and constraint values
        of ``W``. Its global phase is arbitrary.
    snr : ndarray, shape x.shape
        Optimal value of (SDR2.1) as a user SNR, ``tr(H_c W) / sigma^2`` (linear).
        By Remark 1 this is also the optimum of (P2); the precoder attains it up
        to rounding.
    objective : ndarray, shape x.shape
        Optimal value of the scaled problem, ``tr(E_c V)`` in ``[0, 1]``: the SNR
        as a fraction of the MRT SNR ``gamma0 P_max M / (x^2 + H^2)``.
    eigenvalues : ndarray, shape x.shape + (M,)
        Eigenvalues of the solver's ``W`` (before rank reduction), in W,
        descending.
    rank : ndarray of int, shape x.shape
        Numerical rank of the solver's ``W``: eigenvalues above ``RANK_RTOL``
        times the largest. Where it exceeds 1, :func:`reduce_rank` was applied.
    solver : str
        ``"CLARABEL"`` or ``"SCS"``.
    status : str or tuple of str
        cvxpy status of each solve: a single ``str`` when ``x`` is a scalar, else
        a tuple of ``x.size`` strings in C (row-major) order of ``x``. Always
        ``"optimal"`` for Clarabel; ``"optimal"`` or ``"optimal_inaccurate"``
        for SCS. Positions on the edge of the feasible interval
        (``u_s >= 1 - BOUNDARY_RTOL``) report ``"optimal"`` without a solve:
        there ``W = P_max E_r`` is the only feasible point.
    seconds : float
        Total wall-clock time of the solves [s], including the construction and
        cvxpy's one-off compilation of the parametrised problem (but not the
        rank recovery).
    """

    precoder: NDArray[np.complex128]
    snr: NDArray[np.float64]
    objective: NDArray[np.float64]
    eigenvalues: NDArray[np.float64]
    rank: NDArray[np.int_]
    solver: str
    status: str | tuple[str, ...]
    seconds: float


def _solver_name(solver: str | None) -> str:
    if solver is None:
        return "CLARABEL"
    if not isinstance(solver, str) or solver.upper() not in SOLVERS:
        raise ParameterError(
            f"solver: got {solver!r}; must be one of {', '.join(SOLVERS)} (case-insensitive) or None"
        )
    return solver.upper()


def reduce_rank(
    factor: ArrayLike,
    matrices: Sequence[ArrayLike],
    *,
    target_rank: int = 1,
) -> NDArray[np.complex128]:
    """Rank reduction of Huang & Palomar (2010) for a PSD ``W = F F^H``.

    Given ``W = F F^H`` (``F`` of shape ``(M, r)``) and Hermitian matrices
    ``A_1..A_m``, returns ``G`` of shape ``(M, r')`` with ``r' <= r`` such that
    ``G G^H`` is PSD and ``tr(A_i G G^H) = tr(A_i W)`` for every ``i``, and
    ``r'^2 <= m`` or ``r' <= target_rank``. Each step:

    1. ``B_i = F^H A_i F`` (``r x r`` Hermitian);
    2. pick a nonzero Hermitian ``Δ`` (``r x r``) with ``tr(B_i Δ) = 0`` for all
       ``i``: ``m`` real linear equations in ``r^2`` real unknowns, so one exists
       whenever ``r^2 > m`` (taken from the SVD null space);
    3. flip the sign of ``Δ`` if needed so that its largest eigenvalue
       ``δ_1 > 0``, and set ``W' = F (I - Δ / δ_1) F^H``. Then
       ``tr(A_i W') = tr(A_i W) - tr(B_i Δ) / δ_1 = tr(A_i W)`` and
       ``I - Δ / δ_1`` is PSD with at least one zero eigenvalue, so ``W'`` is
       PSD of rank at most ``r - 1``; ``F' = F Q diag(sqrt(μ))`` over the
       nonzero eigenpairs ``(μ, Q)`` of ``I - Δ / δ_1``.

    For (SDR2.1) the matrices are the objective ``E_c``, the sensing matrix
    ``E_r`` and the identity (power): ``m = 3`` and the result has rank one, a
    rank-one *optimal* solution when ``W`` is optimal (objective and both
    constraint values are unchanged). This is the constructive proof behind
    Remark 1 (Huang & Palomar, Theorem 3.2 and its purification procedure).

    Parameters
    ----------
    factor : array_like, shape (M, r)
        A factor ``F`` of ``W = F F^H`` (e.g. eigenvectors times sqrt of
        eigenvalues).
    matrices : sequence of array_like, each (M, M) Hermitian
        The ``A_i`` whose values ``tr(A_i W)`` are to be kept.
    target_rank : int, optional
        Stop once the rank is at most this (default 1).

    Returns
    -------
    ndarray, shape (M, r'), complex
    """
    f = np.array(factor, dtype=complex)
    if f.ndim != 2:
        raise ParameterError(f"factor: expected a 2-D (M, r) array, got shape {f.shape}")
    mats = [np.asarray(a, dtype=complex) for a in matrices]
    m = len(mats)
    while f.shape[1] > max(target_rank, 1) and f.shape[1] ** 2 > m:
        r = f.shape[1]
        b = [f.conj().T @ a @ f for a in mats]
        basis = _hermitian_basis(r)
        # tr(B_i G_k) is real for Hermitian B_i, G_k.
        system = np.array([[np.real(np.trace(bi @ g)) for g in basis] for bi in b]).reshape(
            m, r * r
        )
        _, _, vh = np.linalg.svd(system)  # full_matrices: vh is (r^2, r^2)
        coeffs = vh[-1]  # a null vector: r^2 > m so rank(system) <= m < r^2
        delta = np.tensordot(coeffs, np.asarray(basis), axes=1)
        delta = 0.5 * (delta + delta.conj().T)
        evals = np.linalg.eigvalsh(delta)
        if evals[-1] < -evals[0]:
            delta = -delta
            evals = -evals[::-1]
        step = np.eye(r) - delta / evals[-1]
        mu, q = np.linalg.eigh(0.5 * (step + step.conj().T))
        mu[0] = 0.0  # the eigenvalue 1 - δ_1/δ_1 = 0, exactly
        keep = mu > _NOISE_RTOL * mu[-1]
        f = (f @ q[:, keep]) * np.sqrt(mu[keep])
    return f


def _hermitian_basis(r: int) -> list[NDArray[np.complex128]]:
    """An orthonormal basis (Frobenius inner product) of the r x r Hermitian matrices."""
    basis = []
    for j in range(r):
        e = np.zeros((r, r), dtype=complex)
        e[j, j] = 1.0
        basis.append(e)
    s = 1.0 / math.sqrt(2.0)
    for j in range(r):
        for k in range(j + 1, r):
            re = np.zeros((r, r), dtype=complex)
            re[j, k] = re[k, j] = s
            im = np.zeros((r, r), dtype=complex)
            im[j, k] = -1j * s
            im[k, j] = 1j * s
            basis.extend((re, im))
    return basis


def _rank_one(w_mat: NDArray[np.complex128], matrices: Sequence[NDArray[Any]]):
    """Eigenvalues (descending), numerical rank and a rank-one factor of PSD ``w_mat``."""
    evals, evecs = np.linalg.eigh(w_mat)
    evals, evecs = evals[::-1], evecs[:, ::-1]
    top = evals[0]
    if not top > 0:
        raise SolverError("SDR solution W has no positive eigenvalue")
    rank = int(np.sum(evals > RANK_RTOL * top))
    if rank == 1:
        return evals, rank, evecs[:, 0] * math.sqrt(top)
    keep = evals > _NOISE_RTOL * top
    factor = evecs[:, keep] * np.sqrt(evals[keep])
    reduced = reduce_rank(factor, matrices, target_rank=1)
    return evals, rank, reduced[:, 0]


def _restore_feasibility(
    vec: NDArray[np.complex128],
    e_c: NDArray[np.complex128],
    e_r: NDArray[np.complex128],
    u_s: float,
) -> NDArray[np.complex128]:
    """Move a recovered unit-scale precoder into the feasible set of the scaled (P2).

    The solver meets its constraints only to its tolerance, and dropping the
    eigen-components below ``RANK_RTOL`` loses a little more: for small ``M`` and
    ``rho`` near zero the sensing constraint could end up visibly short.
    This final step writes ``vec = alpha e_r + beta e_perp + rest`` with ``e_perp``
    the unit vector of ``span(e_c, e_r)`` orthogonal to ``e_r``, drops ``rest``
    (orthogonal to both steering directions, it only spends power: the optimum of
    (P2) lies in the span, see :func:`ipsac.letter.model.optimal_precoder`), raises
    ``|alpha|`` to ``sqrt(u_s)`` if it is below (sensing, (P1a)) and caps it at 1,
    then shrinks ``|beta|`` to ``sqrt(1 - |alpha|^2)`` if needed (power, (P1b));
    phases are kept. Each change
    is as large as the violation it removes, so the objective moves by as much.

    Parameters
    ----------
    vec : ndarray, shape (M,), complex
        Rank-one factor of the scaled ``V`` (``tr(V) <= 1``).
    e_c, e_r : ndarray, shape (M,), complex
        Unit steering directions toward the user and the target.
    u_s : float
        Required ``|e_r^H w|^2`` (the power fraction, at most 1).

    Returns
    -------
    ndarray, shape (M,), complex
        ``w`` in ``span(e_c, e_r)`` with ``|e_r^H w|^2 >= u_s`` and
        ``||w||^2 <= 1`` up to rounding (a few ulps).
    """
    q1 = e_r / np.linalg.norm(e_r)
    perp = e_c - np.vdot(q1, e_c) * q1
    norm_perp = float(np.linalg.norm(perp))
    q2 = perp / norm_perp if norm_perp > 1e-12 else np.zeros_like(q1)
    alpha = complex(np.vdot(q1, vec))
    beta = complex(np.vdot(q2, vec))
    phase_a = alpha / abs(alpha) if abs(alpha) > 0 else 1.0
    phase_b = beta / abs(beta) if abs(beta) > 0 else 1.0
    a = min(max(abs(alpha), math.sqrt(max(u_s, 0.0))), 1.0)
    b = min(abs(beta), math.sqrt(max(1.0 - a * a, 0.0)))
    return a * phase_a * q1 + b * phase_b * q2


class _Sdp:
    """The scaled (SDR2.1), built once as a DPP cvxpy problem and re-solved.

    ``max tr(E_c V)  s.t.  V >= 0,  tr(V) <= 1,  tr(E_r V) >= u_s`` with ``E_c``,
    ``E_r`` (Hermitian) and ``u_s`` as cvxpy parameters.
    """

    def __init__(self, m: int, name: str) -> None:
        import cvxpy as cp  # lazy: keep `import ipsac.letter.sdr` light

        self._cp = cp
        self.name = name
        self.v = cp.Variable((m, m), hermitian=True)
        self.e_c = cp.Parameter((m, m), hermitian=True)
        self.e_r = cp.Parameter((m, m), hermitian=True)
        self.u_s = cp.Parameter(nonneg=True)
        self.problem = cp.Problem(
            cp.Maximize(cp.real(cp.trace(self.e_c @ self.v))),
            [
                self.v >> 0,
                cp.real(cp.trace(self.v)) <= 1.0,
                cp.real(cp.trace(self.e_r @ self.v)) >= self.u_s,
            ],
        )
        self.solver = {"CLARABEL": cp.CLARABEL, "SCS": cp.SCS}[name]
        self.attempts = _CLARABEL_ATTEMPTS if name == "CLARABEL" else _SCS_ATTEMPTS
        self.accepted = ("optimal",) if name == "CLARABEL" else ("optimal", "optimal_inaccurate")

    def solve(self, ec_mat, er_mat, u_s: float, x: float) -> tuple[NDArray[np.complex128], str]:
        """Solve at one position; return the Hermitian ``V`` and the cvxpy status."""
        cp = self._cp
        self.e_c.value = ec_mat
        self.e_r.value = er_mat
        self.u_s.value = u_s
        status, failure = None, None
        for options in self.attempts:
            try:
                with warnings.catch_warnings():
                    # cvxpy warns on inaccurate solutions; the status is checked here.
                    warnings.simplefilter("ignore", UserWarning)
                    self.problem.solve(solver=self.solver, **options)
            except cp.error.SolverError as exc:
                failure, status = exc, None
                continue
            status = self.problem.status
            if status in self.accepted and self.v.value is not None:
                v_mat = np.asarray(self.v.value, dtype=complex)
                return 0.5 * (v_mat + v_mat.conj().T), status
        detail = f"status {status!r}" if status is not None else f"error: {failure}"
        raise SolverError(
            f"(SDR2.1) with {self.name} failed at x = {x:.6g} m (u_s = {u_s:.12g}): {detail}"
            + (
                "; positions this close to the edge of the sensing-feasible interval "
                "make the SDP degenerate (no Slater point as u_s -> 1)"
                if u_s > 1.0 - 1e-5
                else ""
            )
        )


def sdr_precoder(params: SystemParams, x: ArrayLike, solver: str | None = None) -> SdrResult:
    """Solve (SDR2.1) numerically at each position and recover a rank-one precoder.

    (P2) maximises ``|h_c^H w|^2`` subject to ``|h_r^H w|^2 >= Γ̃`` and
    ``||w||^2 <= P_max``; (P2.1) lifts it to ``W = w w^H`` and (SDR2.1) drops
    ``rank(W) = 1``. By Remark 1 (SDR2.1) has a rank-one optimum, so its optimal
    value is that of (P2), which Proposition 1 gives in closed form
    (:func:`ipsac.letter.model.sensing_snr`). The problem is solved in the scaled form
    described in the module docstring (``V = W / P_max``, unit steering
    directions), one SDP per position, reusing one parametrised (DPP) cvxpy
    problem.

    Parameters
    ----------
    params : SystemParams
    x : array_like, shape (...)
        UAV positions [m]; every one must be sensing-feasible.
    solver : {"CLARABEL", "SCS"} or None, optional
        Case-insensitive. ``None`` (default) means Clarabel (interior point,
        with tight tolerances); SCS (first order) is looser.

    Returns
    -------
    SdrResult

    Raises
    ------
    ParameterError
        Unknown solver name.
    InfeasibleError
        Sensing is infeasible at some position (``u_s > 1``); raised before
        any solve, with the feasible interval in the message.
    SolverError
        The solver fails or returns a status other than ``"optimal"`` (Clarabel)
        or ``"optimal"``/``"optimal_inaccurate"`` (SCS).
    """
    name = _solver_name(solver)
    xa = np.asarray(x, dtype=float)
    require_sensing_feasible(params, xa)
    u_s = np.minimum(power_fraction(params, xa), 1.0)

    m = params.antennas
    flat_x = xa.reshape(-1)
    flat_u = u_s.reshape(-1)
    e_c = steering_vector(params, flat_x, 0.0) / math.sqrt(m)
    e_r = steering_vector(params, flat_x, params.target_distance) / math.sqrt(m)
    n = flat_x.size
    precoders = np.empty((n, m), dtype=complex)
    objective = np.empty(n)
    eigenvalues = np.empty((n, m))
    ranks = np.empty(n, dtype=int)
    statuses: list[str] = []
    seconds = 0.0
    identity = np.eye(m)
    sdp = None
    for i in range(n):
        ec_mat = np.outer(e_c[i], e_c[i].conj())
        er_mat = np.outer(e_r[i], e_r[i].conj())
        if flat_u[i] >= 1.0 - BOUNDARY_RTOL:
            # Feasibility boundary: tr(E_r V) <= lambda_max(E_r) tr(V) <= 1 with
            # equality iff V = E_r, so V = E_r is the only feasible point (no
            # Slater point: interior-point solvers fail here). No solve needed.
            v_mat, status = er_mat, "optimal"
        else:
            start = time.perf_counter()
            if sdp is None:
                sdp = _Sdp(m, name)
            v_mat, status = sdp.solve(ec_mat, er_mat, float(flat_u[i]), float(flat_x[i]))
            seconds += time.perf_counter() - start
        evals, rank, vec = _rank_one(v_mat, (ec_mat, er_mat, identity))
        vec = _restore_feasibility(vec, e_c[i], e_r[i], float(flat_u[i]))
        precoders[i] = math.sqrt(params.max_power) * vec
        objective[i] = float(np.real(np.trace(ec_mat @ v_mat)))
        eigenvalues[i] = params.max_power * evals
        ranks[i] = rank
        statuses.append(status)

    shape = xa.shape
    snr_mrt = params.gamma0 * params.max_power * m / (xa**2 + params.altitude**2)
    objective_arr = objective.reshape(shape)
    return SdrResult(
        precoder=precoders.reshape(shape + (m,)),
        snr=snr_mrt * objective_arr,
        objective=objective_arr,
        eigenvalues=eigenvalues.reshape(shape + (m,)),
        rank=ranks.reshape(shape),
        solver=name,
        status=statuses[0] if xa.ndim == 0 else tuple(statuses),
        seconds=seconds,
    )
