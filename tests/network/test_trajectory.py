"""The trajectory repair: random infeasible trajectories come out valid, feasible ones unchanged.

References are independent of the repair: the validator's own tolerances (moves at
most ``V_max dt (1 + 1e-9)``, exact endpoints), a brute-force projection onto the
intersection of two discs over a fine polar grid, and the identity on feasible input.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipsac import ParameterError
from ipsac.network import Scenario
from ipsac.network.trajectory import _nearest_in_discs, is_feasible_trajectory, project_trajectory


@pytest.fixture(scope="module")
def sc() -> Scenario:
    return Scenario(duration=20.0, frame_length=10.0, slot=0.5)  # step 15 m, N = 40


def moves(q):
    return np.linalg.norm(np.diff(q, axis=0), axis=1)


def assert_valid(sc, q):
    assert np.all(moves(q) <= sc.step * (1 + 1e-9))
    assert np.array_equal(q[0], sc.start_xy) and np.array_equal(q[-1], sc.end_xy)


def random_feasible(sc, rng, n=None):
    """A random walk from q_I with moves <= V_max dt that ends at q_F: a straight line
    plus a bump that vanishes at both ends, scaled until it is feasible."""
    n = n or sc.num_slots
    t = np.linspace(0.0, 1.0, n)[:, None]
    line = sc.start_xy + t * (sc.end_xy - sc.start_xy)
    bump = np.sin(np.pi * t) * rng.normal(0, 200, 2) + np.sin(3 * np.pi * t) * rng.normal(0, 60, 2)
    for s in np.linspace(1.0, 0.0, 101):
        q = line + s * bump
        if moves(q).max() <= sc.step:
            return q
    raise AssertionError("unreachable: the straight line is feasible")


def test_random_infeasible_trajectories_are_repaired(sc):
    rng = np.random.default_rng(7)
    for trial in range(200):
        scale = [1e-6, 1e-3, 1.0, 50.0, 500.0][trial % 5]
        q = random_feasible(sc, rng) + rng.normal(0, scale, (sc.num_slots, 2))
        assert not is_feasible_trajectory(sc, q)
        out = project_trajectory(sc, q)
        assert_valid(sc, out)
        # a small perturbation is repaired by a change of its own size
        if scale <= 1e-3:
            assert np.max(np.abs(out - q)) <= 20 * scale


def test_micrometre_excess_on_the_first_and_last_moves(sc):
    """What the SCA step left: the endpoints pinned after a solve moved them 1e-5 m."""
    q = random_feasible(sc, np.random.default_rng(3))
    q[1] = q[0] + (q[1] - q[0]) / np.linalg.norm(q[1] - q[0]) * sc.step  # first move at full speed
    q[-2] = q[-1] + (q[-2] - q[-1]) / np.linalg.norm(q[-2] - q[-1]) * sc.step
    q[1] += 4e-5 * (q[1] - q[0]) / sc.step
    q[-2] += 9e-5 * (q[-2] - q[-1]) / sc.step
    assert moves(q).max() > sc.step + 3e-5
    out = project_trajectory(sc, q)
    assert_valid(sc, out)
    assert np.max(np.abs(out - q)) <= 1e-4


def test_feasible_trajectories_are_unchanged(sc):
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = random_feasible(sc, rng)
        q[0], q[-1] = sc.start_xy, sc.end_xy
        assert is_feasible_trajectory(sc, q)
        assert np.array_equal(project_trajectory(sc, q), q)


def test_endpoints_off_only_the_speed(sc):
    rng = np.random.default_rng(5)
    q = rng.uniform(0, 500, (30, 2))
    out = project_trajectory(sc, q, endpoints=False)
    assert np.array_equal(out[0], q[0])
    assert np.all(moves(out) <= sc.step * (1 + 1e-12))


def test_full_speed_span():
    """q_F exactly N - 1 moves away: the only feasible trajectory is the straight line at V_max."""
    sc = Scenario(
        duration=4.0,
        frame_length=4.0,
        slot=1.0,
        start=(0.0, 0.0),
        end=(90.0, 0.0),
        users=[(0.0, 0.0)],
        targets=[(10.0, 0.0)],
    )
    q = np.array([[0.0, 0.0], [40.0, 10.0], [40.0, -5.0], [90.0, 0.0]])
    out = project_trajectory(sc, q)
    assert_valid(sc, out)
    np.testing.assert_allclose(out[:, 0], [0, 30, 60, 90], atol=1e-9)
    np.testing.assert_allclose(out[:, 1], 0.0, atol=1e-6)


def test_nearest_in_discs_against_brute_force():
    rng = np.random.default_rng(2)
    radius = np.sqrt(np.linspace(0, 1, 401))[:, None]
    angle = np.linspace(0, 2 * np.pi, 721)[None]
    for _ in range(30):
        c1, c2 = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        r1, r2 = rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.5)
        if math.dist(c1, c2) > r1 + r2:
            continue
        x = rng.uniform(-3, 3, 2)
        pts = c1 + r1 * np.stack([radius * np.cos(angle), radius * np.sin(angle)], -1).reshape(
            -1, 2
        )
        pts = pts[np.linalg.norm(pts - c2, axis=1) <= r2]
        best = np.min(np.linalg.norm(pts - x, axis=1))
        p = _nearest_in_discs(x, c1, r1, c2, r2)
        assert math.dist(p, c1) <= r1 + 1e-12 and math.dist(p, c2) <= r2 + 1e-12
        assert math.dist(p, x) <= best + 1e-12
        assert math.dist(p, x) >= best - 5e-3  # the grid's resolution


def test_bad_input_is_a_parameter_error(sc):
    with pytest.raises(ParameterError, match="q"):
        project_trajectory(sc, np.zeros((5, 3)))
    with pytest.raises(ParameterError, match="q"):
        project_trajectory(sc, np.full((5, 2), np.nan))
