"""Penalty-SCA's direct Clarabel route against its cvxpy formulation (the reference).

On seeded random small instances (K, J in 1..3, two frames, targets at the edge of
the sensing range so that (J-27) removes some slots, with and without QoS and
penalty, the QoS binding on some), both blocks of Algorithm 1 are solved by both routes:

- the association QP: the same optimum (objective to 1e-7 relative, the objective
  recomputed here from its definition), and the direct solution meets every
  constraint of the relaxed scheduling polytope (J-7, J-24, J-25, J-27, J-12c);
- the trajectory step: the same minorant at the current point and the same optimum
  (to 1e-7 relative), and the direct step's trajectory meets (J-12e), (J-12f);
- the whole scheme on a small scenario: both routes return validated solutions, and
  the direct route gives bitwise the same result twice.
"""

from __future__ import annotations

import numpy as np
import pytest

from ipsac import InfeasibleError
from ipsac.network import Scenario
from ipsac.network.schemes import penalty_sca as ps
from ipsac.network.schemes import penalty_sca_cvxpy as ps_cvx
from ipsac.network.schemes import penalty_sca_qp as ps_qp
from ipsac.network.schemes import penalty_sca_trajectory as ps_traj
from ipsac.network.validate import validate_network

SEEDS = range(6)


def random_instance(seed: int):
    """A scenario (two frames of 8 slots, 0.5 s) and a trajectory q (N, 2) [m] meeting it."""
    rng = np.random.default_rng(1000 + seed)
    k, j = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    centre = np.array([400.0, 300.0])
    steps = rng.normal(size=(7, 2))
    steps *= (rng.uniform(0.5, 0.95, 7) * 15.0 / np.linalg.norm(steps, axis=1))[:, None]
    out = centre + np.vstack([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    q = np.vstack([out, out[::-1]])  # the second frame flies the first one back
    # each target 140-155 m from one slot of the first frame (and its mirror in the
    # second): sensible there, out of the 158 m range at some other slots
    slot = rng.integers(0, 8, j)
    angle = rng.uniform(0, 2 * np.pi, j)
    radius = rng.uniform(140.0, 155.0, j)
    targets = out[slot] + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    users = rng.uniform(200.0, 600.0, (k, 2))
    sc = Scenario(
        users=users.tolist(),
        targets=targets.tolist(),
        duration=8.0,
        frame_length=4.0,
        slot=0.5,
        start=tuple(q[0]),
        end=tuple(q[-1]),
        min_rate=(0.0, 2.0)[seed % 2],  # 2 bit/s/Hz: two slots a frame, binding for K >= 2
    )
    return sc, q, rng


def objective(qp, rc, rd, abar, ebar, inv_eta, r_ref, alpha, e) -> float:
    """``lin . x - ||w o x||^2`` of step b at ``(alpha, e)``, from its definition."""
    k, j, n = e.shape
    tie = qp.tie * r_ref / n
    scale = 1.0 / (r_ref / n + inv_eta)
    ef, ebf = e.reshape(k * j, n), ebar.reshape(k * j, n)
    lin = scale * (rc / n + inv_eta * abar + tie[:k]) * alpha
    lin_e = scale * (rd.reshape(k * j, n) / n + inv_eta * ebf + tie[k:]) * ef
    quad = 0.5 * scale * inv_eta * (((1 - abar) ** 2 + 1) * alpha**2)
    quad_e = 0.5 * scale * inv_eta * (((1 - ebf) ** 2 + 1) * ef**2)
    return float(lin.sum() + lin_e.sum() - quad.sum() - quad_e.sum())


def check_polytope(sc, rc, rd, feas, alpha, e, frames, r_ref, tol=1e-7):
    k, j, n = e.shape
    nl = n // frames
    assert np.all(alpha >= -tol) and np.all(e >= -tol)
    assert np.all(alpha.sum(axis=0) <= 1 + tol)  # (J-7)
    assert np.all(alpha >= e.sum(axis=1) - tol)  # (J-24), tightened
    sensed = e.sum(axis=0)
    np.testing.assert_allclose(sensed.reshape(j, frames, nl).sum(axis=2), 1.0, atol=tol)  # (J-25)
    assert np.all(sensed[~feas] == 0)  # (J-27), exactly
    if sc.min_rate > 0:  # (J-12c) with Lemma 2's rates
        rate = (alpha * rc + np.sum(e * rd, axis=1)).reshape(k, frames, nl).sum(axis=2)
        assert np.all(rate / r_ref >= nl * sc.min_rate / r_ref - tol)


def association_case(seed: int):
    sc, q, rng = random_instance(seed)
    rc, rd, feas = ps_qp._slot_rates(sc, q)
    k, j, n = sc.num_users, sc.num_targets, sc.num_slots
    inv_eta = float(rng.choice([0.0, 1e-3, 0.1, 10.0]))
    abar, ebar = rng.uniform(0, 1, (k, n)), rng.uniform(0, 1, (k, j, n))
    return sc, q, (rc, rd, feas, abar, ebar, inv_eta, float(rc.max()))


@pytest.mark.parametrize("seed", SEEDS)
def test_association_qp_matches_cvxpy(seed):
    sc, _, args = association_case(seed)
    direct = ps_qp.AssociationQP(sc, sc.num_frames)
    reference = ps_cvx.CvxpyAssociationQP(sc, sc.num_frames, "CLARABEL")
    try:
        ref = reference.solve(*args)
    except InfeasibleError:
        with pytest.raises(InfeasibleError):
            direct.solve(*args)
        return
    got = direct.solve(*args)
    rc, rd, feas, abar, ebar, inv_eta, r_ref = args
    f_ref = objective(direct, rc, rd, abar, ebar, inv_eta, r_ref, ref[0], ref[1])
    f_got = objective(direct, rc, rd, abar, ebar, inv_eta, r_ref, got[0], got[1])
    assert abs(f_got - f_ref) <= 1e-7 * abs(f_ref)
    assert got[3] and ref[3]  # both "optimal"
    check_polytope(sc, rc, rd, feas, got[0], got[1], sc.num_frames, r_ref)


def test_some_instances_are_feasible_masked_and_qos_bound():
    """The random instances exercise what they should: solvable QPs with (J-27) active,
    and the QoS (J-12c) binding (without it some user's frame rate falls below R_th)."""
    solved = masked = bound = 0
    for seed in SEEDS:
        sc, _, args = association_case(seed)
        masked += int(not np.all(args[2]))
        ps_qp.AssociationQP(sc, sc.num_frames).solve(*args)
        solved += 1
        if sc.min_rate > 0:
            free = sc.replace(min_rate=0.0)
            alpha, e, _, _ = ps_qp.AssociationQP(free, sc.num_frames).solve(*args)
            rate = alpha * args[0] + np.sum(e * args[1], axis=1)
            per_frame = rate.reshape(sc.num_users, sc.num_frames, -1).sum(axis=2)
            bound += int(per_frame.min() < sc.slots_per_frame * sc.min_rate - 1e-6)
    assert solved == len(SEEDS) and masked >= 3 and bound >= 1


@pytest.mark.parametrize("seed", SEEDS)
def test_trajectory_step_matches_cvxpy(seed):
    sc, q, args = association_case(seed)
    try:
        alpha, e, _, _ = ps_qp.AssociationQP(sc, sc.num_frames).solve(*args)
    except InfeasibleError:
        pytest.skip("no schedule on this instance (the QP test covers it)")
    got = ps_traj.trajectory_step(sc, q, alpha, e, sc.num_frames, True)
    ref = ps_cvx.cvxpy_trajectory_step(sc, q, alpha, e, sc.num_frames, True, "CLARABEL")
    assert got[5] == ref[5] == "optimal"
    assert got[2] == ref[2]  # the minorant at q0: the same numpy terms
    assert abs(got[1] - ref[1]) <= 1e-7 * abs(ref[1])
    assert got[1] >= got[2] - 1e-7  # an ascent
    moves = np.linalg.norm(np.diff(got[0], axis=0), axis=1)
    assert moves.max() <= sc.step * (1 + 1e-9)  # (J-12e)
    np.testing.assert_allclose(got[0][[0, -1]], [sc.start_xy, sc.end_xy], atol=1e-9)  # (J-12f)


@pytest.mark.parametrize("exponent,threshold", [(1.5, 3e-4), (3.0, 6e-8), (4.0, 2e-10)])
def test_trajectory_step_matches_cvxpy_off_free_space(exponent, threshold):
    """The tangent (a < 2), the power cone (a > 2) and the 3-D second-order cone (a = 4)
    of ``z_r^(a/2)``; the thresholds put the sensing range near 300 m (far larger
    ranges leave both of Clarabel's routes badly scaled)."""
    sc, q, args = association_case(1)
    sc = sc.replace(pathloss_exponent=exponent, gain_threshold=threshold)
    rc, rd, feas = ps_qp._slot_rates(sc, q)
    args = (rc, rd, feas, *args[3:6], float(rc.max()))
    alpha, e, _, _ = ps_qp.AssociationQP(sc, sc.num_frames).solve(*args)
    got = ps_traj.trajectory_step(sc, q, alpha, e, sc.num_frames, True)
    ref = ps_cvx.cvxpy_trajectory_step(sc, q, alpha, e, sc.num_frames, True, "CLARABEL")
    assert got[5] == ref[5] == "optimal"
    assert abs(got[1] - ref[1]) <= 1e-7 * abs(ref[1])


def test_both_routes_solve_the_scheme(small_sca):
    for backend in ("direct", "cvxpy"):
        sol = ps.run_penalty_sca(small_sca, ps.PenaltySCAOptions(backend=backend))
        report = validate_network(sol)
        assert report.ok, str(report)
        assert sol.average_rate > sol.info["initial_rate"] + 1e-3


def test_direct_route_is_deterministic(small_sca):
    """The same inputs give bitwise the same trajectory, schedule and rate (no clock)."""
    runs = [ps.run_penalty_sca(small_sca, ps.PenaltySCAOptions()) for _ in range(2)]
    assert np.array_equal(runs[0].q, runs[1].q)
    assert np.array_equal(runs[0].user, runs[1].user)
    assert np.array_equal(runs[0].target, runs[1].target)
    assert runs[0].average_rate == runs[1].average_rate
    assert runs[0].info["history"] == runs[1].info["history"]


@pytest.fixture
def small_sca() -> Scenario:
    """T = 10 s, dt = 0.5 s, one frame, K = J = 2 (the default geometry's first two)."""
    base = Scenario()
    return base.replace(
        users=base.users[:2],
        targets=base.targets[:2],
        duration=10.0,
        frame_length=10.0,
        slot=0.5,
        end=(330.0, 200.0),
    )
