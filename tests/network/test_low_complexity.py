"""The low-complexity design: the shuttle's construction, Lemma 3, and the scheme.

- ``shuttle_trajectory`` is checked by its definition: every move within
  ``V_max dt``, ``q[1] = q_I``, ``q[N] = q_F``, and every frame lying wholly on the
  shuttle equal to the one-frame path or its reversal (frame-aligned phases);
- Lemma 3's time reversal: the path repeated and reversed frame after frame (no
  transit) schedules to exactly the one-frame rate (the exact scheduler run on both);
- the scheme returns validated solutions whose diagnostics match the trajectory;
- at T = T_L = 40 s (reduced), failed convex subproblems of the one-frame problem
  (injected) do not abort the design and are recorded (the figure points, slow, are
  in ``test_penalty_sca.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from ipsac import InfeasibleError, ParameterError, SolverError
from ipsac.network import Scenario
from ipsac.network.dispatch import solve
from ipsac.network.schedule import schedule
from ipsac.network.schemes import low_complexity as lc
from ipsac.network.schemes import penalty_sca_loop as ps_loop
from ipsac.network.schemes import penalty_sca_qp as ps_qp
from ipsac.network.validate import validate_network


@pytest.fixture(scope="module")
def small_solution(small):
    return solve(small, "low-complexity")


def random_path(sc, rng, centre):
    """A one-frame path of N_L positions with moves of at most V_max dt."""
    nl = sc.slots_per_frame
    ang = rng.uniform(0, 2 * np.pi, nl - 1)
    length = rng.uniform(0, sc.step, nl - 1)
    moves = np.stack([np.cos(ang), np.sin(ang)], axis=1) * length[:, None]
    return np.asarray(centre) + np.vstack([[0.0, 0.0], np.cumsum(moves, axis=0)])


@pytest.mark.parametrize("phase_frames", [0, 1])
def test_shuttle_meets_constraints_and_repeats_the_frame(small, rng, phase_frames):
    sc = small.replace(duration=60.0)
    nl = sc.slots_per_frame
    path = random_path(sc, rng, (330.0, 250.0))
    shuttle = lc.shuttle_trajectory(sc, path, phase_frames * nl)
    q, legs = shuttle.q, {"join": shuttle.join, "leave": shuttle.leave}
    assert shuttle.phase == phase_frames * nl
    assert q.shape == (sc.num_slots, 2)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert steps.max() <= sc.step * (1 + 1e-12)
    assert_allclose(q[0], sc.start_xy, atol=0)
    assert_allclose(q[-1], sc.end_xy, atol=0)
    full = 0
    for frame in range(sc.num_frames):
        lo, hi = frame * nl, (frame + 1) * nl - 1
        if lo >= legs["join"] and hi <= legs["leave"]:
            expect = path if (frame + phase_frames) % 2 == 0 else path[::-1]
            assert_allclose(q[lo : hi + 1], expect, atol=0)
            full += 1
    assert full >= 1
    # on the shuttle between join and leave, and on straight legs outside
    assert legs["join"] <= legs["leave"]


def test_shuttle_that_does_not_fit_is_reported(small, rng):
    path = random_path(small, rng, (2000.0, 2000.0))  # far beyond reach in 20 s
    with pytest.raises(InfeasibleError, match="reached"):
        lc.shuttle_trajectory(small, path, 0)


def test_time_reversed_frames_keep_the_frame_rate(small, rng):
    """Lemma 3: P, reversed P, P, ... has the one-frame rate (each frame is a permutation of P)."""
    path = random_path(small, rng, (340.0, 200.0))
    one = small.replace(duration=small.frame_length, start=tuple(path[0]), end=tuple(path[-1]))
    rate_one = schedule(one, path).average_rate
    frames = 4
    periodic = np.vstack([path if f % 2 == 0 else path[::-1] for f in range(frames)])
    many = small.replace(
        duration=frames * small.frame_length, start=tuple(periodic[0]), end=tuple(periodic[-1])
    )
    assert_allclose(schedule(many, periodic).average_rate, rate_one, rtol=1e-12)


def test_solution_validates(small, small_solution):
    sol = small_solution
    report = validate_network(sol)
    assert report.ok, str(report)
    info = sol.info
    assert info["phase"] in (0, small.slots_per_frame)  # frame-aligned on this scenario
    assert 0 <= info["join"] <= info["leave"] <= small.num_slots - 1
    assert info["transit_slots"] == info["join"] + small.num_slots - 1 - info["leave"]
    chosen = [c for c in info["candidates"] if c["phase"] == info["phase"]]
    assert chosen[0]["average_rate"] == pytest.approx(sol.average_rate, rel=1e-12)
    assert sol.average_rate == max(
        c["average_rate"] for c in info["candidates"] if c["average_rate"]
    )
    # the one-frame path is the stretch of q from the join on (its first full copy)
    q = sol.q
    assert np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= small.step * (1 + 1e-9))


def test_beats_straight_flight(small, small_solution):
    assert small_solution.average_rate >= solve(small, "straight-flight").average_rate


def test_options_are_validated(small):
    with pytest.raises(ParameterError, match="alignment"):
        lc.solve_low_complexity(small, alignment="centre")
    with pytest.raises(ParameterError, match="grid"):
        lc.solve_low_complexity(small, grid=2)


def test_immediate_alignment(small):
    """The literal reading: either a validated solution or a clear infeasibility."""
    try:
        sol = solve(small, "low-complexity", alignment="immediate")
    except InfeasibleError as exc:
        assert "phase" in str(exc)
    else:
        assert validate_network(sol).ok
        assert sol.info["alignment"] == "immediate"


def test_no_common_sensing_position(small):
    sc = small.replace(targets=((0.0, 0.0), (900.0, 0.0)), start=(10.0, 0.0), end=(20.0, 0.0))
    with pytest.raises(InfeasibleError, match="sensing"):
        lc.hover_start(sc)


def test_tl40_failed_subproblems_do_not_abort(monkeypatch):
    """T = T_L = 40 s, 1 s slots, K = J = 2: association call 3 and trajectory call 2 fail."""
    base = Scenario()
    sc = base.replace(
        users=base.users[:2], targets=base.targets[:2], duration=40.0, frame_length=40.0, slot=1.0
    )
    clean = solve(sc, "low-complexity")
    solve_qp, step = ps_qp.AssociationQP.solve, ps_loop._trajectory_step
    calls = {"a": 0, "t": 0}

    def qp(obj, *args, **kw):
        calls["a"] += 1
        if calls["a"] == 3:
            raise SolverError(
                "penalty-sca: the association step ended with status 'solver_error' (injected)"
            )
        return solve_qp(obj, *args, **kw)

    def traj(sc_, q0, *args, **kw):
        calls["t"] += 1
        if calls["t"] == 2:
            return q0.copy(), -np.inf, 0.0, 0.0, False, "solver_error (injected)"
        return step(sc_, q0, *args, **kw)

    monkeypatch.setattr(ps_qp.AssociationQP, "solve", qp)
    monkeypatch.setattr(ps_loop, "_trajectory_step", traj)  # the outer loop looks it up there
    sol = solve(sc, "low-complexity")
    report = validate_network(sol)
    assert report.ok, str(report)
    blocks = [f["block"] for f in sol.info["failures"]]
    assert blocks.count("association") == 1 and blocks.count("trajectory") == 1
    assert sol.info["failed_steps"] == {"association": 1, "trajectory": 1}
    assert clean.info["failed_steps"] == {"association": 0, "trajectory": 0}
    assert sol.average_rate >= solve(sc, "straight-flight").average_rate - 1e-9


@pytest.mark.slow
def test_defaults():
    sc = Scenario()
    sol = solve(sc, "low-complexity")
    assert validate_network(sol).ok
    assert sol.average_rate >= solve(sc, "straight-flight").average_rate


# ----------------------------------------------------------------- budgets (issue 18)
def test_refine_path_keeps_the_coarse_positions_and_the_speed(small, rng):
    for factor in (1, 2, 4, 5):  # divisors of N_L = 20
        c_sc = small.replace(slot=small.slot * factor)
        coarse = random_path(c_sc, rng, (330.0, 250.0))[: small.slots_per_frame // factor]
        fine = lc.refine_path(coarse, factor)
        assert fine.shape == (coarse.shape[0] * factor, 2)
        assert_allclose(fine[::factor], coarse, rtol=0, atol=1e-12)
        assert np.all(np.linalg.norm(np.diff(fine, axis=0), axis=1) <= small.step * (1 + 1e-9))
        assert_allclose(fine[-factor:], np.tile(coarse[-1], (factor, 1)), atol=1e-12)


def test_frame_coarsening_is_the_smallest_divisor_that_fits(small):
    """Against a brute-force scan written from the definition."""
    sc = small.replace(frame_length=12.0, duration=24.0)  # N_L = 24, K = J = 2
    nl, kj = sc.slots_per_frame, sc.num_users * sc.num_targets
    for budget in (200, 96, 48, 24, 8):
        ref = min(
            c for c in range(1, nl + 1) if nl % c == 0 and nl // c >= 2 and (nl // c) * kj <= budget
        )
        assert lc.frame_coarsening(sc, budget, 1e12) == ref
    mem = lc.frame_problem_bytes(6, 2, 2)
    assert lc.frame_coarsening(sc, 10**6, mem) == 4  # the memory budget binds: 24 / 4 = 6 slots
    with pytest.raises(ParameterError, match="frame_budget/memory_budget"):
        lc.frame_coarsening(sc, 7, 1e12)  # not even 2 slots x 4 variables fit


def test_frame_problem_bytes_covers_algorithm_1(small):
    """tracemalloc's peak of Algorithm 1 on one frame (two sweeps) is below the estimate."""
    import tracemalloc

    from ipsac.network.schemes.penalty_sca_loop import PenaltySCAOptions, penalty_sca

    sc = small.replace(slot=0.25)  # N_L = 40, K = J = 2
    nl = sc.slots_per_frame
    q0 = np.repeat(lc.hover_start(sc)[None], nl, axis=0)
    opts = PenaltySCAOptions(init="straight-flight", endpoints=False, max_sweeps=2)
    tracemalloc.start()
    penalty_sca(sc, q0, frames=1, options=opts)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak <= lc.frame_problem_bytes(nl, sc.num_users, sc.num_targets)


def test_over_budget_coarsens_the_frame_and_reports_it(small, small_solution):
    sc = small
    nl = sc.slots_per_frame  # 20 slots of 0.5 s, K = J = 2
    sol = solve(sc, "low-complexity", frame_budget=10 * 4)  # 10 slots at most
    info = sol.info
    assert info["frame_coarsening"] == 2 and info["frame_slot"] == pytest.approx(2 * sc.slot)
    assert small_solution.info["frame_coarsening"] == 1
    report = validate_network(sol)
    assert report.ok, str(report)
    # the exact schedule of the trajectory returned, whole (the reference scheduler)
    assert sol.average_rate == pytest.approx(schedule(sc, sol.q).average_rate, rel=1e-12)
    with pytest.raises(ParameterError, match="frame_budget"):
        solve(sc, "low-complexity", frame_budget=3)
    with pytest.raises(ParameterError, match="memory_budget"):
        solve(sc, "low-complexity", memory_budget=-1.0)
    assert nl == 20


def test_phases_share_frames_and_match_whole_scheduling(small):
    """The rate = the returned trajectory scheduled whole by schedule(); the phases and
    the one-frame value share frames (each counted once, solved or reused)."""
    sc = small.replace(duration=50.0)  # 5 frames: the middle ones on the shuttle
    sol = solve(sc, "low-complexity")
    info = sol.info
    assert sol.average_rate == pytest.approx(schedule(sc, sol.q).average_rate, rel=1e-12)
    tried = sum(c["average_rate"] is not None for c in info["candidates"])
    assert info["frames_scheduled"] + info["frames_reused"] == 1 + sc.num_frames * tried
    # P and reversed P are solved once for the one-frame value; at most the two frames
    # cut by transit legs are new in each phase
    assert info["frames_scheduled"] <= 1 + 2 * tried
