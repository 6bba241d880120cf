"""The command line on the bad inputs of issues 17 and 18: exit 2 with one line, or a
one-line warning; the rows of ``docs/bad-input.md`` that go through the CLI."""

from __future__ import annotations

import pytest

from ipsac.cli.main import main

SHORT = ["--set", "duration=20", "--set", "frame_length=20"]


def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "argv, needle",
    [
        # options: exit 1 (an internal error) before, or exit 0 for the solver
        (
            ["network", "solve", "--scheme", "optimal", "--option", "spacing=x", *SHORT],
            "spacing: got 'x'",
        ),
        (
            ["network", "solve", "--scheme", "optimal", "--option", "lattices=5", *SHORT],
            "lattices: got 5",
        ),
        (
            ["network", "solve", "--scheme", "optimal", "--option", "lattices=[[1,2,3]]", *SHORT],
            "must be a pair",
        ),
        (
            ["network", "solve", "--scheme", "optimal", "--option", "starts=5", *SHORT],
            "starts: got 5",
        ),
        (
            ["network", "solve", "--scheme", "optimal", "--option", "certify=maybe", *SHORT],
            "certify: got 'maybe'",
        ),
        (
            ["network", "solve", "--scheme", "optimal", "--option", "refine=1000", *SHORT],
            r"\[1, 8\]",
        ),
        (
            ["network", "solve", "--scheme", "penalty-sca", "--option", "solver=BOGUS", *SHORT],
            "solver: got 'BOGUS'",
        ),
        (
            ["network", "solve", "--scheme", "low-complexity", "--option", "solver=BOGUS", *SHORT],
            "solver",
        ),
        (
            ["network", "solve", "--scheme", "fly-hover-fly", "--option", "grid=100000", *SHORT],
            "lower grid",
        ),
        # physical bounds: exit 1 (OverflowError) before
        (["network", "summary", "--set", "beta0_db=1e308"], r"beta0_db: got 1e\+308"),
        (["network", "summary", "--set", "noise_db=-1e308"], "noise_db"),
        (["network", "summary", "--set", "altitude=1e300"], "altitude"),
        (["network", "summary", "--set", "pathloss_exponent=1000"], "pathloss_exponent"),
        (["network", "summary", "--set", "start=[1e300,0]"], r"error: start: got \[1e\+300"),
        (["network", "summary", "--set", "users=[[1e300,0]]"], r"error: users\[0\]: got \[1e\+300"),
        # the QoS named as the cause
        (
            ["network", "solve", "--scheme", "fly-hover-fly", "--set", "min_rate=100", *SHORT],
            "min_rate: the QoS",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    import re

    code, out, err = run(capsys, argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("ipsac: error: ") and re.search(needle, err), err


def test_an_implausible_value_is_one_warning_line_and_the_command_runs(capsys):
    code, out, err = run(
        capsys, ["network", "summary", "--set", "altitude=0.04", "--set", "gain_threshold=0"]
    )
    assert code == 0 and "scenario" in out
    assert err == "ipsac: warning: altitude 0.04 m is under 1 m: km given for m?\n"
    # a value fixed by a later --set warns about nothing
    code, out, err = run(
        capsys, ["network", "summary", "--set", "noise_db=-20", "--set", "noise_db=-100"]
    )
    assert code == 0 and err == ""


def test_summary_counts_users_and_targets_from_1(capsys):
    code, out, _ = run(capsys, ["network", "summary", "--set", "users=[[250,400]]"])
    assert code == 0
    assert "  1: (250, 400)  R^C =" in out and "  0: (" not in out
    assert "user 1 at (" in out
