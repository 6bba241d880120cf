"""Penalty-SCA's robustness: convex subproblems that fail never abort the scheme.

At T = T_L = 40 s (a reduced scenario: K = J = 2, 1 s slots) association and trajectory
steps are made to fail (an injected SolverError or infeasible status, or Clarabel's and
cvxpy's own exceptions): the scheme returns a validated solution at least as good as
its start (fly-hover-fly) and records every failure, or raises SolverError where no
trajectory step solved.
"""

from __future__ import annotations

import numpy as np
import pytest

from ipsac import InfeasibleError, ParameterError, SolverError
from ipsac.network.dispatch import solve
from ipsac.network.schemes import penalty_sca as ps
from ipsac.network.schemes import penalty_sca_loop as ps_loop
from ipsac.network.schemes import penalty_sca_qp as ps_qp
from ipsac.network.validate import validate_network


class Faults:
    """Make chosen calls of the association and trajectory blocks fail, as Clarabel can."""

    def __init__(self, monkeypatch, association=(), trajectory=(), error=SolverError):
        self.calls = {"association": 0, "trajectory": 0}
        self.injected = {"association": 0, "trajectory": 0}
        solve_qp, step = ps_qp.AssociationQP.solve, ps_loop._trajectory_step

        def qp(obj, *args, **kw):
            self.calls["association"] += 1
            if self.calls["association"] in association:
                self.injected["association"] += 1
                raise error(
                    "penalty-sca: the association step ended with status 'solver_error' (injected)"
                )
            return solve_qp(obj, *args, **kw)

        def traj(sc, q0, *args, **kw):
            self.calls["trajectory"] += 1
            if self.calls["trajectory"] in trajectory:
                self.injected["trajectory"] += 1
                return q0.copy(), -np.inf, 0.0, 0.0, False, "solver_error (injected)"
            return step(sc, q0, *args, **kw)

        monkeypatch.setattr(ps_qp.AssociationQP, "solve", qp)
        monkeypatch.setattr(ps_loop, "_trajectory_step", traj)  # the outer loop looks it up there


def check_robust(sc, sol, faults, fhf_rate):
    report = validate_network(sol)
    assert report.ok, str(report)
    info = sol.info
    assert (
        sum(f["block"] == "association" for f in info["failures"]) == faults.injected["association"]
    )
    if faults.injected["trajectory"]:  # a failed step and its retry make one record
        assert info["failed_steps"]["trajectory"] >= 1
    assert sum(info["failed_steps"].values()) == len(info["failures"])
    assert all(set(f) == {"sweep", "block", "status", "action"} for f in info["failures"])
    assert sol.average_rate >= fhf_rate - 1e-9  # never below the start (FHF)


def test_tl40_unperturbed(tl40):
    """The reduced T_L = 40 s point solves, validated, above FHF, with no failure."""
    sol = solve(tl40, "penalty-sca")
    assert validate_network(sol).ok
    assert sol.average_rate >= solve(tl40, "fly-hover-fly").average_rate - 1e-9
    assert sol.info["stopped"] in ("binaries", "eta_min", "max_sweeps")
    assert sum(sol.info["failed_steps"].values()) == len(sol.info["failures"])


@pytest.mark.parametrize("error", [SolverError, InfeasibleError])
def test_tl40_failed_association_step_is_passed_over(tl40, monkeypatch, error):
    """Sweep 2's association fails: (alpha, e) of sweep 1 are kept and the sweeps go on."""
    fhf = solve(tl40, "fly-hover-fly").average_rate
    faults = Faults(monkeypatch, association={3}, error=error)  # call 1 is the initial LP
    sol = solve(tl40, "penalty-sca")
    check_robust(tl40, sol, faults, fhf)
    info = sol.info
    assert [(f["sweep"], f["action"]) for f in info["failures"]] == [
        (2, "kept the last (alpha, e)")
    ]
    assert info["stopped"] != "association_failed"
    assert error.__name__ in info["failures"][0]["status"]
    assert sol.average_rate > fhf + 1e-3


@pytest.mark.parametrize("error", [SolverError, InfeasibleError])
def test_tl40_two_failed_association_steps_stop_cleanly(tl40, monkeypatch, error):
    """Sweeps 1 and 2 fail in a row: the iterations stop with sweep 1's trajectory."""
    fhf = solve(tl40, "fly-hover-fly").average_rate
    faults = Faults(monkeypatch, association={2, 3}, error=error)
    sol = solve(tl40, "penalty-sca")
    check_robust(tl40, sol, faults, fhf)
    info = sol.info
    assert info["stopped"] == "association_failed"
    assert [(f["sweep"], f["action"]) for f in info["failures"]] == [
        (1, "kept the last (alpha, e)"),
        (2, "stopped"),
    ]
    assert info["iterations"] == len(info["history"]) == 1
    assert info["converged"] is False
    assert sol.average_rate > fhf + 1e-3  # sweep 1's trajectory step was kept


def test_tl40_failed_initial_lp_starts_from_exact_scheduling(tl40, monkeypatch):
    fhf = solve(tl40, "fly-hover-fly").average_rate
    faults = Faults(monkeypatch, association={1})
    sol = solve(tl40, "penalty-sca")
    check_robust(tl40, sol, faults, fhf)
    assert sol.info["failures"][0]["sweep"] == 0
    assert "exact scheduling" in sol.info["failures"][0]["action"]
    assert sol.average_rate > fhf + 1e-3


def test_tl40_no_trajectory_step_solves_is_a_solver_error(tl40, monkeypatch):
    """Every trajectory solve fails: returning FHF's trajectory as if solved would hide
    it, so the scheme raises SolverError naming the failure."""
    Faults(monkeypatch, trajectory=set(range(1, 10_000)))
    with pytest.raises(SolverError, match="no trajectory step solved.*injected"):
        solve(tl40, "penalty-sca")


def test_tl40_some_failed_trajectory_steps_are_recovered(tl40, monkeypatch):
    """The first trajectory solve and its retry fail: recorded, passed over, and later
    steps still move the trajectory."""
    fhf = solve(tl40, "fly-hover-fly")
    faults = Faults(monkeypatch, trajectory={1, 2})
    sol = solve(tl40, "penalty-sca")
    check_robust(tl40, sol, faults, fhf.average_rate)
    assert sol.info["failures"][0]["block"] == "trajectory"
    assert "step not taken" in sol.info["failures"][0]["action"]
    assert sol.average_rate > fhf.average_rate + 1e-3


def test_unknown_solver_is_rejected_up_front(small):
    with pytest.raises(ParameterError, match="solver.*BOGUS"):
        solve(small, "penalty-sca", solver="BOGUS")


def test_real_solver_failure_mid_run_raises(small, monkeypatch):
    """Clarabel's own exception from every trajectory solve of the direct route (not
    an injected return): raised as ipsac's SolverError, not swallowed."""
    import clarabel

    real = clarabel.DefaultSolver

    def failing(P, c, A, b, cones, settings):
        if any(isinstance(k, clarabel.SecondOrderConeT) for k in cones):  # the trajectory step
            raise RuntimeError("Clarabel failed (injected)")
        return real(P, c, A, b, cones, settings)

    monkeypatch.setattr(clarabel, "DefaultSolver", failing)
    with pytest.raises(SolverError, match="no trajectory step solved.*injected"):
        solve(small, "penalty-sca", backend="direct")


def test_real_solver_failure_mid_run_raises_on_the_cvxpy_route(small, monkeypatch):
    """cvxpy's own SolverError from every trajectory solve of the reference route."""
    import cvxpy as cp

    real = cp.Problem.solve

    def failing(self, *args, **kw):
        if any(isinstance(c, cp.constraints.SOC) for c in self.constraints):  # the trajectory step
            raise cp.error.SolverError("Solver 'CLARABEL' failed (injected)")
        return real(self, *args, **kw)

    monkeypatch.setattr(cp.Problem, "solve", failing)
    with pytest.raises(SolverError, match="no trajectory step solved"):
        ps.run_penalty_sca(small, ps.PenaltySCAOptions(backend="cvxpy"))
