"""Schemes of the paper: upper bound, proposed, benchmarks, and solve().

Reference values come from independent routes: the per-frame throughput of the
upper bound by quadrature of the signal model, a brute-force grid over sensing
locations, and the validator (steering vectors + quadrature) for every rate.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.integrate import quad

import ipsac
from ipsac.letter.plans import frame_throughput, sensing_location, sensing_windows

P = ipsac.SystemParams()


@pytest.fixture(scope="module")
def default_solutions():
    return {s: ipsac.solve(P, s) for s in ipsac.SCHEMES}


def test_every_scheme_is_valid_on_the_defaults(default_solutions):
    for name, sol in default_solutions.items():
        report = ipsac.validate(sol)
        assert report.ok, (name, str(report))
        assert sol.scheme == name
        assert len(sol.sensing) == P.frames


def test_ordering_on_the_defaults(default_solutions):
    r = {k: s.average_rate for k, s in default_solutions.items()}
    assert r["upper-bound"] >= r["optimal"] >= r["proposed"]
    assert r["optimal"] >= r["precoder-only"] >= r["time-division"]
    # The paper's claim: Proposed is close to the upper bound.
    assert (r["upper-bound"] - r["proposed"]) / r["upper-bound"] < 0.01


def test_frame_throughput_equals_signal_model_quadrature():
    # C(x_r) = tau0 R_s(x_r) + ∫ f along "fly toward the user at V for T_f - tau0",
    # recomputed here from the definition with adaptive quadrature in time.
    v, fly = P.max_speed, P.frame_length - P.sensing_time
    for x_r in (282.0, 300.0, 400.0, 510.0):
        flight = quad(
            lambda t, x_r=x_r: float(ipsac.communication_rate(P, max(x_r - v * t, 0.0))),
            0,
            fly,
            epsabs=0,
            epsrel=1e-13,
            points=[x_r / v] if x_r / v < fly else None,
        )[0]
        ref = P.sensing_time * float(ipsac.sensing_rate(P, x_r)) + flight
        assert_allclose(frame_throughput(P, x_r), ref, rtol=1e-12)


def test_frame_throughput_hovers_over_the_user_when_reached():
    p = P.replace(target_distance=60.0, gain_threshold=2e-4)
    x_r = float(np.mean(p.sensing_interval))
    fly = p.frame_length - p.sensing_time
    assert x_r < p.max_speed * fly  # the user is reached
    f0 = float(ipsac.communication_rate(p, 0.0))
    flight = (
        quad(
            lambda t: float(ipsac.communication_rate(p, max(x_r - p.max_speed * t, 0.0))),
            0,
            x_r / p.max_speed,
            epsabs=0,
            epsrel=1e-13,
        )[0]
        + (fly - x_r / p.max_speed) * f0
    )
    ref = p.sensing_time * float(ipsac.sensing_rate(p, x_r)) + flight
    assert_allclose(frame_throughput(p, x_r), ref, rtol=1e-12)


@pytest.mark.parametrize(
    "params",
    [
        P,
        P.replace(gain_threshold=1e-4),
        P.replace(frame_length=20.0),
        P.replace(antennas=4, altitude=80.0),
        P.replace(target_distance=90.0),
    ],
)
def test_sensing_location_is_the_global_maximum(params):
    loc = sensing_location(params)
    lo, hi = params.sensing_interval
    grid = np.linspace(
        max(lo, -2 * params.target_distance - 500),
        min(hi, 2 * params.target_distance + 500),
        200001,
    )
    best = np.nanmax(frame_throughput(params, grid))
    assert loc["frame_throughput"] >= best * (1 - 1e-13)
    if loc["interior"]:
        # Lemma 3's condition tau0 V R_s'(x*) = f(x') - f(x*) at an interior optimum.
        assert loc["condition_residual"] < 1e-4


def test_upper_bound_structure():
    sol = ipsac.solve(P, "upper-bound")
    x_r, turn = sol.info["x_r"], sol.info["turn"]
    assert_allclose(sol.average_rate, sol.info["frame_throughput"] / P.frame_length, rtol=1e-12)
    # Lemma 2: x(t1) = x(t2) when t1 + t2 = 2 T_f (time reversal about frame boundaries).
    t = np.linspace(0, P.frame_length, 101)
    assert_allclose(sol.position(t), sol.position(2 * P.frame_length - t), atol=1e-9)
    assert_allclose(sol.position(P.sensing_time), x_r, rtol=1e-12)
    assert_allclose(sol.position(P.frame_length), turn, rtol=1e-12)
    assert sol.free_endpoints


def test_upper_bound_with_frame_equal_to_sensing_hovers_at_best_sensing_rate():
    p = P.replace(frame_length=0.1, duration=1.0)
    sol = ipsac.solve(p, "upper-bound")
    lo, hi = p.sensing_interval
    grid = np.linspace(lo, hi, 400001)
    assert_allclose(sol.average_rate, np.nanmax(ipsac.sensing_rate(p, grid)), rtol=1e-9)
    assert np.ptp(sol.positions) == 0


def test_benchmarks_follow_the_paper():
    for name in ("precoder-only", "time-division"):
        sol = ipsac.solve(P, name)
        assert_allclose(sol.sensing_positions, P.target_distance)
        assert_allclose(sol.sensing_starts, np.arange(P.frames) * P.frame_length, atol=1e-12)
        half = 0.5 * (P.frame_length - P.sensing_time)
        assert_allclose(sol.position(P.sensing_time + half), P.target_distance - P.max_speed * half)
    td = ipsac.solve(P, "time-division")
    assert all(s.snr == 0 and not s.data for s in td.sensing)
    # During sensing, time division beams all power to the target: gain = M P_max.
    g = ipsac.beam_pattern_gain(P, P.target_distance, td.sensing[0].precoder, P.target_distance)
    assert_allclose(g, P.antennas * P.max_power, rtol=1e-12)


def test_proposed_structure_on_the_defaults():
    sol = ipsac.solve(P, "proposed")
    x_r = sol.info["x_r"]
    xs = sol.sensing_positions
    # Fly toward x_r*, sense there periodically, come back to x_F.
    assert np.sum(np.isclose(xs, x_r)) >= P.frames - 4
    assert ipsac.validate(sol).ok


def test_infeasible_start_is_reported():
    p = P.replace(start=0.0)  # 281 m from the sensing region, 147 m reachable
    for scheme in ("proposed", "optimal", "precoder-only"):
        with pytest.raises(ipsac.InfeasibleError, match="start"):
            ipsac.solve(p, scheme)


def test_infeasible_gain_threshold_is_reported():
    p = P.replace(gain_threshold=1.01 * P.max_gain_threshold)
    for scheme in ipsac.SCHEMES:
        with pytest.raises(ipsac.InfeasibleError, match="gain_threshold"):
            ipsac.solve(p, scheme)


def test_sensing_windows_reflect_reachability():
    p = P.replace(start=250.0, end=200.0)
    t_lo, t_hi = sensing_windows(p)
    lo, _ = p.sensing_interval
    assert_allclose(t_lo[0], (lo - 250.0) / P.max_speed)
    assert_allclose(t_hi[-1], P.duration - P.sensing_time - (lo - 200.0) / P.max_speed)


def test_solve_rejects_bad_requests():
    with pytest.raises(ipsac.ParameterError, match="scheme"):
        ipsac.solve(P, "greedy")
    with pytest.raises(ipsac.ParameterError, match="no options"):
        ipsac.solve(P, "proposed", time_step=0.1)
    with pytest.raises(ipsac.ParameterError, match="params"):
        ipsac.solve({"antennas": 4}, "proposed")


@st.composite
def scenarios(draw):
    m = draw(st.integers(2, 16))
    h = draw(st.floats(20, 120))
    d = draw(st.floats(40, 600))
    g = draw(st.floats(0.05, 0.95)) * 0.1 * m / h**2
    tf = draw(st.sampled_from([1.0, 2.0, 2.5, 5.0]))
    frames = draw(st.integers(1, 8))
    v = draw(st.floats(5, 60))
    p = ipsac.SystemParams(
        antennas=m,
        altitude=h,
        target_distance=d,
        gain_threshold=g,
        frame_length=tf,
        duration=tf * frames,
        max_speed=v,
    )
    lo, hi = p.sensing_interval
    reach = v * (tf - p.sensing_time)
    xi = draw(st.floats(lo - 0.8 * reach, hi + 0.8 * reach))
    xf = xi if frames == 1 else draw(st.floats(lo - 0.8 * reach, hi + 0.8 * reach))
    return p.replace(start=xi, end=xf)


@pytest.mark.slow
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_random_scenarios_are_valid_and_ordered(params):
    rates, sols = {}, {}
    for scheme in ipsac.SCHEMES:
        # A short certification keeps the bound valid (only looser) and the test quick.
        options = {"certify_time": 0.3} if scheme == "optimal" else {}
        try:
            sol = ipsac.solve(params, scheme, **options)
        except ipsac.InfeasibleError:
            rates[scheme] = None
            continue
        report = ipsac.validate(sol)
        assert report.ok, (scheme, str(report))
        rates[scheme] = sol.average_rate
        sols[scheme] = sol
    assert rates["upper-bound"] is not None  # gain_threshold < M P_max / H^2 here
    # Proposed and optimal give the same feasibility verdict for (P3).
    assert (rates["proposed"] is None) == (rates["optimal"] is None)
    if rates["proposed"] is None:
        return
    assert rates["upper-bound"] * (1 + 1e-12) >= rates["optimal"] >= rates["proposed"] * (1 - 1e-12)
    # The rigorous bound on (P3) is above every (P3) plan, and below (SP2)'s bound
    # within the latter's own 1-D search accuracy.
    bound = sols["optimal"].certificate.upper_bound
    assert all(
        bound >= r * (1 - 1e-12) for k, r in rates.items() if r is not None and k != "upper-bound"
    )
    assert bound <= rates["upper-bound"] * (1 + 1e-7)
    for b in ("precoder-only", "time-division"):
        if rates[b] is not None:
            assert rates["optimal"] >= rates[b] * (1 - 1e-12)


# Import direction (schemes <- certificate <- optimal <- dispatch) is checked for every
# module by tests/test_import_graph.py.


def test_scheme_name_must_be_a_string():
    with pytest.raises(ipsac.ParameterError, match="scheme"):
        ipsac.solve(P, ["proposed"])


def test_proposed_senses_at_a_stationary_point_of_the_sensing_rate():
    # Lemma 3: on the defaults the UAV leaves x = D and passes the local maximum of R_s
    # near 341 m; sensing there beats sensing at D at t = 0. The derivative is checked
    # by central differences of the signal model (independent of the grid search).
    sol = ipsac.solve(P, "proposed")
    first = sol.sensing[0]
    x, h = first.position, 1e-3
    d1 = (ipsac.sensing_rate(P, x + h) - ipsac.sensing_rate(P, x - h)) / (2 * h)
    scale = abs(ipsac.sensing_rate(P, x + 5.0) - ipsac.sensing_rate(P, x - 5.0)) / 10.0 + 1e-3
    assert abs(d1) < 1e-3 * scale + 1e-9
    assert 300 < x < P.target_distance and first.start > 0
    # The UAV flies at full speed from D to x before sensing (it passes x on its way).
    assert abs(first.start - (P.target_distance - x) / P.max_speed) < 1e-9
    opt = ipsac.solve(P, "optimal", certify=False)
    assert ipsac.validate(sol).ok
    assert (opt.average_rate - sol.average_rate) / opt.average_rate < 1e-6
