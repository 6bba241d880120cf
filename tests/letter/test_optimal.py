"""The certified optimum: lattice DP, its trajectory, its refinement and its limits."""

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

import ipsac
from ipsac.letter.plans import plan_throughput
from ipsac.letter.schemes.optimal import dp_solve, lattice_for, refine_plan

P = ipsac.SystemParams()


def _tiny():
    # Two frames of four 0.1 s steps; dx = 3 m; a narrow sensing region around D = 60 m.
    return ipsac.SystemParams(
        antennas=4,
        altitude=50.0,
        target_distance=60.0,
        gain_threshold=1.4e-4,
        frame_length=0.4,
        duration=0.8,
        sensing_time=0.1,
        max_speed=30.0,
    )


def test_dp_equals_brute_force_on_a_tiny_lattice():
    p = _tiny()
    lat = lattice_for(p, 0.1)
    assert (lat.steps, lat.sense_steps, lat.dx) == (4, 1, 3.0)
    x = lat.positions

    def f(z):
        return float(ipsac.communication_rate(p, z))

    # Step rewards from the definitions, by adaptive quadrature (independent of ipsac.letter.flight).
    move = np.array(
        [
            quad(
                lambda s, c=c: f(x[c] + (x[c + 1] - x[c]) * s / lat.dt),
                0,
                lat.dt,
                epsabs=0,
                epsrel=1e-13,
            )[0]
            for c in range(x.size - 1)
        ]
    )
    hover = np.array([f(z) * lat.dt for z in x])
    feasible = ipsac.sensing_feasible(p, x)
    sense = np.where(feasible, p.sensing_time * np.nan_to_num(ipsac.sensing_rate(p, x)), -np.inf)
    i0 = lat.index(p.x_start)
    steps = 2 * lat.steps
    moves = np.array(list(itertools.product((-1, 0, 1), repeat=steps)))
    path = i0 + np.concatenate(
        [np.zeros((moves.shape[0], 1), int), np.cumsum(moves, axis=1)], axis=1
    )
    ok = np.all((path >= 0) & (path < x.size), axis=1) & (path[:, -1] == i0)
    moves, path = moves[ok], path[ok]
    lo_cell = np.minimum(path[:, :-1], path[:, 1:])
    base = np.where(moves == 0, hover[path[:, 1:]], move[np.clip(lo_cell, 0, x.size - 2)])
    best = -np.inf
    for s1 in range(lat.steps):
        for s2 in range(lat.steps, steps):
            r = base.copy()
            for s in (s1, s2):
                r[:, s] = np.where(moves[:, s] == 0, sense[path[:, s + 1]], -np.inf)
            best = max(best, float(np.max(r.sum(axis=1))))
    dp = dp_solve(p, 0.1)
    assert np.isfinite(best)
    assert_allclose(dp.throughput, best, rtol=1e-12)


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"start": 300.3, "end": 351.7},
        {"duration": 5.0},
        {"duration": 10.0, "start": 330.3, "end": 401.0},
    ],
)
@pytest.mark.parametrize("free", [False, True])
def test_lattice_trajectory_is_feasible_and_achieves_the_dp_value(changes, free):
    p = P.replace(**changes)
    sol = ipsac.solve(p, "optimal", refine=False, free_endpoints=free)
    report = ipsac.validate(sol)
    assert report.ok, str(report)
    assert_allclose(sol.throughput, sol.info["lattice_rate"] * p.duration, rtol=1e-12)
    assert_allclose(report.recomputed_rate, sol.info["lattice_rate"], rtol=1e-9)


def test_free_endpoint_dp_reproduces_the_upper_bound():
    # An independent check of Lemmas 2-3: the DP knows nothing of their structure.
    ub = ipsac.solve(P, "upper-bound").average_rate
    gaps = []
    for step in (0.1, 0.05, 0.025):
        dp = dp_solve(P, step, free_endpoints=True)
        gaps.append((ub - dp.throughput / P.duration) / ub)
    assert all(g >= -1e-12 for g in gaps)  # nothing beats the upper bound
    assert gaps[0] < 2e-4  # lattice error at the default step
    assert gaps[-1] < gaps[0]  # and it shrinks as the lattice is refined


def test_refinement_improves_and_keeps_feasibility():
    sol = ipsac.solve(P, "optimal", certify=False)
    assert sol.info["refined"]
    assert sol.average_rate >= sol.info["lattice_rate"]
    assert ipsac.validate(sol).ok
    assert sol.average_rate <= ipsac.solve(P, "upper-bound").average_rate


def test_refine_plan_never_worsens_a_plan():
    xs, ts = ipsac.letter.plans.proposed_plan(P)
    before = plan_throughput(P, xs, ts, P.x_start, P.x_end)
    rx, rt, value, _ = refine_plan(P, xs, ts, P.x_start, P.x_end, step=1.0)
    assert value >= before
    assert_allclose(plan_throughput(P, rx, rt, P.x_start, P.x_end), value, rtol=1e-12)


def test_default_resolution_is_converged():
    coarse = ipsac.solve(P, "optimal", certify=False).average_rate
    fine = ipsac.solve(P, "optimal", time_step=0.025, certify=False).average_rate
    assert abs(coarse - fine) / fine < 1e-4


def test_one_frame_scenario_with_off_lattice_endpoints():
    p = ipsac.SystemParams(
        antennas=2,
        altitude=20.0,
        target_distance=418.0,
        gain_threshold=2.5e-4,
        duration=1.0,
        frame_length=1.0,
        max_speed=5.0,
        start=396.0,
        end=396.0,
    )
    sol = ipsac.solve(p, "optimal")
    assert ipsac.validate(sol).ok
    assert sol.average_rate >= ipsac.solve(p, "proposed").average_rate * (1 - 1e-12)


def test_bad_time_step_is_rejected():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ipsac.ParameterError, match="time_step"):
            ipsac.solve(P, "optimal", time_step=bad)
    with pytest.raises(ipsac.ParameterError, match="resolution"):
        ipsac.solve(P, "optimal", resolution=3)


def test_declared_options_match_the_signature():
    # solve() and the CLI check option names against SCHEME_OPTIONS; it must not drift.
    import inspect

    from ipsac.letter.dispatch import SCHEME_OPTIONS
    from ipsac.letter.schemes.optimal import optimal

    sig = inspect.signature(optimal).parameters
    assert set(SCHEME_OPTIONS["optimal"]) == {n for n in sig if n != "params"}


# ------------------------------------------------ reliability (budget, fallback, options)
def test_lattice_is_sized_from_the_budget_not_the_scenario():
    # 12,651 cells and a MemoryError at 8 GB before: the span is now clipped to the
    # positions reachable in T, and every lattice fits the budget it is given.
    from ipsac.letter.schemes.optimal import lattice_cost

    p = P.replace(gain_threshold=1e-7, max_speed=5, frame_length=0.5, sensing_time=0.25, duration=5)
    lat = lattice_for(p)
    mem, sec = lattice_cost(lat.steps, lat.sense_steps, lat.size, p.frames)
    assert mem <= 2e9 and sec <= 60
    assert lat.positions.min() >= p.x_start - p.max_speed * p.duration - 2 * lat.dx
    sol = ipsac.solve(p, "optimal", certify=False)
    assert ipsac.validate(sol).ok
    # V_max = 1e4 m/s would have needed hundreds of thousands of cells: a small budget
    # coarsens the lattice (or skips it) and the answer is still valid.
    q = P.replace(max_speed=1e4, duration=50)  # the largest speed ipsac.letter.params.BOUNDS allows
    for budget in (1e8, 1e6):
        try:
            lat = lattice_for(q, memory_budget=budget, time_budget=1.0)
        except ipsac.ParameterError as exc:
            assert "budget" in str(exc)
        else:
            mem, sec = lattice_cost(lat.steps, lat.sense_steps, lat.size, q.frames)
            assert mem <= budget and sec <= 1.0
    sol = ipsac.solve(q, "optimal", time_budget=2.0)
    assert ipsac.validate(sol).ok
    assert sol.average_rate >= ipsac.solve(q, "proposed").average_rate * (1 - 1e-12)
    assert sol.certificate.upper_bound >= sol.average_rate


def test_feasibility_is_decided_exactly_not_by_the_lattice():
    p = P.replace(
        gain_threshold=1e-7,
        sensing_time=3.6,
        end=150,
        frame_length=4,
        duration=40,
        max_speed=40,
        target_distance=300,
    )
    prop = ipsac.solve(p, "proposed")
    sol = ipsac.solve(p, "optimal")
    assert ipsac.validate(sol).ok
    assert sol.average_rate >= prop.average_rate * (1 - 1e-12)
    assert sol.certificate.upper_bound >= sol.average_rate


def test_tiny_positive_threshold_needs_no_time_step():
    p = P.replace(gain_threshold=1e-14)
    sol = ipsac.solve(p, "optimal", certify=False)
    assert ipsac.validate(sol).ok
    assert sol.average_rate >= ipsac.solve(p, "proposed").average_rate * (1 - 1e-12)


@pytest.mark.parametrize(
    "name, bad",
    [
        ("free_endpoints", "maybe"),
        ("refine", "no"),
        ("refine", 1),
        ("certify", None),
        ("time_step", True),
        ("time_step", "0.1"),
        ("time_step", float("inf")),
        ("gap_tol", -1.0),
        ("memory_budget", float("nan")),
        ("time_budget", False),
        ("certify_rounds", 2.5),
        ("certify_rounds", 0),
        ("certify_rounds", True),
        ("certify_time", float("inf")),
    ],
)
def test_options_are_validated_strictly(name, bad):
    with pytest.raises(ipsac.ParameterError, match=name):
        ipsac.solve(P, "optimal", **{name: bad})
