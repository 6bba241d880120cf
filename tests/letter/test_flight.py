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
