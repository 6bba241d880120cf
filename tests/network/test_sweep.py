"""One sweep engine for both models: network rows equal direct solves, serially and on 2
workers; resume from the cache; a reproducible seed axis and its confidence intervals."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from ipsac import ParameterError, SystemParams
from ipsac.engine.run import (
    SweepResult,
    confidence_interval,
    seed_summary,
    sweep,
)
from ipsac.network import Scenario, solve
from ipsac.network.sweep import NETWORK_RESULT_COLUMNS, random_placement

# Tiny scenario: 20 slots of 1 s in one frame; SF solves in well under a second.
BASE = Scenario(duration=20.0, frame_length=20.0, slot=1.0)
GRID = {"gain_threshold": [2e-5, 6e-5], "start": [(270.0, 200.0), (300.0, 200.0)]}
SCHEMES = ("straight-flight",)
AREA = (150.0, -50.0, 650.0, 450.0)


def _without_seconds(res: SweepResult) -> SweepResult:
    return dataclasses.replace(res, rows=tuple({**r, "seconds": 0.0} for r in res.rows))


@pytest.fixture(scope="module")
def serial() -> SweepResult:
    return sweep(BASE, GRID, SCHEMES, workers=1, progress=False)


def test_network_rows_equal_direct_solves(serial):
    assert serial.columns == Scenario.field_names() + NETWORK_RESULT_COLUMNS
    assert serial.inputs["model"] == "network"
    i = 0
    for gamma in GRID["gain_threshold"]:
        for start in GRID["start"]:
            row = serial.rows[i]
            sc = BASE.replace(gain_threshold=gamma, start=start)
            assert row["gain_threshold"] == gamma and tuple(row["start"]) == start
            assert row["status"] == "ok" and row["valid"] is True
            assert row["average_rate"] == solve(sc, "straight-flight").average_rate
            assert math.isnan(row["upper_bound"])  # SF has no certificate
            i += 1


@pytest.mark.slow
def test_two_workers_give_the_same_rows(serial):
    parallel = sweep(BASE, GRID, SCHEMES, workers=2, progress=False)
    assert _without_seconds(parallel) == _without_seconds(serial)


def test_csv_round_trip_keeps_points(serial, tmp_path):
    path = serial.to_csv(tmp_path / "net.csv")
    back = SweepResult.from_csv(path)
    assert back == serial
    assert back.rows[1]["start"] == [300.0, 200.0]
    assert back.rows[0]["users"] == [list(u) for u in BASE.users]


def test_resume_from_cache_solves_only_missing(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    first = sweep(
        BASE, {"gain_threshold": [2e-5]}, SCHEMES, workers=1, progress=False, cache_dir=cache
    )
    assert first.cached == 0 and first.tasks == 1
    import ipsac.network.sweep as net

    calls = []
    real = net.run_network_task

    def counting(sc, scheme, options):
        calls.append(scheme)
        return real(sc, scheme, options)

    monkeypatch.setattr(net, "run_network_task", counting)
    again = sweep(
        BASE, {"gain_threshold": [2e-5, 6e-5]}, SCHEMES, workers=1, progress=False, cache_dir=cache
    )
    assert again.cached == 1 and calls == ["straight-flight"]  # only the new point
    assert again.rows[0]["average_rate"] == first.rows[0]["average_rate"]


def test_letter_sweep_is_unchanged():
    res = sweep(
        SystemParams(duration=50.0),
        {"frame_length": [5.0]},
        ["upper-bound"],
        workers=1,
        progress=False,
    )
    assert "model" not in res.inputs and res.columns[-5:][0] == "scheme"


def test_bad_network_specs():
    with pytest.raises(ParameterError, match="unknown parameter 'antennas'"):
        sweep(BASE, {"antennas": [4]}, SCHEMES, workers=1)
    with pytest.raises(ParameterError, match="unknown scheme 'proposed'"):
        sweep(BASE, None, ["proposed"], workers=1)
    with pytest.raises(ParameterError, match="seed"):
        sweep(BASE, {"seed": [0, -1]}, SCHEMES, workers=1)
    with pytest.raises(ParameterError, match="placement"):
        sweep(BASE, {"gain_threshold": [2e-5]}, SCHEMES, workers=1, placement={"area": AREA})
    with pytest.raises(ParameterError, match="only the network model"):
        sweep(SystemParams(), {"frame_length": [5.0]}, ["upper-bound"], placement={"area": AREA})


# ------------------------------------------------------------------- seed axis
def test_random_placement_is_reproducible_and_follows_its_rule():
    a, b = random_placement(BASE, 7, area=AREA), random_placement(BASE, 7, area=AREA)
    assert a == b and a != random_placement(BASE, 8, area=AREA)
    radius = 0.9 * float(np.min(BASE.sensing_radius))
    c = (np.array(BASE.start) + np.array(BASE.end)) / 2
    for seed in range(30):
        sc = random_placement(BASE, seed, area=AREA)
        for xy in (sc.user_xy, sc.target_xy):
            assert np.all(xy >= np.array(AREA[:2])) and np.all(xy <= np.array(AREA[2:]))
        assert np.all(np.hypot(*(sc.target_xy - c).T) <= radius)
        # every target sensible from the midpoint, by the model's own test
        from ipsac.network import model

        assert model.sensing_feasible(sc, c).all()


def test_seed_axis_reproducible_and_kept_in_csv(tmp_path):
    grid = {"gain_threshold": [2e-5, 6e-5], "seed": [0, 1, 2]}
    res = sweep(BASE, grid, SCHEMES, workers=1, progress=False, placement={"area": AREA})
    again = sweep(BASE, grid, SCHEMES, workers=1, progress=False, placement={"area": AREA})
    assert _without_seconds(res) == _without_seconds(again)
    assert res.columns[len(Scenario.field_names())] == "seed"
    assert [r["seed"] for r in res.rows] == [0, 1, 2, 0, 1, 2]
    # common random numbers: a seed's placement is the same at every Gamma
    assert res.rows[0]["targets"] == res.rows[3]["targets"]
    assert res.rows[0]["targets"] != res.rows[1]["targets"]
    radius = res.inputs["placement"]["radius"]
    assert radius == pytest.approx(
        0.9 * float(np.min(BASE.replace(gain_threshold=6e-5).sensing_radius))
    )
    # the row's placement is the rule's, and its rate is the direct solve's
    sc = random_placement(BASE.replace(gain_threshold=6e-5), 1, area=AREA, radius=radius)
    assert res.rows[4]["targets"] == [list(t) for t in sc.targets]
    assert res.rows[4]["average_rate"] == solve(sc, "straight-flight").average_rate
    back = SweepResult.from_csv(res.to_csv(tmp_path / "mc.csv"))
    assert [r["seed"] for r in back.rows] == [0, 1, 2, 0, 1, 2] and back == res

    summary = seed_summary(res)
    assert [(s["gain_threshold"], s["scheme"]) for s in summary] == [
        (2e-5, "straight-flight"),
        (6e-5, "straight-flight"),
    ]
    # hand computation of the 95% CI: t_{0.975, 2} = 4.302652729749464 (tables)
    x = np.array([r["average_rate"] for r in res.rows[3:]])
    mean = x.sum() / 3
    s = math.sqrt(((x - mean) ** 2).sum() / 2)
    half = 4.302652729749464 * s / math.sqrt(3)
    got = summary[1]
    assert got["n"] == 3 and got["n_missing"] == 0
    assert got["mean"] == pytest.approx(mean, rel=1e-12)
    assert got["ci_low"] == pytest.approx(mean - half, rel=1e-10)
    assert got["ci_high"] == pytest.approx(mean + half, rel=1e-10)


def test_confidence_interval_by_hand():
    # n = 5: t_{0.975, 4} = 2.7764451051977987; mean 3, s^2 = 2.5
    ci = confidence_interval([1.0, 2.0, 3.0, 4.0, 5.0, float("nan")])
    assert ci.n == 5 and ci.mean == 3.0
    assert ci.half_width == pytest.approx(2.7764451051977987 * math.sqrt(2.5 / 5), rel=1e-12)
    one = confidence_interval([2.0])
    assert one.low == one.high == one.mean == 2.0
    assert math.isnan(confidence_interval([]).mean)
    with pytest.raises(ParameterError, match="level"):
        confidence_interval([1.0, 2.0], level=1.5)


def test_seed_summary_needs_a_seed_axis(serial):
    with pytest.raises(ParameterError, match="seed"):
        seed_summary(serial)


def test_placement_json_recorded(tmp_path):
    res = sweep(
        BASE,
        {"seed": [0]},
        SCHEMES,
        workers=1,
        progress=False,
        placement={"area": AREA, "radius": 50.0},
    )
    assert res.inputs["placement"]["radius"] == 50.0
    text = res.to_csv(tmp_path / "p.csv").read_text()
    assert json.loads(
        text.splitlines()[
            [ln.startswith("# placement") for ln in text.splitlines()].index(True)
        ].split(": ", 1)[1]
    )["area"] == list(AREA)
