"""The rigorous upper bound on (P3): each inequality, and the bound against brute force.

Independent routes: the sensing rate and the flights are sampled densely inside the
boxes the bounds cover; the bound is compared with an exhaustive search over a grid
of sensing plans (a Viterbi pass over every grid point of every frame, which is an
exact maximum over the grid), with every scheme and with the lattice DP.
"""

import json
import math

import numpy as np
import pytest

import ipsac
from ipsac.letter.certificate.certify import (
    chain_bound,
    flight_bound,
    frame_bound,
    p3_upper_bound,
    sensing_rate_bound,
)
from ipsac.letter.flight import connection_throughput
from ipsac.letter.plans import frame_throughput, plan_terms, viterbi

P = ipsac.SystemParams()


def _random_params(rng, frames=None):
    m = int(rng.integers(2, 16))
    h = float(rng.uniform(20, 100))
    d = float(rng.uniform(50, 600))
    g = float(rng.uniform(0.05, 0.95)) * 0.1 * m / h**2
    tf = float(rng.choice([1.0, 2.0, 2.5, 5.0]))
    L = int(rng.integers(1, 9)) if frames is None else frames
    v = float(rng.uniform(5, 60))
    p = ipsac.SystemParams(
        antennas=m,
        altitude=h,
        target_distance=d,
        gain_threshold=g,
        frame_length=tf,
        duration=tf * L,
        max_speed=v,
    )
    lo, hi = p.sensing_interval
    reach = v * (tf - p.sensing_time)
    xi = float(rng.uniform(lo - 0.5 * reach, hi + 0.5 * reach))
    xf = xi if L == 1 else float(rng.uniform(lo - 0.5 * reach, hi + 0.5 * reach))
    return p.replace(start=xi, end=xf)


@pytest.mark.parametrize("seed", range(6))
def test_sensing_rate_bound_dominates_the_rate_inside_each_interval(seed):
    rng = np.random.default_rng(seed)
    p = _random_params(rng)
    lo, hi = p.sensing_interval
    a = rng.uniform(lo, hi, 200)
    w = rng.uniform(0, 0.2, 200) * (hi - lo) * rng.choice([1e-3, 1e-1, 1.0], 200)
    b = np.minimum(a + w, hi)
    ub = sensing_rate_bound(p, a, b)
    s = np.linspace(0, 1, 401)
    x = a[:, None] + (b - a)[:, None] * s
    rs = ipsac.sensing_rate(p, x)
    assert np.all(ub >= np.nanmax(rs, axis=1) - 1e-13)
    # And it is tight on small intervals (first order).
    small = (b - a) < 1e-5 * (hi - lo)
    assert np.all(ub[small] - np.nanmax(rs[small], axis=1) < 1e-2)


@pytest.mark.parametrize("seed", range(4))
def test_flight_bound_dominates_every_flight_from_the_boxes(seed):
    rng = np.random.default_rng(100 + seed)
    p = _random_params(rng)
    v = p.max_speed
    n = 20000
    a = rng.uniform(-200, 600, n)
    b = a + rng.uniform(-300, 300, n)
    d = np.abs(a - b) / v + rng.uniform(0, 10, n)
    # Boxes around (a, b) and a longer available time d_max >= d.
    wa, wb = rng.uniform(0, 50, n), rng.uniform(0, 50, n)
    a_lo, b_lo = a - rng.uniform(0, 1, n) * wa, b - rng.uniform(0, 1, n) * wb
    alpha = np.maximum.reduce([a_lo, -(a_lo + wa), np.zeros(n)])
    beta = np.maximum.reduce([b_lo, -(b_lo + wb), np.zeros(n)])
    dmax = d + rng.uniform(0, 2, n)
    g = connection_throughput(p, a, b, d)
    assert np.all(flight_bound(p, alpha, beta, dmax) >= g * (1 - 1e-12))
    # Equal to the optimal flight at the points themselves.
    np.testing.assert_allclose(flight_bound(p, np.abs(a), np.abs(b), d), g, rtol=1e-12)


def test_frame_bound_brackets_the_best_free_endpoint_frame():
    lo_b, hi_b = frame_bound(P)
    lo, hi = P.sensing_interval
    x = np.linspace(lo, hi, 200001)
    brute = float(np.nanmax(frame_throughput(P, x)))
    assert brute <= hi_b and lo_b <= hi_b
    assert (lo_b - brute) / brute < 1e-9  # the lower end is a value C(x) takes
    assert (hi_b - lo_b) / hi_b < 1e-9
    ub = ipsac.solve(P, "upper-bound").throughput / P.frames
    assert hi_b >= ub * (1 - 1e-12)


def _grid_optimum(p, nx=50, nt=30):
    """Exact maximum of (P3) over a grid of sensing plans (every frame: nx x nt points)."""
    lo, hi = p.sensing_interval
    L, tf, tau0 = p.frames, p.frame_length, p.sensing_time
    xs = np.linspace(lo, hi, nx)
    cx, ct = [], []
    for l in range(L):
        t = np.linspace(l * tf, (l + 1) * tf - tau0, nt)
        X, T = np.meshgrid(xs, t, indexing="ij")
        cx.append(X.ravel())
        ct.append(T.ravel())
    node, edge, first, last = plan_terms(p, np.array(cx), np.array(ct), p.x_start, p.x_end)
    node = np.nan_to_num(node, nan=-np.inf)
    return viterbi(node, edge, first, last)[0]


@pytest.mark.parametrize("seed", range(5))
def test_bound_is_above_the_grid_brute_force_on_tiny_instances(seed):
    rng = np.random.default_rng(200 + seed)
    p = _random_params(rng, frames=int(rng.integers(1, 3)))
    try:
        ipsac.solve(p, "proposed")
    except ipsac.InfeasibleError:
        pytest.skip("infeasible draw")
    brute = _grid_optimum(p)
    bound = p3_upper_bound(p, tol=1e-6).upper
    assert bound >= brute * (1 - 1e-12)
    # Also with pruning seeded by a plan (must not cut the optimum).
    sol = ipsac.solve(p, "optimal", certify=False)
    seeded = p3_upper_bound(p, incumbent_plan=(sol.sensing_positions, sol.sensing_starts), tol=1e-6)
    assert seeded.upper >= max(brute, sol.throughput) * (1 - 1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_certificate_is_above_every_scheme_on_random_scenarios(seed):
    rng = np.random.default_rng(300 + seed)
    p = _random_params(rng)
    try:
        # The default work budget: its bound must never be below a validated rate.
        opt = ipsac.solve(p, "optimal")
    except ipsac.InfeasibleError:
        with pytest.raises(ipsac.InfeasibleError):
            ipsac.solve(p, "proposed")
        return
    c = opt.certificate
    assert c is not None and c.gap >= 0
    ub_rate = c.upper_bound
    assert ipsac.validate(opt).ok
    for scheme in ipsac.SCHEMES:
        if scheme == "upper-bound":
            continue
        try:
            r = (
                ipsac.solve(p, scheme, certify=False)
                if scheme == "optimal"
                else ipsac.solve(p, scheme)
            )
        except ipsac.InfeasibleError:
            continue
        assert ub_rate >= r.average_rate * (1 - 1e-12), scheme
    lattice = ipsac.solve(p, "optimal", refine=False, certify=False)
    assert ub_rate >= lattice.average_rate * (1 - 1e-12)


def test_chain_bound_is_exact_on_a_one_frame_head():
    # One frame from x0 with a free end: sensing on the way at full speed is optimal, so
    # the optimum is J(x0, T_f - tau0) + tau0 max R_s over the positions passed (derived
    # in the test: the flights before and after sensing join into one straight flight).
    from ipsac.letter.certificate.certify import toward_user_throughput

    x0 = P.target_distance
    v, tf, tau0 = P.max_speed, P.frame_length, P.sensing_time
    x = np.linspace(x0 - v * (tf - tau0), x0, 400001)
    expected = float(
        toward_user_throughput(P, np.array([x0]), np.array([tf - tau0]))[0]
    ) + tau0 * float(np.nanmax(ipsac.sensing_rate(P, x)))
    cb = chain_bound(P, 1, x0, None, tol=1e-7, max_boxes=4000)
    assert cb.lower <= expected * (1 + 1e-12)
    assert cb.upper >= expected * (1 - 1e-12)


def test_optimal_reports_its_bracket_in_json():
    sol = ipsac.solve(P, "optimal")
    c = sol.certificate
    assert c.upper_bound >= sol.average_rate
    assert math.isclose(c.gap, (c.upper_bound - sol.average_rate) / sol.average_rate, rel_tol=1e-12)
    # Tighter than the (SP2) bound and at least as high as the optimum.
    assert c.upper_bound <= ipsac.solve(P, "upper-bound").average_rate * (1 + 1e-12)
    d = json.loads(sol.to_json())
    assert set(d["certificate"]) >= {"upper_bound", "gap"}
    back = ipsac.Solution.from_dict(d)
    assert back.certificate.upper_bound == c.upper_bound
    assert ipsac.solve(P, "proposed").to_dict()["certificate"] is None


# ------------------------------------------------ boundary-state chain (F_UB, V_k)
def _frame_brute(p, a, b, nx=161, nt=161):
    """Best one-frame throughput from a (at 0) to b (at T_f), one tau0 sensing hover:
    exhaustive over a grid of sensing positions and instants (exact flights)."""
    v, tau0 = p.max_speed, p.sensing_time
    fly = p.frame_length - tau0
    lo, hi = p.sensing_interval
    x = np.linspace(lo, hi, nx)[:, None]
    t = np.linspace(0.0, fly, nt)[None, :]
    ok = (np.abs(x - a) <= v * t) & (np.abs(b - x) <= v * (fly - t))
    rs = np.nan_to_num(ipsac.sensing_rate(p, x), nan=-np.inf)
    val = (
        connection_throughput(p, a, x, t)
        + tau0 * rs
        + connection_throughput(p, x, b, np.maximum(fly - t, 0.0))
    )
    val = np.where(ok, val, -np.inf)
    return float(np.max(val))


@pytest.mark.parametrize("seed", range(3))
def test_frame_operator_bound_dominates_every_frame_between_the_boxes(seed):
    from ipsac.letter.certificate.certify import frame_operator_bound

    rng = np.random.default_rng(400 + seed)
    p = _random_params(rng)
    lo, hi = p.sensing_interval
    reach = p.max_speed * (p.frame_length - p.sensing_time)
    edges = np.sort(rng.uniform(lo - reach, hi + reach, 7))
    pl, ph = edges[:-1], edges[1:]
    xs = np.linspace(lo, hi, 9)
    fub, _ = frame_operator_bound(p, pl, ph, xs[:-1], xs[1:])
    worst = -np.inf
    for i in range(pl.size):
        for j in range(pl.size):
            for _ in range(2):
                a, b = rng.uniform(pl[i], ph[i]), rng.uniform(pl[j], ph[j])
                f = _frame_brute(p, a, b)
                if np.isfinite(f):
                    assert fub[i, j] >= f * (1 - 1e-12), (i, j, a, b)
                    worst = max(worst, f)
    # And it is finite where a frame exists (the bound is not vacuous).
    assert np.isfinite(worst) or not np.any(np.isfinite(fub))


def _random_maxplus(rng):
    """A random max-plus matrix with forbidden (-inf) moves, a unit start vector, its
    first 40 exact powers and a random horizon k to extrapolate from."""
    from ipsac.letter.certificate.powers import capped_powers

    n = int(rng.integers(2, 9))
    m = rng.normal(size=(n, n))
    m[rng.uniform(size=(n, n)) < 0.3] = -np.inf
    e = np.full(n, -np.inf)
    e[int(rng.integers(n))] = 0.0
    return n, m, e, capped_powers(e, m, 40), int(rng.integers(3, 8))


def test_two_frame_induction_bounds_every_later_power():
    # V_k <= V_{k-2} + 2 g' pointwise  =>  V_{k+2m} <= V_k + 2 m g': checked against the
    # max-plus powers themselves, for random matrices with forbidden (-inf) moves and
    # both parities.
    from ipsac.letter.certificate.powers import extend_powers

    rng = np.random.default_rng(7)
    for _ in range(20):
        n, m, e, exact, k = _random_maxplus(rng)
        for nn in range(k + 1, 41):
            ext = extend_powers(exact[: k + 1], nn)
            fin = np.isfinite(exact[nn])
            assert np.all(ext[fin] >= exact[nn][fin] - 1e-9)


def test_boundary_bound_is_above_the_grid_brute_force_and_the_optimum():
    from ipsac.letter.certificate.certify import boundary_bound

    done = 0
    for seed in range(30):
        rng = np.random.default_rng(500 + seed)
        p = _random_params(rng, frames=int(rng.integers(2, 4)))
        try:
            sol = ipsac.solve(p, "optimal", certify=False)
        except ipsac.InfeasibleError:
            continue
        brute = _grid_optimum(p, nx=40, nt=20)
        bb = boundary_bound(p, incumbent=sol.throughput, tol=1e-7, max_iter=4)
        assert bb.upper >= max(brute, sol.throughput) * (1 - 1e-12)
        free = boundary_bound(p, tol=1e-7, max_iter=2)  # no incumbent, no pruning
        assert free.upper >= max(brute, sol.throughput) * (1 - 1e-12)
        done += 1
        if done == 3:
            break
    assert done == 3


@pytest.mark.slow
def test_boundary_bound_sees_the_parity_of_odd_horizons():
    # T_f = 20 s, L = 25 (odd), x_I = x_F = D: the cut at free-end heads loses about one
    # frame's worth (8.9e-3); the boundary chain is far tighter and still above the optimum.
    from ipsac.letter.certificate.certify import boundary_bound

    p = P.replace(frame_length=20.0)
    sol = ipsac.solve(p, "optimal", certify=False)
    bb = boundary_bound(p, incumbent=sol.throughput, tol=1e-7, max_iter=4)
    assert sol.throughput <= bb.upper <= sol.throughput * (1 + 2e-3)


def _grid_heads(p, k, x0, nx=40, nt=10, r_end=None):
    """Exact maximum over a grid of sensing plans of the first ``k`` frames from ``x0``:
    free end (the last flight flies toward the user), or, with ``r_end``, ending at a grid
    point ``b`` with ``|b| >= r_end`` at ``k T_f`` (every flight the optimal MRT flight)."""
    from ipsac.letter.certificate.certify import toward_user_throughput

    lo, hi = p.sensing_interval
    tf, tau0 = p.frame_length, p.sensing_time
    xs = np.linspace(lo, hi, nx)
    cx, ct = [], []
    for l in range(k):
        X, T = np.meshgrid(xs, np.linspace(l * tf, (l + 1) * tf - tau0, nt), indexing="ij")
        cx.append(X.ravel())
        ct.append(T.ravel())
    cx, ct = np.array(cx), np.array(ct)
    node, edge, first, _ = plan_terms(p, cx, ct, x0, x0)
    node = np.nan_to_num(node, nan=-np.inf)
    d_last = k * tf - ct[-1] - tau0
    if r_end is None:
        last = toward_user_throughput(p, cx[-1], d_last)
    else:
        ends = np.linspace(-700, 1200, 381)
        ends = ends[np.abs(ends) >= r_end]
        g = connection_throughput(p, cx[-1][:, None], ends[None, :], d_last[:, None])
        ok = np.abs(ends[None, :] - cx[-1][:, None]) <= p.max_speed * d_last[:, None]
        last = np.max(np.where(ok, g, -np.inf), axis=1)
    if k == 1:
        return float(np.max(first + node[0] + last))
    return viterbi(node, edge, first, last)[0]


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow)])
def test_envelope_bounds_are_above_the_grid_heads(seed):
    # Free end and end beyond a radius: the envelope bounds (free-end and two-sided) hold
    # for every grid plan of the first k frames.
    from ipsac.letter.certificate.bounds import envelope_end_bound, envelope_head_bound, frame_bound

    rng = np.random.default_rng(900 + seed)
    for _ in range(20):
        p = _random_params(rng, frames=3)
        try:
            ipsac.solve(p, "proposed")
            break
        except ipsac.InfeasibleError:
            continue
    c_star = frame_bound(p)[1]
    free = envelope_head_bound(p, p.x_start, 3, c_star)
    radii = np.array([0.0, 0.3, 0.7]) * abs(p.x_start) + rng.uniform(0, 30)
    ends = envelope_end_bound(p, p.x_start, radii, 3, c_star)
    for k in (1, 2, 3):
        assert free[k] >= _grid_heads(p, k, p.x_start) * (1 - 1e-12)
        for i, r in enumerate(radii):
            brute = _grid_heads(p, k, p.x_start, r_end=r)
            assert ends[k, i] >= brute * (1 - 1e-12) or brute == -np.inf


def test_envelope_is_tight_on_a_full_speed_transient():
    # T_f = 1 s from x_I = D = 400 m toward the user: the optimum flies at full speed and
    # senses on the way for about ten frames, so the free-end envelope must equal its
    # frames there (the optimum's throughput integrated numerically from its trajectory).
    from ipsac.letter.certificate.bounds import envelope_head_bound, frame_bound

    p = P.replace(gain_threshold=1e-5, frame_length=1.0, duration=40.0)
    sol = ipsac.solve(p, "optimal", certify=False)
    env = envelope_head_bound(p, p.x_start, 10, frame_bound(p)[1])
    t = np.linspace(0.0, 10.0, 10 * 40000 + 1)
    tm = 0.5 * (t[1:] + t[:-1])
    cum = np.r_[0.0, np.cumsum((sol.rate(tm) * (t[1] - t[0])).reshape(10, -1).sum(axis=1))]
    assert np.all(env >= cum - 1e-6)
    assert np.all(env - cum <= 2e-4)


def test_capped_powers_and_their_induction_bound_every_later_power():
    # Caps at or above the exact powers keep every capped power, and the two-frame
    # induction read off the capped sequence (T^2 computed), above the exact powers.
    from ipsac.letter.certificate.powers import capped_powers, extend_powers, growths

    rng = np.random.default_rng(8)
    for _ in range(20):
        n, m, e, exact, k = _random_maxplus(rng)
        cap = np.array(exact[: k + 1]) + rng.uniform(0, 2, size=(k + 1, n)) * (
            rng.uniform(size=(k + 1, n)) < 0.5
        )
        capped = capped_powers(e, m, k, cap=cap)
        growth = growths(capped, m)
        for nn in range(0, 41):
            ext = extend_powers(capped, nn, growth)
            fin = np.isfinite(exact[nn])
            assert np.all(ext[fin] >= exact[nn][fin] - 1e-9)


def test_flight_bound_is_symmetric_in_its_positions():
    # Used by frame_operator_bound: Gub(a, b, d) = Gub(b, a, d) (s -> d - s).
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 600, 5000), rng.uniform(0, 600, 5000)
    d = rng.uniform(0, 30, 5000)
    np.testing.assert_allclose(flight_bound(P, a, b, d), flight_bound(P, b, a, d), rtol=1e-13)


@pytest.mark.parametrize("seed", range(3))
def test_frame_envelopes_bound_every_frame_of_feasible_trajectories(seed):
    # Each frame's envelope bound B_j (sensing tied to the flight) is above that frame's
    # throughput for the optimum and Proposed on random scenarios (their rates
    # integrated numerically along their trajectories), and, summed, above the grid heads.
    from ipsac.letter.certificate.bounds import frame_envelopes

    rng = np.random.default_rng(1200 + seed)
    for _ in range(30):
        p = _random_params(rng, frames=int(rng.integers(3, 7)))
        try:
            sols = [ipsac.solve(p, "optimal", certify=False), ipsac.solve(p, "proposed")]
            break
        except ipsac.InfeasibleError:
            continue
    L, tf = p.frames, p.frame_length
    env = frame_envelopes(p, p.x_start, L)
    t = np.linspace(0.0, p.duration, L * 20000 + 1)
    tm = 0.5 * (t[1:] + t[:-1])
    for sol in sols:
        per = (sol.rate(tm) * (t[1] - t[0])).reshape(L, -1).sum(axis=1)
        assert np.all(env >= per - 1e-6 * tf)
    assert np.sum(env[:2]) >= _grid_heads(p, 2, p.x_start) * (1 - 1e-12)


def _certificate_key(sol):
    """Everything of a certificate that the work budget shapes (not its seconds)."""
    c = sol.certificate
    return (
        sol.average_rate,
        c.upper_bound,
        c.gap,
        c.converged,
        c.method,
        sol.info["certificate_parts"],
        sol.info["certificate_intervals"],
    )


def test_certificate_is_identical_on_a_ten_times_slower_clock(monkeypatch):
    # Artificial load: the same default solve, once on the real clock and once with
    # time.perf_counter running 10x slower (as if the machine were 10x faster; 10x
    # faster would be a loaded one). A wall-clock budget gives another certificate,
    # a work budget the same bits.
    import time

    first = ipsac.solve(P, "optimal")
    real = time.perf_counter
    t0 = real()
    monkeypatch.setattr(time, "perf_counter", lambda: t0 + 0.1 * (real() - t0))
    second = ipsac.solve(P, "optimal")
    assert _certificate_key(second) == _certificate_key(first)
    assert second.info["certificate_stop"] is None


def test_safety_stop_says_it_fired():
    p = P.replace(duration=100.0)
    full = ipsac.solve(p, "optimal")
    assert full.info["certificate_stop"] is None
    stopped = ipsac.solve(p, "optimal", certify_time=1e-9)
    c = stopped.certificate
    assert stopped.info["certificate_stop"] == "deadline" and not c.converged
    # Stopped early, the bound is still valid, and no tighter than the full budget's.
    assert c.upper_bound >= full.average_rate * (1 - 1e-12)
    assert c.upper_bound >= full.certificate.upper_bound * (1 - 1e-12)


@pytest.mark.slow
def test_more_work_never_loosens_the_bound():
    # The boundary chain's rounds are the same whatever the budget; a larger one only
    # runs more of them, and the bound is the least over the rounds run.
    p = P.replace(duration=100.0)
    sols = [ipsac.solve(p, "optimal", certify_work=w) for w in (2_000, 20_000, 200_000)]
    ubs = [s.certificate.upper_bound for s in sols]
    assert ubs[0] > ubs[1] > ubs[2] >= sols[2].average_rate
