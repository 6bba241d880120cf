"""Penalty-SCA's options, its result, and the memory estimate checked before any work.

:class:`PenaltySCAOptions` holds Algorithm 1's settings (none are given by the paper;
the choices are described in ``docs/theory/penalty-sca.md``), :class:`PenaltySCAResult` what
:func:`~ipsac.network.schemes.penalty_sca_loop.penalty_sca` delivers, and
:func:`memory_estimate` the bytes its convex steps take. Equation numbers (J-n) are the
journal's (Meng et al., IEEE TWC 2023).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.network.scenario import Scenario

__all__ = ["BYTES_PER_ENTRY", "PenaltySCAOptions", "PenaltySCAResult", "memory_estimate"]

_INITS = ("fly-hover-fly", "straight-flight", "low-complexity")
_BACKENDS = ("direct", "cvxpy")


@dataclass(frozen=True)
class PenaltySCAOptions:
    """Settings of Algorithm 1 (none are given by the paper).

    Parameters
    ----------
    init : {"fly-hover-fly", "straight-flight", "low-complexity"} or array, shape (N, 2)
        Initial trajectory [m]. An array must meet (J-12e) and, with ``endpoints``, (J-12f).
    eta0 : float or None
        Initial penalty parameter ``eta`` (> 0; default 1e6); None: ``N / R_ref``
        (module docstring).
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
        Solver of both blocks (default ``"CLARABEL"``); any other installed cvxpy
        solver runs the cvxpy formulation.
    backend : {"cvxpy", "direct"}
        Default ``"cvxpy"`` (the rates the committed figures hold). ``"direct"``: with Clarabel, both blocks are assembled in numpy and passed to
        Clarabel's own API; ``"cvxpy"``: their cvxpy formulation (the reference that
        the speed bench and the tests compare against).
    max_solver_calls : int
        Work budget: convex solves (both blocks, retries included) at most, >= 1.
        Reached: the iterations stop and ``stopped`` says ``"max_solver_calls"``.
    memory_budget : float
        Bytes the convex steps may take [B], > 0; the estimate
        :func:`memory_estimate` is checked before anything is built.
    endpoints : bool
        Impose ``q[1] = q_I``, ``q[N] = q_F`` (J-12f); False is problem (J-44).
    """

    init: Any = "fly-hover-fly"
    eta0: float | None = 1e6
    shrink: float = 0.3
    eta_min: float | None = None
    xi: float = 1e-3
    eps1: float = 1e-3
    max_inner: int = 10
    max_sweeps: int = 80
    solver: str = "CLARABEL"
    backend: str = "cvxpy"
    max_solver_calls: int = 400
    memory_budget: float = 2e9
    endpoints: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.init, str):
            if self.init not in _INITS:
                raise ParameterError(
                    f"init: got {self.init!r}; must be one of {', '.join(_INITS)} "
                    "or an array of shape (N, 2)"
                )
        else:
            arr = np.asarray(self.init, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
                raise ParameterError(
                    f"init: got an array of shape {arr.shape}; must be finite, shape (N, 2)"
                )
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
        if not (_finite(self.memory_budget) and self.memory_budget > 0):
            raise ParameterError(f"memory_budget: got {self.memory_budget!r}; must be > 0 bytes")
        for name in ("max_inner", "max_sweeps", "max_solver_calls"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParameterError(f"{name}: got {v!r}; must be an integer >= 1")
        if self.backend not in _BACKENDS:
            raise ParameterError(
                f"backend: got {self.backend!r}; must be one of {', '.join(_BACKENDS)}"
            )
        if not isinstance(self.solver, str):
            raise ParameterError(f"solver: got {self.solver!r}; must be a cvxpy solver name")
        if self.solver.upper() == "CLARABEL":
            return  # a dependency of ipsac, imported by penalty_sca_qp
        import cvxpy as cp

        installed = cp.installed_solvers()
        if self.solver.upper() not in installed:
            raise ParameterError(
                f"solver: got {self.solver!r}; must be an installed cvxpy solver "
                f"({', '.join(installed)})"
            )


#: Bytes the convex steps take per entry of ``K N (J + 1)`` (measured peak RSS above the
#: interpreter's: 3.3-3.5 KB at K = J = 4, N = 320 and K = J = 8, N = 320 and 1280).
BYTES_PER_ENTRY = 4096


def memory_estimate(sc: Scenario, slots: int) -> float:
    """Bytes Algorithm 1's convex steps need for ``slots`` slots [B].

    Both blocks hold one variable per ``alpha_k[n]`` and ``e_kj[n]`` (the association QP)
    or per ``z_c``, ``u_kj`` (the trajectory step), with a few constraint entries each:
    ``BYTES_PER_ENTRY * K N (J + 1)``.
    """
    return float(BYTES_PER_ENTRY) * sc.num_users * slots * (sc.num_targets + 1)


def _finite(v: Any) -> bool:
    return (
        isinstance(v, (int, float, np.floating, np.integer))
        and not isinstance(v, bool)
        and math.isfinite(v)
    )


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
    failures : tuple of dict
        Every convex subproblem that failed: ``sweep`` (0 = the initial LP), ``block``
        (``"association"``, ``"trajectory"``), ``status`` (the solver's status or error)
        and ``action`` (what the algorithm did instead).
    stopped : str
        Why the iterations ended: ``"binaries"``, ``"eta_min"``, ``"max_sweeps"``,
        ``"max_solver_calls"`` (the work budget) or ``"association_failed"``.
    trajectory_steps : int
        Trajectory steps that solved and were taken.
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
    failures: tuple[dict[str, Any], ...] = ()
    stopped: str = ""
    trajectory_steps: int = 0


def _check_memory(sc: Scenario, slots: int, budget: float) -> None:
    need = memory_estimate(sc, slots)
    if need > budget:
        raise ParameterError(
            f"memory_budget: penalty-sca needs about {need / 1e9:.3g} GB for K = {sc.num_users} users, "
            f"J = {sc.num_targets} targets and N = {slots} slots ({BYTES_PER_ENTRY} bytes per K N (J + 1)), "
            f"over memory_budget = {budget / 1e9:.3g} GB: raise memory_budget, or shorten duration, "
            "lengthen slot, or use fewer users or targets"
        )
