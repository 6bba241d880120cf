"""The relaxed-lattice upper bound of (J-12): each ingredient and the whole.

Reference values come from independent routes: dense sampling of the true model
(``ipsac.network.model``) inside cells and intervals, random true trajectory steps,
every scheme's feasible value, and an instance whose optimum is known in closed
form by enumeration (speed so high that every slot can be anywhere).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize

from ipsac.core import beamforming
from ipsac.core.errors import ParameterError
from ipsac.network import Scenario, model
from ipsac.network.certificate import certify as B
from ipsac.network.dispatch import solve
from ipsac.network.schedule import schedule
from ipsac.network.schemes.benchmarks import straight_flight_trajectory


def small(rng: np.random.Generator, **kw) -> Scenario:
    """A random small scenario: 2 users, 2 targets in an 80 m square, 3 frames of 8 slots."""
    pts = rng.uniform(0, 80, size=(6, 2))
    base = dict(
        users=tuple(map(tuple, pts[:2])),
        targets=tuple(map(tuple, pts[2:4])),
        start=tuple(pts[4]),
        end=tuple(pts[5]),
        gain_threshold=2e-4,
        duration=6.0,
        frame_length=2.0,
        slot=0.25,
        min_rate=0.5,
    )
    base.update(kw)
    return Scenario(**base)


# --------------------------------------------------------------------- ingredients
def test_dirichlet_max_bounds_the_kernel_on_random_intervals(rng):
    for m in (2, 3, 4, 8):
        c = rng.uniform(-2, 2, 400)
        r = rng.uniform(0, 0.6, 400) * rng.integers(0, 2, 400)  # half of them points
        ub = B.dirichlet_max(c, r, m)
        t = c[:, None] + r[:, None] * np.linspace(-1, 1, 2001)
        true = np.abs(np.sinc(0.5 * m * t) / np.sinc(0.5 * t)).max(axis=1)
        assert np.all(ub >= true - 1e-9)  # sinc ratio is 0/0-conditioned near even t
        assert np.all(ub <= 1.0)
    assert np.all(B.dirichlet_max(c, r, 1) == 1.0)


def test_main_lobe_decreasing_and_envelope(rng):
    # the two facts dirichlet_max rests on, checked densely
    for m in (2, 3, 4, 8, 16):
        t = np.linspace(0, 2.0 / m, 5001)
        d = np.abs(np.sinc(0.5 * m * t) / np.sinc(0.5 * t))
        assert np.all(np.diff(d) <= 1e-12)
        t = np.linspace(1e-6, 1, 5001)
        d = np.abs(np.sinc(0.5 * m * t) / np.sinc(0.5 * t))
        assert np.all(d <= 1.0 / (m * np.sin(0.5 * np.pi * t)) + 1e-12)


def test_gain_factor_is_monotone_as_the_bound_uses():
    rho = np.linspace(0, 1, 301)
    u = np.linspace(0, 1, 301)
    G = beamforming.gain_factor(rho[:, None], u[None, :])
    assert np.all(np.diff(G, axis=0) >= -1e-12)  # nondecreasing in rho
    assert np.all(np.diff(G, axis=1) <= 1e-12)  # nonincreasing in u


@pytest.mark.parametrize("angle", [0.0, 0.4])
def test_cell_rewards_dominate_the_true_rates_inside_each_cell(rng, angle):
    sc = Scenario()
    lat = B.cell_lattice(sc, 7.5, angle=angle)
    rw = B.cell_rewards(sc, lat)
    # cells near users and targets, where the rates vary most
    idx = np.stack([rng.integers(0, lat.shape[0], 300), rng.integers(0, lat.shape[1], 300)], axis=1)
    near = lat.cell_of(np.vstack([sc.user_xy, sc.target_xy]) + rng.uniform(-60, 60, (8, 2)))
    idx = np.vstack([idx, near])
    offs = rng.uniform(0, 1, (200, 2))
    offs = np.vstack([offs, [[0, 0], [1, 1], [0, 1], [1, 0]]])
    for i, j in idx:
        qf = np.asarray(lat.origin) + lat.spacing * (np.array([i, j]) + offs)  # lattice frame
        q = qf @ lat.rotation.T  # scene
        assert np.all(lat.cell_of(q[:-4]) == [i, j])
        rc = model.comm_rate(sc, q)  # (P, K)
        ri = model.isac_rate(sc, q)  # (P, K, J), NaN infeasible
        assert np.all(rc <= rw.comm[:, i, j] + 1e-9)
        feas = ~np.isnan(ri)
        ub = np.broadcast_to(rw.isac[:, :, i, j], ri.shape)
        assert np.all(ri[feas] <= ub[feas] + 1e-9)
        assert np.all(np.isfinite(ub[feas]))  # feasible somewhere => allowed


def test_relaxed_moves_contain_every_true_step(rng):
    for step, h in ((7.5, 7.5), (7.5, 3.75), (7.5, 2.5), (5.0, 3.0)):
        moves = {tuple(m) for m in B.relaxed_moves(step, h)}
        q = rng.uniform(-50, 50, (20000, 2))
        ang = rng.uniform(0, 2 * np.pi, 20000)
        r = step * np.sqrt(rng.uniform(0, 1, 20000))
        r[:5000] = step  # full-speed steps
        q2 = q + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        d = np.floor(q2 / h).astype(int) - np.floor(q / h).astype(int)
        assert {tuple(x) for x in d} <= moves


def test_bad_options_raise():
    sc = Scenario()
    with pytest.raises(ParameterError, match="spacing"):
        B.cell_lattice(sc, -1.0)
    with pytest.raises(ParameterError, match="multipliers"):
        B.lagrangian_bound(sc, B.cell_lattice(sc, 7.5), [-1.0, 0, 0, 0])
    with pytest.raises(ParameterError, match="iterations"):
        B.certify(sc, iterations=0)


# --------------------------------------------------------------------- the bound
@pytest.mark.slow
def test_bound_dominates_every_scheme_on_random_scenarios(rng):
    for i in range(3):
        sc = small(rng)
        nb = B.certify(sc, iterations=8, method="cells")
        faces = B.certify(sc, iterations=8, rotations=2 if i == 0 else 1)  # default: faces (step 9)
        assert faces.method == "faces" and faces.to_dict()["method"] == "faces"
        values = {}
        for name in ("straight-flight", "fly-hover-fly"):
            try:
                values[name] = solve(sc, name).average_rate
            except Exception:
                pass
        values["optimal"] = solve(sc, "optimal", certify=False, polish_iterations=10).average_rate
        assert values, "no scheme solved the scenario"
        for name, v in values.items():
            assert v <= nb.value + 1e-9, (name, v, nb.value)
            assert v <= faces.value + 1e-9, (name, v, faces.value)
        # any multipliers give a bound, in particular zero
        lat = B.cell_lattice(sc, sc.step)
        assert max(values.values()) <= B.lagrangian_bound(sc, lat, np.zeros(2)) + 1e-9


def test_bound_on_the_defaults_dominates_the_straight_flight():
    sc = Scenario(duration=40.0)
    nb = B.certify(sc, sc.step, iterations=6, method="cells")
    sf = schedule(sc, straight_flight_trajectory(sc)).average_rate
    assert sf <= nb.value
    assert len(nb.parts) == 2 and {p.kind for p in nb.parts} == {"first", "last"}
    assert not nb.uses_outside
    assert nb.to_dict()["upper_bound"] == nb.value


def _enumerated_optimum(sc: Scenario) -> float:
    """(J-12) when the speed lets every slot be anywhere and R_th = 0, by enumeration.

    Then slots decouple except through the endpoints and "each target once per
    frame": a free slot earns ``c* = max_q max_k R^C_k`` (hover over a user), a free
    sensing slot ``s*_j = max_q max_k R^I_kj`` (found on a dense grid, refined), the
    first and last slots are at q_I and q_F. Enumerate which target (or none) the
    fixed slots sense.
    """
    J, nl, L = sc.num_targets, sc.slots_per_frame, sc.num_frames
    c_star = model.comm_rate(sc, sc.user_xy[:1])[0, 0]  # right above a user
    g = np.linspace(-60, 180, 481)
    grid = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    ri = np.nan_to_num(model.isac_rate(sc, grid), nan=-1.0)  # (P, K, J)
    s_star = np.empty(J)
    for j in range(J):
        best = -1.0

        def f(x, j=j):
            return -np.nan_to_num(model.isac_rate(sc, x)[:, j].max(), nan=-1.0)

        for p in grid[np.argsort(ri[:, :, j].max(axis=1))[-5:]]:
            res = minimize(f, p, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-12})
            best = max(best, -res.fun, ri[:, :, j].max())
        s_star[j] = best

    def fixed(q):  # value of a slot at q: comm, or sensing j (NaN if infeasible)
        return model.comm_rate(sc, q).max(), np.nan_to_num(
            model.isac_rate(sc, q).max(axis=0), nan=-np.inf
        )

    def frame(fixed_slots):
        # fixed_slots: list of (comm, sens) for slots at fixed positions; the others free
        best = -np.inf
        for choice in itertools.product(range(-1, J), repeat=len(fixed_slots)):
            used = [j for j in choice if j >= 0]
            if len(set(used)) != len(used):
                continue
            v = sum(c if j < 0 else s[j] for (c, s), j in zip(fixed_slots, choice))
            rest = [j for j in range(J) if j not in used]
            free = nl - len(fixed_slots)
            if free < len(rest):
                continue
            v += s_star[rest].sum() + (free - len(rest)) * c_star
            best = max(best, v)
        return best

    first, last = fixed(sc.start_xy[None]), fixed(sc.end_xy[None])
    first = (first[0], first[1][0])
    last = (last[0], last[1][0])
    if L == 1:
        total = frame([first, last])
    else:
        total = frame([first]) + frame([last]) + (L - 2) * frame([])
    return total / (L * nl)


@pytest.mark.slow
def test_bound_converges_to_the_enumerated_optimum():
    # V_max dt = 300 m: a step reaches any point of the box, so (J-12) is the
    # enumeration above; the relaxed DP then differs from it only by the cells'
    # reward slack, which vanishes as the cells shrink.
    sc = Scenario(
        users=((0.0, 0.0), (100.0, 40.0)),
        targets=((60.0, 100.0),),
        start=(0.0, 100.0),
        end=(100.0, 100.0),
        gain_threshold=2e-4,
        duration=3.0,
        frame_length=1.0,
        slot=0.25,
        max_speed=1200.0,
        min_rate=0.0,
    )
    opt = _enumerated_optimum(sc)
    values = []
    for h in (20.0, 10.0, 5.0):
        lat = B.cell_lattice(sc, h, margin=90.0)
        rw = B.cell_rewards(sc, lat)
        parts = [
            B.lagrangian_bound(sc, lat, np.zeros(2), start=sc.start_xy, rewards=rw),
            B.lagrangian_bound(sc, lat, np.zeros(2), rewards=rw),
            B.lagrangian_bound(sc, lat, np.zeros(2), end=sc.end_xy, rewards=rw),
        ]
        values.append((parts[0] + parts[1] + parts[2]) / 3)
    assert all(v >= opt - 1e-9 for v in values)
    assert values[-1] - opt < 0.5 * (values[0] - opt) + 1e-6  # first order in h
    assert values[-1] - opt < 0.02 * opt
    # faces (step 9) with lines 50 m apart: six hops per slot
    lat = B.face_lattice(sc, 50.0, 4, margin=90.0)
    rw = B.face_rewards(sc, lat)
    v = (
        sum(
            B.face_bound(sc, lat, np.zeros(2), start=a, end=b, rewards=rw)
            for a, b in ((sc.start_xy, None), (None, None), (None, sc.end_xy))
        )
        / 3
    )
    assert lat.hops == 6 and opt - 1e-9 <= v < opt + 0.1 * opt


# --------------------------------------------------------------------- triangles
def test_triangle_index_splits_each_cell_by_its_diagonals(rng):
    sc = Scenario()
    lat = B.cell_lattice(sc, 3.75, angle=0.3)
    q = rng.uniform(150, 650, (5000, 2))
    t = B.triangle_index(lat, q)
    assert np.all(t[:, :2] == lat.cell_of(q))
    s = (lat.to_frame(q) - np.asarray(lat.origin)) / lat.spacing - t[
        :, :2
    ]  # position in the cell, [0, 1)^2
    assert np.all(t[:, 2] == (s[:, 0] + s[:, 1] >= 1))  # above the anti-diagonal
    assert np.all(t[:, 3] == (s[:, 0] >= s[:, 1]))  # below the diagonal


def test_triangle_moves_contain_every_true_step(rng):
    for step, h, angle in ((7.5, 3.75, 0.0), (7.5, 2.5, 0.7), (7.5, 7.5, 0.0)):
        lat = B.CellLattice(
            spacing=h,
            origin=(-100.0, -100.0),
            shape=(100, 100),
            moves=B.relaxed_moves(step, h),
            band=1,
            angle=angle,
        )
        tm = {k: {tuple(m) for m in v} for k, v in B.triangle_moves(step, h).items()}
        q = rng.uniform(-50, 50, (20000, 2))
        ang = rng.uniform(0, 2 * np.pi, 20000)
        r = step * np.sqrt(rng.uniform(0, 1, 20000))
        r[:8000] = step
        q2 = q + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        t1, t2 = B.triangle_index(lat, q), B.triangle_index(lat, q2)
        for a, b in zip(t1, t2):
            assert (b[0] - a[0], b[1] - a[1]) in tm[(a[2], a[3], b[2], b[3])]


@pytest.mark.slow
def test_triangle_bound_lies_between_the_cell_bound_and_every_scheme(rng):
    sc = small(rng)
    while True:
        try:
            best = solve(sc, "optimal", certify=False, polish_iterations=5).average_rate
            break
        except Exception:
            sc = small(rng)
    nb = B.certify(sc, iterations=6, method="cells")
    tri = B.certify(sc, iterations=6, triangles=True)
    assert best <= tri.value + 1e-9
    assert tri.value <= nb.value + 1e-9
    for p, q in zip(tri.parts, nb.parts):  # the same multipliers: the refinement can only lower
        assert p.value <= q.value + 1e-9
