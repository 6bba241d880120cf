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


def letter_params(dt: float, array: str = "horizontal") -> ipsac.SystemParams:
    return ipsac.SystemParams(duration=10.0, frame_length=5.0, sensing_time=dt, array=array)


def network_scenario(p: ipsac.SystemParams, dt: float) -> Scenario:
    d = p.target_distance
    return Scenario(users=[(0.0, 0.0)], targets=[(d, 0.0)], antennas_x=p.antennas, antennas_y=1,
                    altitude=p.altitude, max_power=p.max_power, beta0_db=p.beta0_db,
                    noise_db=p.noise_db, gain_threshold=p.gain_threshold, min_rate=0.0,
                    duration=p.duration, frame_length=p.frame_length, slot=dt,
                    max_speed=p.max_speed, start=(d, 0.0), end=(d, 0.0))


def discretization_scale(p: ipsac.SystemParams, dt: float) -> float:
    """``max |f'| V_max dt / 2`` [bit/s/Hz]: the rate change over half a move."""
    x = np.linspace(-p.altitude * 20, p.altitude * 20, 400001)
    f = ipsac.model.communication_rate(p, x)
    return float(np.max(np.abs(np.diff(f) / np.diff(x)))) * p.max_speed * dt / 2


def test_steering_vectors_are_conjugate_and_rates_agree():
    p = letter_params(0.1)
    sc = network_scenario(p, 0.1)
    x = np.linspace(-150.0, 650.0, 33)
    q = np.stack([x, np.zeros_like(x)], axis=1)
    for point in (0.0, p.target_distance):
        a_net = nm.steering_vector(sc, q, (point, 0.0))
        a_let = ipsac.model.steering_vector(p, x, point)
        assert_allclose(a_net, np.conj(a_let), atol=1e-12)
    assert_allclose(nm.comm_rate(sc, q)[:, 0], ipsac.model.communication_rate(p, x), rtol=1e-13)
    feasible = nm.sensing_feasible(sc, q)[:, 0]
    assert feasible.any() and not feasible.all()
    assert_allclose(nm.isac_rate(sc, q)[feasible, 0, 0], ipsac.model.sensing_rate(p, x[feasible]), rtol=1e-12)
    # the letter's vertical array is another model: its sensing rates differ
    vertical = ipsac.model.sensing_rate(letter_params(0.1, "vertical"), x[feasible])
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
        gaps.append(abs(solve(network_scenario(p, dt), "penalty-sca").average_rate - ref))
    assert gaps[1] < gaps[0]
