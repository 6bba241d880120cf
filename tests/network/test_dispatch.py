"""The scheme registry and solve()."""

from __future__ import annotations

import pytest

from ipsac import ParameterError
from ipsac.network import SCHEMES, NetworkSolution, Scenario, scheme_options, solve


def test_registry_has_the_benchmarks():
    assert {"straight-flight", "fly-hover-fly"} <= set(SCHEMES)
    assert scheme_options("fly-hover-fly") == (
        "grid",
        "candidates",
        "point_budget",
        "memory_budget",
    )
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


def test_network_exports_are_declared_and_documented():
    import inspect

    import ipsac.network as net

    public = {n for n, v in vars(net).items() if not n.startswith("_") and not inspect.ismodule(v)}
    assert public <= set(net.__all__)
    for name in net.__all__:
        obj = getattr(net, name)
        doc = inspect.getdoc(obj)
        assert doc and len(doc.splitlines()[0]) > 10, name
        if inspect.isfunction(obj):
            for p in list(inspect.signature(obj).parameters)[1:]:
                assert p in doc or "Parameters" in doc, (name, p)


def test_a_scheme_that_is_not_a_name_and_a_q_that_is_not_numbers():
    from ipsac.network import schedule

    sc = Scenario(duration=20.0)
    with pytest.raises(
        ParameterError, match=r"scheme: expected one scheme name \(a str\), got \['straight"
    ):
        solve(sc, ["straight-flight"])  # TypeError (unhashable) before
    with pytest.raises(ParameterError, match="scheme: expected one scheme name"):
        scheme_options(None)
    with pytest.raises(
        ParameterError, match=r"q: got 'abc'; expected finite positions of shape \(80, 2\)"
    ):
        schedule(sc, "abc")  # ValueError before
    with pytest.raises(ParameterError, match="q: got"):
        schedule(sc, [[0, 0], [1]])
