"""`ipsac network solve|summary`, in-process: exit codes, one-line errors, JSON keys."""

from __future__ import annotations

import json

import matplotlib
import pytest

matplotlib.use("Agg")

from ipsac.cli import main
from ipsac.network import NetworkSolution, Scenario, validate_network
from ipsac.network.cli import parse_set

SHORT = ["--set", "duration=20", "--set", "frame_length=10"]


def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_json(capsys):
    code, out, err = run(capsys, ["network", "solve", "--scheme", "straight-flight", "--json", *SHORT,
                                  "--set", "users=[[250,400],[350,450]]"])
    assert code == 0 and err == ""
    data = json.loads(out)
    assert set(data) >= {"scheme", "scenario", "average_rate", "slots", "user_frame_rates", "validation", "info"}
    assert set(data["slots"]) >= {"q", "user", "target", "precoder"}
    assert set(data["slots"]["precoder"]) == {"re", "im"}
    assert set(data["scenario"]) == set(Scenario.field_names())
    assert data["scenario"]["users"] == [[250.0, 400.0], [350.0, 450.0]]
    assert data["validation"]["ok"] is True
    assert "iterations" in data["info"] and "seconds" in data["info"]
    sol = NetworkSolution.from_dict(data)
    assert validate_network(sol).ok
    assert sol.average_rate == pytest.approx(data["average_rate"], rel=1e-15)


def test_solve_text_and_plot(capsys, tmp_path):
    path = tmp_path / "fhf.png"
    code, out, err = run(capsys, ["network", "solve", "--scheme", "fly-hover-fly", *SHORT,
                                  "--option", "grid=21", "--plot", str(path)])
    assert code == 0, err
    assert "validation" in out and "ok" in out
    assert path.stat().st_size > 1000


def test_config_file(capsys, tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text("duration = 20\nframe_length = 10\nmin_rate = 0\n")
    code, out, _ = run(capsys, ["network", "solve", "--scheme", "straight-flight", "--config", str(cfg), "--json"])
    assert code == 0 and json.loads(out)["scenario"]["min_rate"] == 0.0


@pytest.mark.parametrize("argv, needle", [
    (["network", "solve", "--scheme", "nope"], "unknown scheme 'nope'"),
    (["network", "solve", "--scheme", "straight-flight", "--set", "duration=50"], "duration"),
    (["network", "solve", "--scheme", "straight-flight", "--set", "altitud=3"], "unknown scenario field"),
    (["network", "solve", "--scheme", "straight-flight", "--set", "users"], "NAME=VALUE"),
    (["network", "solve", "--scheme", "fly-hover-fly", "--option", "grd=3", *SHORT], "no option 'grd'"),
    (["network", "solve", "--scheme", "straight-flight", "--config", "/nonexistent.toml"], "cannot read"),
    (["network", "solve"], "--scheme"),
    (["network"], "missing command"),
    (["network", "solve", "--scheme", "straight-flight", "--set", "gain_threshold=5e-3"], "gain_threshold"),
    # infeasible: the straight flight passes too far from the targets in frame 0
    (["network", "solve", "--scheme", "straight-flight", "--set", "start=[270,700]", "--set", "end=[530,700]"],
     "frame 0"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    code, out, err = run(capsys, argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("ipsac: error:")
    assert needle in err


def test_summary(capsys):
    code, out, err = run(capsys, ["network", "summary", "--set", "gain_threshold=[1e-5,2e-5,3e-5,4e-5]"])
    assert code == 0 and err == ""
    assert "radius" in out and "13.2879" in out and "Lemma 1" in out


def test_validation_failure_exits_2_with_one_line(capsys, monkeypatch):
    import ipsac.network.validate as v
    from ipsac.validate import Check, ValidationReport

    def broken(sol):
        return ValidationReport(False, (Check("x", False, "forced"),), sol.average_rate, 0.0)

    monkeypatch.setattr(v, "validate_network", broken)
    code, out, err = run(capsys, ["network", "solve", "--scheme", "straight-flight", *SHORT])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "fails validation (x: forced)" in err


def test_unknown_solver_exits_2(capsys):
    code, out, err = run(capsys, ["network", "solve", "--scheme", "penalty-sca", "--option", "solver=BOGUS",
                                  *SHORT])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "BOGUS" in err


def test_parse_set():
    assert parse_set("users=[[250,400],[350,450]]") == ("users", [[250, 400], [350, 450]])
    assert parse_set("start = [1.5, 2]") == ("start", [1.5, 2])
    assert parse_set("gain_threshold=6e-5") == ("gain_threshold", 6e-5)
    assert parse_set("x=abc") == ("x", "abc")
