"""ipsac.network.model against independent routes.

- steering vectors: built element by element from their definition;
- correlation: the explicit |a(q,u)^H a(q,v)| / M;
- Proposition 1 with the planar array: an SDR of the precoder problem solved by
  cvxpy/Clarabel (the letter's parametrised SDP, ``ipsac.letter.sdr``), on random geometries;
- rates: |h^H w|^2 / sigma^2 of the reported precoders;
- Lemma 2: never above the true rate; Lemma 1: a 2-D numerical maximization over the plane;
- the letter: K = J = 1 on the x-axis with a ULA is the letter's horizontal array.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.optimize import minimize

import ipsac
from ipsac import InfeasibleError, ParameterError
from ipsac.network import Scenario
from ipsac.network import model as nm


def ref_steering(sc, q, p):
    """Element (m_x, m_y) at flat index m_x * M_y + m_y, phase -pi (m_x Phi + m_y Omega)."""
    d = math.sqrt(sc.altitude**2 + (q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2)
    phi, omega = (q[0] - p[0]) / d, (q[1] - p[1]) / d
    a = np.empty(sc.antennas_x * sc.antennas_y, dtype=complex)
    for mx in range(sc.antennas_x):
        for my in range(sc.antennas_y):
            a[mx * sc.antennas_y + my] = complex(
                math.cos(-math.pi * (mx * phi + my * omega)),
                math.sin(-math.pi * (mx * phi + my * omega)),
            )
    return a


def random_scenario(rng, mx=None, my=None, k=3, j=3, **kw):
    kw.setdefault("altitude", float(rng.uniform(20, 100)))
    kw.setdefault("gain_threshold", 0.0)
    return Scenario(
        users=rng.uniform(0, 400, (k, 2)).tolist(),
        targets=rng.uniform(0, 400, (j, 2)).tolist(),
        antennas_x=mx or int(rng.integers(1, 7)),
        antennas_y=my or int(rng.integers(1, 7)),
        start=(200.0, 200.0),
        end=(200.0, 200.0),
        **kw,
    )


def test_steering_vector_definition(rng):
    sc = random_scenario(rng, mx=3, my=5)
    q = rng.uniform(-100, 500, (7, 2))
    p = np.array([120.0, -30.0])
    a = nm.steering_vector(sc, q, p)
    assert a.shape == (7, 15)
    for i in range(7):
        assert_allclose(a[i], ref_steering(sc, q[i], p), rtol=0, atol=1e-12)
    assert_allclose(np.sum(np.abs(a) ** 2, axis=-1), 15.0)
    # batch dims broadcast, a single position works
    assert nm.steering_vector(sc, q[0], p).shape == (15,)
    assert nm.steering_vector(sc, q.reshape(7, 1, 2), p).shape == (7, 1, 15)
    with pytest.raises(ParameterError, match="q"):
        nm.steering_vector(sc, [1.0, 2.0, 3.0], p)


def test_correlation_against_explicit_inner_product(rng):
    for _ in range(5):
        sc = random_scenario(rng)
        q = rng.uniform(-200, 600, (20, 2))
        rho = nm.correlation(sc, q)
        assert rho.shape == (20, sc.num_users, sc.num_targets)
        au = np.stack([nm.steering_vector(sc, q, u) for u in sc.user_xy], axis=-2)  # (N, K, M)
        av = np.stack([nm.steering_vector(sc, q, v) for v in sc.target_xy], axis=-2)  # (N, J, M)
        ref = np.abs(np.einsum("nkm,njm->nkj", np.conj(au), av)) / sc.antennas
        assert_allclose(rho, ref, rtol=1e-10, atol=1e-12)


def test_correlation_is_one_for_coincident_points():
    sc = Scenario(users=[[100, 100]], targets=[[100, 100]], start=(0, 0), end=(0, 0))
    assert_allclose(nm.correlation(sc, [[37.0, -3.0], [100, 100]]), 1.0, rtol=1e-14)


def test_comm_rate_from_channel(rng):
    sc = random_scenario(rng)
    q = rng.uniform(0, 400, (10, 2))
    h = nm.user_channel(sc, q)  # (N, K, M)
    w = math.sqrt(sc.max_power) * h / np.linalg.norm(h, axis=-1, keepdims=True)  # MRT
    snr = np.abs(np.sum(np.conj(h) * w, axis=-1)) ** 2 / sc.noise_power
    assert_allclose(nm.comm_rate(sc, q), np.log2(1 + snr), rtol=1e-12)


def isac_case(sc, q, k, j):
    """SNR and constraints of the reported precoder, from channels alone."""
    w = nm.isac_precoder(sc, q, k, j)
    h = nm.user_channel(sc, q)[..., k, :]
    snr = np.abs(np.sum(np.conj(h) * w, axis=-1)) ** 2 / sc.noise_power
    dj = math.sqrt(sc.altitude**2 + float(np.sum((q - sc.target_xy[j]) ** 2)))
    gain = nm.beam_pattern_gain(sc, q, w, sc.target_xy[j]) / dj**sc.pathloss_exponent
    return w, snr, gain


def feasible_cases(rng, n, pathloss=2.0, mmax=4):
    out = []
    while len(out) < n:
        mx, my, h = (
            int(rng.integers(1, mmax + 1)),
            int(rng.integers(1, mmax + 1)),
            float(rng.uniform(20, 100)),
        )
        limit = mx * my * 0.1 / h**pathloss  # sensible from directly above
        sc = random_scenario(
            rng,
            mx=mx,
            my=my,
            altitude=h,
            gain_threshold=float(rng.uniform(0.05, 1.0)) * limit,
            pathloss_exponent=pathloss,
        )
        q = rng.uniform(0, 400, 2)
        u = nm.power_fraction(sc, q)
        ok = np.flatnonzero(u < 1 - 1e-4)
        if ok.size:
            out.append((sc, q, int(rng.integers(sc.num_users)), int(rng.choice(ok))))
    return out


def check_prop1_against_sdr(cases):
    from ipsac.letter.sdr import _Sdp

    sdps = {}
    branches = set()
    for sc, q, k, j in cases:
        m = sc.antennas
        e_c = nm.steering_vector(sc, q, sc.user_xy[k]) / math.sqrt(m)
        e_r = nm.steering_vector(sc, q, sc.target_xy[j]) / math.sqrt(m)
        u = float(nm.power_fraction(sc, q)[j])
        sdp = sdps.setdefault(m, _Sdp(m, "CLARABEL"))
        v, status = sdp.solve(np.outer(e_c, e_c.conj()), np.outer(e_r, e_r.conj()), u, 0.0)
        assert status == "optimal"
        sdr_snr = nm.comm_snr(sc, q)[k] * float(np.real(np.trace(np.outer(e_c, e_c.conj()) @ v)))
        closed = float(nm.isac_snr(sc, q)[k, j])
        assert closed == pytest.approx(sdr_snr, rel=1e-6)
        branches.add(bool(nm.correlation(sc, q)[k, j] ** 2 >= u))
        w, snr, gain = isac_case(sc, q, k, j)
        assert snr == pytest.approx(closed, rel=1e-10)
        assert gain >= sc.thresholds[j] * (1 - 1e-10)
        assert np.sum(np.abs(w) ** 2) <= sc.max_power * (1 + 1e-12)
    return branches


def test_prop1_against_sdr(rng):
    branches = check_prop1_against_sdr(
        feasible_cases(rng, 14) + feasible_cases(rng, 4, pathloss=4.0)
    )
    assert branches == {True, False}  # both the MRT and the constrained branch were met


@pytest.mark.slow
def test_prop1_against_sdr_large_arrays(rng):
    check_prop1_against_sdr(
        feasible_cases(rng, 5, mmax=6) + feasible_cases(rng, 2, pathloss=3.0, mmax=6)
    )


def test_mrt_branch_when_target_and_user_align():
    sc = Scenario(users=[[100, 100]], targets=[[100, 100]], start=(0, 0), end=(0, 0))
    q = np.array([120.0, 90.0])
    assert_allclose(nm.isac_snr(sc, q), nm.comm_snr(sc, q)[:, None], rtol=1e-13)
    assert_allclose(
        nm.isac_precoder(sc, q, 0, 0), nm.mrt_precoder(sc, q, sc.user_xy[0]), atol=1e-14
    )


def test_infeasible_is_nan_and_precoder_raises():
    sc = Scenario()
    q = np.array([900.0, 900.0])
    assert not nm.sensing_feasible(sc, q).any()
    assert np.isnan(nm.isac_rate(sc, q)).all() and np.isnan(nm.isac_rate_bound(sc, q)).all()
    with pytest.raises(InfeasibleError, match=r"target 3 \(index 2\)"):
        nm.isac_precoder(sc, q, 0, 2)
    with pytest.raises(ParameterError, match="k"):
        nm.isac_precoder(sc, q, 7, 0)


def test_feasibility_matches_radius(rng):
    sc = Scenario()
    q = rng.uniform(0, 800, (2000, 2))
    horiz = np.linalg.norm(q[:, None, :] - sc.target_xy, axis=-1)
    assert (nm.sensing_feasible(sc, q) == (horiz <= sc.sensing_radius)).all()


@settings(max_examples=60, deadline=None)
@given(
    mx=st.integers(1, 8),
    my=st.integers(1, 8),
    h=st.floats(10, 150),
    gamma=st.floats(0, 3e-4),
    seed=st.integers(0, 2**31),
    a=st.sampled_from([2.0, 3.0, 4.0]),
)
def test_lemma2_bound_never_above_true_rate(mx, my, h, gamma, seed, a):
    rng = np.random.default_rng(seed)
    gamma = gamma if a == 2.0 else gamma * 1e-4
    mp = mx * my * 0.1
    if gamma * h**a > mp:
        return
    sc = Scenario(
        users=rng.uniform(0, 300, (3, 2)).tolist(),
        targets=rng.uniform(0, 300, (2, 2)).tolist(),
        antennas_x=mx,
        antennas_y=my,
        altitude=h,
        gain_threshold=gamma,
        pathloss_exponent=a,
        start=(0, 0),
        end=(0, 0),
    )
    q = rng.uniform(-50, 350, (50, 2))
    true, bound = nm.isac_rate(sc, q), nm.isac_rate_bound(sc, q)
    assert (np.isnan(true) == np.isnan(bound)).all()
    ok = ~np.isnan(true)
    assert np.all(bound[ok] <= true[ok] * (1 + 1e-12) + 1e-12)
    assert np.all(true[ok] <= nm.comm_rate(sc, q)[..., None].repeat(2, -1)[ok] * (1 + 1e-12))


def test_lemma2_gap_shrinks_with_large_arrays(rng):
    q = rng.uniform(250, 550, (200, 2))
    gaps = []
    for m in (2, 8, 32):
        sc = Scenario(antennas_x=m, antennas_y=m, gain_threshold=6e-5 * m * m / 16)
        gap = nm.isac_rate(sc, q) - nm.isac_rate_bound(sc, q)
        gaps.append(np.nanmean(gap))
    assert gaps[0] > gaps[1] > gaps[2] >= 0


@pytest.mark.parametrize("a", [2.0, 4.0])
def test_lemma1_against_2d_maximization(a):
    gamma = 6e-5 if a == 2.0 else 8e-9
    sc = Scenario(gain_threshold=gamma, pathloss_exponent=a)
    for k, j in [(0, 0), (1, 2), (3, 3), (2, 1)]:
        p = nm.large_array_position(sc, k, j)
        uk, vj = sc.user_xy[k], sc.target_xy[j]
        mp, h2 = sc.antennas * sc.max_power, sc.altitude**2

        def neg(z, mp=mp, h2=h2, uk=uk, vj=vj):
            return -(mp - gamma * (h2 + np.sum((z - vj) ** 2, axis=-1)) ** (a / 2)) / (
                h2 + np.sum((z - uk) ** 2, axis=-1)
            )

        gx, gy = np.meshgrid(np.linspace(150, 650, 251), np.linspace(50, 500, 226))
        grid = np.stack([gx, gy], -1)
        z0 = grid.reshape(-1, 2)[np.argmin(neg(grid).ravel())]
        res = minimize(
            neg, z0, method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-16, "maxiter": 4000}
        )
        assert_allclose(p, res.x, atol=1e-3)
        # on the segment from u_k to v_j
        t = np.dot(p - uk, vj - uk) / np.dot(vj - uk, vj - uk)
        assert 0 <= t <= 1
        assert_allclose(uk + t * (vj - uk), p, atol=1e-9)


def test_lemma1_degenerate_cases():
    sc = Scenario(gain_threshold=0.0)
    assert_allclose(nm.large_array_position(sc, 1, 2), sc.user_xy[1])
    sc = Scenario(users=[[320, 160]], start=(300, 160), end=(300, 160))
    assert_allclose(nm.large_array_position(sc, 0, 0), [320, 160])


@pytest.mark.parametrize("m", [1, 4, 10])
def test_reduces_to_the_letter(m):
    """K = J = 1 on the x-axis with a ULA along x is the letter's horizontal array."""
    p = ipsac.SystemParams(
        antennas=m,
        array="horizontal",
        altitude=50.0,
        target_distance=300.0,
        gain_threshold=1e-5 * m,
    )
    sc = Scenario(
        users=[[0, 0]],
        targets=[[300, 0]],
        antennas_x=m,
        antennas_y=1,
        altitude=50.0,
        gain_threshold=p.gain_threshold,
        start=(0, 0),
        end=(0, 0),
    )
    x = np.linspace(150, 450, 301)
    q = np.stack([x, np.zeros_like(x)], -1)
    assert_allclose(nm.correlation(sc, q)[:, 0, 0], ipsac.correlation(p, x), rtol=1e-12, atol=1e-14)
    assert_allclose(nm.comm_rate(sc, q)[:, 0], ipsac.communication_rate(p, x), rtol=1e-13)
    assert_allclose(
        nm.isac_snr(sc, q)[:, 0, 0], ipsac.sensing_snr(p, x), rtol=1e-12, equal_nan=True
    )
    assert (nm.sensing_feasible(sc, q)[:, 0] == ipsac.sensing_feasible(p, x)).all()


def test_slot_precoders_cases():
    sc = Scenario()
    q = np.array([[320.0, 200], [320, 200], [320, 200], [320, 200]])
    w = nm.slot_precoders(sc, q, [0, 1, -1, -1], [-1, 0, 2, -1])
    assert_allclose(w[0], nm.mrt_precoder(sc, q[0], sc.user_xy[0]))
    assert_allclose(w[1], nm.isac_precoder(sc, q[1], 1, 0))
    assert_allclose(w[2], nm.mrt_precoder(sc, q[2], sc.target_xy[2]))
    assert (w[3] == 0).all()
