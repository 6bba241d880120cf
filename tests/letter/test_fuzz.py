"""A hundred random scenarios of ``bench/letter/fuzz.py`` through the schemes and the validator:
no solution may fail validation and no exception other than ParameterError,
InfeasibleError or SolverError may escape (an OverflowError, MemoryError or a wrong
rate would). ``optimal`` is left to the full benchmark run: some random lattices
take minutes (its bounding in time and memory is separate work)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parents[2] / "bench" / "letter" / "fuzz.py"


@pytest.fixture(scope="module")
def fuzz():
    if not FUZZ.is_file():
        pytest.skip("bench/letter/fuzz.py is not in this checkout")
    spec = importlib.util.spec_from_file_location("ipsac_bench_fuzz", FUZZ)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_hundred_random_scenarios(fuzz):
    schemes = ("upper-bound", "proposed", "precoder-only", "time-division")
    summary = fuzz.fuzz(100, schemes, seed=1, workers=1)
    assert summary["bugs"] == []
    for scheme in schemes:
        counts = summary["counts"][scheme]
        assert sum(counts.values()) == 100
        assert counts["valid"] > 0  # the generator is not all infeasible
    # Every scenario with a field out of bounds is a ParameterError for every scheme.
    bad = [i for i in range(100) if _out_of_bounds(fuzz, fuzz.scenario(1, i))]
    assert all(summary["counts"][s]["ParameterError"] >= len(bad) for s in schemes)


def _out_of_bounds(fuzz, p):
    for name, (lo, hi) in fuzz.BOUNDS.items():
        v = p.get(name)
        if v is not None and not lo <= v <= hi:
            return True
    return False


def test_scenarios_are_reproducible(fuzz):
    assert fuzz.scenario(7, 3) == fuzz.scenario(7, 3)
    assert fuzz.scenario(7, 3) != fuzz.scenario(7, 4)
