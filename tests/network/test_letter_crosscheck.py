"""The network model with K = J = 1 on the x-axis is the letter's (P1) sampled in time.

Mapping: user at (0, 0), target at (D, 0), a ULA along x (``M_x = M``, ``M_y = 1``),
the letter's ``array="horizontal"``, ``tau0 = dt``, no QoS, start and end at D.

Conventions: the letter's horizontal steering vector has phase ``pi m s`` with
``s = (p - x) / d``; the network's planar array has ``Phi = (q_x - p_x) / d = -s``.
So ``a_network = conj(a_letter)``: every correlation ``|a(u)^H a(v)|`` and every
rate agree (checked below, exactly), while the letter's default vertical array
(phase ``pi m H / d``) gives different rates (also checked: the mapping matters).

Rates: the network's optimum differs from the letter's certified optimum
(``ipsac.solve(p, "optimal")``) only by the time discretization: a slot holds its
position for ``dt`` (at most ``V_max dt / 2`` from a continuous trajectory, which
changes the rate by at most ``max |f'| V_max dt / 2``), and sensing instants sit
on the slot grid. The tests hold the network solvers to that O(dt) scale, and (slow)
check that penalty-sca's difference shrinks as dt does.

Longer horizons (slow, T = 10, 50, 100 s): every solution validates, ``optimal`` is
within that scale of the letter's optimum and its certificate must bracket the
letter's optimum with a gap of at most 2%. penalty-sca and low-complexity are held
to the letter's optimum from below only. Measured: at T = 50 s, slot 0.1 s, the
letter gives 7.5469, ``optimal`` 7.5623 (+0.20%), penalty-sca 7.2553 (-3.9%) and
low-complexity 7.1898 (-4.7%); at T = 100 s, slot 0.2 s, 7.6185, 7.6532 (+0.46%),
7.2841 (-4.4%) and 7.4360 (-2.4%); at T = 10 s all three are within 0.03% but
low-complexity at slot 0.2 s (-0.81%). The certificate's gap is 0.99% at T = 10 s
and 0.43% / 0.55% at T = 50 / 100 s (29.6% / 28.5% before its box was the reachable
region).

Validity on the geometry of issue 17 (T in {10, 20, 30, 40, 50, 100} s, slot in
{0.05, 0.1, 0.2} s): penalty-sca's SCA step left its first and last moves up to
9e-5 m above V_max dt in 13 of the 18 runs; all 18 must now validate (three in the
fast suite, all in the slow one).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

import ipsac
from ipsac.network import Scenario
from ipsac.network import model as nm
from ipsac.network.dispatch import solve
from ipsac.network.validate import validate_network


def letter_params(
    dt: float, array: str = "horizontal", duration: float = 10.0
) -> ipsac.SystemParams:
    return ipsac.SystemParams(duration=duration, frame_length=5.0, sensing_time=dt, array=array)


def network_scenario(p: ipsac.SystemParams, dt: float) -> Scenario:
    d = p.target_distance
    return Scenario(
        users=[(0.0, 0.0)],
        targets=[(d, 0.0)],
        antennas_x=p.antennas,
        antennas_y=1,
        altitude=p.altitude,
        max_power=p.max_power,
        beta0_db=p.beta0_db,
        noise_db=p.noise_db,
        gain_threshold=p.gain_threshold,
        min_rate=0.0,
        duration=p.duration,
        frame_length=p.frame_length,
        slot=dt,
        max_speed=p.max_speed,
        start=(d, 0.0),
        end=(d, 0.0),
    )


def discretization_scale(p: ipsac.SystemParams, dt: float) -> float:
    """``max |f'| V_max dt / 2`` [bit/s/Hz]: the rate change over half a move."""
    x = np.linspace(-p.altitude * 20, p.altitude * 20, 400001)
    f = ipsac.letter.model.communication_rate(p, x)
    return float(np.max(np.abs(np.diff(f) / np.diff(x)))) * p.max_speed * dt / 2


def test_steering_vectors_are_conjugate_and_rates_agree():
    p = letter_params(0.1)
    sc = network_scenario(p, 0.1)
    x = np.linspace(-150.0, 650.0, 33)
    q = np.stack([x, np.zeros_like(x)], axis=1)
    for point in (0.0, p.target_distance):
        a_net = nm.steering_vector(sc, q, (point, 0.0))
        a_let = ipsac.letter.model.steering_vector(p, x, point)
        assert_allclose(a_net, np.conj(a_let), atol=1e-12)
    assert_allclose(
        nm.comm_rate(sc, q)[:, 0], ipsac.letter.model.communication_rate(p, x), rtol=1e-13
    )
    feasible = nm.sensing_feasible(sc, q)[:, 0]
    assert feasible.any() and not feasible.all()
    assert_allclose(
        nm.isac_rate(sc, q)[feasible, 0, 0],
        ipsac.letter.model.sensing_rate(p, x[feasible]),
        rtol=1e-12,
    )
    # the letter's vertical array is another model: its sensing rates differ
    vertical = ipsac.letter.model.sensing_rate(letter_params(0.1, "vertical"), x[feasible])
    assert np.max(np.abs(vertical - nm.isac_rate(sc, q)[feasible, 0, 0])) > 1e-3


@pytest.fixture(scope="module")
def letter_optimum():
    return ipsac.solve(letter_params(0.1), "optimal").average_rate


@pytest.mark.parametrize("scheme", ["penalty-sca", "low-complexity"])
def test_network_solvers_match_the_letter_optimum(scheme, letter_optimum):
    p = letter_params(0.1)
    sc = network_scenario(p, 0.1)
    sol = solve(sc, scheme)
    assert validate_network(sol).ok
    tol = discretization_scale(p, 0.1)
    assert abs(sol.average_rate - letter_optimum) <= tol
    # and much closer than a benchmark that is not optimized
    assert abs(solve(sc, "straight-flight").average_rate - letter_optimum) > tol


@pytest.mark.slow
def test_penalty_sca_gap_shrinks_with_dt():
    gaps = []
    for dt in (0.2, 0.05):
        p = letter_params(dt)
        ref = ipsac.solve(p, "optimal").average_rate
        sol = solve(network_scenario(p, dt), "penalty-sca")
        assert validate_network(sol).ok  # a rate counts only for a valid solution
        gaps.append(abs(sol.average_rate - ref))
    assert gaps[1] < gaps[0]


# ----------------------------------------------------------- issue 17: validity
ISSUE_RUNS = [(t, dt) for t in (10.0, 20.0, 30.0, 40.0, 50.0, 100.0) for dt in (0.05, 0.1, 0.2)]
FAST_RUNS = [(50.0, 0.1), (10.0, 0.05), (100.0, 0.2)]  # the first failed by 1.6e-5 m


def _issue_run(t: float, dt: float, scheme: str) -> None:
    sc = network_scenario(letter_params(dt, duration=t), dt)
    sol = solve(sc, scheme)
    report = validate_network(sol)
    assert report.ok, str(report)
    moves = np.linalg.norm(np.diff(sol.q, axis=0), axis=1)
    assert moves.max() <= sc.step  # not merely within the validator's 1e-9
    assert np.array_equal(sol.q[0], sc.start_xy) and np.array_equal(sol.q[-1], sc.end_xy)


@pytest.mark.parametrize("t,dt", FAST_RUNS)
def test_issue_geometry_penalty_sca_validates(t, dt):
    _issue_run(t, dt, "penalty-sca")


@pytest.mark.slow
@pytest.mark.parametrize("t,dt", [r for r in ISSUE_RUNS if r not in FAST_RUNS])
@pytest.mark.parametrize("scheme", ["penalty-sca", "low-complexity"])
def test_issue_geometry_all_runs_validate(t, dt, scheme):
    _issue_run(t, dt, scheme)


# ------------------------------------------------------- longer horizons (slow)
LONG_POINTS = [(10.0, 0.05), (10.0, 0.2), (50.0, 0.1), (100.0, 0.2)]
_CACHE: dict = {}


def _long(t: float, dt: float, scheme: str):
    key = (t, dt, scheme)
    if key not in _CACHE:
        p = letter_params(dt, duration=t)
        if (t, dt) not in _CACHE:
            _CACHE[(t, dt)] = ipsac.solve(p, "optimal").average_rate
        _CACHE[key] = solve(network_scenario(p, dt), scheme)
    return _CACHE[(t, dt)], discretization_scale(letter_params(dt, duration=t), dt), _CACHE[key]


@pytest.mark.slow
@pytest.mark.parametrize("t,dt", LONG_POINTS)
@pytest.mark.parametrize("scheme", ["penalty-sca", "low-complexity"])
def test_long_horizon_schemes_validate_below_the_letter(t, dt, scheme):
    ref, scale, sol = _long(t, dt, scheme)
    assert validate_network(sol).ok
    assert sol.average_rate <= ref + scale
    assert sol.average_rate >= 0.9 * ref


@pytest.mark.slow
@pytest.mark.parametrize("t,dt", LONG_POINTS)
def test_long_horizon_optimal_matches_the_letter(t, dt):
    ref, scale, sol = _long(t, dt, "optimal")
    assert validate_network(sol).ok
    assert abs(sol.average_rate - ref) <= scale


@pytest.mark.slow
@pytest.mark.parametrize("t,dt", LONG_POINTS)
def test_long_horizon_certificate_brackets_the_letter(t, dt):
    ref, scale, sol = _long(t, dt, "optimal")
    cert = sol.certificate
    assert cert is not None
    assert cert["upper_bound"] >= ref - scale  # brackets the letter's optimum
    assert cert["gap"] <= 0.02
