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
    path.write_text(
        "users = [[1, 2], [3, 4]]\ngain_threshold = [1e-5, 0, 2e-5, 3e-5]\nmin_rate = 0.5\n"
    )
    assert Scenario.from_toml(path) == sc
    path.write_text("[scenario]\nduration = 40\n")
    assert Scenario.from_toml(path).num_frames == 2
    path.write_text("duration = \n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        Scenario.from_toml(path)
    with pytest.raises(ParameterError, match="cannot read"):
        Scenario.from_toml(tmp_path / "missing.toml")


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"duration": 50.0}, "duration"),  # not a whole number of 20 s frames
        ({"slot": 0.3}, "frame_length"),  # 20 s is not a whole number of 0.3 s slots
        (
            {"frame_length": 0.5, "duration": 80.0, "slot": 0.25},
            "frame_length",
        ),  # 2 slots < 4 targets
        (
            {"gain_threshold": 1e-3},
            "gain_threshold",
        ),  # M P / H^2 = 1e-3: exactly at the limit is fine...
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
    ],
)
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
    # it (an internal error, exit 1, from the CLI); both now share ipsac.core.paramset.
    path = tmp_path / "utf16.toml"
    path.write_bytes("altitude = 50\n".encode("utf-16"))
    with pytest.raises(ParameterError, match="not UTF-8"):
        Scenario.from_toml(path)
    table = tmp_path / "table.toml"
    table.write_text("[scenario]\naltitude = 50\n", encoding="utf-8")
    assert Scenario.from_toml(table).altitude == 50


# ----------------------------------------------------------- BOUNDS and sizes
@pytest.mark.parametrize(
    "changes, field",
    [
        # issue 18: these overflowed (exit 1, OverflowError) or printed RuntimeWarnings
        ({"beta0_db": 1e308}, "beta0_db"),
        ({"noise_db": -1e308}, "noise_db"),
        ({"altitude": 1e300}, "altitude"),
        ({"pathloss_exponent": 1000}, "pathloss_exponent"),
        ({"start": (1e300, 0.0)}, "start"),
        ({"end": (0.0, -1e300)}, "end"),
        ({"users": [[1e300, 0.0]]}, "users[0]"),
        ({"targets": [[0.0, 1e300]] * 4}, "targets[0]"),
        ({"max_power": 1e7}, "max_power"),
        ({"max_speed": 1e5}, "max_speed"),
        ({"min_rate": 1e4}, "min_rate"),
        ({"gain_threshold": 1e13}, "gain_threshold"),
        ({"gain_threshold": [0.0, 0.0, 0.0, 1e13]}, "gain_threshold"),
        ({"duration": 2e6, "frame_length": 2e6, "slot": 2e5}, "duration"),
        ({"slot": 1e-7, "frame_length": 1e-5, "duration": 1e-5}, "slot"),
        ({"antennas_x": 65}, "antennas_x"),
        ({"antennas_y": 1000}, "antennas_y"),
    ],
)
def test_values_beyond_the_bounds_name_the_field_and_the_range(changes, field):
    with pytest.raises(ParameterError) as err:
        Scenario(**changes)
    assert str(err.value).startswith(field + ":")
    assert "BOUNDS" in str(err.value) or "[1, 64]" in str(err.value)


def test_bounds_hold_the_limits_and_admit_their_ends():
    from ipsac.network import BOUNDS

    assert set(BOUNDS) - {"num_users", "num_targets", "num_slots"} <= set(Scenario.field_names())
    assert BOUNDS["beta0_db"] == (-200.0, 50.0) and BOUNDS["num_targets"][1] == 16
    Scenario(beta0_db=-200.0, noise_db=-300.0, gain_threshold=0.0)  # the ends themselves are valid
    Scenario(users=[[1e6, -1e6]], pathloss_exponent=10.0, gain_threshold=0.0)


@pytest.mark.parametrize(
    "changes, field, needle",
    [
        ({"slot": 1e-4, "duration": 20.0}, "slot", "N = 200000 slots; at most 100000"),  # N
        ({"users": [[float(i), 0.0] for i in range(65)]}, "users", "at most 64"),  # K
        (
            {"targets": [[float(i), 0.0] for i in range(17)], "gain_threshold": 0.0},
            "targets",
            "at most 16",
        ),  # J
        # N M = 3200 x 4096 precoder entries (210 MB) > 1e7
        (
            {"antennas_x": 64, "antennas_y": 64, "slot": 0.025},
            "antennas_x",
            "N M = 3200 slots x 4096",
        ),
        # N K J = 10000 x 64 x 16 > 1e7
        (
            {
                "users": [[float(i), 400.0] for i in range(64)],
                "targets": [[float(i), 100.0] for i in range(16)],
                "gain_threshold": 0.0,
                "slot": 0.008,
            },
            "users",
            "N K J = 10000 slots x 64 users x 16 targets",
        ),
    ],
)
def test_sizes_that_no_scheme_could_hold_are_refused(changes, field, needle):
    with pytest.raises(ParameterError, match=needle) as err:
        Scenario(**changes)
    assert str(err.value).startswith(field + ":")


def test_unknown_constructor_arguments_give_a_parameter_error():
    from ipsac import SystemParams

    with pytest.raises(ParameterError, match="unknown scenario field.*foo"):
        Scenario(foo=1)  # TypeError from the dataclass before
    with pytest.raises(ParameterError, match="positional"):
        Scenario(*range(18))
    with pytest.raises(ParameterError, match="users given by position and by name"):
        Scenario(((0.0, 0.0),), users=((1.0, 1.0),))
    with pytest.raises(ParameterError, match="unknown parameter"):
        SystemParams(foo=1)  # the letter's shares the wrapper
    assert Scenario(((0.0, 0.0),)).users == ((0.0, 0.0),)


@pytest.mark.parametrize(
    "path", [None, 987654, ["a.toml"]]
)  # an int was opened as a file descriptor
def test_from_toml_of_a_non_path_names_the_config(path):
    with pytest.raises(ParameterError, match="config: expected a path"):
        Scenario.from_toml(path)


# ----------------------------------------------------------- plausibility
@pytest.mark.parametrize(
    "changes, needle",
    [
        (
            {"altitude": 0.04, "gain_threshold": 0.0},
            r"altitude 0.04 m is under 1 m: km given for m\?",
        ),
        ({"beta0_db": 30.0}, r"beta0_db 30 dB is above 0 dB .*sign dropped"),
        ({"noise_db": -20.0}, r"noise_db -20 dB is above -30 dB .*0.01 W.*sign dropped"),
    ],
)
def test_implausible_values_warn_naming_the_field_and_the_likely_mistake(changes, needle):
    from ipsac.core.errors import PlausibilityWarning

    with pytest.warns(PlausibilityWarning, match=needle):
        sc = Scenario(**changes)
    assert len(sc.implausible()) == 1 and issubclass(PlausibilityWarning, UserWarning)


def test_plausible_values_do_not_warn():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc = Scenario(altitude=1.0, beta0_db=0.0, noise_db=-30.0, gain_threshold=0.0)
    assert sc.implausible() == () and Scenario().implausible() == ()
