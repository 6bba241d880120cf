"""(SDR2.1) solved numerically against the closed form of Proposition 1.

The SDR is an independent route to the optimum of (P2): a generic conic solver on
the lifted problem. Agreement with ``ipsac.letter.model.sensing_snr`` on many random
geometries (and on the special points: branch boundary, rho ~ 1, rho ~ 0, ends of
the feasible interval) certifies the closed form.

Observed accuracy with Clarabel (tolerances 1e-8, scaled problem): relative SNR
errors ~1e-8, power and sensing constraints met to ~1e-8 relative; asserted
below with margin at 1e-5 (SNR) and 1e-6 (constraints).
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from ipsac import InfeasibleError, ParameterError, SystemParams
from ipsac.letter import model, sdr
from ipsac.letter.sdr import reduce_rank, sdr_precoder

SNR_RTOL = 1e-5  # SDR optimum vs closed form
CON_RTOL = 1e-6  # constraints of the recovered precoder


# ------------------------------------------------------------------ references
def ref_sine(p, x, point):
    x = np.asarray(x, dtype=float)
    dist = np.sqrt((x - point) ** 2 + p.altitude**2)
    return p.altitude / dist if p.array == "vertical" else (point - x) / dist


def ref_unit_steering(p, x, point):
    s = ref_sine(p, x, point)
    return np.exp(-1j * np.pi * np.multiply.outer(s, np.arange(p.antennas))) / math.sqrt(p.antennas)


def ref_rho(p, x):
    return np.abs(
        np.sum(
            np.conj(ref_unit_steering(p, x, 0.0)) * ref_unit_steering(p, x, p.target_distance),
            axis=-1,
        )
    )


def ref_power_fraction(p, x):
    return (
        p.gain_threshold
        * ((p.target_distance - np.asarray(x)) ** 2 + p.altitude**2)
        / (p.antennas * p.max_power)
    )


def ref_radius(p):
    return math.sqrt(p.antennas * p.max_power / p.gain_threshold - p.altitude**2)


def inner(a, b):
    return np.sum(np.conj(a) * b, axis=-1)


def check_result(p, x, res, snr_rtol=SNR_RTOL, con_rtol=CON_RTOL):
    """SDR optimum = closed form; the recovered precoder is feasible and attains it."""
    x = np.asarray(x, dtype=float)
    closed = model.sensing_snr(p, x)
    assert_allclose(res.snr, closed, rtol=snr_rtol)
    w = res.precoder
    assert w.shape == x.shape + (p.antennas,)
    power = np.sum(np.abs(w) ** 2, axis=-1)
    assert np.all(power <= p.max_power * (1 + con_rtol))
    gain = np.abs(inner(model.sensing_channel(p, x), w)) ** 2
    assert np.all(gain >= p.gain_threshold * (1 - con_rtol))
    snr_w = np.abs(inner(model.user_channel(p, x), w)) ** 2 / p.noise_power
    assert_allclose(snr_w, closed, rtol=snr_rtol)
    assert np.all((res.objective >= -con_rtol) & (res.objective <= 1 + con_rtol))
    ev = res.eigenvalues
    assert ev.shape == x.shape + (p.antennas,)
    assert np.all(np.diff(ev, axis=-1) <= 1e-12)  # descending
    # The power constraint is active at the optimum (Appendix A): tr(W) = P_max.
    assert_allclose(ev.sum(axis=-1), p.max_power, rtol=con_rtol)


# ------------------------------------------------------------ random geometries
def _geometries(n=50, seed=2022):
    gen = np.random.default_rng(seed)
    # M from 2 to 32; mostly small M (an M = 32 solve takes seconds).
    # fmt: off
    ms = [
        2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 16,
        2, 3, 4, 5, 6, 8, 10, 12,
        2, 4, 6, 8, 10,
        3, 5, 7, 9, 11,
        2, 4, 6, 8, 10, 12, 14, 16,
        3, 6, 9, 12,
        5, 10, 15, 20, 24, 32,
    ]
    # fmt: on
    out = []
    for i in range(n):
        m = ms[i % len(ms)]
        h = float(gen.uniform(20.0, 200.0))
        d = float(gen.uniform(0.0, 600.0))
        power = float(gen.choice([0.1, 0.05, 0.5]))
        gamma = float(gen.uniform(0.02, 0.9)) * m * power / h**2
        orientation = "horizontal" if i % 6 == 5 else "vertical"
        p = SystemParams(
            antennas=m,
            altitude=h,
            target_distance=d,
            max_power=power,
            gain_threshold=gamma,
            array=orientation,
        )
        npos = 1 if m >= 24 else 2
        x = d + ref_radius(p) * gen.uniform(-0.98, 0.98, size=npos)
        out.append(pytest.param(p, x, id=f"g{i}-M{m}-{orientation[0]}"))
    return out


@pytest.mark.parametrize(("p", "x"), _geometries())
def test_sdr_matches_closed_form_random_geometry(p, x):
    res = sdr_precoder(p, x)
    assert res.solver == "CLARABEL"
    assert res.status == ("optimal",) * x.size
    check_result(p, x, res)


# ------------------------------------------------------------- special points
def _branch_boundaries(p):
    r = ref_radius(p)
    d = p.target_distance

    def gap(x):
        return ref_rho(p, x) ** 2 - ref_power_fraction(p, x)

    grid = np.linspace(d - 0.999 * r, d + 0.999 * r, 2001)
    values = gap(grid)
    return [
        brentq(gap, grid[i], grid[i + 1], xtol=1e-12, rtol=1e-15)
        for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]
    ]


@pytest.mark.parametrize("m", [4, 10])
def test_sdr_at_mrt_constrained_boundary(m):
    """rho^2 = u_s, found by root-finding here: both cases of Proposition 1 meet."""
    p = SystemParams(antennas=m, gain_threshold=1e-5 * m / 10)
    roots = _branch_boundaries(p)
    assert len(roots) >= 2
    x = np.concatenate([[xb - 1e-3, xb, xb + 1e-3] for xb in roots[:2]])
    res = sdr_precoder(p, x)
    check_result(p, x, res)
    # At the boundary the optimum is the MRT value.
    assert_allclose(res.objective[[1, 4]], 1.0, rtol=SNR_RTOL)


def test_sdr_rho_near_one():
    """Vertical array above D/2: the elevation angles coincide, rho = 1 (MRT also senses)."""
    p = SystemParams(gain_threshold=1e-6)
    d2 = p.target_distance / 2
    x = np.array([d2, d2 + 1e-6, d2 + 1e-2, d2 - 0.5])
    assert np.all(ref_rho(p, x) > 0.999)
    res = sdr_precoder(p, x)
    check_result(p, x, res)
    assert_allclose(res.objective, 1.0, rtol=1e-6)
    assert np.all(res.rank == 1)


def test_sdr_rho_near_zero_dirichlet_nulls():
    """Nulls of the Dirichlet kernel (M Delta / 2 integer): e_c orthogonal to e_r.

    There the optimum of (SDR2.1) is not unique (any phase between the e_c and e_r
    components is optimal), so the solver may return a rank-two W; the rank
    reduction must still deliver a feasible, optimal rank-one precoder.
    """
    p = SystemParams()
    m = p.antennas

    def delta(x):
        return ref_sine(p, x, 0.0) - ref_sine(p, x, p.target_distance)

    lo, hi = p.target_distance - ref_radius(p), p.target_distance + ref_radius(p)
    grid = np.linspace(lo + 1e-3, hi - 1e-3, 4001)
    roots = []
    for k in range(1, m):
        g = delta(grid) + 2 * k / m
        for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
            roots.append(
                brentq(lambda t, k=k: delta(t) + 2 * k / m, grid[i], grid[i + 1], xtol=1e-13)
            )
    assert len(roots) >= 4
    x = np.array(roots)
    assert np.all(ref_rho(p, x) < 1e-12)
    res = sdr_precoder(p, x)
    check_result(p, x, res)
    # With rho = 0 the optimum is (1 - u_s) of the MRT SNR.
    assert_allclose(res.objective, 1 - ref_power_fraction(p, x), rtol=SNR_RTOL)


@pytest.mark.parametrize("orientation", ["vertical", "horizontal"])
def test_sdr_at_ends_of_feasible_interval(orientation):
    """At x = D +- r the only feasible W is P_max e_r e_r^H: SNR = MRT SNR * rho^2."""
    p = SystemParams(array=orientation)
    r = ref_radius(p)
    x = np.array([p.target_distance - r, p.target_distance + r])
    res = sdr_precoder(p, x)
    assert res.status == ("optimal", "optimal")
    check_result(p, x, res)
    assert_allclose(res.objective, ref_rho(p, x) ** 2, rtol=1e-9)
    e_r = ref_unit_steering(p, x, p.target_distance)
    overlap = np.abs(inner(e_r, res.precoder)) ** 2
    assert_allclose(overlap, p.max_power, rtol=1e-9)


def test_sdr_scalar_and_array_shapes(rng):
    p = SystemParams(antennas=4)
    lo, hi = p.sensing_interval
    res0 = sdr_precoder(p, 0.5 * (lo + hi))
    assert isinstance(res0.status, str) and res0.status == "optimal"
    assert res0.precoder.shape == (4,)
    assert np.shape(res0.snr) == () and np.shape(res0.objective) == ()
    assert res0.eigenvalues.shape == (4,)
    assert res0.seconds > 0
    x = rng.uniform(lo + 1.0, hi - 1.0, size=(2, 3))
    res = sdr_precoder(p, x)
    assert res.precoder.shape == (2, 3, 4)
    assert res.snr.shape == (2, 3) and res.rank.shape == (2, 3)
    assert res.eigenvalues.shape == (2, 3, 4)
    assert isinstance(res.status, tuple) and len(res.status) == 6
    check_result(p, x, res)
    # Row-major order: element [1, 2] is the last solve; same answer solved alone.
    alone = sdr_precoder(p, x[1, 2])
    assert_allclose(alone.snr, res.snr[1, 2], rtol=1e-7)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.solver = "SCS"  # type: ignore[misc]


# ----------------------------------------------------------------------- solvers
def test_sdr_scs_selectable():
    p = SystemParams()
    x = np.array([300.0, 420.0])
    for name in ("SCS", "scs"):
        res = sdr_precoder(p, x, solver=name)
        assert res.solver == "SCS"
        assert all(s in ("optimal", "optimal_inaccurate") for s in res.status)
        check_result(p, x, res, snr_rtol=1e-3, con_rtol=1e-3)


def test_sdr_solver_names_case_insensitive():
    p = SystemParams(antennas=3)
    for name in (None, "CLARABEL", "clarabel", "Clarabel"):
        assert sdr_precoder(p, 400.0, solver=name).solver == "CLARABEL"


@pytest.mark.parametrize("bad", ["MOSEK", "", "clarabel ", 3])
def test_sdr_bad_solver_name(bad):
    with pytest.raises(ParameterError, match="solver") as info:
        sdr_precoder(SystemParams(), 400.0, solver=bad)
    assert isinstance(info.value, ValueError)


def test_sdr_infeasible_raises_before_solving(monkeypatch):
    def no_solve(*args, **kwargs):
        raise AssertionError("the SDP must not be built for an infeasible request")

    monkeypatch.setattr(sdr, "_Sdp", no_solve)
    p = SystemParams()
    r = ref_radius(p)
    with pytest.raises(InfeasibleError) as info:
        sdr_precoder(p, np.array([400.0, p.target_distance + r + 1.0]))
    msg = str(info.value)
    assert f"{p.target_distance - r:.6g}" in msg and f"{p.target_distance + r:.6g}" in msg
    with pytest.raises(InfeasibleError, match="no position"):
        sdr_precoder(SystemParams(gain_threshold=1.0), 400.0)


def test_import_does_not_load_cvxpy():
    code = textwrap.dedent("""
        import sys
        import ipsac, ipsac.letter.sdr
        assert 'cvxpy' not in sys.modules, 'import ipsac.letter.sdr loaded cvxpy'
        try:
            ipsac.letter.sdr.sdr_precoder(ipsac.SystemParams(), 5000.0)
        except ipsac.InfeasibleError:
            pass
        assert 'cvxpy' not in sys.modules, 'an infeasible request loaded cvxpy'
    """)
    subprocess.run([sys.executable, "-c", code], check=True)


# ------------------------------------------------------------------ rank reduction
def _random_hermitian(gen, m):
    a = gen.standard_normal((m, m)) + 1j * gen.standard_normal((m, m))
    return a + a.conj().T


@pytest.mark.parametrize("m", [2, 3, 5, 8, 12])
def test_reduce_rank_synthetic(rng, m):
    """Random PSD W of full rank: rank one, tr(A_i W) kept, for 3 matrices."""
    for r in sorted({2, m}):
        factor = rng.standard_normal((m, r)) + 1j * rng.standard_normal((m, r))
        w = factor @ factor.conj().T
        mats = [np.eye(m), _random_hermitian(rng, m), _random_hermitian(rng, m)]
        g = reduce_rank(factor, mats)
        assert g.shape == (m, 1)
        w1 = g @ g.conj().T
        for a in mats:
            assert_allclose(np.trace(a @ w1).real, np.trace(a @ w).real, rtol=1e-9)
        # PSD with one nonzero eigenvalue.
        ev = np.linalg.eigvalsh(w1)
        assert ev[-1] > 0 and np.all(np.abs(ev[:-1]) <= 1e-9 * ev[-1])


def test_reduce_rank_more_constraints(rng):
    """With m = 5 matrices the guarantee is rank^2 <= 5, i.e. rank <= 2."""
    m = 6
    factor = rng.standard_normal((m, m)) + 1j * rng.standard_normal((m, m))
    w = factor @ factor.conj().T
    mats = [np.eye(m)] + [_random_hermitian(rng, m) for _ in range(4)]
    g = reduce_rank(factor, mats)
    assert g.shape[1] <= 2
    w2 = g @ g.conj().T
    for a in mats:
        assert_allclose(np.trace(a @ w2).real, np.trace(a @ w).real, rtol=1e-9)


def test_reduce_rank_on_constructed_optimal_rank_two_solution():
    """At a Dirichlet null the optimum is not unique: mix two optimal rank-one W.

    With e_c orthogonal to e_r, w_phi = sqrt(P_max) (sqrt(1 - u_s) e_c +
    e^{j phi} sqrt(u_s) e_r) is optimal for every phi (Proposition 1 with rho = 0
    gives the factor 1 - u_s). W = (w_0 w_0^H + w_1 w_1^H) / 2 is optimal and has
    rank two; the reduction must return a rank-one optimal solution.
    """
    p = SystemParams()
    m = p.antennas

    def delta(x):
        return ref_sine(p, x, 0.0) - ref_sine(p, x, p.target_distance)

    # Delta falls from -0.21 at the interval's lower end to -0.88 at x = D:
    # Delta = -2 * 3 / M = -0.6 (a null) lies in between.
    x0 = brentq(
        lambda t: delta(t) + 6 / m, p.target_distance - ref_radius(p), p.target_distance, xtol=1e-13
    )
    assert model.sensing_feasible(p, x0)
    e_c = ref_unit_steering(p, x0, 0.0)
    e_r = ref_unit_steering(p, x0, p.target_distance)
    assert abs(inner(e_c, e_r)) < 1e-12
    u = ref_power_fraction(p, x0)
    w0 = math.sqrt(p.max_power) * (math.sqrt(1 - u) * e_c + math.sqrt(u) * e_r)
    w1 = math.sqrt(p.max_power) * (math.sqrt(1 - u) * e_c + 1j * math.sqrt(u) * e_r)
    w = 0.5 * (np.outer(w0, w0.conj()) + np.outer(w1, w1.conj()))
    ev = np.linalg.eigvalsh(w)
    assert ev[-2] > 1e-3 * ev[-1]  # genuinely rank two
    h_c = model.user_channel(p, x0)
    h_r = model.sensing_channel(p, x0)
    obj = np.real(h_c.conj() @ w @ h_c) / p.noise_power
    assert_allclose(obj, model.sensing_snr(p, x0), rtol=1e-9)  # W is optimal
    mats = [np.outer(e_c, e_c.conj()), np.outer(e_r, e_r.conj()), np.eye(m)]
    vals, vecs = np.linalg.eigh(w)
    keep = vals > 1e-12 * vals[-1]
    g = reduce_rank(vecs[:, keep] * np.sqrt(vals[keep]), mats)
    assert g.shape == (m, 1)
    v = g[:, 0]
    assert_allclose(abs(h_c.conj() @ v) ** 2 / p.noise_power, obj, rtol=1e-9)
    assert_allclose(abs(h_r.conj() @ v) ** 2, np.real(h_r.conj() @ w @ h_r), rtol=1e-9)
    assert abs(h_r.conj() @ v) ** 2 >= p.gain_threshold * (1 - 1e-9)
    assert_allclose(np.vdot(v, v).real, p.max_power, rtol=1e-9)


def test_reduce_rank_leaves_rank_one_alone(rng):
    v = rng.standard_normal((4, 1)) + 1j * rng.standard_normal((4, 1))
    assert_allclose(reduce_rank(v, [np.eye(4)]), v)


# ------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_sdr_matches_closed_form_many_geometries():
    """More geometries, larger arrays (several seconds per M = 32 solve)."""
    for param in _geometries(n=30, seed=7):
        p, x = param.values
        check_result(p, x, sdr_precoder(p, x))


@pytest.mark.slow
def test_sdr_large_array_special_points():
    p = SystemParams(antennas=32, gain_threshold=2e-5)
    roots = _branch_boundaries(p)
    x = np.array([roots[0], p.target_distance])
    check_result(p, x, sdr_precoder(p, x))


# ------------------------------------------- constraints met exactly at small M
EXACT_RTOL = (
    1e-9  # the returned precoder meets (P1a) and (P1b) to this, not to the solver's tolerance
)


def _small_m_positions(m, seed):
    """Random and adversarial positions for M antennas: Dirichlet nulls (rho = 0) and
    points next to them (rho ~ 1e-4..1e-3), the ends of the feasible interval and
    points just inside them, the MRT/constrained branch boundary."""
    gen = np.random.default_rng(seed)
    h = float(gen.uniform(30.0, 150.0))
    d = float(gen.uniform(100.0, 500.0))
    gamma = float(gen.uniform(0.05, 0.8)) * m * 0.1 / h**2
    p = SystemParams(antennas=m, altitude=h, target_distance=d, gain_threshold=gamma)
    r = ref_radius(p)
    lo, hi = d - r, d + r
    xs = list(d + r * gen.uniform(-0.99, 0.99, size=4))
    xs += [lo, hi, lo + 1e-4 * r, hi - 1e-4 * r]

    def delta(x):
        return ref_sine(p, x, 0.0) - ref_sine(p, x, d)

    grid = np.linspace(lo + 1e-6 * r, hi - 1e-6 * r, 4001)
    for k in range(-m + 1, m):
        if k == 0:
            continue
        g = delta(grid) + 2 * k / m
        for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0][:1]:
            x0 = brentq(lambda t, k=k: delta(t) + 2 * k / m, grid[i], grid[i + 1], xtol=1e-13)
            # rho grows linearly away from a null: offsets giving rho ~ 4e-4 and ~ 1e-3
            slope = abs(ref_rho(p, x0 + 1e-3) - ref_rho(p, x0)) / 1e-3
            xs += [x0] + [x0 + s * t / max(slope, 1e-12) for t in (4e-4, 1e-3) for s in (-1, 1)]
    xs += _branch_boundaries(p)
    x = np.clip(np.array(xs), lo, hi)
    return p, x


@pytest.mark.parametrize("m", [2, 3, 4])
@pytest.mark.parametrize("seed", [0, 1])
def test_sdr_precoder_meets_constraints_to_rounding_small_m(m, seed):
    """Checked on the constraints themselves, from the reference steering vectors."""
    p, x = _small_m_positions(m, seed)
    res = sdr_precoder(p, x)
    w = res.precoder
    e_r = ref_unit_steering(p, x, p.target_distance)
    e_c = ref_unit_steering(p, x, 0.0)
    dist_r2 = (p.target_distance - x) ** 2 + p.altitude**2
    # (P1a): |h_r^H w|^2 = (M / d_v^2) |e_r^H w|^2 >= Γ̃
    gain = p.antennas / dist_r2 * np.abs(inner(e_r, w)) ** 2
    assert np.all(gain >= p.gain_threshold * (1 - EXACT_RTOL)), np.min(gain / p.gain_threshold - 1)
    # (P1b): ||w||^2 <= P_max
    power = np.sum(np.abs(w) ** 2, axis=-1)
    assert np.all(power <= p.max_power * (1 + EXACT_RTOL)), np.max(power / p.max_power - 1)
    # ... and still optimal: the user SNR of w is Proposition 1's.
    snr_w = (
        p.gamma0
        * p.max_power
        * p.antennas
        / (x**2 + p.altitude**2)
        * np.abs(inner(e_c, w)) ** 2
        / p.max_power
    )
    assert_allclose(snr_w, model.sensing_snr(p, x), rtol=SNR_RTOL)
