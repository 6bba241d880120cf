"""ipsac.core.beamforming: Proposition 1 in terms of (rho, u), against brute force.

Reference: in the orthonormal basis (e1, e2) of span(e_c, e_r) with e1 = e_r, write
e_c = rho e1 + sqrt(1 - rho^2) e2. Any unit-power beam outside the span wastes
power, and complex phases can only lower |e_c^H w|, so the optimum is
w = cos(t) e1 + sin(t) e2 with |e_r^H w|^2 = cos(t)^2 >= u. The test maximizes
(rho cos t + sqrt(1 - rho^2) sin t)^2 over a dense grid of t, then by bounded Brent.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import minimize_scalar

from ipsac.core import beamforming


def brute_force_gain(rho: float, u: float) -> float:
    if u > 1:
        return float("nan")
    tmax = np.arccos(np.sqrt(u))  # cos(t)^2 >= u  <=>  |t| <= tmax
    f = lambda t: -((rho * np.cos(t) + np.sqrt(1 - rho**2) * np.sin(t)) ** 2)  # noqa: E731
    grid = np.linspace(-tmax, tmax, 4001)
    i = int(np.argmin(f(grid)))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    best = min(
        f(grid[i]),
        minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-13}).fun,
    )
    return -best


def test_gain_factor_matches_brute_force(rng):
    rho = rng.uniform(0, 1, 200)
    u = rng.uniform(0, 1, 200)
    rho[:5] = [0.0, 1.0, 0.5, 0.3, 0.9]
    u[:5] = [0.4, 0.7, 0.25, 1.0, 0.0]
    ref = np.array([brute_force_gain(r, v) for r, v in zip(rho, u)])
    assert_allclose(beamforming.gain_factor(rho, u), ref, rtol=1e-9, atol=1e-12)


def test_infeasible_is_nan_and_boundary_tolerance():
    g = beamforming.gain_factor([0.5, 0.5, 0.5], [1.0 + 1e-13, 1.0 + 1e-9, 2.0])
    assert np.isfinite(g[0]) and np.isnan(g[1]) and np.isnan(g[2])
    assert beamforming.sensing_feasible([1.0 + 1e-13, 1.0 + 1e-9]).tolist() == [True, False]


@pytest.mark.parametrize("m", [2, 5, 16])
def test_direction_attains_gain_and_meets_constraint(rng, m):
    n = 300
    e_c = rng.normal(size=(n, m)) + 1j * rng.normal(size=(n, m))
    e_r = rng.normal(size=(n, m)) + 1j * rng.normal(size=(n, m))
    e_r[:20] = e_c[:20] * np.exp(1j * rng.uniform(0, 6, (20, 1)))  # rho = 1
    e_c /= np.linalg.norm(e_c, axis=-1, keepdims=True)
    e_r /= np.linalg.norm(e_r, axis=-1, keepdims=True)
    u = rng.uniform(0, 1, n)
    w = beamforming.optimal_direction(e_c, e_r, u)
    assert_allclose(np.linalg.norm(w, axis=-1), 1.0, rtol=1e-12)
    rho = np.abs(np.sum(np.conj(e_c) * e_r, axis=-1))
    gain_r = np.abs(np.sum(np.conj(e_r) * w, axis=-1)) ** 2
    assert np.all(gain_r >= u * (1 - 1e-12) - 1e-15)
    gain_c = np.abs(np.sum(np.conj(e_c) * w, axis=-1)) ** 2
    assert_allclose(gain_c, beamforming.gain_factor(rho, u), rtol=1e-10, atol=1e-13)
    w2 = beamforming.optimal_precoder(e_c, e_r, u, 0.1)
    assert_allclose(w2, np.sqrt(0.1) * w)
