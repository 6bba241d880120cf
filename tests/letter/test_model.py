"""The signal model of ipsac.letter.model against explicit, independently built references.

References are written here from the paper's formulas as docs/theory/letter.md reads them: steering vectors
element by element, correlations as explicit inner products, Proposition 1 in the
paper's own form g(x). Nothing is compared with numbers produced by the code under
test.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.optimize import brentq

import ipsac
from ipsac import InfeasibleError, SystemParams
from ipsac.letter import model

ORIENTATIONS = ("vertical", "horizontal")


# ------------------------------------------------------------------ references
def ref_sine(p: SystemParams, x, point):
    """s(x, p): H / d for the vertical (paper's) array, (p - x) / d for the horizontal."""
    x = np.asarray(x, dtype=float)
    dist = np.sqrt((x - point) ** 2 + p.altitude**2)
    return p.altitude / dist if p.array == "vertical" else (point - x) / dist


def ref_steering(p: SystemParams, x, point):
    """a_m(x, p) = exp(-j pi m s(x, p)), m = 0..M-1 (eq. 2 with d = lambda / 2)."""
    s = ref_sine(p, x, point)
    m = np.arange(p.antennas)
    return np.exp(-1j * np.pi * np.multiply.outer(s, m))


def ref_rho(p: SystemParams, x):
    """|a(x,u)^H a(x,v)| / M as an explicit inner product."""
    au = ref_steering(p, x, 0.0)
    av = ref_steering(p, x, p.target_distance)
    return np.abs(np.sum(np.conj(au) * av, axis=-1)) / p.antennas


def ref_snr_paper(p: SystemParams, x):
    """Proposition 1 as printed (with the MRT case divided by sigma^2, docs/theory/letter.md)."""
    x = np.asarray(x, dtype=float)
    m, power, gamma = p.antennas, p.max_power, p.gain_threshold
    gamma0 = 10 ** (p.beta0_db / 10) / 10 ** (p.noise_db / 10)
    dv2 = (p.target_distance - x) ** 2 + p.altitude**2
    d2 = x**2 + p.altitude**2
    rho = ref_rho(p, x)
    mrt = gamma0 * power * m / d2
    g = (
        gamma0
        * dv2
        * (
            rho * np.sqrt(gamma)
            + np.sqrt(1 - rho**2) * np.sqrt(np.maximum(m * power / dv2 - gamma, 0.0))
        )
        ** 2
        / d2
    )
    return np.where(m * power * rho**2 / dv2 >= gamma, mrt, g)


def ref_radius(p: SystemParams) -> float:
    return math.sqrt(p.antennas * p.max_power / p.gain_threshold - p.altitude**2)


def inner(a, b):
    """a^H b along the last axis."""
    return np.sum(np.conj(a) * b, axis=-1)


def random_params(rng, orientation="vertical", m_max=32):
    m = int(rng.integers(1, m_max + 1))
    h = float(rng.uniform(10.0, 200.0))
    d = float(rng.uniform(0.0, 800.0))
    power = float(rng.uniform(0.01, 1.0))
    gamma = float(rng.uniform(0.05, 0.95)) * m * power / h**2
    return SystemParams(
        antennas=m,
        altitude=h,
        target_distance=d,
        max_power=power,
        gain_threshold=gamma,
        array=orientation,
    )


def feasible_positions(rng, p, size):
    r = ref_radius(p)
    return p.target_distance + r * rng.uniform(-1.0, 1.0, size=size)


# ------------------------------------------------------------ steering & channels
@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_steering_and_channels_match_the_formulas(rng, orientation):
    for _ in range(20):
        p = random_params(rng, orientation)
        x = rng.uniform(-500.0, 1200.0, size=7)
        assert_allclose(
            model.steering_vector(p, x, 0.0), ref_steering(p, x, 0.0), rtol=0, atol=1e-12
        )
        beta0 = 10 ** (p.beta0_db / 10)
        hc = np.sqrt(beta0 / (x**2 + p.altitude**2))[:, None] * ref_steering(p, x, 0.0)
        assert_allclose(model.user_channel(p, x), hc, rtol=1e-12, atol=0)
        dv = np.sqrt((p.target_distance - x) ** 2 + p.altitude**2)
        hr = ref_steering(p, x, p.target_distance) / dv[:, None]
        assert_allclose(model.sensing_channel(p, x), hr, rtol=1e-12, atol=0)


# ---------------------------------------------------------------- Dirichlet kernel
@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_dirichlet_identity_random(rng, orientation):
    for _ in range(200):
        p = random_params(rng, orientation, m_max=64)
        x = rng.uniform(-500.0, 1200.0, size=5)
        rho = model.correlation(p, x)
        assert_allclose(rho, ref_rho(p, x), rtol=0, atol=1e-12)
        assert np.all((rho >= 0) & (rho <= 1 + 1e-15))


def test_dirichlet_identity_delta_zero(rng):
    """Vertical array above the midpoint: s(x,0) = s(x,D), Delta = 0, rho = 1."""
    for _ in range(50):
        p = random_params(rng, "vertical", m_max=64)
        x = p.target_distance / 2
        assert abs(ref_sine(p, x, 0.0) - ref_sine(p, x, p.target_distance)) < 1e-15
        assert abs(model.correlation(p, x) - 1.0) <= 1e-12
        # Delta -> 0 but nonzero: still the explicit inner product, no 0/0.
        xs = x + np.array([-1e-3, -1e-7, 1e-10, 1e-7, 1e-3])
        rho = model.correlation(p, xs)
        assert np.all(np.isfinite(rho))
        assert_allclose(rho, ref_rho(p, xs), rtol=0, atol=1e-12)
        assert np.all(np.abs(rho[1:4] - 1.0) <= 1e-12)


def test_dirichlet_identity_single_antenna():
    p = SystemParams(antennas=1)
    assert_allclose(model.correlation(p, np.linspace(-300, 900, 13)), 1.0, rtol=0, atol=1e-15)


def test_dirichlet_nulls():
    """rho = 0 where M Delta / 2 is a nonzero integer (Delta = 2k/M)."""
    p = SystemParams()
    m = p.antennas

    def delta(x):
        return ref_sine(p, x, 0.0) - ref_sine(p, x, p.target_distance)

    found = 0
    for k in (1, 2, 3):
        # Delta runs from 0 at x = D/2 down to about -0.88 at x = D.
        target = -2 * k / m
        if not delta(p.target_distance) < target:
            continue
        x0 = brentq(
            lambda t, target=target: delta(t) - target,
            p.target_distance / 2,
            p.target_distance,
            xtol=1e-13,
        )
        assert ref_rho(p, x0) < 1e-12
        assert model.correlation(p, x0) < 1e-12
        found += 1
    assert found >= 3


# ------------------------------------------------------------------------ shapes
@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_shapes(rng, default_params, shape):
    p = default_params
    m = p.antennas
    x = np.asarray(feasible_positions(rng, p, shape))
    assert x.shape == shape
    vec = shape + (m,)
    assert model.steering_vector(p, x, 0.0).shape == vec
    assert model.steering_vector(p, x, p.target_distance).shape == vec
    assert model.user_channel(p, x).shape == vec
    assert model.sensing_channel(p, x).shape == vec
    assert model.mrt_precoder(p, x, 0.0).shape == vec
    w = model.optimal_precoder(p, x)
    assert w.shape == vec and np.iscomplexobj(w)
    for f in (
        model.correlation,
        model.communication_snr,
        model.communication_rate,
        model.sensing_feasible,
        model.sensing_snr,
        model.sensing_rate,
    ):
        assert np.shape(f(p, x)) == shape, f.__name__
    assert model.sensing_feasible(p, x).dtype == bool
    assert np.shape(model.beam_pattern_gain(p, x, w, p.target_distance)) == shape
    # Plain Python scalars work as well as 0-d arrays.
    if shape == ():
        assert np.shape(model.sensing_snr(p, float(x))) == ()


# ------------------------------------------------------------ communication rate
@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_communication_rate_is_mrt_rate(rng, orientation):
    for _ in range(20):
        p = random_params(rng, orientation)
        x = rng.uniform(-600.0, 900.0, size=9)
        w = model.mrt_precoder(p, x, 0.0)
        assert_allclose(np.sum(np.abs(w) ** 2, axis=-1), p.max_power, rtol=1e-12)
        snr = np.abs(inner(model.user_channel(p, x), w)) ** 2 / p.noise_power
        assert_allclose(model.communication_snr(p, x), snr, rtol=1e-10)
        assert_allclose(model.communication_rate(p, x), np.log2(1 + snr), rtol=1e-10)
        # f(x) = log2(1 + gamma0 P_max M / (x^2 + H^2)), gamma0 from the dB values.
        gamma0 = 10 ** ((p.beta0_db - p.noise_db) / 10)
        f = np.log2(1 + gamma0 * p.max_power * p.antennas / (x**2 + p.altitude**2))
        assert_allclose(model.communication_rate(p, x), f, rtol=1e-12)


def test_mrt_towards_target_gain(default_params):
    p = default_params
    x = np.linspace(300.0, 500.0, 9)
    w = model.mrt_precoder(p, x, p.target_distance)
    assert_allclose(
        model.beam_pattern_gain(p, x, w, p.target_distance), p.antennas * p.max_power, rtol=1e-12
    )


# ------------------------------------------------------ closed-form optimum (P2)
def check_closed_form(p, x):
    w = model.optimal_precoder(p, x)
    power = np.sum(np.abs(w) ** 2, axis=-1)
    assert np.all(power <= p.max_power * (1 + 1e-9))
    gain = np.abs(inner(model.sensing_channel(p, x), w)) ** 2
    assert np.all(gain >= p.gain_threshold * (1 - 1e-9))
    dv2 = (p.target_distance - x) ** 2 + p.altitude**2
    bpg = model.beam_pattern_gain(p, x, w, p.target_distance)
    assert np.all(bpg >= dv2 * p.gain_threshold * (1 - 1e-9))
    snr_w = np.abs(inner(model.user_channel(p, x), w)) ** 2 / p.noise_power
    snr = model.sensing_snr(p, x)
    assert_allclose(snr_w, snr, rtol=1e-9)
    assert_allclose(snr, ref_snr_paper(p, x), rtol=1e-9)
    assert_allclose(model.sensing_rate(p, x), np.log2(1 + ref_snr_paper(p, x)), rtol=1e-9)
    # Never above MRT; full power is used.
    assert np.all(snr <= model.communication_snr(p, x) * (1 + 1e-12))
    assert_allclose(power, p.max_power, rtol=1e-9)


@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_closed_form_precoder_is_feasible_and_attains_proposition_1(rng, orientation):
    for _ in range(100 if orientation == "vertical" else 40):
        p = random_params(rng, orientation)
        check_closed_form(p, feasible_positions(rng, p, 8))


def test_closed_form_at_defaults_and_interval_ends(default_params):
    p = default_params
    r = ref_radius(p)
    x = np.array(
        [
            p.target_distance - r,
            p.target_distance + r,
            p.target_distance,
            p.target_distance - 0.5 * r,
        ]
    )
    check_closed_form(p, x)
    # At the ends the whole budget goes along e_r: SNR = MRT SNR * rho^2.
    ends = x[:2]
    assert_allclose(
        model.sensing_snr(p, ends),
        model.communication_snr(p, ends) * ref_rho(p, ends) ** 2,
        rtol=1e-9,
    )


def test_closed_form_with_zero_threshold_is_mrt(rng):
    p = SystemParams(gain_threshold=0.0)
    x = rng.uniform(-1000.0, 1000.0, size=20)
    assert_allclose(model.sensing_snr(p, x), model.communication_snr(p, x), rtol=1e-12)
    assert_allclose(model.optimal_precoder(p, x), model.mrt_precoder(p, x, 0.0), rtol=0, atol=1e-15)


# ----------------------------------------------------------------- infeasibility
def interval_in(message: str) -> tuple[float, float]:
    match = re.search(r"\[\s*([-+0-9.eE]+)\s*,\s*([-+0-9.eE]+)\s*\]", message)
    assert match, f"no interval in message: {message!r}"
    return float(match.group(1)), float(match.group(2))


@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_optimal_precoder_infeasible_outside_interval(rng, orientation):
    for _ in range(10):
        p = random_params(rng, orientation)
        r = ref_radius(p)
        lo, hi = p.target_distance - r, p.target_distance + r
        for bad in (hi + 1.0, lo - 0.5, np.array([p.target_distance, hi + 3.0])):
            with pytest.raises(InfeasibleError) as info:
                model.optimal_precoder(p, bad)
            got_lo, got_hi = interval_in(str(info.value))
            assert got_lo == pytest.approx(lo, rel=1e-5, abs=1e-3)
            assert got_hi == pytest.approx(hi, rel=1e-5, abs=1e-3)
            assert isinstance(info.value, ValueError)


def test_optimal_precoder_no_feasible_position():
    p = SystemParams(gain_threshold=2 * 10 * 0.1 / 50.0**2)
    with pytest.raises(InfeasibleError, match="no position"):
        model.optimal_precoder(p, 400.0)
    assert np.isnan(model.sensing_snr(p, 400.0))
    assert not model.sensing_feasible(p, 400.0)


@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_sensing_snr_nan_exactly_where_infeasible(rng, orientation):
    for _ in range(10):
        p = random_params(rng, orientation)
        r = ref_radius(p)
        d = p.target_distance
        x = np.concatenate([np.linspace(d - r - 50.0, d + r + 50.0, 401), [d - r, d + r]])
        feasible = model.sensing_feasible(p, x)
        snr = model.sensing_snr(p, x)
        assert np.array_equal(np.isnan(snr), ~feasible)
        assert np.array_equal(np.isnan(model.sensing_rate(p, x)), ~feasible)
        assert feasible[-2] and feasible[-1]  # the interval ends are feasible
        # Away from the ends (rounding), feasibility is M P_max / d_v^2 >= Γ̃.
        dv2 = (d - x) ** 2 + p.altitude**2
        clear = np.abs(np.abs(d - x) - r) > 1e-6 * max(r, 1.0)
        expected = p.antennas * p.max_power / dv2 >= p.gain_threshold
        assert np.array_equal(feasible[clear], expected[clear])


# --------------------------------------------- MRT / constrained branch boundary
def branch_boundaries(p: SystemParams):
    """Positions where rho^2 = u_s (MRT case meets the constrained case)."""
    r = ref_radius(p)
    d = p.target_distance

    def gap(x):
        u = p.gain_threshold * ((d - x) ** 2 + p.altitude**2) / (p.antennas * p.max_power)
        return ref_rho(p, x) ** 2 - u

    grid = np.linspace(d - r * (1 - 1e-9), d + r * (1 - 1e-9), 4001)
    values = gap(grid)
    roots = []
    for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]:
        roots.append(brentq(gap, grid[i], grid[i + 1], xtol=1e-12, rtol=1e-15))
    return roots


@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_snr_continuous_at_mrt_boundary(orientation):
    # A small threshold: the feasible interval contains x = D/2, where (vertical
    # array) rho = 1 and MRT is optimal; rho^2 = u_s is crossed on both sides.
    p = SystemParams(gain_threshold=1e-5, array=orientation)
    roots = branch_boundaries(p)
    assert len(roots) >= 2
    for xb in roots:
        delta = 1e-6
        x = np.array([xb - delta, xb, xb + delta])
        snr = model.sensing_snr(p, x)
        mrt = model.communication_snr(p, x)
        # At the boundary both cases give the MRT SNR.
        assert_allclose(snr[1], mrt[1], rtol=1e-9)
        assert_allclose(snr[[0, 2]], snr[1], rtol=1e-7)
        # One side is MRT, the other constrained; the constrained factor
        # cos^2(arccos(rho) - arccos(sqrt(u_s))) leaves 1 only quadratically, so
        # look a little further out to see it.
        xs = xb + np.array([-1e-2, 1e-2])
        u = (
            p.gain_threshold
            * ((p.target_distance - xs) ** 2 + p.altitude**2)
            / (p.antennas * p.max_power)
        )
        is_mrt = ref_rho(p, xs) ** 2 >= u
        assert is_mrt[0] != is_mrt[1]
        ratio = model.sensing_snr(p, xs) / model.communication_snr(p, xs)
        assert np.all(ratio[is_mrt] == 1.0) and np.all(ratio[~is_mrt] < 1.0)
        w = model.optimal_precoder(p, x)
        assert np.max(np.abs(w[0] - w[2])) < 1e-4 * math.sqrt(p.max_power)
        check_closed_form(p, x)


def test_constrained_branch_dominates_mrt_elsewhere(rng):
    """Where MRT misses the target, the SNR is strictly below MRT (constraint active)."""
    p = SystemParams()
    x = feasible_positions(rng, p, 200)
    u = (
        p.gain_threshold
        * ((p.target_distance - x) ** 2 + p.altitude**2)
        / (p.antennas * p.max_power)
    )
    constrained = ref_rho(p, x) ** 2 < u
    assert constrained.any()
    ratio = model.sensing_snr(p, x) / model.communication_snr(p, x)
    assert np.all(ratio[constrained] < 1.0)
    assert_allclose(ratio[~constrained], 1.0, rtol=1e-12)


# ----------------------------------------------------- optimality (property test)
@settings(max_examples=300, deadline=None)
@given(
    m=st.integers(1, 16),
    h=st.floats(10.0, 200.0),
    d=st.floats(0.0, 600.0),
    gamma_frac=st.floats(0.01, 0.99),
    t=st.floats(-1.0, 1.0),
    power_frac=st.floats(0.0, 1.0),
    share_frac=st.floats(0.0, 1.0),
    closeness=st.sampled_from([0.0, 1e-6, 1e-3, 0.1, 1.0, 10.0]),
    phase=st.floats(-0.1, 0.1),
    seed=st.integers(0, 2**32 - 1),
    orientation=st.sampled_from(ORIENTATIONS),
)
def test_no_feasible_precoder_beats_the_closed_form(
    m, h, d, gamma_frac, t, power_frac, share_frac, closeness, phase, seed, orientation
):
    """Every precoder meeting (P1a) and (P1b) has SNR <= Proposition 1's value.

    Every feasible w can be written w = sqrt(P_max tau) (sqrt(q) e^{j phi} e_r +
    sqrt(1 - q) z_perp) with tau <= 1 its power fraction, q its share along e_r
    (q tau >= u_s is (P1a)) and z_perp a unit vector orthogonal to e_r. The
    direction z is drawn near e_c (``closeness``) so that near-optimal candidates
    are tried too.
    """
    power = 0.1
    gamma = gamma_frac * m * power / h**2
    p = SystemParams(
        antennas=m,
        altitude=h,
        target_distance=d,
        max_power=power,
        gain_threshold=gamma,
        array=orientation,
    )
    x = d + t * ref_radius(p) * (1 - 1e-9)
    u = gamma * ((d - x) ** 2 + h**2) / (m * power)
    assert u <= 1.0
    gen = np.random.default_rng(seed)
    e_c = ref_steering(p, x, 0.0) / math.sqrt(m)
    e_r = ref_steering(p, x, d) / math.sqrt(m)
    noise = (gen.standard_normal(m) + 1j * gen.standard_normal(m)) / math.sqrt(2 * m)
    z = e_c + closeness * noise
    z_perp = z - inner(e_r, z) * e_r
    norm = np.linalg.norm(z_perp)
    if norm > 1e-6:
        z_perp = z_perp / norm
        z_perp = z_perp - inner(e_r, z_perp) * e_r  # Gram-Schmidt twice
        z_perp = z_perp / np.linalg.norm(z_perp)
    else:  # z along e_r (e.g. M = 1): the candidate is a multiple of e_r
        z_perp = np.zeros(m)
    tau = u + (1 - u) * power_frac
    q_min = u / tau if tau > 0 else 1.0
    q = q_min + (1 - q_min) * share_frac
    if norm <= 1e-6:
        q = 1.0
    phi = np.angle(inner(e_r, e_c)) + phase
    w = math.sqrt(power * tau) * (math.sqrt(q) * np.exp(1j * phi) * e_r + math.sqrt(1 - q) * z_perp)
    # The candidate is feasible.
    assert np.sum(np.abs(w) ** 2) <= power * (1 + 1e-12)
    hr = model.sensing_channel(p, x)
    assert abs(inner(hr, w)) ** 2 >= gamma * (1 - 1e-9)
    snr_w = abs(inner(model.user_channel(p, x), w)) ** 2 / p.noise_power
    assert snr_w <= model.sensing_snr(p, x) * (1 + 1e-9)


# ------------------------------------------------------------------ package API
def test_model_functions_are_exported():
    for name in model.__all__:
        assert getattr(ipsac, name) is getattr(model, name)
