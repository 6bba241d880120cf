"""Validation, defaults, (de)serialisation and derived quantities of SystemParams."""

from __future__ import annotations

import dataclasses
import math

import pytest

import ipsac
from ipsac import ParameterError, SystemParams


# ------------------------------------------------------------------ defaults
def test_defaults_are_section_iv_values():
    # Section IV: P_max = 0.1 W, beta0 = -30 dB, sigma^2 = -100 dB, Γ̃ = 6e-5,
    # T = 500 s, T_f = 5 s, tau0 = 0.1 s, M = 10, V_max = 30 m/s, H = 50 m,
    # D = 400 m, x_I = x_F = D; the paper's array convention is the default.
    p = SystemParams()
    assert p.max_power == 0.1
    assert p.beta0_db == -30.0
    assert p.noise_db == -100.0
    assert p.gain_threshold == 6e-5
    assert p.duration == 500.0
    assert p.frame_length == 5.0
    assert p.sensing_time == 0.1
    assert p.antennas == 10 and isinstance(p.antennas, int)
    assert p.max_speed == 30.0
    assert p.altitude == 50.0
    assert p.target_distance == 400.0
    assert p.x_start == 400.0 and p.x_end == 400.0
    assert p.array == "vertical"


def test_params_are_frozen():
    p = SystemParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.altitude = 60.0  # type: ignore[misc]


# ------------------------------------------------------------ bad parameters
BAD = [
    pytest.param({"altitude": 0.0}, "altitude", id="altitude-zero"),
    pytest.param({"altitude": -50.0}, "altitude", id="altitude-negative"),
    pytest.param({"antennas": 0}, "antennas", id="antennas-zero"),
    pytest.param({"antennas": -3}, "antennas", id="antennas-negative"),
    pytest.param({"antennas": 2.5}, "antennas", id="antennas-non-integer"),
    pytest.param({"antennas": True}, "antennas", id="antennas-bool"),
    pytest.param({"altitude": True}, "altitude", id="altitude-bool"),
    pytest.param({"altitude": "50"}, "altitude", id="altitude-string"),
    pytest.param({"antennas": "10"}, "antennas", id="antennas-string"),
    pytest.param({"max_power": math.nan}, "max_power", id="max_power-nan"),
    pytest.param({"beta0_db": math.nan}, "beta0_db", id="beta0_db-nan"),
    pytest.param({"max_speed": math.inf}, "max_speed", id="max_speed-inf"),
    pytest.param({"noise_db": -math.inf}, "noise_db", id="noise_db-minus-inf"),
    pytest.param({"sensing_time": 6.0}, "sensing_time", id="sensing_time-above-frame"),
    pytest.param({"duration": 501.0}, "duration", id="duration-not-multiple"),
    pytest.param({"duration": 2.5}, "duration", id="duration-shorter-than-frame"),
    pytest.param({"array": "diagonal"}, "array", id="array-orientation"),
    pytest.param({"target_distance": -1.0}, "target_distance", id="target_distance-negative"),
    pytest.param({"gain_threshold": -1e-5}, "gain_threshold", id="gain_threshold-negative"),
    pytest.param({"start": "left"}, "start", id="start-string"),
    pytest.param({"end": math.nan}, "end", id="end-nan"),
]


@pytest.mark.parametrize(("changes", "field"), BAD)
def test_bad_parameter_is_rejected_with_its_name(changes, field):
    with pytest.raises(ParameterError, match=rf"\b{field}\b") as info:
        SystemParams(**changes)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, ipsac.IpsacError)


@pytest.mark.parametrize(("changes", "field"), BAD)
def test_bad_parameter_is_rejected_by_replace_and_from_dict(changes, field):
    with pytest.raises(ParameterError, match=rf"\b{field}\b"):
        SystemParams().replace(**changes)
    with pytest.raises(ParameterError, match=rf"\b{field}\b"):
        SystemParams.from_dict(changes)


def test_unknown_name_in_from_dict():
    with pytest.raises(ParameterError, match="altitud") as info:
        SystemParams.from_dict({"altitud": 60.0})
    assert isinstance(info.value, ValueError)


def test_unknown_name_in_replace():
    with pytest.raises(ParameterError, match="frame_len") as info:
        SystemParams().replace(frame_len=2.0)
    assert isinstance(info.value, ValueError)


def test_from_dict_rejects_a_non_mapping():
    with pytest.raises(ParameterError):
        SystemParams.from_dict([("altitude", 60.0)])  # type: ignore[arg-type]


def test_integral_float_antennas_is_accepted_as_int():
    p = SystemParams(antennas=16.0)
    assert p.antennas == 16 and isinstance(p.antennas, int)


def test_integer_values_become_floats():
    p = SystemParams(altitude=60, duration=500, frame_length=5)
    assert isinstance(p.altitude, float) and p.altitude == 60.0
    assert p.frames == 100


def test_boundary_values_are_accepted():
    # tau0 = T_f, D = 0 and Γ̃ = 0 are allowed.
    p = SystemParams(sensing_time=5.0, target_distance=0.0, gain_threshold=0.0)
    assert p.sensing_time == p.frame_length
    assert p.sensing_radius == math.inf


# ------------------------------------------------------- (de)serialisation
def test_to_dict_from_dict_round_trip():
    p = SystemParams(
        antennas=12,
        altitude=80.0,
        gain_threshold=1e-4,
        frame_length=2.0,
        start=100.0,
        end=-20.0,
        array="horizontal",
    )
    d = p.to_dict()
    assert set(d) == set(SystemParams.field_names())
    assert SystemParams.from_dict(d) == p
    assert SystemParams.from_dict(SystemParams().to_dict()) == SystemParams()


def test_replace_changes_only_the_given_field():
    p = SystemParams().replace(frame_length=2.0)
    assert p.frame_length == 2.0
    assert p.frames == 250
    assert p.replace(frame_length=5.0) == SystemParams()


def test_from_toml_top_level(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(
        'frame_length = 2.0\ngain_threshold = 1e-4\nantennas = 16\narray = "horizontal"\n'
    )
    p = SystemParams.from_toml(path)
    assert p == SystemParams(frame_length=2.0, gain_threshold=1e-4, antennas=16, array="horizontal")


def test_from_toml_params_table(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text("[params]\naltitude = 80\nstart = 0.0\n")
    p = SystemParams.from_toml(str(path))
    assert p.altitude == 80.0 and p.x_start == 0.0 and p.x_end == p.target_distance


def test_from_toml_unknown_name(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text("altitude = 80\nspeed = 3\n")
    with pytest.raises(ParameterError, match="speed"):
        SystemParams.from_toml(path)


def test_from_toml_bad_value(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text("antennas = 0\n")
    with pytest.raises(ParameterError, match="antennas"):
        SystemParams.from_toml(path)


def test_from_toml_unreadable_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ParameterError, match="nope.toml") as info:
        SystemParams.from_toml(missing)
    assert isinstance(info.value, ValueError)
    with pytest.raises(ParameterError):
        SystemParams.from_toml(tmp_path)  # a directory


def test_from_toml_invalid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("altitude = = 3\n[params\n")
    with pytest.raises(ParameterError, match="TOML") as info:
        SystemParams.from_toml(path)
    assert isinstance(info.value, ValueError)


# ------------------------------------------------------- derived quantities
def test_frames():
    assert SystemParams().frames == 500 // 5
    assert SystemParams(duration=300.0, frame_length=0.5).frames == 600
    # T = L T_f must hold up to rounding only: 0.1 * 3 is not exactly 0.3.
    assert SystemParams(duration=0.3, frame_length=0.1, sensing_time=0.05).frames == 3


def test_linear_scale_quantities():
    p = SystemParams()
    # beta0 = -30 dB = 1e-3, sigma^2 = -100 dB = 1e-10, gamma0 = beta0 / sigma^2 = 1e7.
    assert p.beta0 == pytest.approx(1e-3, rel=1e-12)
    assert p.noise_power == pytest.approx(1e-10, rel=1e-12)
    assert p.gamma0 == pytest.approx(1e7, rel=1e-12)
    q = SystemParams(beta0_db=-40.0, noise_db=-90.0)
    assert q.gamma0 == pytest.approx(1e-4 / 1e-9, rel=1e-12)
    assert q.gamma0 == pytest.approx(q.beta0 / q.noise_power, rel=1e-12)


def test_sensing_interval_by_hand():
    p = SystemParams()
    # Feasible iff M P_max / ((D - x)^2 + H^2) >= Γ̃, i.e. |D - x| <= r.
    m, power, gamma, h, d = 10, 0.1, 6e-5, 50.0, 400.0
    r = math.sqrt(m * power / gamma - h**2)
    assert p.sensing_radius == pytest.approx(r, rel=1e-12)
    lo, hi = p.sensing_interval
    assert lo == pytest.approx(d - r, rel=1e-12)
    assert hi == pytest.approx(d + r, rel=1e-12)
    assert p.max_gain_threshold == pytest.approx(m * power / h**2, rel=1e-12)
    # At the ends the gain constraint holds with equality.
    for x in (lo, hi):
        assert m * power / ((d - x) ** 2 + h**2) == pytest.approx(gamma, rel=1e-12)


def test_sensing_interval_other_values():
    p = SystemParams(
        antennas=4, max_power=0.5, gain_threshold=1e-4, altitude=100.0, target_distance=250.0
    )
    r = math.sqrt(4 * 0.5 / 1e-4 - 100.0**2)
    assert p.sensing_interval == pytest.approx((250.0 - r, 250.0 + r), rel=1e-12)


def test_sensing_interval_empty_when_threshold_too_high():
    p = SystemParams(gain_threshold=1.01 * 10 * 0.1 / 50.0**2)
    assert math.isnan(p.sensing_radius)
    lo, hi = p.sensing_interval
    assert math.isnan(lo) and math.isnan(hi)
    # Just below M P_max / H^2 the interval shrinks to a neighbourhood of D.
    gamma = (1.0 - 1e-6) * 10 * 0.1 / 50.0**2
    q = SystemParams(gain_threshold=gamma)
    assert q.sensing_radius == pytest.approx(math.sqrt(10 * 0.1 / gamma - 50.0**2), rel=1e-6)


def test_start_and_end_resolution():
    p = SystemParams(start=10.0, end=None, target_distance=300.0)
    assert p.x_start == 10.0 and p.x_end == 300.0


def test_sensing_radius_at_the_largest_feasible_threshold_is_zero():
    # r^2 = M P / Γ - H^2 rounds to about -9e-13 for this scenario; the single feasible
    # position D must still be reported (model.sensing_feasible says D is feasible).
    p = ipsac.SystemParams(antennas=13, max_power=0.9795500624551693, altitude=88.43843885936535)
    p = p.replace(gain_threshold=p.max_gain_threshold)
    assert p.sensing_radius == 0.0
    assert p.sensing_interval == (p.target_distance, p.target_distance)
    assert bool(ipsac.sensing_feasible(p, p.target_distance))


def test_toml_with_params_table_and_top_level_keys_is_rejected(tmp_path):
    f = tmp_path / "both.toml"
    f.write_text("altitude = 60.0\n[params]\nantennas = 4\n")
    with pytest.raises(ipsac.ParameterError, match="top-level"):
        ipsac.SystemParams.from_toml(f)
