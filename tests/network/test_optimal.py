"""Scheme ``optimal``: the lattice DP against enumeration, feasibility, the polish, the certificate.

References: an enumeration of every lattice path of a tiny instance (independent of
the DP), the independent validator (steering vectors and precoders only), and the
other schemes' values.
"""

from __future__ import annotations

import itertools
import math
import tracemalloc

import numpy as np
import pytest

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network import Scenario, model
from ipsac.network.certificate.certify import certify, face_lattice
from ipsac.network.dispatch import SCHEMES, solve
from ipsac.network.schedule import Schedule, schedule
from ipsac.network.schemes import optimal as O
from ipsac.network.schemes import optimal_budget as OB
from ipsac.network.schemes import optimal_certify as OC
from ipsac.network.schemes.benchmarks import straight_flight_trajectory
from ipsac.network.validate import validate_network


def small(rng: np.random.Generator, **kw) -> Scenario:
    pts = rng.uniform(0, 80, size=(6, 2))
    base = dict(
        users=tuple(map(tuple, pts[:2])),
        targets=tuple(map(tuple, pts[2:4])),
        start=tuple(pts[4]),
        end=tuple(pts[5]),
        gain_threshold=2e-4,
        duration=6.0,
        frame_length=2.0,
        slot=0.25,
        min_rate=0.5,
    )
    base.update(kw)
    return Scenario(**base)


def test_true_moves_are_within_the_speed_limit():
    for step, h in ((7.5, 7.5), (7.5, 3.75), (7.5, 2.5), (5.0, 1.3)):
        m = O.true_moves(step, h)
        assert np.all(h * np.hypot(m[:, 0], m[:, 1]) <= step * (1 + 1e-12))
        # and every lattice vector within the limit is there
        r = int(step // h) + 1
        g = np.arange(-r, r + 1)
        allv = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
        inside = allv[h * np.hypot(allv[:, 0], allv[:, 1]) <= step * (1 - 1e-9)]
        assert {tuple(v) for v in inside} <= {tuple(v) for v in m}


def _enumerate(sc: Scenario, h: float, angle: float = 0.0) -> float:
    """Best Lagrangian value (lambda = 0) over every lattice path, by brute force."""
    moves = O.true_moves(sc.step, h)
    c, s = np.cos(angle), np.sin(angle)
    moves = moves @ np.array([[c, s], [-s, c]])  # rows rotated by +angle
    N, nl, J = sc.num_slots, sc.slots_per_frame, sc.num_targets
    best = -np.inf
    for seq in itertools.product(range(len(moves)), repeat=N - 2):
        q = np.empty((N, 2))
        q[0] = sc.start_xy
        q[1 : N - 1] = sc.start_xy + h * np.cumsum(moves[list(seq)], axis=0)
        q[N - 1] = sc.end_xy
        if np.linalg.norm(q[N - 1] - q[N - 2]) > sc.step * (1 + 1e-12):
            continue
        rc = model.comm_rate(sc, q).max(axis=1)  # (N,)
        ri = np.nan_to_num(model.isac_rate(sc, q), nan=-np.inf).max(axis=1)  # (N, J)
        ri = np.where(np.isfinite(ri), np.maximum(ri, 0.0), -np.inf)
        total = 0.0
        for l in range(sc.num_frames):
            sl = range(l * nl, (l + 1) * nl)
            fb = -np.inf
            for slots in itertools.permutations(sl, J):  # slot sensing target j
                v = rc[list(sl)].sum() + sum(ri[s, j] - rc[s] for j, s in enumerate(slots))
                fb = max(fb, v)
            total += fb
        best = max(best, total)
    return best


def test_lattice_dp_equals_enumeration_of_every_lattice_path():
    sc = Scenario(
        users=((0.0, 0.0), (30.0, 10.0)),
        targets=((10.0, 25.0),),
        start=(5.0, 5.0),
        end=(12.0, 8.0),
        gain_threshold=5e-4,
        duration=1.5,
        frame_length=0.75,
        slot=0.25,
        max_speed=20.0,
        min_rate=0.0,
    )
    h = sc.step / 1.0
    q, value = O.lattice_trajectory(sc, h, np.zeros((2, 2)), margin=10.0)
    assert value == pytest.approx(_enumerate(sc, h), rel=1e-12)
    # the returned path is feasible and its value is what the DP says
    assert np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= sc.step * (1 + 1e-12))
    assert np.array_equal(q[0], sc.start_xy) and np.array_equal(q[-1], sc.end_xy)


def test_rotated_lattice_dp_equals_enumeration_and_flies_true_moves():
    sc = Scenario(
        users=((0.0, 0.0), (30.0, 10.0)),
        targets=((10.0, 25.0),),
        start=(5.0, 5.0),
        end=(12.0, 8.0),
        gain_threshold=5e-4,
        duration=1.5,
        frame_length=0.75,
        slot=0.25,
        max_speed=20.0,
        min_rate=0.0,
    )
    h, angle = sc.step / 1.0, 0.6
    q, value = O.lattice_trajectory(sc, h, np.zeros((2, 2)), margin=10.0, angle=angle)
    assert value == pytest.approx(_enumerate(sc, h, angle), rel=1e-12)
    assert abs(value - _enumerate(sc, h, 0.0)) > 1e-6  # it is another lattice
    steps = np.diff(q[:-1], axis=0)  # lattice moves: rotated lattice vectors
    c, s = np.cos(angle), np.sin(angle)
    local = steps @ np.array([[c, -s], [s, c]]) / h
    assert np.allclose(local, np.round(local), atol=1e-9)
    assert np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= sc.step * (1 + 1e-12))


def _random_candidates(rng, sc: Scenario, C: int):
    """C feasible trajectories, offsets of a random walk (some too far apart to switch
    between), and random schedules sensing every target once per frame."""
    N, nl, J, K = sc.num_slots, sc.slots_per_frame, sc.num_targets, sc.num_users
    base = sc.start_xy + np.cumsum(rng.uniform(-0.3, 0.3, (N, 2)) * sc.step, axis=0)
    qs, scheds = [], []
    for _ in range(C):  # own steps <= (0.3 + 0.2) sqrt(2) V dt < V dt
        q = base + rng.uniform(-1.0, 1.0, 2) * sc.step + rng.uniform(-0.1, 0.1, (N, 2)) * sc.step
        target = np.full(N, -1)
        for l in range(sc.num_frames):
            target[l * nl + rng.choice(nl, J, replace=False)] = np.arange(J)
        user = rng.integers(0, K, N)
        rate = rng.uniform(0.0, 1.0, N)
        qs.append(q)
        scheds.append(Schedule(user, target, rate, np.zeros((sc.num_frames, K))))
    return qs, scheds


def test_splice_equals_enumeration_of_every_piece_sequence(rng):
    sc = Scenario(
        users=((0.0, 0.0), (30.0, 10.0)),
        targets=((10.0, 25.0), (20.0, 5.0)),
        start=(5.0, 5.0),
        end=(12.0, 8.0),
        gain_threshold=5e-4,
        duration=2.0,
        frame_length=1.0,
        slot=0.25,
        max_speed=20.0,
        min_rate=0.0,
    )
    N, nl, J, C = sc.num_slots, sc.slots_per_frame, sc.num_targets, 3
    mixed = 0
    for _ in range(3):
        qs, scheds = _random_candidates(rng, sc, C)
        Q = np.stack(qs)
        R = np.stack([s.rate for s in scheds])
        T = np.stack([s.target for s in scheds])
        assert all(np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= sc.step) for q in qs)
        best_rule, best_any = -np.inf, -np.inf
        blocked = 0
        for seq in itertools.product(range(C), repeat=N):
            seq = np.array(seq)
            q = Q[seq, np.arange(N)]
            if np.any(np.linalg.norm(np.diff(q, axis=0), axis=1) > sc.step * (1 + 1e-12)):
                blocked += 1
                continue
            t = T[seq, np.arange(N)].reshape(sc.num_frames, nl)
            once = all(sorted(row[row >= 0].tolist()) == list(range(J)) for row in t)
            if not once:
                continue
            v = R[seq, np.arange(N)].mean()
            best_any = max(best_any, v)
            # the splice's rule: inside a frame, switch only where both have sensed the same targets
            ok = True
            for n in range(N - 1):
                a, b = seq[n], seq[n + 1]
                if a != b and (n + 1) % nl:
                    fs = n - n % nl
                    if set(T[a, fs : n + 1][T[a, fs : n + 1] >= 0]) != set(
                        T[b, fs : n + 1][T[b, fs : n + 1] >= 0]
                    ):
                        ok = False
                        break
            if ok:
                best_rule = max(best_rule, v)
        assert blocked > 0  # the speed rule matters here
        q, value, pieces = O.splice(sc, qs, scheds)
        assert value == pytest.approx(best_rule, rel=1e-12)
        assert value <= best_any + 1e-12  # the rule is sufficient, not necessary
        assert np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= sc.step * (1 + 1e-12))
        t = T[pieces, np.arange(N)].reshape(sc.num_frames, nl)
        assert all(sorted(row[row >= 0].tolist()) == list(range(J)) for row in t)
        assert value >= max(R.mean(axis=1)) - 1e-12  # never below the best single candidate
        mixed += bool(np.any(pieces != pieces[0]))
    assert mixed  # some optimum switches candidates


@pytest.mark.slow
def test_optimal_is_feasible_certified_and_beats_its_starts(rng):
    for _ in range(2):
        sc = small(rng)
        sol = solve(sc, "optimal", polish_iterations=15)
        rep = validate_network(sol)
        assert rep.ok, [c.name for c in rep.failed]
        cert = sol.certificate
        assert cert is not None and cert["upper_bound"] >= sol.average_rate
        assert cert["gap"] == pytest.approx(
            (cert["upper_bound"] - sol.average_rate) / sol.average_rate
        )
        for name, r in sol.info["start_rates"].items():
            assert r is None or sol.average_rate >= r - 1e-12, name
        for name, r in sol.info["polished_rates"].items():  # never below a start after its polish
            assert r >= sol.info["start_rates"][name] - 1e-12 and sol.average_rate >= r - 1e-12, (
                name
            )
        splice_rate = sol.info["splice_rate"]
        assert splice_rate is None or sol.average_rate >= splice_rate - 1e-12
        assert len(sol.info["lattices"]) == len(O.DEFAULT_LATTICES)
        sf = schedule(sc, straight_flight_trajectory(sc)).average_rate
        assert sol.average_rate >= sf - 1e-12


@pytest.mark.slow
def test_tight_bound_refines_the_chain_on_faces_half_as_large_and_still_bounds(rng):
    sc = small(rng)
    sol = solve(sc, "optimal", polish_iterations=3, start_iterations=2, tight_bound=True)
    bound = sol.info["bound"]
    ref = bound["refined"]
    assert (
        ref["factor"] == 2
        and ref["spacing"] == pytest.approx(bound["spacing"] / 2)
        and bound["method"] == "faces"
    )
    assert ref["floor"] == sol.average_rate and 0 < ref["kept"] < 1
    assert (
        sol.certificate["upper_bound"]
        == bound["upper_bound"]
        == min(bound["chain_value"], ref["value"])
    )
    assert bound["upper_bound"] >= sol.average_rate
    with pytest.raises(ParameterError, match="refine"):
        solve(sc, "optimal", refine=0)
    # L = 8 > 2 * 3: refining chains all frames at once, so it applies there too
    long = small(rng, duration=16.0)
    sol = solve(long, "optimal", polish_iterations=2, start_iterations=1, refine=2, gap_tol=0.01)
    ref = sol.info["bound"]["refined"]
    assert (
        long.num_frames == 8
        and ref is not None
        and ref["floor"] == pytest.approx(sol.average_rate * 1.01)
    )
    b = sol.info["bound"]
    # refining, the certificate is the chains alone (no frame-by-frame bound, multipliers 0)
    assert b["frames_value"] is None and b["parts"] == [] and ref["multipliers"] == [[0.0] * 2] * 8
    assert sol.certificate["upper_bound"] == min(b["chain_value"], ref["value"]) >= sol.average_rate
    assert sol.certificate["upper_bound"] >= solve(long, "fly-hover-fly").average_rate


def test_polish_never_loses_and_keeps_feasibility(rng):
    sc = small(rng)
    q0 = straight_flight_trajectory(sc)
    r0 = schedule(sc, q0).average_rate
    q, s, steps = O.polish(sc, q0, iterations=10)
    assert s.average_rate >= r0
    assert steps >= 1 and s.average_rate > r0  # a straight flight is far from optimal
    assert np.all(np.linalg.norm(np.diff(q, axis=0), axis=1) <= sc.step * (1 + 1e-12))
    assert np.allclose(q[0], sc.start_xy) and np.allclose(q[-1], sc.end_xy)


def test_registered_and_options_checked():
    assert "optimal" in SCHEMES
    sc = Scenario(duration=20.0, frame_length=10.0)
    with pytest.raises(ParameterError, match="spacing"):
        solve(sc, "optimal", spacing=100.0)
    with pytest.raises(ParameterError, match="starts"):
        solve(sc, "optimal", starts=("nope",))
    with pytest.raises(ParameterError, match="polish_best"):
        solve(sc, "optimal", polish_best=-1)
    with pytest.raises(ParameterError, match="start_iterations"):
        solve(sc, "optimal", start_iterations=-1)
    with pytest.raises(ParameterError, match="lattices"):
        solve(sc, "optimal", lattices=())
    with pytest.raises(ParameterError, match="spacing"):
        solve(sc, "optimal", lattices=((1.0, 0.0), (9.0, 45.0)))
    with pytest.raises(ParameterError, match="workers"):
        solve(sc, "optimal", workers=0)


@pytest.mark.slow
def test_optimal_on_a_short_default_scenario_beats_the_benchmarks():
    sc = Scenario(duration=20.0, frame_length=10.0)
    sol = solve(sc, "optimal", polish_iterations=15, certify=False)
    assert validate_network(sol).ok and sol.certificate is None
    for name in ("straight-flight", "fly-hover-fly"):
        assert sol.average_rate > solve(sc, name).average_rate


@pytest.mark.slow
def test_optimal_is_never_below_a_start_scheme_run_alone(rng):
    # every cheap scheme is a start by default, and the result is at least each one's
    # validated rate (each scheme run independently as the reference)
    for _ in range(2):
        sc = small(rng)
        sol = solve(sc, "optimal", polish_iterations=8, certify=False)
        assert validate_network(sol).ok
        assert set(sol.info["start_rates"]) >= {
            "straight-flight",
            "fly-hover-fly",
            "low-complexity",
            "penalty-sca",
        }
        for name in ("straight-flight", "fly-hover-fly", "low-complexity", "penalty-sca"):
            try:
                other = solve(sc, name)
            except InfeasibleError:
                continue
            if validate_network(other).ok:
                assert sol.average_rate >= other.average_rate - 1e-12, name


@pytest.mark.slow
def test_budgets_coarsen_or_drop_lattices_and_size_the_bound_before_allocating(rng):
    sc = small(rng)
    h = sc.step / 2
    mem, work = OB.lattice_cost(sc, h)
    # a budget that holds the lattice only at a coarser spacing: coarsened, still valid
    budget = 0.9 * mem / O.LATTICE_MEMORY_SHARE
    sol = solve(
        sc, "optimal", lattices=[(h, 0.0)], memory_budget=budget, polish_iterations=3, starts=()
    )
    ((h0, a0, h1),) = sol.info["lattices_coarsened"]
    assert (
        h0 == h
        and h < h1 <= sc.step
        and OB.lattice_cost(sc, h1)[0] <= O.LATTICE_MEMORY_SHARE * budget
    )
    assert validate_network(sol).ok and sol.info["spacing"] == h1
    # a budget that holds nothing: no lattice, no certificate (said why), the starts' plan
    sol = solve(sc, "optimal", memory_budget=1e3, polish_iterations=3)
    assert sol.info["lattices"] == [] and len(sol.info["lattices_dropped"]) == len(
        O.DEFAULT_LATTICES
    )
    assert sol.certificate is None and "memory_budget" in sol.info["bound_skipped"]
    assert validate_network(sol).ok
    with pytest.raises(ParameterError, match="memory_budget"):
        solve(sc, "optimal", memory_budget=1e3, starts=())
    with pytest.raises(ParameterError, match="work_budget"):
        solve(sc, "optimal", work_budget=-1.0)


def test_budget_estimates_hold_the_measured_peaks(rng):
    # the estimates must not undercount: tracemalloc's peak of a lattice DP and of the
    # bound stays below them (the budgets rely on it)
    sc = small(rng, targets=((10.0, 10.0), (70.0, 60.0), (40.0, 20.0)))
    h = sc.step / 2
    tracemalloc.start()
    O.lattice_trajectory(sc, h, np.zeros((sc.num_frames, sc.num_users)))
    lattice_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.reset_peak()
    certify(sc, margin=math.inf, chain_frames=3)
    bound_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert lattice_peak <= OB.lattice_cost(sc, h)[0]
    assert bound_peak <= OB.bound_cost(sc, sc.step, math.inf)[0]


def test_issue_scenario_with_ten_slots_builds_faces_only_where_it_can_fly():
    # issue 18: K = 3, J = 7, N = 10 took 3.2 GB building faces over the whole scene;
    # the UAV flies 34 m in all, so the box is the reachable region's (closed, small)
    sc = Scenario(
        users=((381.715, 236.58), (609.143, 636.051), (362.57, 705.563)),
        targets=(
            (620.381, -5.278),
            (669.127, 52.712),
            (608.191, -3.542),
            (704.433, 39.492),
            (504.574, -98.395),
            (723.748, 145.092),
            (638.763, 106.46),
        ),
        altitude=31.54,
        max_power=1.0,
        gain_threshold=3.3734e-05,
        min_rate=0.4885,
        duration=2.5,
        frame_length=2.5,
        slot=0.25,
        max_speed=15.0,
        start=(584.821, 8.244),
        end=(593.443, 35.706),
    )
    lat = face_lattice(sc)
    x0, x1, y0, y1 = lat.base.box
    assert (
        lat.base.closed and (x1 - x0) * (y1 - y0) <= (34.0 + 2 * sc.step) ** 2 and lat.size < 1000
    )


def test_an_allocation_failure_beyond_the_estimates_degrades_instead_of_raising(rng, monkeypatch):
    # a safety net behind the budgets: a MemoryError in the bound or a lattice DP leaves
    # the plan of the other starts, and the missing certificate says why
    def no_memory(*args, **kwargs):
        raise MemoryError

    sc = small(rng)
    monkeypatch.setattr(OC, "certify", no_memory)
    monkeypatch.setattr(O, "lattice_trajectory", no_memory)
    sol = solve(sc, "optimal", polish_iterations=3)
    assert validate_network(sol).ok and sol.certificate is None
    assert "memory" in sol.info["bound_skipped"] and sol.info["lattice_rate"] is None
