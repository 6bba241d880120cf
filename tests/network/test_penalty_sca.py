"""Algorithm 1 (penalty-SCA): its blocks against independent references, and the scheme.

- the slack update against a brute-force minimization of the penalty over a grid;
- the association step without penalty (an LP) against an enumeration of every
  integral schedule with Lemma 2's rates (the LP is a bipartite matching of targets
  to slots, so its optimum is integral);
- the trajectory step: its minorant equals the Lemma 2 objective at the current
  point, stays below it at the new one (recomputed from the model), ascends, and
  keeps the speed and endpoint constraints;
- the scheme: validated solutions, at least as good as both benchmarks (small
  scenario; defaults and random scenarios in the slow tests), consistent diagnostics;
- budgets (memory, work), the tour and the exact starts; the journal's figure points
  (1 s slots) all solve (slow). Robustness to failed subproblems is in
  ``test_penalty_sca_robustness.py``, the direct route against cvxpy in
  ``test_penalty_sca_reference.py``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

from ipsac import InfeasibleError, ParameterError
from ipsac.network import Scenario
from ipsac.network import model as nm
from ipsac.network.dispatch import solve
from ipsac.network.schemes import penalty_sca as ps
from ipsac.network.schemes import penalty_sca_cvxpy as ps_cvx
from ipsac.network.schemes import penalty_sca_loop as ps_loop
from ipsac.network.schemes import penalty_sca_options as ps_opts
from ipsac.network.schemes import penalty_sca_qp as ps_qp
from ipsac.network.schemes import penalty_sca_trajectory as ps_traj
from ipsac.network.schemes.benchmarks import straight_flight_trajectory
from ipsac.network.validate import validate_network


@pytest.fixture(scope="module")
def small_solution(small):
    return solve(small, "penalty-sca")


def bound_objective(sc, q, alpha, e):
    """(1/N) sum of alpha R^C + sum_j e (Rb - R^C), from the model (Lemma 2, J-19, J-21)."""
    rc = nm.comm_rate(sc, q).T
    rb = np.transpose(nm.isac_rate_bound(sc, q), (1, 2, 0))
    rb = np.where(np.isnan(rb), 0.0, rb)
    per = alpha * rc + np.sum(e * (rb - rc[:, None, :]), axis=1)
    return float(per.sum() / q.shape[0])


# ------------------------------------------------------------------------ options
@pytest.mark.parametrize(
    "field,value",
    [
        ("shrink", 1.5),
        ("shrink", 0.0),
        ("xi", 0.7),
        ("eps1", -1.0),
        ("eta0", 0.0),
        ("eta_min", -2.0),
        ("max_sweeps", 0),
        ("max_inner", 2.5),
        ("init", "hover"),
    ],
)
def test_options_are_validated(field, value):
    with pytest.raises(ParameterError, match=field):
        ps.PenaltySCAOptions(**{field: value})


def test_init_array_is_checked(small):
    q = straight_flight_trajectory(small)
    with pytest.raises(ParameterError, match="init"):
        ps.initial_trajectory(small, q[:-1])
    fast = q.copy()
    fast[5] += 10 * small.step
    with pytest.raises(ParameterError, match="V_max"):
        ps.initial_trajectory(small, fast)
    moved = q + 1.0
    with pytest.raises(ParameterError, match="start"):
        ps.initial_trajectory(small, moved)


def test_unknown_option_rejected(small):
    with pytest.raises(ParameterError, match="option"):
        solve(small, "penalty-sca", tolerance=1.0)


# ------------------------------------------------------------------------- step a
def test_slack_update_minimizes_penalty():
    """xbar = (x + x^2)/(1 + x^2) minimizes (x(1 - xbar))^2 + (x - xbar)^2 over xbar."""
    grid = np.linspace(-0.5, 1.5, 200001)
    for x in (0.0, 0.1, 0.37, 0.5, 0.82, 1.0):
        pen = (x * (1 - grid)) ** 2 + (x - grid) ** 2
        assert abs(grid[np.argmin(pen)] - ps_qp._slack(np.array(x))) < 2e-5


# ------------------------------------------------------------------------- step b
def test_association_lp_equals_enumeration():
    """No penalty: the relaxed scheduling optimum equals the best integral schedule."""
    sc = Scenario(
        users=[(0.0, 0.0), (120.0, 30.0)],
        targets=[(60.0, -40.0), (90.0, 80.0)],
        duration=2.0,
        frame_length=2.0,
        slot=0.5,
        min_rate=0.0,
        start=(30.0, 10.0),
        end=(40.0, 20.0),
    )
    q = np.array([[30.0, 10.0], [35.0, 14.0], [50.0, 20.0], [40.0, 20.0]])
    rc, rd, feas = ps_qp._slot_rates(sc, q)
    qp = ps_qp.AssociationQP(sc, 1, "CLARABEL")
    k, j, n = sc.num_users, sc.num_targets, q.shape[0]
    alpha, e, _, _ = qp.solve(
        rc, rd, feas, np.zeros((k, n)), np.zeros((k, j, n)), 0.0, float(rc.max())
    )
    got = bound_objective(sc, q, alpha, e)
    # enumeration: targets to distinct slots, each with a user; other slots serve the best user
    rcm = nm.comm_rate(sc, q)  # (N, K)
    rb = nm.isac_rate_bound(sc, q)  # (N, K, J)
    best = -np.inf
    for slots in itertools.permutations(range(n), j):
        for users in itertools.product(range(k), repeat=j):
            vals = [rb[s, u, t] for t, (s, u) in enumerate(zip(slots, users))]
            if np.any(np.isnan(vals)):
                continue
            total = sum(vals) + sum(rcm[s].max() for s in range(n) if s not in slots)
            best = max(best, total / n)
    assert np.isfinite(best)
    assert_allclose(got, best, rtol=1e-6)


# ------------------------------------------------------------------------- step c
def test_trajectory_step_minorizes_and_ascends(small):
    sc = small
    q0 = straight_flight_trajectory(sc)
    rc, rd, feas = ps_qp._slot_rates(sc, q0)
    k, j, n = sc.num_users, sc.num_targets, sc.num_slots
    qp = ps_qp.AssociationQP(sc, sc.num_frames, "CLARABEL")
    alpha, e, _, _ = qp.solve(
        rc, rd, feas, np.zeros((k, n)), np.zeros((k, j, n)), 0.0, float(rc.max())
    )
    e = np.where(e > ps_qp._ACTIVE, e, 0.0)  # what the step sees
    q1, val_new, val_old, _, _, _ = ps_traj.trajectory_step(
        sc, q0, alpha, e, sc.num_frames, True, "CLARABEL"
    )
    alpha_c = np.where(alpha - e.sum(axis=1) > ps_qp._ACTIVE, alpha, e.sum(axis=1))
    # tangent exact at the current point
    assert_allclose(val_old, bound_objective(sc, q0, alpha_c, e), rtol=1e-9)
    # a minorant below the true objective at the new point, and an ascent
    feas1 = nm.sensing_feasible(sc, q1).T
    assert np.all(feas1[e.sum(axis=0) > 0])  # (J-27) where the step senses
    assert val_new <= bound_objective(sc, q1, alpha_c, e) + 1e-7
    assert val_new >= val_old - 1e-7
    steps = np.linalg.norm(np.diff(q1, axis=0), axis=1)
    assert steps.max() <= sc.step * (1 + 1e-9)
    assert_allclose(q1[[0, -1]], [sc.start_xy, sc.end_xy], atol=1e-12)


# ------------------------------------------------------------------------ scheme
def test_solution_validates_and_beats_benchmarks(small, small_solution):
    sol = small_solution
    report = validate_network(sol)
    assert report.ok, str(report)
    assert sol.scheme == "penalty-sca"
    sf = solve(small, "straight-flight").average_rate
    fhf = solve(small, "fly-hover-fly").average_rate
    assert sol.average_rate >= max(sf, fhf) - 1e-9
    # the algorithm starts at FHF's trajectory and must have moved it
    assert sol.info["initial_rate"] == pytest.approx(fhf, rel=1e-9)
    assert sol.average_rate > fhf + 1e-3


def test_diagnostics_are_consistent(small_solution):
    info = small_solution.info
    assert info["iterations"] == len(info["history"]) >= 1
    assert info["solver_calls"]["trajectory"] >= info["iterations"]  # + retries of failed steps
    assert info["solver_calls"]["association"] == info["iterations"] + 1  # + the LP start
    for block in ("association", "trajectory"):
        assert info["seconds_per_call"][block] > 0
    # the exact scheduling is optimal for the trajectory: a feasible own schedule cannot beat it
    if info["own_schedule_feasible"]:
        assert info["own_schedule_rate"] <= small_solution.average_rate + 1e-9
    # Lemma 2 is a lower bound of the true rate on the algorithm's own relaxed variables
    assert info["bound_rate"] <= small_solution.average_rate + 0.5
    etas = [h["eta"] for h in info["history"]]
    assert all(b <= a for a, b in zip(etas, etas[1:]))  # eta only shrinks


def test_block_ascent_is_monotone_for_fixed_eta(small_solution):
    """Within one value of eta every sweep (steps a, b, c) raises the penalized objective."""
    hist = small_solution.info["history"]
    for a, b in zip(hist, hist[1:]):
        if a["eta"] == b["eta"]:
            assert b["objective"] >= a["objective"] - 1e-6 * max(1.0, abs(a["objective"]))


def test_infeasible_initial_trajectory_is_reported(small):
    # a straight flight far from the targets cannot sense them
    sc = small.replace(start=(250.0, 700.0), end=(400.0, 700.0))
    with pytest.raises(InfeasibleError):
        solve(sc, "penalty-sca", init="straight-flight")


def test_memory_estimate_is_checked_before_work(small):
    need = ps_opts.memory_estimate(small, small.num_slots)
    k, j, n = small.num_users, small.num_targets, small.num_slots
    assert need == ps_opts.BYTES_PER_ENTRY * k * n * (j + 1)
    with pytest.raises(ParameterError, match="memory_budget.*duration"):
        solve(small, "penalty-sca", memory_budget=need / 2)
    with pytest.raises(ParameterError, match="memory_budget"):
        solve(small, "penalty-sca", memory_budget=-1.0)


@pytest.mark.parametrize("route", ["direct", "cvxpy"])
def test_association_qp_memory_is_linear_in_size(route):
    """Traced bytes of building and solving one association QP (K = J = 4, N = 160), by
    either route: within the estimate, and far below the 8 (K J N)^2 bytes of the former
    DPP form (264 MB measured there against 4 MB)."""
    import tracemalloc

    sc = Scenario(duration=40.0)
    q = straight_flight_trajectory(sc)
    rc, rd, feas = ps_qp._slot_rates(sc, q)
    k, j, n = sc.num_users, sc.num_targets, sc.num_slots
    args = (rc, rd, feas, np.zeros((k, n)), np.zeros((k, j, n)), 0.01, float(rc.max()))
    qp_class = ps_qp.AssociationQP if route == "direct" else ps_cvx.CvxpyAssociationQP
    qp_class(sc, sc.num_frames, "CLARABEL").solve(*args)  # lazy imports, untraced
    tracemalloc.start()
    try:
        qp_class(sc, sc.num_frames, "CLARABEL").solve(*args)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= (k * j * n) ** 2
    assert peak <= ps_opts.memory_estimate(sc, n)


def test_issue_18_scenario_fits_and_a_small_budget_refuses_it():
    """K = J = 8, T = 320 s, 0.25 s slots: the DPP form asked for 8 (K J N)^2 = 50 GiB;
    the constant form needs 4 KB per K N (J + 1) entry, 0.38 GB, inside the default
    2 GB, and a budget below that is refused before any start is searched."""
    base = Scenario()
    users = [(250.0 + 45 * i, 400.0 + 10 * (i % 2)) for i in range(8)]
    targets = [(360.0 + 12 * i, 130.0 + 8 * (i % 3)) for i in range(8)]
    sc = base.replace(users=users, targets=targets, duration=320.0)
    need = ps_opts.memory_estimate(sc, sc.num_slots)
    assert need == 4096 * 8 * 1280 * 9 < 2e9 < 8 * (8 * 8 * 1280) ** 2
    with pytest.raises(ParameterError, match="memory_budget.*0.377 GB.*N = 1280"):
        solve(sc, "penalty-sca", memory_budget=1e8)


def test_work_budget_stops_and_says_so(small):
    sol = solve(small, "penalty-sca", max_solver_calls=5)
    info = sol.info
    assert validate_network(sol).ok
    assert info["stopped"] == "max_solver_calls" and info["budget_hit"] is True
    assert sum(info["solver_calls"].values()) <= 5
    assert not small_default_hits_budget(small)


def small_default_hits_budget(sc):
    return solve(sc, "penalty-sca").info["budget_hit"]


def test_tour_start_where_fly_hover_fly_is_infeasible(tl40):
    """Gamma = 8e-4 (sensing radius 20 m): no position senses both targets, so FHF is
    infeasible, but one 40 s frame can visit both; both schemes solve it."""
    sc = tl40.replace(gain_threshold=8e-4)
    with pytest.raises(InfeasibleError):
        solve(sc, "fly-hover-fly")
    q = ps.tour_trajectory(sc)
    assert np.linalg.norm(np.diff(q, axis=0), axis=1).max() <= sc.step
    assert_allclose(q[[0, -1]], [sc.start_xy, sc.end_xy], atol=1e-12)
    near = np.linalg.norm(q[:, None] - sc.target_xy[None], axis=-1).min(axis=0)
    assert np.all(near <= sc.sensing_radius)  # passes within range of each target
    for scheme in ("penalty-sca", "low-complexity"):
        sol = solve(sc, scheme)
        report = validate_network(sol)
        assert report.ok, str(report)
    assert sol.info["start"] == "tour"


def test_exact_start_is_the_exact_schedule(small):
    """The fallback start is binary, feasible for the relaxed polytope, and the exact schedule."""
    q = ps.initial_trajectory(small, "fly-hover-fly")
    alpha, e = ps_loop._exact_start(small, q, small.num_frames, True)
    from ipsac.network.schedule import schedule

    sched = schedule(small, q)
    assert set(np.unique(alpha)) <= {0.0, 1.0} and set(np.unique(e)) <= {0.0, 1.0}
    assert np.all(alpha.sum(axis=0) <= 1)  # (J-7)
    assert np.all(alpha >= e.sum(axis=1))  # (J-24)
    sensed = e.sum(axis=0).reshape(small.num_targets, small.num_frames, -1).sum(axis=2)
    assert np.all(sensed == 1)  # (J-25)
    assert_allclose(
        np.where(alpha.max(axis=0) > 0, alpha.argmax(axis=0), -1)[sched.user >= 0],
        sched.user[sched.user >= 0],
    )


# -------------------------------------------------------------------- slow checks
FIGURE_POINTS = {  # the journal's figure scenarios, 1 s slots unless stated
    "fig5/7 T_L=40": dict(duration=40.0, frame_length=40.0),
    "fig7 Gamma=1e-4": dict(duration=40.0, frame_length=40.0, gain_threshold=1e-4),
    "fig5 T_L=10": dict(duration=40.0, frame_length=10.0),
    "fig5 T_L=5": dict(duration=40.0, frame_length=5.0),
    "fig3 Gamma=0": dict(duration=40.0, frame_length=20.0, gain_threshold=0.0),
    "fig3 Gamma=12e-5": dict(duration=40.0, frame_length=20.0, gain_threshold=12e-5),
    # at 1 s slots the first 5 s frame cannot reach four targets (every scheme is infeasible)
    "fig4 Gamma=1.2e-4 T_L=5": dict(
        duration=40.0, frame_length=5.0, gain_threshold=1.2e-4, slot=0.5
    ),
    "fig8b T=320": dict(duration=320.0, slot=2.0),
    "fig9 a=4": dict(duration=40.0, frame_length=20.0, pathloss_exponent=4.0, gain_threshold=8e-9),
}


@pytest.mark.slow
@pytest.mark.parametrize("point", list(FIGURE_POINTS))
@pytest.mark.parametrize("scheme", ["penalty-sca", "low-complexity"])
def test_figure_points_solve(point, scheme):
    sc = Scenario(**{"slot": 1.0, **FIGURE_POINTS[point]})
    sol = solve(sc, scheme)
    report = validate_network(sol)
    assert report.ok, str(report)
    for benchmark in ("straight-flight", "fly-hover-fly"):  # SF is infeasible at T_L = 5 s
        try:
            rate = solve(sc, benchmark).average_rate
        except InfeasibleError:
            continue
        if scheme == "penalty-sca" or benchmark == "straight-flight":  # penalty-sca starts at FHF
            assert sol.average_rate >= rate - 1e-9, benchmark


@pytest.mark.slow
def test_defaults_beat_benchmarks():
    sc = Scenario()
    sol = solve(sc, "penalty-sca")
    assert validate_network(sol).ok
    best = max(solve(sc, s).average_rate for s in ("straight-flight", "fly-hover-fly"))
    assert sol.average_rate >= best


@pytest.mark.slow
def test_random_scenarios_beat_benchmarks(rng):
    done = 0
    while done < 3:
        k, j = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        try:
            sc = Scenario(
                users=rng.uniform(0, 500, (k, 2)).tolist(),
                targets=rng.uniform(0, 500, (j, 2)).tolist(),
                start=rng.uniform(0, 500, 2).tolist(),
                end=rng.uniform(0, 500, 2).tolist(),
                duration=20.0,
                frame_length=10.0,
                slot=0.5,
                min_rate=float(rng.choice([0.0, 0.25])),
            )
        except ParameterError:
            continue
        rates = {}
        for scheme in ("straight-flight", "fly-hover-fly"):
            try:
                rates[scheme] = solve(sc, scheme).average_rate
            except InfeasibleError:
                pass
        if not rates:
            continue
        # FHF's trajectory is the default start; where FHF is infeasible, SF's
        init = "fly-hover-fly" if "fly-hover-fly" in rates else "straight-flight"
        sol = solve(sc, "penalty-sca", init=init)
        assert validate_network(sol).ok
        assert sol.average_rate >= max(rates.values()) - 1e-9
        done += 1
