"""FrameScheduler: the same schedules as :func:`schedule`, each distinct frame solved once.

References: :func:`ipsac.network.schedule.schedule` on the whole trajectory (the
scheduler the cheap schemes called before), and for the bound an enumeration of
every placement of the targets in distinct slots of a tiny frame.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from ipsac import InfeasibleError
from ipsac.network import Scenario, model, schedule
from ipsac.network.schemes.frame_cache import FrameScheduler


def walk(sc, rng, centre, n):
    """``n`` positions with moves of at most V_max dt from ``centre``."""
    ang = rng.uniform(0, 2 * np.pi, n - 1)
    length = rng.uniform(0, sc.step, n - 1)
    moves = np.stack([np.cos(ang), np.sin(ang)], axis=1) * length[:, None]
    return np.asarray(centre) + np.vstack([[0.0, 0.0], np.cumsum(moves, axis=0)])


@pytest.fixture
def sc():
    base = Scenario()
    return base.replace(
        users=base.users[:3],
        targets=base.targets[:2],
        duration=30.0,
        frame_length=5.0,
        slot=0.5,
        start=(400.0, 200.0),
        end=(400.0, 200.0),
    )


@pytest.mark.parametrize("min_rate", [0.0, 0.25, 1.5])
def test_schedule_matches_the_whole_trajectory_schedule(sc, rng, min_rate):
    sc = sc.replace(min_rate=min_rate)
    nl = sc.slots_per_frame
    p = walk(sc, rng, (400.0, 180.0), nl)
    other = walk(sc, rng, (380.0, 170.0), nl)
    # frames: P, reversed P, P, a different frame, reversed P, the different one again
    q = np.vstack([p, p[::-1], p, other, p[::-1], other])
    fs = FrameScheduler(sc)
    try:
        ref = schedule(sc, q)
    except InfeasibleError:
        with pytest.raises(InfeasibleError):
            fs.schedule(q)
        return
    got = fs.schedule(q)
    assert fs.solved == 2 and fs.reused == 4
    assert_array_equal(got.user, ref.user)
    assert_array_equal(got.target, ref.target)
    assert got.average_rate == pytest.approx(ref.average_rate, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(got.user_frame_rates, ref.user_frame_rates, rtol=1e-12, atol=1e-12)
    assert got.method == ref.method
    # the schedule is feasible on q: every target once a frame, from where it can be sensed
    feas = model.sensing_feasible(sc, q)
    tgt = got.target.reshape(sc.num_frames, nl)
    for f in range(sc.num_frames):
        assert sorted(tgt[f][tgt[f] >= 0]) == list(range(sc.num_targets))
    s = got.target >= 0
    assert np.all(feas[np.flatnonzero(s), got.target[s]])
    # a second trajectory of the same frames is answered from the cache
    again = fs.schedule(np.vstack([other, p, p, p, other, p[::-1]]))
    assert fs.solved == 2
    assert np.isfinite(again.average_rate)


def test_frame_rate_is_the_one_frame_schedule(sc, rng):
    nl = sc.slots_per_frame
    p = walk(sc, rng, (400.0, 180.0), nl)
    one = sc.replace(duration=sc.frame_length, start=tuple(p[0]), end=tuple(p[-1]))
    assert FrameScheduler(sc).frame_rate(p) == pytest.approx(
        schedule(one, p).average_rate, rel=1e-12
    )


def _enumerated_no_qos(sc, qf):
    """Best frame sum rate without QoS: every placement of the targets in distinct slots."""
    rc, ri = model.comm_rate(sc, qf), model.isac_rate(sc, qf)
    best_c = rc.max(axis=1)
    best = -np.inf
    for slots in itertools.permutations(range(qf.shape[0]), sc.num_targets):
        vals = [
            np.nanmax(ri[n, :, j]) if not np.all(np.isnan(ri[n, :, j])) else -np.inf
            for j, n in enumerate(slots)
        ]
        rest = best_c.sum() - best_c[list(slots)].sum()
        best = max(best, rest + sum(vals))
    return best


def test_bound_against_enumeration_and_exact(sc, rng):
    tiny = sc.replace(frame_length=2.0, duration=4.0)  # 4 slots a frame, 2 frames
    for _ in range(6):
        q = walk(tiny, rng, rng.uniform(330, 470, 2), tiny.num_slots)
        fs = FrameScheduler(tiny)
        frames = q.reshape(tiny.num_frames, tiny.slots_per_frame, 2)
        ref = sum(_enumerated_no_qos(tiny, f) for f in frames) / tiny.num_slots
        got = fs.bound(q)
        if not np.isfinite(ref):
            assert got == -np.inf
            continue
        assert got == pytest.approx(ref, rel=1e-12)
        try:
            exact = schedule(tiny, q).average_rate
        except InfeasibleError:
            continue
        assert exact <= got * (1 + 1e-12)


def test_infeasible_frame_is_named(sc, rng):
    nl = sc.slots_per_frame
    p = walk(sc, rng, (400.0, 180.0), nl)
    far = np.tile([[2000.0, 2000.0]], (nl, 1))  # no target within reach
    q = np.vstack([p] * 3 + [far] + [p] * 2)
    with pytest.raises(InfeasibleError, match=rf"^frame 4 \(slots {3 * nl + 1}\.\.{4 * nl}\)"):
        FrameScheduler(sc.replace(min_rate=0.0)).schedule(q)
