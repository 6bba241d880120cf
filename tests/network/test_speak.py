"""Long single solves speak: ``optimal`` and ``penalty-sca`` report their progress.

With a reporter installed (its lines captured), the phases come in the order the
schemes run them, with rates, and for ``optimal`` the certificate's bound and gap
(checked against the returned certificate); with none installed nothing is printed,
and the results are bitwise those of a silent solve. On the command line the
reporter is on only for a terminal (forced here) without ``--json`` or ``--quiet``.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import ipsac
from ipsac.cli.main import main
from ipsac.core import progress
from ipsac.core.progress import solve_progress
from ipsac.network import Scenario
from ipsac.network.dispatch import solve

FIELDS = dict(
    users=((10.0, 20.0), (60.0, 50.0)),
    targets=((30.0, 60.0), (70.0, 15.0)),
    start=(0.0, 0.0),
    end=(80.0, 70.0),
    gain_threshold=2e-4,
    duration=4.0,
    frame_length=2.0,
    slot=0.25,
    min_rate=0.5,
)

#: A short ``optimal``: one start scheme, few polish steps.
OPTIMAL = dict(starts=("straight-flight",), polish_iterations=6, start_iterations=3)

LINE = re.compile(r"^\[ *\d+\.\d s\]  (?P<label>\S+)  (?P<phase>[^ ]+(?: [A-Za-z]+)?)(?P<rest>.*)$")


def scenario() -> Scenario:
    return Scenario(**FIELDS)


def parsed(lines: list[str]) -> list[tuple[str, dict[str, str]]]:
    """(phase, fields) of each line; the fields as the text shown."""
    out = []
    for line in lines:
        m = LINE.match(line)
        assert m is not None, line
        parts = [p for p in m["rest"].split("  ") if p]
        out.append((m["phase"], dict(p.split(" ", 1) for p in parts)))
    return out


def first_seen(phases: list[str]) -> list[str]:
    seen: list[str] = []
    for p in phases:
        if p not in seen:
            seen.append(p)
    return seen


def captured(scheme: str, **options):
    lines: list[str] = []
    with solve_progress(True, scheme, emit=lines.append, interval=0.0):
        sol = solve(scenario(), scheme, **options)
    return sol, parsed(lines)


def test_optimal_reports_its_phases_in_order_with_rate_bound_and_gap(capsys):
    sol, updates = captured("optimal", **OPTIMAL)
    phases = first_seen([p for p, _ in updates])
    assert phases[:3] == ["starts", "lattice DP", "polish"]
    assert phases[-2:] == ["certificate", "done"]
    assert set(phases) <= {"starts", "lattice DP", "polish", "splice", "certificate", "done"}
    lattices = [f for p, f in updates if p == "lattice DP"]
    assert [f["lattice"] for f in lattices] == ["1/3", "2/3", "3/3"]
    assert float(lattices[0]["rate"]) == pytest.approx(sol.info["lattice_rate"], rel=1e-5)
    iterations = [int(f["iteration"]) for p, f in updates if "iteration" in f]
    assert iterations and max(iterations) <= OPTIMAL["polish_iterations"]
    phase, done = updates[-1]
    assert phase == "done"
    assert float(done["rate"]) == pytest.approx(sol.average_rate, rel=1e-5)
    assert float(done["bound"]) == pytest.approx(sol.certificate["upper_bound"], rel=1e-5)
    assert done["gap"].endswith("%")
    assert float(done["gap"][:-1]) == pytest.approx(100 * sol.certificate["gap"], rel=1e-3)
    assert capsys.readouterr() == ("", "")  # the lines went to the capture only


def test_optimal_rates_are_bitwise_those_of_a_silent_solve(capsys):
    loud, _ = captured("optimal", **OPTIMAL)
    quiet = solve(scenario(), "optimal", **OPTIMAL)
    assert capsys.readouterr() == ("", "")  # no reporter installed: nothing printed
    assert np.array_equal(loud.q, quiet.q)
    assert np.array_equal(loud.rate, quiet.rate)
    assert loud.average_rate == quiet.average_rate
    assert loud.certificate == quiet.certificate


def test_penalty_sca_reports_its_sweeps_and_stays_bitwise(capsys):
    sol, updates = captured("penalty-sca", max_sweeps=6)
    assert {p for p, _ in updates} == {"penalty-sca sweep"}
    sweeps = [int(f["sweep"]) for _, f in updates]
    assert sweeps == list(range(1, len(sweeps) + 1)) and len(sweeps) >= 2
    assert all(np.isfinite(float(f["rate"])) for _, f in updates)
    quiet = solve(scenario(), "penalty-sca", max_sweeps=6)
    assert capsys.readouterr() == ("", "")
    assert np.array_equal(sol.q, quiet.q)
    assert np.array_equal(sol.rate, quiet.rate)


def _set_args() -> list[str]:
    args = []
    for key, value in FIELDS.items():
        if isinstance(value, tuple):
            value = json.dumps(value)  # a JSON list of lists is a TOML literal too
        args += ["--set", f"{key}={value}"]
    return args


@pytest.mark.parametrize("flag", [None, "--json", "--quiet"])
def test_network_solve_speaks_on_a_terminal_only_without_json_or_quiet(capsys, monkeypatch, flag):
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    argv = ["network", "solve", "--scheme", "penalty-sca", "--option", "max_sweeps=4"]
    argv += _set_args()
    assert main(argv + ([flag] if flag else [])) == 0
    out, err = capsys.readouterr()
    if flag is None:
        assert "penalty-sca  penalty-sca sweep  sweep 1" in err
    else:
        assert err == ""
    if flag == "--json":
        json.loads(out)  # stdout holds the JSON object alone


@pytest.mark.parametrize("flag", [None, "--json", "--quiet"])
def test_letter_solve_speaks_on_a_terminal_only_without_json_or_quiet(capsys, monkeypatch, flag):
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    argv = ["solve", "--scheme", "optimal", "--option", "certify_time=0.2"]
    assert main(argv + ([flag] if flag else [])) == 0
    out, err = capsys.readouterr()
    if flag is None:
        assert "optimal  done  rate" in err and "gap" in err
    else:
        assert err == ""


def test_letter_optimal_reports_lattice_refine_certificate_in_order():
    lines: list[str] = []
    with solve_progress(True, "optimal", emit=lines.append, interval=0.0):
        sol = ipsac.solve(ipsac.SystemParams(), "optimal", certify_time=0.2)
    updates = parsed(lines)
    assert first_seen([p for p, _ in updates]) == ["lattice DP", "refine", "certificate", "done"]
    done = updates[-1][1]
    assert float(done["bound"]) == pytest.approx(sol.certificate.upper_bound, rel=1e-5)
