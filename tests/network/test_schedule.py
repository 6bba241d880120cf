"""Exact scheduling against an enumeration of every schedule on tiny instances.

The brute force enumerates, per slot, all four options of the problem (serve k
only; sense j and serve k; sense j and serve nobody; idle), keeps the schedules
that sense every target exactly once per frame and meet every user's QoS, and
takes the best sum rate. Its rates come from the model's R^C and R^I, the
quantities the problem is stated in.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from ipsac import InfeasibleError, ParameterError
from ipsac.network import Scenario
from ipsac.network import model as nm
from ipsac.network.schedule import evaluate_schedule, schedule


def brute_force_frame(sc, q):
    """Best frame sum rate over all schedules (None if infeasible); q (N_L, 2)."""
    k, j, nl = sc.num_users, sc.num_targets, q.shape[0]
    rc, ri = nm.comm_rate(sc, q), nm.isac_rate(sc, q)
    options = (
        [(u, -1) for u in range(k)]
        + [(u, t) for u in range(k) for t in range(j)]
        + [(-1, t) for t in range(j)]
        + [(-1, -1)]
    )
    best = None
    for combo in itertools.product(options, repeat=nl):
        targets = [t for _, t in combo if t >= 0]
        if sorted(targets) != list(range(j)):
            continue
        served = np.zeros(k)
        ok = True
        for n, (u, t) in enumerate(combo):
            if t >= 0 and np.isnan(ri[n, 0, t]):
                ok = False
                break
            if u >= 0:
                served[u] += rc[n, u] if t < 0 else ri[n, u, t]
        if not ok or np.any(served < nl * sc.min_rate * (1 - 1e-12)):
            continue
        total = served.sum()
        best = total if best is None else max(best, total)
    return best


def tiny(rng, k, j, nl, frames, min_rate):
    users = rng.uniform(0, 300, (k, 2))
    targets = rng.uniform(0, 300, (j, 2))
    return Scenario(
        users=users.tolist(),
        targets=targets.tolist(),
        antennas_x=2,
        antennas_y=3,
        gain_threshold=float(rng.uniform(1e-6, 3e-5)),
        min_rate=min_rate,
        duration=frames * nl * 0.5,
        frame_length=nl * 0.5,
        slot=0.5,
        start=(150.0, 150.0),
        end=(150.0, 150.0),
        max_speed=1000.0,
    )


def check_against_brute_force(sc, q):
    nl = sc.slots_per_frame
    refs = [brute_force_frame(sc, q[f * nl : (f + 1) * nl]) for f in range(sc.num_frames)]
    if any(r is None for r in refs):
        with pytest.raises(InfeasibleError, match="frame"):
            schedule(sc, q)
        with pytest.raises(InfeasibleError, match="frame"):
            schedule(sc, q, method="milp")
        return False
    for method in ("auto", "milp"):
        s = schedule(sc, q, method=method)
        frame_sums = s.rate.reshape(sc.num_frames, nl).sum(axis=1)
        assert_allclose(frame_sums, refs, rtol=1e-8)
        # the reported schedule is feasible and its rates are what it claims
        ev = evaluate_schedule(sc, q, s.user, s.target)
        assert_allclose(ev.rate, s.rate, rtol=1e-14)
        assert np.all(s.user_frame_rates >= sc.min_rate * (1 - 1e-9))
        for f in range(sc.num_frames):
            t = s.target[f * nl : (f + 1) * nl]
            assert sorted(t[t >= 0].tolist()) == list(range(sc.num_targets))
    return True


def test_brute_force_random_instances(rng):
    feasible = binding = 0
    for _trial in range(30):
        k, j = int(rng.integers(1, 3)), int(rng.integers(1, 3))
        nl = 3 if k * j < 4 else 2 + int(rng.integers(0, 2))
        sc = tiny(rng, k, j, nl, frames=2, min_rate=0.0)
        q = rng.uniform(0, 300, (sc.num_slots, 2))
        try:  # a QoS between 0 and a little above the fair share of the free optimum
            share = schedule(sc, q).user_frame_rates.sum(axis=1).min() / k
            sc = sc.replace(min_rate=float(rng.uniform(0.0, 1.1)) * share)
        except InfeasibleError:
            pass
        if check_against_brute_force(sc, q):
            feasible += 1
            binding += "milp" in schedule(sc, q).method
    assert feasible >= 10 and binding >= 3  # the sample exercises both solvers


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), k=st.integers(1, 3), j=st.integers(1, 2), r=st.floats(0, 9))
def test_brute_force_property(seed, k, j, r):
    rng = np.random.default_rng(seed)
    sc = tiny(rng, k, j, nl=2 if k * j > 3 else 3, frames=1, min_rate=r)
    check_against_brute_force(sc, rng.uniform(50, 250, (sc.num_slots, 2)))


def test_assignment_and_milp_agree_without_qos(rng):
    sc = Scenario(min_rate=0.0)
    t = np.linspace(0, 1, sc.num_slots)[:, None]
    q = sc.start_xy + (sc.end_xy - sc.start_xy) * t + rng.normal(0, 5, (sc.num_slots, 2))
    a, m = schedule(sc, q), schedule(sc, q, method="milp")
    assert a.method == ("assignment",) * 4 and m.method == ("milp",) * 4
    assert a.average_rate == pytest.approx(m.average_rate, rel=1e-9)


def test_qos_binds_on_straight_flight():
    sc = Scenario()
    t = np.linspace(0, 1, sc.num_slots)[:, None]
    q = sc.start_xy + (sc.end_xy - sc.start_xy) * t
    free = schedule(sc.replace(min_rate=0.0), q)
    s = schedule(sc, q)
    assert free.user_frame_rates.min() < sc.min_rate  # without QoS someone starves...
    assert s.user_frame_rates.min() >= sc.min_rate * (1 - 1e-9)  # ...with it nobody does
    assert s.average_rate <= free.average_rate
    assert "milp" in s.method


def test_infeasible_messages():
    sc = Scenario()
    far = np.tile([[900.0, 900.0]], (sc.num_slots, 1))
    with pytest.raises(
        InfeasibleError, match=r"frame 1 \(slots 1\.\.80\).*target 1 cannot be sensed"
    ):
        schedule(sc, far)
    q = np.tile([[400.0, 140.0]], (sc.num_slots, 1))
    with pytest.raises(InfeasibleError, match="user .* at most"):
        schedule(sc.replace(min_rate=9.0), q)
    with pytest.raises(ParameterError, match="q"):
        schedule(sc, q[:10])
    with pytest.raises(InfeasibleError, match=r"slot 1 \(index 0\) senses target 1"):
        evaluate_schedule(sc, far, np.zeros(sc.num_slots, int), np.zeros(sc.num_slots, int))


def test_node_limit_keeps_the_incumbent_and_reports_its_gap():
    """A frame whose MILP reaches its work budget (branch-and-bound nodes) returns
    HiGHS's best feasible schedule, says so in ``method`` and reports the gap it
    proved: never a silent "optimal", and the same on every machine."""
    from ipsac.network.schedule import MIP_GAP
    from ipsac.network.schemes.benchmarks import straight_flight_trajectory
    from ipsac.network.sweep import random_placement

    sc = random_placement(Scenario(gain_threshold=2e-5, duration=20, frame_length=20), 4)
    q = straight_flight_trajectory(sc)
    full = schedule(sc, q)
    assert full.method == ("milp",) and full.mip_gap <= MIP_GAP and full.proved
    ref = schedule(sc, q, method="milp")  # the per-slot reference, without the cut
    assert ref.proved and full.average_rate == pytest.approx(ref.average_rate, rel=1e-9)
    quick = schedule(sc, q, node_limit=1)
    assert quick.method == ("milp (node limit)",)
    assert MIP_GAP < quick.mip_gap < 1e-2 and not quick.proved
    assert quick.average_rate <= full.average_rate * (1 + 1e-9)
    assert quick.average_rate >= full.average_rate * (1 - quick.mip_gap) - 1e-9
    # The incumbent is a real schedule: its rates and QoS are those of the model.
    again = evaluate_schedule(sc, q, quick.user, quick.target)
    np.testing.assert_allclose(again.rate, quick.rate, rtol=1e-12)
    assert np.all(quick.user_frame_rates >= sc.min_rate * (1 - 1e-9))
    assert quick.to_dict()["mip_gap"] == quick.mip_gap


def test_budget_arguments_are_checked():
    sc = Scenario()
    q = np.tile([[400.0, 140.0]], (sc.num_slots, 1))
    for bad in (0, 2.5, True):
        with pytest.raises(ParameterError, match="node_limit"):
            schedule(sc, q, node_limit=bad)
    with pytest.raises(ParameterError, match="time_limit"):
        schedule(sc, q, time_limit=0.0)


def test_hovering_slots_against_brute_force(rng):
    """Frames with repeated positions (hovering): the merged classes of "auto" give
    the enumeration's optimum, with binding and non-binding QoS."""
    checked = binding = 0
    for _ in range(12):
        k, j = int(rng.integers(1, 3)), int(rng.integers(1, 3))
        nl = 3 if k * j < 4 else 2 + int(rng.integers(0, 2))
        sc = tiny(rng, k, j, nl, frames=1, min_rate=0.0)
        spots = rng.uniform(0, 300, (2, 2))
        q = spots[rng.integers(0, 2, nl)]
        q[0] = spots[0]
        try:
            share = schedule(sc, q).user_frame_rates.sum() / k
        except InfeasibleError:
            continue
        sc = sc.replace(min_rate=float(rng.uniform(0.3, 1.1)) * share)
        if check_against_brute_force(sc, q):
            checked += 1
            binding += "milp" in schedule(sc, q).method
    assert checked >= 4 and binding >= 2


def test_hover_frame_merged_equals_per_slot_milp():
    """A mid-size frame (N_L = 80, K = J = 4) of the defaults hovering at two spots:
    the merged MILP of "auto" and the per-slot reference MILP agree."""
    sc = Scenario(duration=20, frame_length=20)
    q = np.repeat([[400.0, 200.0], [420.0, 230.0], [380.0, 160.0], [400.0, 200.0]], 20, axis=0)
    a, m = schedule(sc, q), schedule(sc, q, method="milp")
    assert a.method == ("milp",) and m.method == ("milp",)
    assert a.average_rate == pytest.approx(m.average_rate, rel=1e-9)
    assert np.all(a.user_frame_rates >= sc.min_rate * (1 - 1e-9))
    ev = evaluate_schedule(sc, q, a.user, a.target)
    assert_allclose(ev.rate, a.rate, rtol=1e-14)


def test_highs_prints_nothing(capfd):
    """A frame whose MILP made HiGHS print ``HighsMipSolverData::transformNewInteger
    FeasibleSolution`` from C++ to fd 1: nothing reaches stdout or stderr now."""
    from ipsac.network.schemes.benchmarks import straight_flight_trajectory
    from ipsac.network.sweep import random_placement

    sc = random_placement(Scenario(gain_threshold=6e-5, duration=20, frame_length=20), 5)
    q = straight_flight_trajectory(sc)
    capfd.readouterr()
    schedule(sc, q, method="milp")
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_native_quiet_guards_file_descriptors(capfd):
    import os

    from ipsac.core.quiet import native_quiet

    with native_quiet():
        os.write(1, b"native stdout\n")
        os.write(2, b"native stderr\n")
        with native_quiet():  # nested (another thread's solve) keeps the guard
            os.write(1, b"inner\n")
        os.write(1, b"after inner\n")
    os.write(1, b"visible\n")
    out, err = capfd.readouterr()
    assert out == "visible\n" and err == ""


def test_schedule_gap_reaches_json_sweep_row_and_csv(monkeypatch, tmp_path):
    """An unproved schedule says so: ``schedule_gap`` in the solution's JSON, the sweep
    row's ``schedule_gap`` column and ``status == "gap"``, while ``valid`` stays about
    the constraints; a proved one has gap 0 and status "ok"."""
    import functools
    import json

    from ipsac.engine.result import SweepResult
    from ipsac.engine.run import sweep
    from ipsac.network import NetworkSolution
    from ipsac.network import solution as ns
    from ipsac.network.sweep import random_placement, run_network_task

    sc = random_placement(Scenario(gain_threshold=2e-5, duration=20, frame_length=20), 4)
    proved = run_network_task(sc, "straight-flight", {})
    assert proved["status"] == "ok" and proved["schedule_gap"] == 0.0 and proved["valid"] is True
    monkeypatch.setattr(ns, "schedule", functools.partial(schedule, node_limit=1))
    row = run_network_task(sc, "straight-flight", {})
    assert row["status"] == "gap" and 1e-9 < row["schedule_gap"] < 1e-2 and row["valid"] is True
    sol = ns.NetworkSolution.from_trajectory(
        sc, "straight-flight", np.linspace(sc.start_xy, sc.end_xy, sc.num_slots)
    )
    data = json.loads(sol.to_json())
    assert data["schedule_gap"] == row["schedule_gap"] > 0
    assert NetworkSolution.from_dict(data).schedule_gap == data["schedule_gap"]
    res = sweep(sc, {"min_rate": [sc.min_rate]}, ["straight-flight"], workers=1, progress=False)
    path = res.to_csv(tmp_path / "s.csv")
    back = SweepResult.from_csv(path).rows[0]
    assert back["status"] == "gap" and back["schedule_gap"] == row["schedule_gap"]


def test_cli_solve_prints_the_schedule_gap_and_json_parses(capsys, monkeypatch):
    """``ipsac network solve``: a line "schedule gap" when the scheduling was not proved
    (none when it was), and ``--json`` output that is JSON alone (no HiGHS lines)."""
    import functools
    import json

    from ipsac.cli.main import main
    from ipsac.network import solution as ns
    from ipsac.network.sweep import random_placement

    sc = random_placement(Scenario(gain_threshold=2e-5, duration=20, frame_length=20), 4)
    argv = [
        "network",
        "solve",
        "--scheme",
        "straight-flight",
        "--set",
        "duration=20",
        "--set",
        "frame_length=20",
        "--set",
        "gain_threshold=2e-5",
        "--set",
        f"users={[list(u) for u in sc.users]}",
        "--set",
        f"targets={[list(t) for t in sc.targets]}",
    ]
    assert main(argv) == 0
    assert "schedule gap" not in capsys.readouterr().out
    monkeypatch.setattr(ns, "schedule", functools.partial(schedule, node_limit=1))
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "schedule gap" in out
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["schedule_gap"] > 1e-9


def test_min_slots_cut_against_subsets(rng):
    """The cut "user k is served in at least m_k slots" of the merged MILP: m_k is the
    smallest size of a set of slots whose R^C_k reach the need, found here by trying
    every set of slots (classes expanded), so it never cuts off a schedule."""
    from ipsac.network.schedule_milp import min_slots

    for _ in range(40):
        classes, k = int(rng.integers(1, 5)), int(rng.integers(1, 4))
        rc = rng.uniform(0.5, 10.0, (classes, k))
        count = rng.integers(1, 3, classes)
        slots = np.repeat(rc, count, axis=0)
        need = float(rng.uniform(0.5, slots.sum(axis=0).max() * 1.1))
        got = min_slots(rc, count.astype(float), need)
        for user in range(k):
            sizes = [
                len(s)
                for r in range(1, len(slots) + 1)
                for s in itertools.combinations(range(len(slots)), r)
                if slots[list(s), user].sum() >= need
            ]
            assert got[user] == (min(sizes) if sizes else len(slots) + 1)
