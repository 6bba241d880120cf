"""Solution objects: evaluation, serialization and the exported API."""

import inspect
import json

import numpy as np
from numpy.testing import assert_allclose

import ipsac

P = ipsac.SystemParams(duration=50.0)


def test_position_and_rate_are_vectorized_and_consistent():
    sol = ipsac.solve(P, "proposed")
    t = np.linspace(0, P.duration, 20001)
    x = sol.position(t)
    r = sol.rate(t)
    assert x.shape == r.shape == t.shape
    assert_allclose(sol.position(sol.times), sol.positions)
    s = sol.sensing[3]
    mid = 0.5 * (s.start + s.end)
    assert_allclose(sol.rate(mid), s.rate)
    assert_allclose(sol.rate(s.end + 1e-6), ipsac.communication_rate(P, sol.position(s.end + 1e-6)))
    # The trapezoid rule of R(t) on a fine grid approaches the exact throughput.
    assert_allclose(np.trapezoid(r, t), sol.throughput, rtol=2e-4)


def test_json_round_trip():
    for scheme in ("upper-bound", "time-division", "optimal"):
        sol = ipsac.solve(P, scheme)
        back = ipsac.Solution.from_json(sol.to_json())
        assert back.scheme == sol.scheme and back.params == sol.params
        assert_allclose(back.times, sol.times, rtol=0)
        assert_allclose(back.positions, sol.positions, rtol=0)
        assert back.average_rate == sol.average_rate
        for a, b in zip(back.sensing, sol.sensing):
            assert_allclose(a.precoder, b.precoder, rtol=0)
            assert (a.frame, a.start, a.end, a.position, a.snr, a.data) == (
                b.frame,
                b.start,
                b.end,
                b.position,
                b.snr,
                b.data,
            )
        assert ipsac.validate(back).ok
        d = json.loads(sol.to_json())
        assert set(d["params"]) == set(ipsac.SystemParams.field_names())


def test_exported_names_match_all():
    public = {
        n for n, v in vars(ipsac).items() if not n.startswith("_") and not inspect.ismodule(v)
    }
    assert set(ipsac.__all__) - {"__version__"} == public
    for name in ipsac.__all__:
        assert hasattr(ipsac, name)


def test_public_api_is_documented():
    # Every exported function and class says what it does; functions that take
    # arguments document them numpydoc-style or in prose that names them.
    for name in ipsac.__all__:
        obj = getattr(ipsac, name)
        if not callable(obj):
            continue
        doc = inspect.getdoc(obj)
        assert doc and len(doc.splitlines()[0]) > 10, name
        if inspect.isfunction(obj):
            params = [p for p in inspect.signature(obj).parameters if p not in ("params", "self")]
            for p in params:
                assert p in doc or "Parameters" in doc, (name, p)
