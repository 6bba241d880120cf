"""A sample of ``bench/network/network_fuzz.py``: random scenarios through the schemes and the validator.

No returned solution may fail ``validate_network``, no exception other than
ParameterError, InfeasibleError or SolverError may escape, no solve may run into the
safety stop, and ``optimal``'s certified bound must be at least every scheme's
validated rate. The full runs (10,000 scenarios with the cheap schemes, and the
others) are the benchmark's; their results are in ``bench/results/``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parents[2] / "bench" / "network" / "network_fuzz.py"


@pytest.fixture(scope="module")
def fuzz():
    if not FUZZ.is_file():
        pytest.skip("bench/network/network_fuzz.py is not in this checkout")
    spec = importlib.util.spec_from_file_location("ipsac_bench_network_fuzz", FUZZ)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scenarios_are_reproducible_and_span_the_space(fuzz):
    assert fuzz.scenario(7, 3) == fuzz.scenario(7, 3)
    assert fuzz.scenario(7, 3) != fuzz.scenario(7, 4)
    draws = [fuzz.scenario(0, i) for i in range(400)]
    ks = {len(d["users"]) for d in draws}
    js = {len(d["targets"]) for d in draws}
    assert ks == set(range(1, 9)) and js == set(range(1, 9))
    assert {d["antennas_x"] for d in draws} == set(range(1, 9))
    heights = [d["altitude"] for d in draws]
    assert 20 <= min(heights) < 40 and 180 < max(heights) <= 200
    coords = [
        c for d in draws for p in d["users"] + d["targets"] + [d["start"], d["end"]] for c in p
    ]
    assert min(coords) >= -1e-9 and max(coords) <= 1000 + 1e-9
    assert any(d["min_rate"] == 0 for d in draws) and any(d["min_rate"] > 0 for d in draws)
    assert any(d["gain_threshold"] == 0 for d in draws)
    assert any(isinstance(d["gain_threshold"], list) for d in draws)


def test_cross_checks_flag_a_bound_below_a_rate_and_optimal_alone_infeasible(fuzz):
    def rec(i, scheme, outcome, rate=float("nan"), bound=float("nan")):
        return {"i": i, "scheme": scheme, "outcome": outcome, "rate": rate, "bound": bound}

    records = [
        rec(0, "optimal", "valid", 10.0, 10.5),
        rec(0, "penalty-sca", "valid", 10.6),
        rec(0, "straight-flight", "InfeasibleError"),
        rec(1, "optimal", "InfeasibleError"),
        rec(1, "fly-hover-fly", "valid", 3.0),
        rec(2, "optimal", "valid", 5.0, 5.0),
        rec(2, "low-complexity", "valid", 5.0),
    ]
    got = fuzz.cross_checks(records)
    assert got["bound_below_rate"] == [
        {"i": 0, "scheme": "penalty-sca", "rate": 10.6, "bound": 10.5}
    ]
    assert got["optimal_infeasible"] == [1]
    assert got["feasibility_splits"] == {
        "straight-flight infeasible where another solved": 1,
        "optimal infeasible where another solved": 1,
    }


@pytest.mark.slow
def test_sample_of_random_scenarios_with_the_cheap_schemes(fuzz):
    # The first 8 scenarios of seed 1 with N <= 150 slots (the full runs are the bench's).
    small = [i for i in range(80) if _slots(fuzz.scenario(1, i)) <= 150][:8]
    records = [r for i in small for r in fuzz.run_one(1, i, fuzz.CHEAP, timeout=300)]
    assert not [r for r in records if r["outcome"] in ("INVALID", "other", "hang")]
    assert len(records) == 8 * len(fuzz.CHEAP) and any(r["outcome"] == "valid" for r in records)
    assert fuzz.cross_checks(records)["optimal_infeasible"] == []


@pytest.mark.slow
def test_sample_of_random_scenarios_with_every_scheme(fuzz):
    # Scenarios of seed 2 small enough for every scheme in a test (N <= 120 slots).
    small = [i for i in range(60) if _slots(fuzz.scenario(2, i)) <= 120][:3]
    records = [r for i in small for r in fuzz.run_one(2, i, fuzz.ALL, timeout=300)]
    assert not [r for r in records if r["outcome"] in ("INVALID", "other", "hang")]
    cross = fuzz.cross_checks(records)
    assert cross["bound_below_rate"] == [] and cross["optimal_infeasible"] == []


def _slots(d):
    return round(d["duration"] / d["slot"])
