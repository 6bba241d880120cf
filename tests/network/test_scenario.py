"""ipsac.network.Scenario: defaults, derived values, round trips, errors that name the field."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ipsac import ParameterError
from ipsac.network import Scenario


def test_defaults_and_derived():
    sc = Scenario()
    assert (sc.num_users, sc.num_targets, sc.antennas) == (4, 4, 16)
    assert (sc.num_slots, sc.num_frames, sc.slots_per_frame) == (320, 4, 80)
    assert sc.step == pytest.approx(7.5)
    assert sc.gamma0 == pytest.approx(1e7, rel=1e-12)
    assert sc.user_xy.shape == (4, 2) and sc.target_xy.shape == (4, 2)
    assert sc.thresholds.tolist() == [6e-5] * 4
    # the page: with Gamma = 6e-5 a target can be sensed within 158.3 m horizontally
    r = math.sqrt(16 * 0.1 / 6e-5 - 40.0**2)
    np.testing.assert_allclose(sc.sensing_radius, r, rtol=1e-12)
    assert round(r, 1) == 158.3
    assert sc.start == (270.0, 200.0) and sc.end == (530.0, 200.0)


def test_frozen_and_replace():
    sc = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.altitude = 50.0  # type: ignore[misc]
    sc2 = sc.replace(users=[[0, 0], [10, 10]], gain_threshold=[1e-5, 2e-5, 3e-5, 4e-5])
    assert sc2.users == ((0.0, 0.0), (10.0, 10.0))
    assert sc2.thresholds.tolist() == [1e-5, 2e-5, 3e-5, 4e-5]
    with pytest.raises(ParameterError, match="unknown scenario field"):
        sc.replace(altitud=3)


def test_dict_and_toml_round_trip(tmp_path):
    sc = Scenario(users=((1, 2), (3, 4)), gain_threshold=(1e-5, 0, 2e-5, 3e-5), min_rate=0.5)
    assert Scenario.from_dict(sc.to_dict()) == sc
    assert set(sc.to_dict()) == set(Scenario.field_names())
    path = tmp_path / "s.toml"
    path.write_text("users = [[1, 2], [3, 4]]\ngain_threshold = [1e-5, 0, 2e-5, 3e-5]\nmin_rate = 0.5\n")
    assert Scenario.from_toml(path) == sc
    path.write_text("[scenario]\nduration = 40\n")
    assert Scenario.from_toml(path).num_frames == 2
    path.write_text("duration = \n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        Scenario.from_toml(path)
    with pytest.raises(ParameterError, match="cannot read"):
        Scenario.from_toml(tmp_path / "missing.toml")


@pytest.mark.parametrize("changes, field", [
    ({"duration": 50.0}, "duration"),            # not a whole number of 20 s frames
    ({"slot": 0.3}, "frame_length"),             # 20 s is not a whole number of 0.3 s slots
    ({"frame_length": 0.5, "duration": 80.0, "slot": 0.25}, "frame_length"),  # 2 slots < 4 targets
    ({"gain_threshold": 1e-3}, "gain_threshold"),  # M P / H^2 = 1e-3: exactly at the limit is fine...
    ({"gain_threshold": 1.1e-3}, "gain_threshold"),
    ({"gain_threshold": [1e-5, 1e-5]}, "gain_threshold"),
    ({"gain_threshold": -1.0}, "gain_threshold"),
    ({"end": (5000.0, 200.0)}, "end"),
    ({"end": (1.0,)}, "end"),
    ({"users": []}, "users"),
    ({"users": [[0, 0], [1, "a"]]}, "users[1]"),
    ({"targets": "abc"}, "targets"),
    ({"antennas_x": 2.5}, "antennas_x"),
    ({"antennas_y": 0}, "antennas_y"),
    ({"altitude": -1.0}, "altitude"),
    ({"max_speed": float("nan")}, "max_speed"),
    ({"min_rate": -0.1}, "min_rate"),
    ({"pathloss_exponent": 0}, "pathloss_exponent"),
    ({"noise_db": True}, "noise_db"),
])
def test_bad_input_names_the_field(changes, field):
    if changes == {"gain_threshold": 1e-3}:
        assert Scenario(**changes).sensing_radius.tolist() == [0.0] * 4
        return
    with pytest.raises(ParameterError) as err:
        Scenario(**changes)
    assert str(err.value).startswith(field + ":") or f"{field}:" in str(err.value)


def test_error_says_what_to_change():
    with pytest.raises(ParameterError, match="lower gain_threshold"):
        Scenario(gain_threshold=2e-3)
    with pytest.raises(ParameterError, match="raise duration or max_speed"):
        Scenario(end=(5000.0, 200.0))
    with pytest.raises(ParameterError, match="change duration or frame_length"):
        Scenario(duration=30.0)


def test_end_reachable_boundary():
    # N - 1 = 319 moves of 7.5 m: exactly reachable at 2392.5 m
    sc = Scenario(start=(0.0, 0.0), end=(319 * 7.5, 0.0))
    assert sc.num_slots == 320
    with pytest.raises(ParameterError, match="end"):
        Scenario(start=(0.0, 0.0), end=(319 * 7.5 + 0.01, 0.0))


def test_integers_become_floats():
    sc = Scenario(altitude=40, users=[[250, 400]], gain_threshold=0)
    assert isinstance(sc.altitude, float) and isinstance(sc.users[0][0], float)
    assert sc.sensing_radius.tolist() == [math.inf] * 4


def test_from_toml_rejects_non_utf8_files_with_a_parameter_error(tmp_path):
    # The letter's SystemParams.from_toml had this check and the Scenario's copy lacked
    # it (an internal error, exit 1, from the CLI); both now share ipsac.paramset.
    path = tmp_path / "utf16.toml"
    path.write_bytes('altitude = 50\n'.encode("utf-16"))
    with pytest.raises(ParameterError, match="not UTF-8"):
        Scenario.from_toml(path)
    table = tmp_path / "table.toml"
    table.write_text("[scenario]\naltitude = 50\n", encoding="utf-8")
    assert Scenario.from_toml(table).altitude == 50
