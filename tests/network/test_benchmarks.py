"""SF and FHF: their trajectories, hover position search, exact scheduling."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from ipsac import InfeasibleError
from ipsac.network import Scenario, schedule, solve
from ipsac.network.schemes.benchmarks import (fly_hover_fly_trajectory, hover_frame_value,
                                              straight_flight_trajectory)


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
    assert_allclose(steps[:max(n1 - 1, 0)], sc.step, rtol=1e-12)
    assert_allclose(steps[len(steps) - max(n2 - 1, 0):], sc.step, rtol=1e-12)
    hover = q[n1:sc.num_slots - n2]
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
