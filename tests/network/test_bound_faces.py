"""The network certificate on faces (steps 9-10): moves, rewards, the DP, chains, reach.

Reference values come from independent routes: random true trajectory steps, dense
sampling of the true model inside faces, a brute force over every relaxed face path
of tiny instances, every scheme's feasible value, and the letter's certified optimum
at its own geometry.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import ipsac
from ipsac.network import Scenario, model
from ipsac.network.certificate import certify as B
from ipsac.network.dispatch import solve
from ipsac.network.schemes.optimal_certify import certify_plan, plan_certificate
from ipsac.network.validate import validate_network

from .test_bound import small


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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_certificate_brackets_the_letters_optimum_at_its_geometry():
    # issue 17: the letter's geometry (one user, one target 400 m away, start = end at the
    # target) with T = 10 s; the box is the reachable region (no exterior), and the chain
    # over all frames with each slot's reach brings the bound within 2% of the letter's
    # certified optimum (the network is the letter sampled at dt; reference: ipsac.solve)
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
