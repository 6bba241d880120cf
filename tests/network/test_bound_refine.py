"""Step 11 of the network bound: the face DP on finer faces, pruned by a coarser one.

The pruned DP is checked against the unpruned one on the same fine faces (which
the brute-force tests of ``test_bound.py`` check against enumeration), the parent
map against geometry, and the bound against the schemes' feasible rates.
"""

from __future__ import annotations

import numpy as np
import pytest

from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.certificate import certify as B
from ipsac.network.certificate import face_moves
from ipsac.network.certificate import faces as BF
from ipsac.network.certificate.cells import CellRewards
from ipsac.network.certificate.face_dp import face_bound
from ipsac.network.certificate.refine import pack_up, refined_face_bound, slack_lattice
from ipsac.network.dispatch import solve

from .test_bound import small


def _fine_rewards(sc, coarse, fine):
    """Fine rewards capped by the parents' (the rewards step 11 uses), computed here from the parts."""
    rc, rf = BF.face_rewards(sc, coarse), BF.face_rewards(sc, fine)
    par = BF.parent_faces(coarse, fine)  # checked against the geometry above
    return CellRewards(
        comm=np.minimum(rf.comm, rc.comm[:, par]),
        isac=np.minimum(rf.isac, rc.isac[:, :, par]),
        comm_out=rf.comm_out,
        isac_out=rf.isac_out,
    )


def test_parents_hold_the_fine_faces(rng):
    sc = small(rng)
    coarse = BF.face_lattice(sc, None, 4, angle=0.3)
    for factor in (2, 3):
        fine = BF.refine_lattice(sc, coarse, factor)
        par = BF.parent_faces(coarse, fine)
        assert fine.spacing == pytest.approx(coarse.spacing / factor) and fine.hops == factor
        assert np.all(par >= 0)
        # every vertex of a fine face lies in (the closure of) its parent: all of its index bands
        z = fine.local_vertices  # (F, V, 2) lattice-frame coordinates
        proj = z @ coarse.normals.T / coarse.spacing  # (F, V, m)
        k = coarse.index[par][:, None, :]
        assert np.all((proj >= k - 1e-9) & (proj <= k + 1 + 1e-9))


def test_slack_moves_hold_every_fine_slot(rng):
    # a fine slot is fine.hops hops; the parents of its first and last faces must be
    # neighbours on the coarse lattice with step 11.1's slack, and the fine faces are
    # the coarse ones scaled down (the radius the slack assumes)
    sc = small(rng)
    coarse = BF.face_lattice(sc, None, 4, angle=0.7)
    for factor in (2, 3):
        fine = BF.refine_lattice(sc, coarse, factor)
        assert fine.radius.max() == pytest.approx(coarse.radius.max() / factor, rel=1e-6)
        par = BF.parent_faces(coarse, fine)
        slack = slack_lattice(sc, coarse, 2 * fine.hops * coarse.radius.max() / factor * (1 + 1e-9))
        pairs = {(int(a), int(b)) for a in range(coarse.size) for b in slack.neighbors[a]}
        assert all(
            (int(a), int(b)) in pairs for a in range(coarse.size) for b in coarse.neighbors[a]
        )
        for _ in range(4):
            a = rng.integers(0, fine.size, 500)
            path = [a]
            for _ in range(fine.hops):
                path.append(fine.neighbors[path[-1], rng.integers(0, fine.neighbors.shape[1], 500)])
            assert all((int(par[y]), int(par[x])) in pairs for x, y in zip(path[0], path[-1]))


@pytest.mark.parametrize("ends", ["both", "start", "end", "none"])
def test_pruned_dp_equals_the_fine_dp_when_the_floor_is_feasible(rng, ends):
    sc = small(rng)
    a = sc.start_xy if ends in ("both", "start") else None
    b = sc.end_xy if ends in ("both", "end") else None
    coarse = BF.face_lattice(sc, None, 4, angle=0.2)
    fine = BF.refine_lattice(sc, coarse, 2)
    rw = _fine_rewards(sc, coarse, fine)
    lam = rng.uniform(0, 0.2, (sc.num_frames, sc.num_users))
    L = sc.num_frames
    exact = face_bound(sc, fine, lam, start=a, end=b, rewards=rw, frames=L)
    floor = solve(sc, "fly-hover-fly").average_rate  # feasible, so nothing is lost (step 11.4)
    assert floor <= exact
    got = refined_face_bound(sc, coarse, 2, lam, floor, start=a, end=b, frames=L)
    assert got.fine == pytest.approx(exact, rel=1e-12) and got.value == got.fine
    assert 0 < got.kept < 1  # it pruned something, and kept something
    coarse_value = face_bound(sc, coarse, lam, start=a, end=b, frames=L)
    assert got.value <= coarse_value + 1e-9


def test_pruning_above_the_fine_value_returns_the_floor_and_below_loses_nothing(rng):
    sc = small(rng)
    coarse = BF.face_lattice(sc, None, 4, angle=1.0)
    lam = np.zeros(sc.num_users)
    L = sc.num_frames
    low = refined_face_bound(sc, coarse, 2, lam, 0.0, start=sc.start_xy, end=sc.end_xy, frames=L)
    high = refined_face_bound(
        sc, coarse, 2, lam, low.fine + 0.5, start=sc.start_xy, end=sc.end_xy, frames=L
    )
    assert high.value == low.fine + 0.5 and high.fine < high.value
    mid = refined_face_bound(
        sc, coarse, 2, lam, low.fine - 1e-3, start=sc.start_xy, end=sc.end_xy, frames=L
    )
    assert mid.fine == pytest.approx(low.fine, rel=1e-12) and mid.kept <= low.kept


@pytest.mark.slow
def test_refined_bound_is_above_every_scheme_on_random_scenarios(rng):
    for _ in range(2):
        sc = small(rng)
        coarse = BF.face_lattice(sc, None, 4, angle=rng.uniform(0, np.pi / 4))
        got = refined_face_bound(
            sc,
            coarse,
            3,
            np.zeros(sc.num_users),
            0.0,
            start=sc.start_xy,
            end=sc.end_xy,
            frames=sc.num_frames,
        )
        for scheme in ("fly-hover-fly", "straight-flight", "low-complexity"):
            try:
                rate = solve(sc, scheme).average_rate
            except InfeasibleError:  # infeasible for that scheme: nothing to compare
                continue
            assert rate <= got.value


def test_threads_give_the_same_bound(rng, monkeypatch):
    sc = small(rng)
    coarse = BF.face_lattice(sc, None, 4, angle=0.5)
    lam = np.zeros(sc.num_users)
    one = refined_face_bound(
        sc, coarse, 2, lam, 0.0, start=sc.start_xy, end=sc.end_xy, frames=sc.num_frames
    )
    monkeypatch.setattr(face_moves, "_THREAD_ROWS", 1)  # every hop shared between the threads
    two = refined_face_bound(
        sc, coarse, 2, lam, 0.0, start=sc.start_xy, end=sc.end_xy, frames=sc.num_frames, workers=2
    )
    assert two.fine == one.fine


def test_refined_bound_rejects_bad_input(rng):
    sc = small(rng)
    coarse = BF.face_lattice(sc, None, 4)
    with pytest.raises(ParameterError, match="one hop a slot"):
        refined_face_bound(sc, BF.face_lattice(sc, sc.step / 2, 4), 2, np.zeros(2), 0.0)
    with pytest.raises(ParameterError, match="factor"):
        refined_face_bound(sc, coarse, 0, np.zeros(2), 0.0)
    with pytest.raises(ParameterError, match="floor"):
        refined_face_bound(sc, coarse, 2, np.zeros(2), float("nan"))
    with pytest.raises(ParameterError, match="multipliers"):
        refined_face_bound(sc, coarse, 2, -np.ones(2), 0.0)
    with pytest.raises(ParameterError, match="workers"):
        refined_face_bound(sc, coarse, 2, np.zeros(2), 0.0, workers=0)


def test_refine_bound_tightens_the_chain_of_the_certificate(rng):
    sc = small(rng)
    nb = B.certify(sc, iterations=4, rotations=1)
    rate = solve(sc, "fly-hover-fly").average_rate
    got = B.refine_bound(sc, nb, rate, 2)
    assert rate <= got.value <= nb.value and got.refined["factor"] == 2
    assert (
        got.value == min(nb.value, got.refined["value"]) and got.to_dict()["refined"] == got.refined
    )
    with pytest.raises(ParameterError, match="one chain"):
        B.refine_bound(sc, B.certify(sc, iterations=4, rotations=1, chain_frames=0), rate)
    with pytest.raises(ParameterError, match="factor"):
        B.refine_bound(sc, nb, rate, 1)


def test_prepared_refinement_is_the_refinement_of_its_chain(rng):
    # step 11 split at theta: the chain at lambda = 0 on each rotated copy (from face_bound
    # directly), and the rest of step 11 (the same value as refined_face_bound run in one
    # go on the copy chosen)
    sc = small(rng)
    L, K = sc.num_frames, sc.num_users
    prep = B.prepare_refinement(sc, 2, rotations=2)
    faces = [BF.face_lattice(sc, None, 4, angle=k * np.pi / 8) for k in range(2)]
    zero = [
        face_bound(sc, f, np.zeros((L, K)), start=sc.start_xy, end=sc.end_xy, frames=L)
        for f in faces
    ]
    assert prep.zero == pytest.approx(zero, rel=1e-12)
    assert prep.angle == faces[int(np.argmin(zero))].base.angle
    plain = B.certify(sc, iterations=4)
    rate = solve(sc, "fly-hover-fly").average_rate
    got = prep.run(rate)
    again = refined_face_bound(
        sc,
        faces[int(np.argmin(zero))],
        2,
        np.zeros(K),
        rate,
        start=sc.start_xy,
        end=sc.end_xy,
        frames=L,
    )
    assert (got.value, got.fine) == (again.value, again.fine)
    nb = B.attach_refinement(plain, prep, got)
    assert nb.value == min(plain.value, got.value) and nb.refined["angle"] == prep.angle
    with pytest.raises(ParameterError, match="used already"):
        prep.run(rate)
    with pytest.raises(ParameterError, match="another"):
        refined_face_bound(
            sc, faces[0], 3, np.zeros(K), rate, prepared=B.prepare_refinement(sc, 2).reversed
        )
    with pytest.raises(ParameterError, match="two frames"):
        B.prepare_refinement(
            small(rng, duration=2.0, start=tuple(sc.start_xy), end=tuple(sc.start_xy)), 2
        )


def test_half_precision_values_are_rounded_up(rng):
    # the reversed values only prune: each must decode to at least itself (and -inf stay -inf)
    for scale in (1e-7, 1e-3, 1.0, 300.0, 5e4):
        V = 2500.0 - rng.uniform(0, scale, (16, 3000))
        V[rng.random(V.shape) < 0.3] = -np.inf
        top, h = pack_up(V)
        d = V - top  # what is packed, exactly as float64
        fin = np.isfinite(V)
        assert h.dtype == np.float16 and np.array_equal(np.isfinite(h), fin)
        assert np.all(h[fin].astype(np.float64) >= d[fin])
        assert np.all(
            h[fin].astype(np.float64) - d[fin] <= 1.5 * 2.0**-10 * np.abs(d[fin]) + 2.0**-23
        )
