"""NetworkSolution: construction, derived values, JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from ipsac import ParameterError
from ipsac.network import NetworkSolution, Scenario, schedule
from ipsac.network import model as nm
from ipsac.network.schemes.benchmarks import straight_flight_trajectory


@pytest.fixture(scope="module")
def sf():
    sc = Scenario(duration=40.0)
    return NetworkSolution.from_trajectory(
        sc, "straight-flight", straight_flight_trajectory(sc), {"iterations": 0}
    )


def test_from_trajectory(sf):
    sc = sf.scenario
    s = schedule(sc, sf.q)
    assert_array_equal(sf.user, s.user)
    assert sf.average_rate == pytest.approx(s.average_rate)
    assert sf.precoder.shape == (sc.num_slots, sc.antennas)
    assert_allclose(np.sum(np.abs(sf.precoder) ** 2, axis=1), sc.max_power, rtol=1e-12)
    # user_frame_rates from the definition
    ref = np.zeros((sc.num_frames, sc.num_users))
    for n in range(sc.num_slots):
        if sf.user[n] >= 0:
            ref[n // sc.slots_per_frame, sf.user[n]] += sf.rate[n] / sc.slots_per_frame
    assert_allclose(sf.user_frame_rates, ref, rtol=1e-13)
    assert sf.sensing_slots.size == sc.num_frames * sc.num_targets
    assert "scheduling_seconds" in sf.info and sf.info["iterations"] == 0


def test_json_round_trip_is_exact(sf):
    text = sf.to_json()
    back = NetworkSolution.from_json(text)
    assert back.scenario == sf.scenario and back.scheme == sf.scheme
    for name in ("q", "user", "target", "precoder", "rate"):
        assert_array_equal(getattr(back, name), getattr(sf, name))
    data = json.loads(text)
    assert set(data) >= {"scheme", "scenario", "average_rate", "slots", "user_frame_rates", "info"}
    assert set(data["slots"]) >= {"q", "user", "target", "precoder"}
    assert set(data["slots"]["precoder"]) == {"re", "im"}
    assert set(data["scenario"]) == set(Scenario.field_names())
    assert "certificate" not in data


def test_certificate_and_own_schedule(sf):
    sc = sf.scenario
    own = (np.zeros(sc.num_slots, int), sf.target.copy())  # always serve user 0
    sol = NetworkSolution.from_trajectory(
        sc, "x", sf.q, own_schedule=own, certificate={"upper_bound": 20.0, "gap": 0.5}
    )
    assert sol.info["scheduling_gain"] == pytest.approx(
        sol.average_rate - sol.info["own_schedule_rate"]
    )
    assert sol.info["scheduling_gain"] > 0
    back = NetworkSolution.from_json(sol.to_json())
    assert back.certificate == {"upper_bound": 20.0, "gap": 0.5}


def test_arrays_are_read_only_and_shapes_checked(sf):
    with pytest.raises(ValueError):
        sf.rate[0] = 1.0
    with pytest.raises(ParameterError, match="rate"):
        NetworkSolution(sf.scenario, "x", sf.q, sf.user, sf.target, sf.precoder, sf.rate[:-1])
    with pytest.raises(ParameterError, match="malformed"):
        NetworkSolution.from_dict({"scheme": "x"})
    with pytest.raises(ParameterError, match="JSON"):
        NetworkSolution.from_json("{")


def test_slot_precoders_meet_sensing(sf):
    sc = sf.scenario
    s = sf.sensing_slots
    d2 = sc.altitude**2 + np.sum((sf.q[s] - sc.target_xy[sf.target[s]]) ** 2, axis=1)
    gain = np.array(
        [nm.beam_pattern_gain(sc, sf.q[i], sf.precoder[i], sc.target_xy[sf.target[i]]) for i in s]
    )
    assert np.all(gain / d2 >= sc.thresholds[sf.target[s]] * (1 - 1e-10))


def test_from_dict_refuses_what_a_cast_or_broadcast_would_change(sf):
    sc = sf.scenario
    good = json.loads(sf.to_json())

    def changed(edit):
        data = json.loads(json.dumps(good))
        edit(data["slots"])
        return data

    # im of shape (N, 1) broadcast against re (N, M) before
    bad = changed(lambda s: s["precoder"].update(im=[[0.0] for _ in range(sc.num_slots)]))
    with pytest.raises(
        ParameterError, match=r"precoder: im has shape \(160, 1\); expected \(160, 16\)"
    ):
        NetworkSolution.from_dict(bad)
    # a user index of 0.5 was truncated to 0
    bad = changed(lambda s: s["user"].__setitem__(3, 0.5))
    with pytest.raises(ParameterError, match="user: got 0.5; indices must be integers"):
        NetworkSolution.from_dict(bad)
    bad = changed(lambda s: s["target"].__setitem__(0, "a"))
    with pytest.raises(ParameterError, match="target"):
        NetworkSolution.from_dict(bad)
    # an integral float is an index
    ok = changed(lambda s: s["user"].__setitem__(3, 2.0))
    assert NetworkSolution.from_dict(ok).user[3] == 2
    for data in (None, "x", [1, 2]):
        with pytest.raises(ParameterError, match="expected a mapping"):
            NetworkSolution.from_dict(data)


def test_the_constructor_refuses_fractional_indices_and_ragged_arrays(sf):
    user = sf.user.astype(float)
    user[0] = 1.5
    with pytest.raises(ParameterError, match="user: got 1.5"):
        NetworkSolution(sf.scenario, "x", sf.q, user, sf.target, sf.precoder, sf.rate)
    target = sf.target.astype(float)
    target[1] = np.nan
    with pytest.raises(ParameterError, match="target: got nan"):
        NetworkSolution(sf.scenario, "x", sf.q, sf.user, target, sf.precoder, sf.rate)
    with pytest.raises(ParameterError, match="rate: got complex"):
        NetworkSolution(sf.scenario, "x", sf.q, sf.user, sf.target, sf.precoder, sf.rate + 1j)
