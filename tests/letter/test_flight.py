"""Exact flight integrals and optimal connecting paths (ipsac.letter.flight).

References are independent: adaptive quadrature (scipy.integrate.quad) of the MRT
rate along the path, and random admissible paths for optimality.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

import ipsac
from ipsac.letter.flight import (
    connection_breakpoints,
    connection_throughput,
    rate_antiderivative,
    segment_throughput,
)

P = ipsac.SystemParams()


def f(params, x):
    return float(ipsac.communication_rate(params, x))


@pytest.mark.parametrize("params", [P, P.replace(altitude=5.0, antennas=32, max_power=2.0)])
def test_antiderivative_matches_quadrature(params):
    rng = np.random.default_rng(1)
    for a, b in rng.uniform(-700, 700, size=(20, 2)):
        ref, _ = quad(lambda x: f(params, x), a, b, epsabs=0, epsrel=1e-13, limit=200)
        got = rate_antiderivative(params, b) - rate_antiderivative(params, a)
        assert_allclose(got, ref, rtol=1e-11)


@pytest.mark.parametrize("length", [0.0, 1e-9, 1e-4, 0.3, 6.0, 6.5, 40.0, 400.0])
def test_segment_throughput_matches_quadrature(length):
    # Covers hovers, the Gauss-Legendre branch (< H/8 = 6.25 m) and the closed form.
    x0, dur = 137.0, 2.5
    x1 = x0 - length
    ref, _ = quad(lambda s: f(P, x0 + (x1 - x0) * s / dur), 0, dur, epsabs=0, epsrel=1e-13)
    assert_allclose(segment_throughput(P, x0, x1, dur), ref, rtol=1e-13)


def _path_throughput(params, s, x):
    """∫ f along the piecewise-linear path (s, x) by adaptive quadrature, piece by piece."""
    total = 0.0
    for k in range(len(s) - 1):
        if s[k + 1] > s[k]:
            total += quad(
                lambda u: f(params, np.interp(u, s, x)), s[k], s[k + 1], epsabs=0, epsrel=1e-13
            )[0]
    return total


CASES = [  # (a, b, tau): turn before the user, reach the user and hover, cross the user, tight
    (400.0, 400.0, 4.9),
    (283.0, 250.0, 9.8),
    (50.0, 30.0, 4.9),
    (-20.0, 30.0, 4.9),
    (-80.0, -10.0, 3.0),
    (100.0, 10.0, 3.0),
    (0.0, 0.0, 1.0),
    (12.0, 12.0, 0.0),
]


@pytest.mark.parametrize("a,b,tau", CASES)
def test_connection_path_is_admissible(a, b, tau):
    s, x = connection_breakpoints(P, a, b, tau)
    assert s[0] == 0 and s[-1] == tau and x[0] == a and x[-1] == b
    assert np.all(np.diff(s) >= 0)
    ds = np.diff(s)
    moving = ds > 0
    assert np.all(np.abs(np.diff(x))[moving] <= P.max_speed * ds[moving] * (1 + 1e-12) + 1e-12)
    assert np.all(np.abs(np.diff(x))[~moving] <= 1e-12)


@pytest.mark.parametrize("a,b,tau", CASES)
def test_connection_throughput_matches_quadrature_of_its_path(a, b, tau):
    s, x = connection_breakpoints(P, a, b, tau)
    assert_allclose(
        connection_throughput(P, a, b, tau), _path_throughput(P, s, x), rtol=1e-12, atol=1e-12
    )


def test_connection_beats_random_admissible_paths():
    # Any path from a to b with speed <= V is clip(z, lo, hi) of some V-Lipschitz z;
    # the optimal connection must never be beaten.
    rng = np.random.default_rng(7)
    v = P.max_speed
    for _ in range(40):
        a, b = rng.uniform(-50, 450, 2)
        tau = abs(a - b) / v + rng.exponential(4.0)
        s = np.linspace(0, tau, 801)
        z = a + np.cumsum(np.r_[0, rng.uniform(-v, v, 800) * np.diff(s)])
        lo = np.maximum(a - v * s, b - v * (tau - s))
        hi = np.minimum(a + v * s, b + v * (tau - s))
        y = np.clip(z, lo, hi)
        trial = float(segment_throughput(P, y[:-1], y[1:], np.diff(s)).sum())
        assert trial <= connection_throughput(P, a, b, tau) * (1 + 1e-12)


def test_connection_throughput_broadcasts():
    a = np.linspace(100, 400, 6)[:, None]
    b = np.linspace(150, 300, 4)[None, :]
    out = connection_throughput(P, a, b, 20.0)
    assert out.shape == (6, 4)
    assert_allclose(out[2, 1], connection_throughput(P, a[2, 0], b[0, 1], 20.0), rtol=0)


# -------------- low SNR and far flights (from the reliability issue): the flight integral
@pytest.mark.parametrize(
    "gamma0_db, h, x0, x1",
    [
        (13.8, 790.0, 222462.3, 222087.7),
        (-20.0, 50.0, 400.0, 25.0),
        (-30.0, 5.0, 31388.0, 31378.0),
        (70.0, 50.0, 400.0, -400.0),
    ],
)
def test_flight_integral_at_low_snr_matches_quadrature(gamma0_db, h, x0, x1):
    # Before: 2A arctan(x/A) - 2H arctan(x/H) cancelled when K << H^2 (relative error
    # 4e-7 at the first case), and the difference quotient cancelled far from the user.
    p = ipsac.SystemParams(
        beta0_db=gamma0_db - 100.0,
        noise_db=-100.0,
        altitude=h,
        antennas=16,
        max_power=0.2,
        gain_threshold=0.0,
    )
    ref = (
        quad(
            lambda s: float(ipsac.communication_rate(p, x0 + (x1 - x0) * s)),
            0.0,
            1.0,
            epsabs=0.0,
            epsrel=1e-13,
            limit=200,
        )[0]
        * 20.0
    )
    assert float(segment_throughput(p, x0, x1, 20.0)) == pytest.approx(ref, rel=1e-10)


def test_far_low_snr_scenarios_validate():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(40):
        tf = float(10 ** rng.uniform(-1, 2))
        p = ipsac.SystemParams(
            beta0_db=float(rng.uniform(-30, 40)),
            noise_db=0.0,
            altitude=float(10 ** rng.uniform(0.7, 4)),
            target_distance=float(10 ** rng.uniform(2, 5.5)),
            antennas=int(rng.choice([1, 4, 16])),
            max_power=float(10 ** rng.uniform(-3, 0)),
            gain_threshold=0.0,
            max_speed=float(10 ** rng.uniform(0, 3)),
            frame_length=tf,
            duration=5 * tf,
            sensing_time=tf / 10,
        )
        for scheme in ("proposed", "upper-bound", "precoder-only"):
            try:
                sol = ipsac.solve(p, scheme)
            except ipsac.InfeasibleError:
                continue
            report = ipsac.validate(sol)
            assert report.ok, (p, scheme, str(report))
            checked += 1
    assert checked > 40
