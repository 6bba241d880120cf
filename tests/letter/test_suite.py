"""The letter's benchmark suite: certificates bound every built-in scheme; a user's
solver is scored on it from Python and from the command line."""

from __future__ import annotations

import math
import textwrap

import pytest

import ipsac
from ipsac.cli.main import main
from ipsac.letter.suite import judge, load_suite, score, suite_recipe

SUITE = load_suite()


def test_the_shipped_suite_is_the_recipe():
    recipe = suite_recipe()
    assert [e.name for e in SUITE] == [n for n, _, _ in recipe]
    for entry, (_, p, tags) in zip(SUITE, recipe):
        assert entry.params == p and entry.tags == tags


def test_each_certificate_bounds_every_built_in_rate():
    for e in SUITE:
        rates = [r for r in e.rates.values() if math.isfinite(r)]
        assert e.best_rate == max(rates) and e.certified_bound >= e.best_rate, e.name
        # (SP2)'s "upper-bound" ignores (P1d): a relaxation, not a solution, so not scored
        assert "upper-bound" not in e.rates


@pytest.mark.parametrize("name", ["T-50", "Tf-2"])
def test_a_recomputed_rate_matches_the_suite(name):
    (e,) = load_suite(names=[name])
    sol = ipsac.solve(e.params, "proposed")
    assert ipsac.validate(sol).recomputed_rate == pytest.approx(e.rates["proposed"], rel=1e-12)


def test_judge_refuses_what_is_not_a_solution_of_the_entry():
    a, b = load_suite(names=["T-50", "T-100"])
    assert "expected an ipsac.Solution" in judge(a, [1, 2, 3]).why
    sol = ipsac.solve(a.params, "proposed")  # its trajectory as a user would give it
    starts = [s.start for s in sol.sensing]
    ok = judge(a, (sol.times, sol.positions, starts))
    assert ok.valid and ok.rate == pytest.approx(a.rates["proposed"], rel=1e-9)
    too_fast = sol.positions.copy()
    too_fast[1] += 500.0
    bad = judge(a, (sol.times, too_fast, starts))
    assert not bad.valid and "speed" in bad.why
    assert judge(a, ipsac.solve(b.params, "proposed")).why == "the solution is for other parameters"
    ok = judge(a, ipsac.solve(a.params, "proposed"))
    assert ok.valid and ok.rate == pytest.approx(a.rates["proposed"], rel=1e-12)


def test_score_and_the_cli(tmp_path, monkeypatch, capsys):
    (tmp_path / "my_letter.py").write_text(
        textwrap.dedent("""
        import ipsac

        def benchmark_like(p):
            return ipsac.solve(p, "precoder-only")
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    names = "T-50,T-100"
    code = main(
        [
            "benchmark",
            "--solver",
            "my_letter:benchmark_like",
            "--only",
            names,
            "--out",
            str(tmp_path / "s.csv"),
            "--quiet",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "2/2 valid" in out
    rows = (tmp_path / "s.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == names.split(",")
    for row, e in zip(rows[1:], load_suite(names=names.split(","))):
        rate = float(row.split(",")[1])
        assert (
            rate == pytest.approx(e.rates["precoder-only"], rel=1e-12) and rate <= e.certified_bound
        )

    import my_letter  # the same function from Python

    scores = score(my_letter.benchmark_like, names=["T-50"])
    assert scores.scores[0].valid
