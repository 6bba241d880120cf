"""The scheme registry and solve()."""

from __future__ import annotations

import pytest

from ipsac import ParameterError
from ipsac.network import SCHEMES, NetworkSolution, Scenario, scheme_options, solve


def test_registry_has_the_benchmarks():
    assert {"straight-flight", "fly-hover-fly"} <= set(SCHEMES)
    assert scheme_options("fly-hover-fly") == ("grid", "candidates")
    assert scheme_options("straight-flight") == ()


def test_solve_and_errors():
    sc = Scenario(duration=20.0)
    sol = solve(sc, "straight-flight")
    assert isinstance(sol, NetworkSolution) and sol.info["seconds"] >= 0
    with pytest.raises(ParameterError, match="unknown scheme 'nope'; must be one of"):
        solve(sc, "nope")
    with pytest.raises(ParameterError, match="no option 'grd'"):
        solve(sc, "fly-hover-fly", grd=3)
    with pytest.raises(ParameterError, match="grid"):
        solve(sc, "fly-hover-fly", grid=1)
    with pytest.raises(ParameterError, match="Scenario"):
        solve({"duration": 20.0}, "straight-flight")
