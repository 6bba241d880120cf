"""SF and FHF: their trajectories, hover position search, exact scheduling."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from ipsac import InfeasibleError
from ipsac.network import Scenario, schedule, solve
from ipsac.network.schemes.benchmarks import (
    fly_hover_fly_trajectory,
    hover_frame_value,
    straight_flight_trajectory,
)


def test_straight_flight_trajectory():
    sc = Scenario()
    q = straight_flight_trajectory(sc)
    assert q.shape == (sc.num_slots, 2)
    assert_array_equal(q[0], sc.start_xy)
    assert_array_equal(q[-1], sc.end_xy)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert_allclose(steps, np.linalg.norm(sc.end_xy - sc.start_xy) / (sc.num_slots - 1), rtol=1e-9)
    assert np.all(steps <= sc.step)


@pytest.mark.parametrize("p", [(400.0, 300.0), (270.0, 200.0), (530.0, 200.0), (100.0, 700.0)])
def test_fly_hover_fly_trajectory(p):
    sc = Scenario()
    q = fly_hover_fly_trajectory(sc, p)
    assert_array_equal(q[0], sc.start_xy)
    assert_array_equal(q[-1], sc.end_xy)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert np.all(steps <= sc.step * (1 + 1e-12))
    d1, d2 = np.linalg.norm(np.subtract(p, sc.start_xy)), np.linalg.norm(np.subtract(p, sc.end_xy))
    n1, n2 = int(np.ceil(d1 / sc.step - 1e-12)), int(np.ceil(d2 / sc.step - 1e-12))
    # full-speed moves except the last move of each leg; hovering in between
    assert_allclose(steps[: max(n1 - 1, 0)], sc.step, rtol=1e-12)
    assert_allclose(steps[len(steps) - max(n2 - 1, 0) :], sc.step, rtol=1e-12)
    hover = q[n1 : sc.num_slots - n2]
    assert_allclose(hover, np.tile(p, (len(hover), 1)), atol=1e-9)
    assert np.count_nonzero(steps > 1e-9) == n1 + n2


def test_fly_hover_fly_unreachable():
    sc = Scenario(duration=20.0, frame_length=20.0)
    with pytest.raises(InfeasibleError, match="moves"):
        fly_hover_fly_trajectory(sc, (2000.0, 2000.0))


def test_hover_frame_value_exact_without_qos(rng):
    """Without QoS, the score of a hover frame is the exact schedule of that frame."""
    sc = Scenario(min_rate=0.0, duration=20.0)
    for p in rng.uniform(300, 500, (5, 2)):
        v = float(hover_frame_value(sc, p))
        if not np.isfinite(v):
            continue
        s = schedule(sc, np.tile(p, (sc.num_slots, 1)))
        assert v == pytest.approx(s.average_rate, rel=1e-12)


def test_hover_frame_value_with_qos_is_feasible_lower_bound(rng):
    sc = Scenario(duration=20.0)
    for p in rng.uniform(330, 470, (5, 2)):
        v = float(hover_frame_value(sc, p))
        try:
            exact = schedule(sc, np.tile(p, (sc.num_slots, 1))).average_rate
        except InfeasibleError:
            continue
        if np.isfinite(v):  # a fractional feasible point: within one slot's rate of the optimum
            assert v <= exact + 14.0 / sc.slots_per_frame


def test_fhf_search_beats_a_grid_of_hover_positions():
    sc = Scenario(duration=40.0)
    sf, fhf = solve(sc, "straight-flight"), solve(sc, "fly-hover-fly")
    assert fhf.average_rate > sf.average_rate
    p = np.asarray(fhf.info["hover_position"])
    assert np.all(np.linalg.norm(p - sc.target_xy, axis=1) <= sc.sensing_radius)
    # a coarse grid of hover positions, each flown and scheduled exactly, does not beat the search
    gx, gy = np.meshgrid(np.linspace(350, 450, 3), np.linspace(200, 300, 3))
    best = -np.inf
    for c in np.stack([gx.ravel(), gy.ravel()], -1):
        try:
            s = schedule(sc, fly_hover_fly_trajectory(sc, c))
        except InfeasibleError:
            continue
        best = max(best, s.average_rate)
    assert fhf.average_rate >= best - 1e-3


def test_no_common_sensing_position():
    sc = Scenario(targets=[[0, 0], [1000, 0]], start=(500, 0), end=(500, 0))
    with pytest.raises(InfeasibleError, match="no position"):
        solve(sc, "fly-hover-fly")


# ----------------------------------------------------------------- budgets (issue 18)
import math  # noqa: E402
import tracemalloc  # noqa: E402

from ipsac import ParameterError  # noqa: E402
from ipsac.network.schemes import benchmarks as B  # noqa: E402


def _placed(rng, k, j):
    base = Scenario()
    return base.replace(
        users=rng.uniform(200, 600, (k, 2)).tolist(),
        targets=(np.array([400.0, 180.0]) + rng.uniform(-30, 30, (j, 2))).tolist(),
        duration=40.0,
    )


@pytest.mark.parametrize("ties", ["index", "argsort"])
@pytest.mark.parametrize("k,j", [(1, 1), (4, 4), (8, 8), (6, 2)])
def test_score_memory_estimate_covers_the_actual_peak(rng, k, j, ties):
    """tracemalloc's peak of scoring a chunk (the fly-hover-fly score and the merge)
    is below the estimate, and the estimate is not more than three times it."""
    sc = _placed(rng, k, j)
    lo, hi = B._search_box(sc)
    grid = 60
    per = B.score_bytes_per_point(sc)

    def score(p):
        v = B.hover_frame_value(sc, p)
        reach = B._moves(np.linalg.norm(p - sc.start_xy, axis=-1), sc.step) + B._moves(
            np.linalg.norm(p - sc.end_xy, axis=-1), sc.step
        )
        return np.where(reach <= sc.num_slots - 1, v, -np.inf)

    tracemalloc.start()
    B.grid_top(sc, score, lo, hi, grid, 75, memory_budget=per * grid * grid, ties=ties)  # one chunk
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak <= per * grid * grid
    assert per * grid * grid <= 3 * peak


def test_grid_top_in_chunks_is_the_full_grid_sorted(rng):
    """Chunked (a tiny memory budget: 7 points a chunk) = the whole grid scored at once,
    sorted by value then index (brute force)."""
    sc = Scenario(duration=40.0)
    lo, hi = B._search_box(sc)
    grid = 23
    gx, gy = np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid)
    pts = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    vals = np.round(hover_frame_value(sc, pts), 1)  # rounded: many ties
    order = [
        i for i in sorted(range(len(vals)), key=lambda i: (-vals[i], i)) if np.isfinite(vals[i])
    ]
    score = lambda p: np.round(hover_frame_value(sc, p), 1)  # noqa: E731
    got_p, got_v = B.grid_top(
        sc, score, lo, hi, grid, 40, memory_budget=7.5 * B.score_bytes_per_point(sc)
    )
    assert_array_equal(got_p, pts[order[:40]])
    assert_array_equal(got_v, vals[order[:40]])


def test_grid_top_argsort_ties_are_fly_hover_fly_s_old_ranking():
    """In one chunk, ties="argsort" ranks as the old full-grid search did:
    numpy.argsort(-values) over the whole meshgrid, infinite scores dropped."""
    sc = Scenario(duration=40.0, gain_threshold=0.0)  # mirror-symmetric users: ties
    lo, hi = B._search_box(sc)
    grid = 31
    gx, gy = np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid)
    pts = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    score = lambda p: np.round(hover_frame_value(sc, p), 2)  # noqa: E731
    vals = score(pts)
    order = np.argsort(-vals)
    order = order[np.isfinite(vals[order])]
    got_p, got_v = B.grid_top(sc, score, lo, hi, grid, 60, memory_budget=2e9, ties="argsort")
    assert_array_equal(got_p, pts[order[:60]])
    assert len(set(vals[order[:60]].tolist())) < 60  # the ranking met ties


def test_separated_among_the_best_25_per_pick_equals_the_full_greedy(rng):
    """The first c picks two cells apart, from the 25 c best points only = from all points."""
    grid = 30
    spacing = np.array([1.0, 1.0])
    pts = (
        np.stack(np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij"), axis=-1).reshape(
            -1, 2
        )
        * 1.0
    )
    for _ in range(5):
        order = rng.permutation(len(pts))  # any ranking of the grid
        ranked = pts[order]
        full: list = []
        for p in ranked:  # the original loop, over every point
            if all(np.any(np.abs(p - c) > 2 * spacing) for c in full):
                full.append(p)
            if len(full) == 7:
                break
        got = B._separated(ranked[: 25 * 7], spacing, 7)
        assert_array_equal(np.array(got), np.array(full))


def test_fhf_point_budget_coarsens_the_grid_and_says_so():
    sc = Scenario(duration=40.0)
    sol = solve(sc, "fly-hover-fly", grid=121, point_budget=40 * 40 + 5)
    assert sol.info["grid"] == 40 and sol.info["grid_requested"] == 121
    full = solve(sc, "fly-hover-fly", grid=40)
    assert sol.average_rate == full.average_rate


def test_fhf_budgets_and_caps_are_clean_errors():
    sc = Scenario(duration=40.0)
    with pytest.raises(ParameterError, match="memory_budget: got 100.0 bytes, below"):
        solve(sc, "fly-hover-fly", memory_budget=100.0)
    assert B.MAX_CANDIDATES == 100
    with pytest.raises(ParameterError, match=r"candidates.*\[1, 100\]"):  # the option check, first
        solve(sc, "fly-hover-fly", candidates=1_000_000_000)
    with pytest.raises(ParameterError, match="candidates.*at most"):  # the scheme's own cap
        B.solve_fly_hover_fly(sc, candidates=1_000_000_000)
    with pytest.raises(ParameterError, match="point_budget"):
        solve(sc, "fly-hover-fly", point_budget=0)


def test_fhf_grid_far_over_budget_runs_on_the_budget_grid():
    """grid = 100000 (74.5 GiB as one array; the option check refuses it, the scheme itself
    lowers it): the grid of the work budget, same answer."""
    sc = Scenario(duration=40.0)
    sol = B.solve_fly_hover_fly(sc, grid=100_000, point_budget=2_500)
    assert sol.info["grid"] == math.isqrt(2_500) == 50
    assert sol.average_rate == solve(sc, "fly-hover-fly", grid=50).average_rate


def test_fhf_pruned_candidates_could_not_win():
    """Every candidate skipped by its bound schedules (exactly, whole) to no more than the
    result; and the result is the best exact rate over every candidate."""
    sc = Scenario(duration=40.0, min_rate=0.0, gain_threshold=1.2e-4, frame_length=5.0)
    sol = solve(sc, "fly-hover-fly", candidates=8)
    cands = sol.info["candidates"]
    rates = []
    for c in cands:
        try:
            rates.append(
                schedule(sc, fly_hover_fly_trajectory(sc, c["hover_position"])).average_rate
            )
        except InfeasibleError:
            continue
        if c.get("pruned"):
            assert c["bound"] >= rates[-1] - 1e-12
            assert rates[-1] <= sol.average_rate + 1e-12
        else:
            assert c["average_rate"] == pytest.approx(rates[-1], rel=1e-12)
    assert sol.average_rate == pytest.approx(max(rates), rel=1e-12)
    assert sol.info["pruned"] == sum(bool(c.get("pruned")) for c in cands) >= 1
