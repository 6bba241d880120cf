"""The relaxed-lattice upper bound of (J-12): each ingredient and the whole.

Reference values come from independent routes: dense sampling of the true model
(``ipsac.network.model``) inside cells and intervals, random true trajectory steps,
every scheme's feasible value, and an instance whose optimum is known in closed
form by enumeration (speed so high that every slot can be anywhere).
"""

from __future__ import annotations

import numpy as np
import pytest

from ipsac.core import beamforming
from ipsac.core.errors import ParameterError
from ipsac.network import Scenario, model
from ipsac.network.certificate import certify as B
from ipsac.network.dispatch import solve
from ipsac.network.schedule import schedule
from ipsac.network.schemes.benchmarks import straight_flight_trajectory
from ipsac.network.validate import validate_network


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
    from scipy.optimize import minimize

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
        import itertools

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


# --------------------------------------------------------------------- faces (step 9)
def _tiny(**kw) -> Scenario:
    # a low altitude makes the rates vary on the scale of the faces
    base = dict(
        users=((6.0, 3.0),),
        targets=((9.0, 5.0),),
        start=(0.0, 0.0),
        end=(4.0, 0.0),
        altitude=5.0,
        gain_threshold=0.025,
        duration=0.75,
        frame_length=0.75,
        slot=0.25,
        max_speed=10.0,
        min_rate=0.2,
    )
    base.update(kw)
    return Scenario(**base)


@pytest.mark.parametrize(
    "directions, spacing, angle", [(4, None, 0.0), (4, 3.75, 0.3), (6, None, 0.5)]
)
def test_every_true_step_is_a_relaxed_face_move(rng, directions, spacing, angle):
    sc = small(rng)
    lat = B.face_lattice(sc, spacing, directions, angle=angle)
    x0, x1, y0, y1 = lat.base.box
    q = rng.uniform(0, 1, (20000, 2)) * [x1 - x0 - 2 * sc.step, y1 - y0 - 2 * sc.step] + [
        x0 + sc.step,
        y0 + sc.step,
    ]
    q = q @ lat.base.rotation.T  # inside the box, a step away from its border
    ang = rng.uniform(0, 2 * np.pi, q.shape[0])
    r = sc.step * np.sqrt(rng.uniform(0, 1, q.shape[0]))
    r[:8000] = sc.step
    q2 = q + r[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    f1, f2 = lat.faces_of(q), lat.faces_of(q2)
    assert lat.face_of(q[0]) == f1[0]
    # each position lies in its face's closed polygon, within the radius of its centre
    z = lat.local(q) @ lat.normals.T / lat.spacing
    assert np.all((z >= lat.index[f1] - 1e-9) & (z <= lat.index[f1] + 1 + 1e-9))
    assert np.all(np.linalg.norm(q - lat.centers[f1], axis=1) <= lat.radius[f1] + 1e-9)
    nb = lat.neighbors
    if lat.hops == 1:
        assert np.all(np.any(nb[f2] == f1[:, None], axis=1))
    else:
        assert lat.hops == 2
        assert np.all(np.any(nb[nb[f2]] == f1[:, None, None], axis=(1, 2)))


def test_face_rewards_dominate_the_true_rates_inside_each_face(rng):
    sc = small(rng, duration=30.0)  # the box (cut to the reachable region) holds every sample
    lat = B.face_lattice(sc, 3.75, 4, angle=0.2)
    rw = B.face_rewards(sc, lat)
    q = np.vstack([sc.user_xy, sc.target_xy]).repeat(1500, axis=0) + rng.uniform(-40, 40, (6000, 2))
    f = lat.faces_of(q)
    rc = model.comm_rate(sc, q)  # (P, K)
    ri = model.isac_rate(sc, q)  # (P, K, J), NaN infeasible
    assert np.all(rc <= rw.comm[:, f].T + 1e-9)
    ub = np.moveaxis(rw.isac[:, :, f], -1, 0)
    feas = ~np.isnan(ri)
    assert np.all(ri[feas] <= ub[feas] + 1e-9) and np.all(np.isfinite(ub[feas]))


def _face_brute_force(sc: Scenario, lat, rw, lam, start=None, end=None, frames=1) -> float:
    """The relaxed face DP by enumerating every state sequence: faces, the outside, the endpoints as points.

    ``frames`` consecutive frames of ``N_L`` slots: every target once in each frame.
    """
    import itertools

    F, J = lat.size, sc.num_targets
    nl = sc.slots_per_frame
    n = frames * nl
    wgt = 1.0 + np.asarray(lam)
    out, pt = F, F + 1  # the outside state; an endpoint (slot 0 or n - 1)
    assert lat.hops == 1
    x0, x1, y0, y1 = lat.base.box

    def k_of(q):
        return np.floor(lat.local(q) @ lat.normals.T / lat.spacing)

    def adjacent_face(a, ka, ca, ra, b):  # the relaxed move of step 9 between regions
        return (
            np.all(np.abs(ka - lat.index[b]) <= np.ceil(sc.step / lat.spacing - 1e-12))
            and np.linalg.norm(ca - lat.centers[b]) <= sc.step + ra + lat.radius[b] + 1e-9
        )

    def allowed(a, b, q):  # q: the endpoint if a or b is it
        if a == b and a != pt:
            return True
        if pt in (a, b):
            o = b if a == pt else a
            if o == out:
                z = lat.base.to_frame(q)
                return min(z[0] - x0, x1 - z[0], z[1] - y0, y1 - z[1]) <= sc.step
            return o != pt and adjacent_face(pt, k_of(q), q, 0.0, o)
        if out in (a, b):
            return bool(lat.band[a if b == out else b])
        return adjacent_face(a, lat.index[a], lat.centers[a], lat.radius[a], b)

    point_rates = {}

    def reward(f, j, q):  # j = -1: serve only
        if f == pt:
            key = tuple(q)
            if key not in point_rates:
                point_rates[key] = (
                    model.comm_rate(sc, q[None])[0],
                    model.isac_rate(sc, q[None])[0],
                )
            rc, ri = point_rates[key]  # (K,), (K, J) with NaN: infeasible
            if j < 0:
                return (wgt * rc).max()
            return -np.inf if np.isnan(ri[0, j]) else max(0.0, (wgt * ri[:, j]).max())
        if j < 0:
            return (wgt * (rw.comm_out if f == out else rw.comm[:, f])).max()
        r = rw.isac_out[:, j] if f == out else rw.isac[:, j, f]
        return -np.inf if not np.isfinite(r[0]) else max(0.0, (wgt * r).max())

    middle = list(range(F + 1))
    slots = (
        [[pt] if start is not None else middle]
        + [middle] * (n - 2)
        + [[pt] if end is not None else middle]
    )
    best = -np.inf
    for path in itertools.product(*slots):
        qs = [start if t == 0 else end for t in range(n)]
        if not all(
            allowed(a, b, qs[t] if a == pt else qs[t + 1])
            for t, (a, b) in enumerate(zip(path, path[1:]))
        ):
            continue
        one = list(itertools.permutations(list(range(J)) + [-1] * (nl - J)))
        for acts in itertools.product(one, repeat=frames):
            acts = sum(acts, ())
            best = max(best, sum(reward(f, j, qs[t]) for t, (f, j) in enumerate(zip(path, acts))))
    return best / n - sc.min_rate * float(np.sum(lam))


def test_face_bound_equals_a_brute_force_over_relaxed_paths():
    sc = _tiny()
    lat = B.face_lattice(sc, 5.0, 4, margin=1.0, reach=False)
    assert lat.hops == 1 and 10 <= lat.size <= 30 and not lat.band.all()
    rw = B.face_rewards(sc, lat)
    lam = np.array([0.3])
    for a, b in ((None, None), (sc.start_xy, None), (None, sc.end_xy), (sc.start_xy, sc.end_xy)):
        ref = _face_brute_force(sc, lat, rw, lam, a, b)
        assert B.face_bound(sc, lat, lam, start=a, end=b, rewards=rw, reach=False) == pytest.approx(
            ref, abs=1e-5
        )


def test_chained_face_bound_equals_a_brute_force_over_two_frames():
    # step 10: two frames of three slots, one relaxed move between them, each target
    # once in each frame; coarse faces keep the enumeration small. The DP rounds each
    # slot's float32 values up by at most 2^-22 relative: six slots allow 6 * 2^-22.
    sc = _tiny(duration=1.5)
    lam = np.array([0.3])
    for spacing, ends in (
        (12.0, ((sc.start_xy, None), (None, sc.end_xy))),
        (10.0, ((sc.start_xy, sc.end_xy),)),
    ):
        lat = B.face_lattice(sc, spacing, 4, margin=1.0, reach=False)
        assert lat.hops == 1 and 4 <= lat.size <= 10
        rw = B.face_rewards(sc, lat)
        for a, b in ends:
            ref = _face_brute_force(sc, lat, rw, lam, a, b, frames=2)
            v = B.face_bound(sc, lat, lam, start=a, end=b, rewards=rw, frames=2, reach=False)
            assert ref - 1e-12 <= v <= ref + 6 * 2.0**-22 * (ref + sc.min_rate * lam.sum()), (
                spacing,
                a,
                b,
            )
        # and coupling only restricts: at most the two frames bounded apart (up to the rounding)
        apart = (
            B.face_bound(sc, lat, lam, start=sc.start_xy, rewards=rw)
            + B.face_bound(sc, lat, lam, end=sc.end_xy, rewards=rw)
        ) / 2
        chained = B.face_bound(sc, lat, lam, start=sc.start_xy, end=sc.end_xy, rewards=rw, frames=2)
        assert chained <= apart + 6 * 2.0**-22 * (apart + sc.min_rate * lam.sum())


def test_chain_is_at_most_its_frames_bounded_apart_and_above_every_scheme(rng):
    # coupling only restricts: at the same multipliers the chain of three frames is at
    # most the three frames bounded apart (up to the float32 rounding, at most 2^-22
    # relative per slot); and through certify (L = 3: one chain; L = 8: chained
    # head and tail around free frames) it stays above the schemes' rates
    sc = small(rng)
    lat = B.face_lattice(sc, None, 4, angle=0.4)
    rw = B.face_rewards(sc, lat)
    lam = rng.uniform(0, 0.3, (3, 2))
    chained = B.face_bound(sc, lat, lam, start=sc.start_xy, end=sc.end_xy, rewards=rw, frames=3)
    apart = (
        B.face_bound(sc, lat, lam[0], start=sc.start_xy, rewards=rw)
        + B.face_bound(sc, lat, lam[1], rewards=rw)
        + B.face_bound(sc, lat, lam[2], end=sc.end_xy, rewards=rw)
    ) / 3
    slack = sc.num_slots * 2.0**-22 * (apart + sc.min_rate * lam.sum())
    assert chained <= apart + slack
    for s_ in (sc, small(rng, duration=16.0)):
        nb = B.certify(s_, iterations=6, rotations=1)
        assert np.isfinite(nb.chain_value) and nb.value == min(nb.chain_value, nb.frames_value)
        rate = solve(s_, "fly-hover-fly").average_rate
        assert rate <= nb.value
    off = B.certify(s_, iterations=6, rotations=1, chain_frames=0)
    assert (
        off.value == off.frames_value
        and np.isinf(off.chain_value)
        and off.to_dict()["chain_value"] is None
    )


# --------------------------------------------------------------------- the reachable region
def test_reachable_box_is_the_ellipse_of_the_flight_time(rng):
    # every position lies in |q - q_I| + |q - q_F| <= (N - 1) V_max dt: the box of
    # that ellipse, from its parametric boundary, in a turned frame
    for _ in range(4):
        sc = small(rng, duration=float(rng.choice([2.0, 6.0])), max_speed=float(rng.uniform(5, 40)))
        angle = float(rng.uniform(0, np.pi))
        lo, hi = B.reachable_box(sc, angle)
        qi, qf = sc.start_xy, sc.end_xy
        a = 0.5 * (sc.num_slots - 1) * sc.step
        f = 0.5 * np.linalg.norm(qf - qi)
        b = np.sqrt(a * a - f * f)
        u = (qf - qi) / (2 * f)
        t = np.linspace(0, 2 * np.pi, 200001)
        pts = 0.5 * (qi + qf) + np.outer(a * np.cos(t), u) + np.outer(b * np.sin(t), [-u[1], u[0]])
        assert np.allclose(
            np.abs(np.linalg.norm(pts - qi, axis=1) + np.linalg.norm(pts - qf, axis=1)), 2 * a
        )
        c, s = np.cos(angle), np.sin(angle)
        loc = pts @ np.array([[c, -s], [s, c]])
        assert np.allclose(loc.min(axis=0), lo, atol=1e-6 * a) and np.allclose(
            loc.max(axis=0), hi, atol=1e-6 * a
        )


def test_closed_box_and_reachable_faces_only_tighten_and_still_bound(rng):
    # short flights: the box is the reachable region (no exterior), and each slot keeps
    # only the faces it can reach; the bound is at most the one without either and at
    # least every scheme's validated rate
    for _ in range(2):
        sc = small(rng, duration=4.0, min_rate=0.0)
        lat = B.face_lattice(sc)
        assert lat.base.closed and not B.face_lattice(sc, reach=False).base.closed
        lam = np.zeros((sc.num_frames, sc.num_users))
        tight = B.face_bound(sc, lat, lam, start=sc.start_xy, end=sc.end_xy, frames=sc.num_frames)
        loose = B.face_bound(
            sc,
            B.face_lattice(sc, reach=False),
            lam,
            start=sc.start_xy,
            end=sc.end_xy,
            frames=sc.num_frames,
            reach=False,
        )
        assert tight <= loose + 1e-9
        for name in ("straight-flight", "fly-hover-fly", "optimal"):
            try:
                sol = solve(
                    sc,
                    name,
                    **({"certify": False, "polish_iterations": 10} if name == "optimal" else {}),
                )
            except Exception:
                continue
            assert validate_network(sol).ok
            assert sol.average_rate <= tight + 1e-9, name


def test_reachable_faces_bite_when_the_flight_is_short():
    # start = end 200 m from the only user, 1 s at 20 m/s: no trajectory comes within
    # 190 m of the user; without the per-slot limits a relaxed path could fly there
    sc = Scenario(
        users=((0.0, 0.0),),
        targets=((200.0, 10.0),),
        start=(200.0, 0.0),
        end=(200.0, 0.0),
        gain_threshold=2e-4,
        duration=2.0,
        frame_length=1.0,
        slot=0.1,
        max_speed=20.0,
        min_rate=0.0,
    )
    lat = B.face_lattice(sc, margin=250.0, reach=False)
    lam = np.zeros((2, 1))
    free = B.face_bound(sc, lat, lam, start=sc.start_xy, end=sc.end_xy, frames=2, reach=False)
    held = B.face_bound(sc, lat, lam, start=sc.start_xy, end=sc.end_xy, frames=2)
    # closed form: slot t is at least d_t = 200 - V_max dt min(t, N - 1 - t) from the
    # user (R^I <= R^C), so no trajectory beats the mean of R^C at d_t; the faces' own
    # slack (a face's nearest point) is at most a few moves
    t = np.arange(sc.num_slots)
    d = 200.0 - sc.step * np.minimum(t, sc.num_slots - 1 - t)

    def mean_rate(dist):
        return float(
            np.mean(model.comm_rate(sc, np.c_[np.maximum(dist, 0.0), np.zeros_like(dist)])[:, 0])
        )

    assert held < free and held <= mean_rate(d - 3 * sc.step)
    for name in ("straight-flight", "fly-hover-fly"):  # and it still bounds
        sol = solve(sc, name)
        assert validate_network(sol).ok and sol.average_rate <= held + 1e-9


def test_certificate_brackets_the_letters_optimum_at_its_geometry():
    # issue 17: the letter's geometry (one user, one target 400 m away, start = end at the
    # target) with T = 10 s; the box is the reachable region (no exterior), and the chain
    # over all frames with each slot's reach brings the bound within 2% of the letter's
    # certified optimum (the network is the letter sampled at dt; reference: ipsac.solve)
    import ipsac
    from ipsac.network.schemes.optimal_certify import certify_plan, plan_certificate

    p = ipsac.SystemParams(duration=10.0, frame_length=5.0, sensing_time=0.1, array="horizontal")
    ref = ipsac.solve(p, "optimal").average_rate
    d = p.target_distance
    sc = Scenario(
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
        slot=0.1,
        max_speed=p.max_speed,
        start=(d, 0.0),
        end=(d, 0.0),
    )
    plan = plan_certificate(sc, None, 1.3e9, 1e11)
    nb, notes = certify_plan(sc, plan, chain_frames=3)
    assert plan.margin == np.inf and not nb.uses_outside and notes == []
    assert ref <= nb.value <= 1.02 * ref
