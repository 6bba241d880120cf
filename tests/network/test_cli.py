"""`ipsac network solve|summary`, in-process: exit codes, one-line errors, JSON keys."""

from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from ipsac.cli.main import main
from ipsac.cli.network import parse_set
from ipsac.network import NetworkSolution, Scenario, validate_network

SHORT = ["--set", "duration=20", "--set", "frame_length=10"]


def run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_json(capsys):
    code, out, err = run(
        capsys,
        [
            "network",
            "solve",
            "--scheme",
            "straight-flight",
            "--json",
            *SHORT,
            "--set",
            "users=[[250,400],[350,450]]",
        ],
    )
    assert code == 0 and err == ""
    data = json.loads(out)
    assert set(data) >= {
        "scheme",
        "scenario",
        "average_rate",
        "slots",
        "user_frame_rates",
        "validation",
        "info",
    }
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
    code, out, err = run(
        capsys,
        [
            "network",
            "solve",
            "--scheme",
            "fly-hover-fly",
            *SHORT,
            "--option",
            "grid=21",
            "--plot",
            str(path),
        ],
    )
    assert code == 0, err
    assert "validation" in out and "ok" in out
    assert path.stat().st_size > 1000


def test_config_file(capsys, tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text("duration = 20\nframe_length = 10\nmin_rate = 0\n")
    code, out, _ = run(
        capsys, ["network", "solve", "--scheme", "straight-flight", "--config", str(cfg), "--json"]
    )
    assert code == 0 and json.loads(out)["scenario"]["min_rate"] == 0.0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["network", "solve", "--scheme", "nope"], "unknown scheme 'nope'"),
        (["network", "solve", "--scheme", "straight-flight", "--set", "duration=50"], "duration"),
        (
            ["network", "solve", "--scheme", "straight-flight", "--set", "altitud=3"],
            "unknown scenario field",
        ),
        (["network", "solve", "--scheme", "straight-flight", "--set", "users"], "NAME=VALUE"),
        (
            ["network", "solve", "--scheme", "fly-hover-fly", "--option", "grd=3", *SHORT],
            "no option 'grd'",
        ),
        (
            ["network", "solve", "--scheme", "straight-flight", "--config", "/nonexistent.toml"],
            "cannot read",
        ),
        (["network", "solve"], "--scheme"),
        (["network"], "missing command"),
        (
            ["network", "solve", "--scheme", "straight-flight", "--set", "gain_threshold=5e-3"],
            "gain_threshold",
        ),
        # infeasible: the straight flight passes too far from the targets in frame 1 (counted from 1)
        (
            [
                "network",
                "solve",
                "--scheme",
                "straight-flight",
                "--set",
                "start=[270,700]",
                "--set",
                "end=[530,700]",
            ],
            "frame 1 ",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    code, out, err = run(capsys, argv)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("ipsac: error:")
    assert needle in err


def test_summary(capsys):
    code, out, err = run(
        capsys, ["network", "summary", "--set", "gain_threshold=[1e-5,2e-5,3e-5,4e-5]"]
    )
    assert code == 0 and err == ""
    assert "radius" in out and "13.2879" in out and "Lemma 1" in out


def test_validation_failure_exits_2_with_one_line(capsys, monkeypatch):
    import ipsac.network.validate as v
    from ipsac.letter.validate import Check, ValidationReport

    def broken(sol):
        return ValidationReport(False, (Check("x", False, "forced"),), sol.average_rate, 0.0)

    monkeypatch.setattr(v, "validate_network", broken)
    code, out, err = run(capsys, ["network", "solve", "--scheme", "straight-flight", *SHORT])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "fails validation (x: forced)" in err


def test_unknown_solver_exits_2(capsys):
    code, out, err = run(
        capsys, ["network", "solve", "--scheme", "penalty-sca", "--option", "solver=BOGUS", *SHORT]
    )
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "BOGUS" in err


def test_parse_set():
    assert parse_set("users=[[250,400],[350,450]]") == ("users", [[250, 400], [350, 450]])
    assert parse_set("start = [1.5, 2]") == ("start", [1.5, 2])
    assert parse_set("gain_threshold=6e-5") == ("gain_threshold", 6e-5)
    assert parse_set("x=abc") == ("x", "abc")


# ----------------------------------------------- paths and messages (issue 18, item 3)
@pytest.fixture
def no_solve(monkeypatch):
    import ipsac.network.dispatch as d

    def fail(*args, **kwargs):
        raise AssertionError("solved before the arguments were checked")

    monkeypatch.setattr(d, "solve", fail)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--config", ""], "--config"),  # before: ignored
        (["--plot", ""], "--plot"),  # before: ignored
        (["--plot", "noext"], "suffix"),  # before: wrote noext.png, reported noext
        (["--plot", "plot.txt"], "suffix"),  # before: found after the solve
        (["--plot", "missing/plot.png"], "does not exist"),  # before: found after the solve
    ],
)
def test_bad_paths_exit_2_before_solving(capsys, tmp_path, monkeypatch, no_solve, argv, needle):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, ["network", "solve", "--scheme", "straight-flight", *SHORT, *argv])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("ipsac: error:") and needle in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "command", [["sweep", "--out", "s.csv"], ["figures", "--out", "figs", "--quick"]]
)
def test_empty_cache_or_config_is_an_error(capsys, tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    for extra, needle in ((["--cache", ""], "--cache"), (["--config", ""], "--config")):
        code, out, err = run(
            capsys, ["network", *command, *extra, "--set", "duration=20", "--set", "slot=1"]
        )
        assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "s.cache").exists() and not (tmp_path / "s.csv").exists()


def test_solve_plot_reports_the_file_written(capsys, tmp_path):
    path = tmp_path / "plot.pdf"
    code, out, err = run(
        capsys, ["network", "solve", "--scheme", "straight-flight", *SHORT, "--plot", str(path)]
    )
    assert code == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["plot.pdf"] and path.read_bytes()[
        :5
    ] == b"%PDF-"
    (line,) = [ln for ln in out.splitlines() if ln.startswith("plot ")]
    assert line.split()[1] == str(path)


def test_bound_spacing_is_named_in_its_error(capsys):
    # Before: "spacing: must be a positive length [m], got 0" (the lattice's option).
    code, out, err = run(
        capsys, ["network", "solve", "--scheme", "optimal", *SHORT, "--option", "bound_spacing=0"]
    )
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("ipsac: error: ") and "bound_spacing: got 0" in err, err


# ------------------------------------------------------------- evaluate (issue 20)
TINY = ["--set", "duration=20", "--set", "frame_length=20", "--set", "slot=1.0"]


def _write_q(path, q) -> str:
    path.write_text("x,y\n" + "".join(f"{a!r},{b!r}\n" for a, b in q))
    return str(path)


def _line() -> list[tuple[float, float]]:
    sc = Scenario(duration=20, frame_length=20, slot=1.0)
    return [(float(a), float(b)) for a, b in np.linspace(sc.start_xy, sc.end_xy, sc.num_slots)]


def test_evaluate_a_valid_trajectory_exits_0_with_its_rate(capsys, tmp_path):
    traj = _write_q(tmp_path / "q.csv", _line())
    code, out, err = run(capsys, ["network", "evaluate", *TINY, "--trajectory", traj, "--json"])
    assert code == 0 and err == ""
    data = json.loads(out)
    assert set(data) == {"ok", "rate", "upper_bound", "gap", "violations", "validation", "solution"}
    assert data["ok"] is True and data["violations"] == [] and data["upper_bound"] is None
    sol = NetworkSolution.from_dict(data["solution"])
    assert validate_network(sol).ok and data["rate"] == sol.average_rate
    code, out, err = run(capsys, ["network", "evaluate", *TINY, "--trajectory", traj])
    assert code == 0 and "verdict" in out and "valid" in out


def test_evaluate_an_invalid_trajectory_exits_1_naming_the_violations(capsys, tmp_path):
    q = _line()
    q[5] = (q[5][0], q[5][1] + 100.0)
    traj = _write_q(tmp_path / "q.csv", q)
    code, out, err = run(capsys, ["network", "evaluate", *TINY, "--trajectory", traj])
    assert code == 1 and err == ""
    assert "VIOLATION speed at slots 5-6" in out and "VIOLATION speed at slots 6-7" in out
    code, out, err = run(capsys, ["network", "evaluate", *TINY, "--trajectory", traj, "--json"])
    data = json.loads(out)
    assert code == 1 and data["ok"] is False
    assert [v["where"] for v in data["violations"]] == ["slots 5-6", "slots 6-7"]


def test_evaluate_animates_the_flight(capsys, tmp_path):
    from PIL import Image

    traj = _write_q(tmp_path / "q.csv", _line())
    gif = tmp_path / "flight.gif"
    argv = ["network", "evaluate", *TINY, "--trajectory", traj, "--animate", str(gif)]
    code, out, err = run(capsys, argv)
    assert code == 0 and any(l.split() == ["animation", str(gif)] for l in out.splitlines())
    with Image.open(gif) as im:
        assert im.n_frames == 20  # one frame per slot: 20 slots, under the 120-frame cap
    bad = ["network", "evaluate", *TINY, "--trajectory", traj, "--animate", str(tmp_path / "a.txt")]
    code, out, err = run(capsys, bad)
    assert code == 2 and err.count("\n") == 1 and "--animate" in err


def test_evaluate_an_unschedulable_trajectory_writes_no_solution(capsys, tmp_path):
    q = [(270.0, 200.0)] * 20  # hovering at the start: end missed, far targets unsensed
    traj = _write_q(tmp_path / "q.csv", q)
    mat = tmp_path / "out.mat"
    argv = ["network", "evaluate", *TINY, "--trajectory", traj, "--mat", str(mat)]
    code, out, err = run(capsys, argv)
    assert code == 1 and not mat.exists()
    assert "cannot be scheduled" in out and "VIOLATION sensing gain at frame 1, target" in out
    assert err.count("\n") == 1 and "--mat: nothing written" in err


@pytest.mark.parametrize(
    "text, needle",
    [
        ("x,y\n1,2\n", "got 1 slot positions"),
        ("x,y\n1,abc\n", "row 2, column y"),
        ("t,x\n0,1\n20,1\n", "a letter trajectory"),
        ("", "empty"),
    ],
)
def test_evaluate_bad_input_is_one_line_exit_2(capsys, tmp_path, text, needle):
    path = tmp_path / "q.csv"
    path.write_text(text)
    code, out, err = run(capsys, ["network", "evaluate", *TINY, "--trajectory", str(path)])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("ipsac: error: ") and needle in err


def test_evaluate_certify_plot_and_mat(capsys, tmp_path):
    import scipy.io

    traj = _write_q(tmp_path / "q.csv", _line())
    plot, mat = tmp_path / "e.png", tmp_path / "e.mat"
    argv = ["network", "evaluate", *TINY, "--trajectory", traj, "--certify"]
    code, out, err = run(capsys, [*argv, "--plot", str(plot), "--mat", str(mat), "--json"])
    data = json.loads(out)
    assert code == 0 and data["upper_bound"] >= data["rate"] and data["gap"] >= 0
    assert plot.stat().st_size > 0
    assert scipy.io.loadmat(mat)["q"].shape == (20, 2)


def test_solve_writes_mat_that_evaluate_reads(capsys, tmp_path):
    mat = tmp_path / "sol.mat"
    solve = ["network", "solve", "--scheme", "straight-flight", *TINY, "--mat", str(mat)]
    code, out, err = run(capsys, solve)
    assert code == 0 and f"mat               {mat}" in out
    code, out, err = run(capsys, ["network", "evaluate", *TINY, "--trajectory", str(mat)])
    assert code == 0
    code, out, err = run(capsys, [*solve[:-1], str(tmp_path / "sol.txt")])
    assert code == 2 and "--mat" in err and "does not end in one of .mat" in err
