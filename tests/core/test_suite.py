"""The suite runner: time limits, errors of the user's code, scores, solver specs."""

from __future__ import annotations

import math
import os
import time

import pytest

from ipsac.core.errors import ParameterError
from ipsac.core.suite import Judgement, SuiteEntry, call_with_limit, load_solver, run_suite

ENTRIES = [
    SuiteEntry("a", 2.0, best_rate=3.0, best_scheme="x", certified_bound=4.0),
    SuiteEntry("b", 5.0, best_rate=6.0, best_scheme="x", certified_bound=8.0),
]


def _judge(entry, returned):
    if returned < 0:
        return Judgement(math.nan, False, "negative")
    return Judgement(float(returned), True)


def double(x):
    return 2 * x


def test_scores_are_the_rate_against_the_bound_and_the_best():
    scores = run_suite(ENTRIES, double, _judge, solver_name="double", suite_name="toy")
    a, b = scores.scores
    # double(2) = 4 = the bound of "a": gap 0, ratio 4/3; double(5) = 10 > the bound 8
    assert (a.rate, a.gap, a.ratio, a.valid) == (4.0, 0.0, 4.0 / 3.0, True)
    assert (b.rate, b.gap, b.ratio) == (10.0, (8.0 - 10.0) / 10.0, 10.0 / 6.0)
    assert scores.valid == 2 and scores.mean_gap == pytest.approx(-0.1)
    text = scores.to_csv()
    assert (
        text.splitlines()[0]
        == "scenario,rate,certified_bound,gap,best_known,ratio,seconds,valid,why"
    )
    assert text.splitlines()[1].startswith("a,4.0,4.0,0.0,3.0,1.3333333333333333,")
    assert "| a | 4.0000 | 4.0000 | 0.00% |" in scores.table()


def test_an_invalid_result_says_why_and_scores_nan():
    scores = run_suite(ENTRIES[:1], lambda x: -1.0, _judge, solver_name="neg", suite_name="toy")
    (s,) = scores.scores
    assert not s.valid and s.why == "negative" and math.isnan(s.gap) and math.isnan(s.rate)
    assert scores.mean_ratio == 0.0


def test_the_time_limit_stops_a_slow_solver():
    start = time.perf_counter()
    status, value, seconds = call_with_limit(time.sleep, 30.0, 0.5)
    assert status == "timeout" and value is None and seconds == 0.5
    assert time.perf_counter() - start < 10.0  # stopped, not waited for
    scores = run_suite(
        ENTRIES[:1], time.sleep, _judge, solver_name="s", suite_name="t", time_limit=0.3
    )
    assert scores.scores[0].why == "time limit of 0.3 s reached"


def _boom(x):
    raise ZeroDivisionError("no luck")


def _die(x):
    os._exit(3)


def test_the_users_exceptions_and_crashes_are_reported_not_raised():
    status, value, _ = call_with_limit(_boom, 1.0, 20.0)
    assert status == "error" and value.startswith("ZeroDivisionError: no luck (test_suite.py:")
    status, value, _ = call_with_limit(_die, 1.0, 20.0)
    assert (status, value) == ("error", "the solver's process died (exit code 3)")


@pytest.mark.parametrize("limit", [0, -1, math.nan, math.inf, "5"])
def test_a_bad_time_limit_is_a_parameter_error(limit):
    with pytest.raises(ParameterError, match="time_limit"):
        run_suite(ENTRIES, double, _judge, solver_name="d", suite_name="t", time_limit=limit)


def test_load_solver():
    assert load_solver("math:sqrt")(9.0) == 3.0
    assert load_solver("os.path:join")("a", "b") == os.path.join("a", "b")
    for spec, msg in [
        ("math", "expected"),
        ("nosuchmodule_xyz:f", "cannot import"),
        ("math:nosuch", "has no"),
        ("math:pi", "not callable"),
    ]:
        with pytest.raises(ParameterError, match=msg):
            load_solver(spec)
