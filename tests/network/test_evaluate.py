"""ipsac.network.evaluate: a user's trajectory scheduled, validated, its violations named.

The rates of hand-written trajectories are recomputed here from the signal model
alone: the steering vectors of a ULA written out below, the MRT rate in closed form,
and the best rate while sensing by a brute-force search over precoders (not
Proposition 1, not the scheduler).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipsac.core.errors import ParameterError
from ipsac.core.evaluation import Evaluation
from ipsac.network import Scenario, evaluate
from ipsac.network.evaluate import trajectory_positions

# One user, one target, a 4-element ULA along x; 2 frames of 4 slots.
BASE = dict(
    users=[[0.0, 0.0]],
    targets=[[60.0, 0.0]],
    antennas_x=4,
    antennas_y=1,
    altitude=40.0,
    min_rate=0.0,
    duration=4.0,
    frame_length=2.0,
    slot=0.5,
    max_speed=30.0,
)


def _steer(sc: Scenario, q, p) -> np.ndarray:
    """ULA response exp(-j pi m (q_x - p_x) / d), m = 0..M-1 (written out, not imported)."""
    q, p = np.asarray(q, float), np.asarray(p, float)
    d = math.sqrt(sc.altitude**2 + float(np.sum((q - p) ** 2)))
    return np.exp(-1j * np.pi * np.arange(sc.antennas_x) * (q[0] - p[0]) / d)


def _mrt_rate(sc: Scenario, q) -> float:
    d2 = sc.altitude**2 + float(np.sum((np.asarray(q, float) - sc.users[0]) ** 2))
    return math.log2(1 + sc.gamma0 * sc.antennas * sc.max_power / d2)


def _best_sensing_rate(sc: Scenario, q) -> float:
    """max log2(1 + |h^H w|^2 / sigma^2) s.t. |a_t^H w|^2 / d_t^2 >= Gamma, ||w||^2 = P,
    by grid search over w = sqrt(P) (cos t e1 + sin t e^{j f} e2) in span(a_u, a_t)."""
    a_u, a_t = _steer(sc, q, sc.users[0]), _steer(sc, q, sc.targets[0])
    e1 = a_u / np.linalg.norm(a_u)
    r = a_t - (e1.conj() @ a_t) * e1
    e2 = r / np.linalg.norm(r)
    du2 = sc.altitude**2 + float(np.sum((np.asarray(q) - sc.users[0]) ** 2))
    dt2 = sc.altitude**2 + float(np.sum((np.asarray(q) - sc.targets[0]) ** 2))
    need = sc.thresholds[0] * dt2
    best, t0, f0, span = -1.0, math.pi / 4, math.pi, (math.pi / 2, 2 * math.pi)
    for _ in range(10):  # a grid, then finer grids around its best point
        t = t0 + np.linspace(-span[0] / 2, span[0] / 2, 801)[:, None]
        f = f0 + np.linspace(-span[1] / 2, span[1] / 2, 801)[None, :]
        c1, c2 = np.cos(t), np.sin(t) * np.exp(1j * f)
        scale = math.sqrt(sc.max_power)
        gain_u = np.abs(scale * (c1 * (a_u.conj() @ e1) + c2 * (a_u.conj() @ e2))) ** 2
        gain_t = np.abs(scale * (c1 * (a_t.conj() @ e1) + c2 * (a_t.conj() @ e2))) ** 2
        value = np.where(gain_t >= need, gain_u, -1.0)
        i, j = np.unravel_index(int(np.argmax(value)), value.shape)
        best, t0, f0 = float(value[i, j]), float(t[i, 0]), float(f[0, j])
        span = (span[0] / 6, span[1] / 6)
    return math.log2(1 + sc.beta0 * best / du2 / sc.noise_power)


def test_hover_rate_matches_a_brute_force_recomputation():
    # Hovering between user and target: every frame serves the user in N_L - 1 slots
    # and senses (still serving) in one, so the average is ((N_L - 1) R^C + R^I) / N_L.
    here = (30.0, 0.0)
    probe = Scenario(**BASE, start=here, end=here)
    d_t2 = probe.altitude**2 + 30.0**2
    gamma = 0.9 * probe.antennas * probe.max_power / d_t2  # MRT to the user falls short
    sc = probe.replace(gain_threshold=gamma)
    q = np.tile(here, (sc.num_slots, 1))
    ev = evaluate(sc, q)
    assert isinstance(ev, Evaluation) and ev.ok and ev.violations == ()
    rc, ri = _mrt_rate(sc, here), _best_sensing_rate(sc, here)
    assert ri < rc - 1e-3  # the sensing constraint binds: a real test of the sensing slot
    nl = sc.slots_per_frame
    assert ev.rate == pytest.approx(((nl - 1) * rc + ri) / nl, rel=1e-6)
    assert ev.solution.scheme == "user"
    assert ev.report.ok and ev.report.recomputed_rate == pytest.approx(ev.rate, rel=1e-9)


def test_straight_line_rate_is_the_mean_mrt_rate_when_sensing_is_free():
    # Gamma = 0: sensing costs nothing (MRT meets it), every slot earns R^C(q[n]).
    sc = Scenario(**BASE, gain_threshold=0.0, start=(0.0, 0.0), end=(100.0, 0.0))
    q = np.column_stack([np.linspace(0, 100, sc.num_slots), np.zeros(sc.num_slots)])
    ev = evaluate(sc, q)
    assert ev.ok
    assert ev.rate == pytest.approx(np.mean([_mrt_rate(sc, p) for p in q]), rel=1e-12)


def _line(sc: Scenario) -> np.ndarray:
    return np.linspace(sc.start_xy, sc.end_xy, sc.num_slots)


@pytest.fixture
def line_scenario() -> Scenario:
    return Scenario(**BASE, start=(0.0, 0.0), end=(60.0, 0.0))


def test_too_fast_names_the_slots_and_the_excess(line_scenario):
    sc = line_scenario
    q = _line(sc)
    q[3, 1] += 40.0  # a detour: 40+ m in one 0.5 s slot (limit V_max dt = 15 m)
    ev = evaluate(sc, q)
    assert not ev.ok and ev.solution is not None  # it can still be scheduled
    speed = [v for v in ev.violations if v.constraint == "speed"]
    assert [v.where for v in speed] == ["slots 3-4", "slots 4-5"]
    step = math.hypot(q[3, 0] - q[2, 0], 40.0)
    assert speed[0].amount == pytest.approx((step - sc.step) / sc.slot, rel=1e-12)
    assert not ev.report.ok


def test_wrong_endpoints_are_named(line_scenario):
    sc = line_scenario
    q = _line(sc)
    q[0] += (5.0, 0.0)
    q[-1] += (0.0, -3.0)
    ev = evaluate(sc, q)
    got = {v.constraint: v for v in ev.violations}
    assert got["start"].where == "slot 1" and got["start"].amount == pytest.approx(5.0)
    assert got["end"].where == f"slot {sc.num_slots}" and got["end"].amount == pytest.approx(3.0)
    assert "start/end" not in got  # the validator's failed check is not listed twice


def test_a_target_out_of_reach_is_named_by_frame_and_target():
    sc = Scenario(**BASE, gain_threshold=1e-4, start=(0.0, 0.0), end=(0.0, 0.0))
    radius = float(sc.sensing_radius[0])
    assert radius < 60.0  # hovering over the user, the target is out of reach
    ev = evaluate(sc, np.zeros((sc.num_slots, 2)))
    assert ev.solution is None and ev.report is None and not ev.ok
    assert math.isnan(ev.rate)
    assert [(v.constraint, v.where) for v in ev.violations] == [
        ("sensing gain", "frame 1, target 1"),
        ("sensing gain", "frame 2, target 1"),
    ]
    assert ev.violations[0].amount == pytest.approx(60.0 - radius)


def test_an_unreachable_qos_is_named_by_frame_and_user():
    # Two users; hovering over the first leaves the far second one short in every frame.
    sc = Scenario(
        **dict(BASE, users=[[0.0, 0.0], [5000.0, 0.0]], min_rate=1.0),
        gain_threshold=0.0,
        start=(0.0, 0.0),
        end=(0.0, 0.0),
    )
    ev = evaluate(sc, np.zeros((sc.num_slots, 2)))
    qos = [v for v in ev.violations if v.constraint == "QoS"]
    assert [v.where for v in qos] == ["frame 1, user 2", "frame 2, user 2"]
    d2 = sc.altitude**2 + 5000.0**2
    best = math.log2(1 + sc.gamma0 * sc.antennas * sc.max_power / d2)  # served in every slot
    assert qos[0].amount == pytest.approx(1.0 - best, rel=1e-9)
    assert ev.solution is None


def test_area_violations_name_the_run_of_slots(line_scenario):
    sc = line_scenario
    ev = evaluate(sc, _line(sc), area=(-1.0, -1.0, 30.0, 1.0))
    (v,) = ev.violations
    xs = _line(sc)[:, 0]
    first = int(np.argmax(xs > 30.0))
    assert v.constraint == "area" and v.where == f"slots {first + 1}-{sc.num_slots}"
    assert v.amount == pytest.approx(30.0)
    with pytest.raises(ParameterError, match="area"):
        evaluate(sc, _line(sc), area=(1, 1, 0, 0))


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((3, 2)), r"3 slot positions.*8 slots"),
        (np.zeros((8, 4)), r"expected \(8, 2\)"),
        (np.zeros((2, 8)), "transpose"),
        (np.zeros(8), r"shape \(8,\)"),
        ("not numbers", "not an array of numbers"),
    ],
)
def test_malformed_trajectories_are_parameter_errors(line_scenario, bad, match):
    with pytest.raises(ParameterError, match=match):
        evaluate(line_scenario, bad)


def test_nan_names_the_slot(line_scenario):
    q = _line(line_scenario)
    q[2, 1] = np.nan
    with pytest.raises(ParameterError, match=r"slot 3 is \[.*nan\]"):
        evaluate(line_scenario, q)


def test_an_altitude_column_must_be_the_scenarios(line_scenario):
    sc = line_scenario
    q3 = np.column_stack([_line(sc), np.full(sc.num_slots, sc.altitude)])
    np.testing.assert_array_equal(trajectory_positions(sc, q3), _line(sc))
    assert evaluate(sc, q3).rate == evaluate(sc, _line(sc)).rate
    q3[4, 2] = 41.0
    with pytest.raises(ParameterError, match="altitude 41 m in slot 5"):
        evaluate(sc, q3)


def test_not_a_scenario_is_a_parameter_error():
    with pytest.raises(ParameterError, match="Scenario"):
        evaluate({"users": []}, np.zeros((8, 2)))


def test_certify_gives_a_bound_above_the_rate_and_the_gap(line_scenario):
    sc = line_scenario.replace(gain_threshold=1e-5)
    ev = evaluate(sc, _line(sc), certify=True)
    assert ev.ok and ev.upper_bound >= ev.rate
    assert ev.gap == pytest.approx((ev.upper_bound - ev.rate) / ev.rate)
    data = ev.to_dict()
    assert set(data) == {"ok", "rate", "upper_bound", "gap", "violations", "validation", "solution"}
    assert data["solution"]["scheme"] == "user"


def test_an_invalid_trajectory_has_no_gap_and_a_strict_json(line_scenario):
    import json

    sc = line_scenario
    q = _line(sc)
    q[0] += 1.0
    ev = evaluate(sc, q)
    assert ev.gap is None
    text = json.dumps(ev.to_dict(), allow_nan=False)
    assert '"constraint": "start"' in text
    assert "start at slot 1" in str(ev)
