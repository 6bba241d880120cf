"""The network benchmark suite: its certificates bound every built-in scheme, and a
user's solver is scored on it (validated independently, violations named)."""

from __future__ import annotations

import csv as csv_module
import math
import sys
import textwrap

import numpy as np
import pytest

from ipsac.cli.main import main
from ipsac.core.errors import ParameterError
from ipsac.network import solve, validate_network
from ipsac.network.suite import judge, load_suite, score, suite_data, suite_recipe

SUITE = load_suite()


def test_the_shipped_suite_is_the_recipe():
    recipe = suite_recipe()
    assert [e.name for e in SUITE] == [n for n, _, _ in recipe]
    for entry, (_, sc, tags) in zip(SUITE, recipe):
        assert entry.params == sc and entry.tags == tags
    assert len({e.name for e in SUITE}) == len(SUITE) >= 20
    assert suite_data()["version"] == "1"


def test_each_certificate_bounds_every_built_in_rate():
    for e in SUITE:
        rates = [r for r in e.rates.values() if math.isfinite(r)]
        assert rates, e.name
        assert e.best_rate == max(rates) and e.rates[e.best_scheme] == e.best_rate
        assert e.certified_bound >= e.best_rate, e.name


@pytest.mark.parametrize("name", ["random-k2-j1", "random-k3-j2"])
def test_a_recomputed_rate_matches_the_suite_and_stays_under_its_certificate(name):
    (e,) = load_suite(names=[name])
    sol = solve(e.params, "fly-hover-fly")
    rate = validate_network(sol).recomputed_rate
    assert rate == pytest.approx(e.rates["fly-hover-fly"], rel=1e-12)
    assert rate <= e.certified_bound


def test_unknown_names_and_versions_are_parameter_errors():
    with pytest.raises(ParameterError, match="unknown 'nope'"):
        load_suite(names=["nope"])
    with pytest.raises(ParameterError, match="no file suite-99.json"):
        load_suite("99")


def _line(sc):
    """Constant speed from start to end: a straight-flight trajectory of the user's own."""
    s = np.linspace(0.0, 1.0, sc.num_slots)[:, None]
    return sc.start_xy * (1 - s) + sc.end_xy * s


def test_judge_names_what_is_wrong():
    (e,) = load_suite(names=["random-k2-j1"])
    sc = e.params
    assert "got 3 slot positions" in judge(e, np.zeros((3, 2))).why
    q = _line(sc)
    q[5, 0] = np.nan
    assert "slot 6 is [nan" in judge(e, q).why
    fast = _line(sc)
    fast[10] += 200.0  # a 200 m jump in one slot
    verdict = judge(e, fast)
    assert not verdict.valid and "speed at slots 10-11" in verdict.why  # named, with where
    good = judge(e, solve(sc, "fly-hover-fly").q)
    assert good.valid and good.rate == pytest.approx(e.rates["fly-hover-fly"], rel=1e-12)


def test_score_from_python_on_two_scenarios():
    def my_solver(sc):
        return solve(sc, "fly-hover-fly").q

    scores = score(my_solver, names=["random-k2-j1", "random-k3-j2"], time_limit=300)
    assert [s.scenario for s in scores.scores] == ["random-k2-j1", "random-k3-j2"]
    for s, e in zip(scores.scores, load_suite(names=["random-k2-j1", "random-k3-j2"])):
        assert s.valid and s.rate == pytest.approx(e.rates["fly-hover-fly"], rel=1e-12)
        assert s.gap == pytest.approx((e.certified_bound - s.rate) / s.rate)
        assert 0.0 <= s.gap < 1.0


def test_a_user_trajectory_function_scored_on_the_whole_suite_by_one_command(
    tmp_path, monkeypatch, capsys
):
    (tmp_path / "my_uav.py").write_text(
        textwrap.dedent('''
        import numpy as np

        def greedy(sc):
            """Fly to the targets' centroid, hover there, and leave in time for the end."""
            c = sc.target_xy.mean(axis=0)
            n, step = sc.num_slots, sc.max_speed * sc.slot * 0.999
            out_slots = int(np.ceil(np.linalg.norm(c - sc.start_xy) / step))
            back_slots = int(np.ceil(np.linalg.norm(sc.end_xy - c) / step))
            if out_slots + back_slots + 1 > n:
                s = np.linspace(0.0, 1.0, n)[:, None]
                return sc.start_xy * (1 - s) + sc.end_xy * s
            go = sc.start_xy + (c - sc.start_xy) * np.linspace(0, 1, out_slots + 1)[:, None]
            hover = np.repeat(c[None], n - out_slots - back_slots - 2, axis=0)
            back = c + (sc.end_xy - c) * np.linspace(0, 1, back_slots + 1)[:, None]
            return np.vstack([go, hover, back])
    ''')
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    csv = tmp_path / "scores.csv"
    code = main(
        [
            "network",
            "benchmark",
            "--solver",
            "my_uav:greedy",
            "--time-limit",
            "600",
            "--out",
            str(csv),
            "--plot",
            str(tmp_path / "scores.png"),
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    rows = csv.read_text().splitlines()[1:]
    assert len(rows) == len(SUITE) and code == 1  # one scenario's QoS defeats the greedy
    assert sum(_split(r)[3] == "True" for r in rows) >= len(SUITE) // 2
    for row, e in zip(rows, SUITE):
        name, rate, bound, valid, why = _split(row)
        assert name == e.name and float(bound) == e.certified_bound
        if valid == "True":
            assert float(rate) <= e.certified_bound and why == ""
        else:
            assert why, row  # an invalid trajectory says why, never a traceback
    assert (tmp_path / "scores.png").stat().st_size > 0
    assert "my_uav:greedy" in out


def _split(row):
    (cells,) = list(csv_module.reader([row]))
    return cells[0], cells[1], cells[2], cells[7], cells[8]


def test_the_cli_refuses_a_bad_solver_in_one_line(capsys):
    assert main(["network", "benchmark", "--solver", "no_such_module_q:f"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ipsac: error: solver: cannot import") and err.count("\n") == 1


if sys.platform == "win32":  # pragma: no cover
    pytestmark = pytest.mark.skip("forks the solver")
