"""The validator catches every kind of broken solution, and passes sound ones."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

import ipsac
from ipsac.letter.solution import Solution

P = ipsac.SystemParams(duration=50.0)


@pytest.fixture(scope="module")
def good():
    return ipsac.solve(P, "proposed")


def failed(sol):
    return {c.name for c in ipsac.validate(sol).failed}


def rebuild(sol, **changes):
    """A copy of ``sol`` with fields changed, its rate recomputed by Solution.build."""
    fields = dict(times=sol.times, positions=sol.positions, sensing=sol.sensing)
    fields.update(changes)
    return Solution.build(
        sol.params,
        sol.scheme,
        fields["times"],
        fields["positions"],
        fields["sensing"],
        free_endpoints=sol.free_endpoints,
    )


def test_sound_solution_passes(good):
    report = ipsac.validate(good)
    assert report.ok, str(report)
    assert_allclose(report.recomputed_rate, good.average_rate, rtol=1e-9)
    assert {c.name for c in report.checks} >= {
        "speed",
        "start",
        "end",
        "frames",
        "hover",
        "power",
        "sensing gain",
        "snr",
        "rate",
    }


def test_speed_violation(good):
    x = good.positions.copy()
    i = int(np.argmax(np.abs(np.diff(x)) > 0)) + 1
    x[i] += np.sign(x[i] - x[i - 1]) * 1.0  # the segment into x[i] was at V_max
    assert "speed" in failed(rebuild(good, positions=x))


def test_wrong_endpoints(good):
    bad = dataclasses.replace(good, params=good.params.replace(start=good.params.x_start + 5.0))
    assert "start" in failed(bad)
    bad = dataclasses.replace(good, params=good.params.replace(end=good.params.x_end - 5.0))
    assert "end" in failed(bad)


def test_missing_sensing_interval(good):
    assert "frames" in failed(rebuild(good, sensing=good.sensing[:3] + good.sensing[4:]))


def test_sensing_interval_too_short(good):
    s = list(good.sensing)
    s[2] = dataclasses.replace(s[2], end=s[2].start + 0.5 * P.sensing_time)
    assert "frames" in failed(rebuild(good, sensing=tuple(s)))


def test_sensing_while_moving(good):
    s = list(good.sensing)
    s[0] = dataclasses.replace(s[0], start=s[0].start + 1.0, end=s[0].end + 1.0)
    assert "hover" in failed(rebuild(good, sensing=tuple(s)))


def test_power_violation(good):
    s = list(good.sensing)
    s[1] = dataclasses.replace(s[1], precoder=1.01 * s[1].precoder)
    assert "power" in failed(rebuild(good, sensing=tuple(s)))


def test_sensing_gain_violation(good):
    # MRT to the user does not meet the beam pattern gain at the sensing position.
    s = list(good.sensing)
    w = ipsac.mrt_precoder(P, s[1].position, 0.0)
    assert (
        ipsac.beam_pattern_gain(P, s[1].position, w, P.target_distance)
        < ((P.target_distance - s[1].position) ** 2 + P.altitude**2) * P.gain_threshold
    )
    s[1] = dataclasses.replace(s[1], precoder=w)
    assert "sensing gain" in failed(rebuild(good, sensing=tuple(s)))


def test_reported_snr_mismatch(good):
    s = list(good.sensing)
    s[1] = dataclasses.replace(s[1], snr=1.001 * s[1].snr)
    assert "snr" in failed(rebuild(good, sensing=tuple(s)))


def test_misreported_rate(good):
    bad = dataclasses.replace(good, average_rate=good.average_rate * (1 + 1e-7))
    assert failed(bad) == {"rate"}


def test_free_endpoints_skip_the_endpoint_check():
    ub = ipsac.solve(P, "upper-bound")
    report = ipsac.validate(ub)
    assert report.ok
    assert "skipped" in {c.name: c.detail for c in report.checks}["endpoints"]


def test_report_serializes(good):
    d = ipsac.validate(good).to_dict()
    assert d["ok"] is True and all({"name", "ok", "detail"} <= set(c) for c in d["checks"])
    assert "valid" in str(ipsac.validate(good))
