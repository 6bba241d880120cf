"""The ``ipsac`` command line, run in-process: output, JSON, files, and one-line errors."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import pytest

import ipsac
from ipsac import SystemParams
from ipsac.cli.main import main, parse_value, parse_vary

SMALL = ["--set", "duration=50"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------- basics
def test_version(capsys):
    code, out, err = run(capsys, "--version")
    assert code == 0
    assert out.strip() == f"ipsac {ipsac.__version__}"


@pytest.mark.parametrize(
    "argv",
    [
        ["--help"],
        ["solve", "--help"],
        ["sweep", "--help"],
        ["summary", "--help"],
        ["figures", "--help"],
        ["evaluate", "--help"],
        ["network", "evaluate", "--help"],
    ],
)
def test_help(capsys, argv):
    code, out, err = run(capsys, *argv)
    assert code == 0
    assert "usage: ipsac" in out and err == ""


def test_parse_value():
    assert parse_value("6e-5") == 6e-5
    assert parse_value("10") == 10 and isinstance(parse_value("10"), int)
    assert parse_value(".5") == 0.5
    assert parse_value("none") is None and parse_value("None") is None
    assert parse_value("true") is True and parse_value("False") is False
    assert parse_value("horizontal") == "horizontal"
    assert parse_value('"quoted"') == "quoted"


def test_parse_vary():
    assert parse_vary("frame_length=2.5,5") == ("frame_length", [2.5, 5])
    assert parse_vary("target_distance,start,end=50:50:50,100:none:none") == (
        ("target_distance", "start", "end"),
        [(50, 50, 50), (100, None, None)],
    )


# ------------------------------------------------------------------ summary
def test_summary(capsys):
    code, out, err = run(capsys, "summary")
    assert code == 0 and err == ""
    p = SystemParams()
    lo, hi = p.sensing_interval
    assert f"[{lo:.6g}, {hi:.6g}] m" in out
    assert "x_r*" in out and "rho" in out and "f(x)" in out and "SNR* [dB]" in out
    for name in SystemParams.field_names():
        assert name in out
    assert len(out.splitlines()) < 60  # one screen


def test_summary_with_config_and_set(capsys, tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text("[params]\ngain_threshold = 1e-4\nframe_length = 2.5\n")
    code, out, err = run(capsys, "summary", "--config", str(cfg), "--set", "target_distance=200")
    assert code == 0
    p = SystemParams(gain_threshold=1e-4, frame_length=2.5, target_distance=200)
    lo, hi = p.sensing_interval
    assert f"[{lo:.6g}, {hi:.6g}] m" in out


# -------------------------------------------------------------------- solve
def test_solve_human(capsys):
    code, out, err = run(capsys, "solve", "--scheme", "proposed", *SMALL)
    assert code == 0, err
    sol = ipsac.solve(SystemParams(duration=50), "proposed")
    assert "proposed" in out
    assert f"{sol.average_rate:.8g} bit/s/Hz" in out
    assert "validation" in out and "ok" in out
    assert "x_l in [" in out


def test_solve_json(capsys):
    code, out, err = run(capsys, "solve", "--scheme", "precoder-only", "--json", *SMALL)
    assert code == 0, err
    data = json.loads(out)  # stdout is exactly one JSON object
    assert data["scheme"] == "precoder-only"
    assert set(data["params"]) == set(SystemParams.field_names())
    assert data["params"]["duration"] == 50
    assert isinstance(data["average_rate"], float)
    assert len(data["trajectory"]["t"]) == len(data["trajectory"]["x"]) >= 2
    assert len(data["sensing"]) == SystemParams(duration=50).frames
    first = data["sensing"][0]
    for key in ("frame", "start", "end", "x", "snr"):
        assert key in first
    assert len(first["precoder"]["re"]) == len(first["precoder"]["im"]) == 10
    assert data["validation"]["ok"] is True


def test_solve_json_upper_bound_is_strict_json(capsys):
    # the upper bound's info may hold NaN (condition residual at a boundary optimum)
    code, out, err = run(
        capsys,
        "solve",
        "--scheme",
        "upper-bound",
        "--json",
        "--set",
        "duration=50",
        "--set",
        "gain_threshold=4e-4",
    )
    assert code == 0, err
    json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


def test_solve_optimal_with_option(capsys):
    code, out, err = run(
        capsys,
        "solve",
        "--scheme",
        "optimal",
        "--option",
        "time_step=0.1",
        "--set",
        "duration=20",
        "--json",
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["scheme"] == "optimal" and data["validation"]["ok"] is True


def test_solve_plot(capsys, tmp_path):
    path = tmp_path / "sol.png"
    code, out, err = run(capsys, "solve", *SMALL, "--plot", str(path), "--frames", "1,3")
    assert code == 0, err
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


BAD_INPUT = [
    ["solve", "--scheme", "nope"],
    ["solve", "--set", "antenas=10"],  # unknown field
    ["solve", "--set", "antennas=abc"],  # bad value
    ["solve", "--set", "max_speed=-1"],  # out of range
    ["solve", "--set", "gain_threshold=1e-3"],  # infeasible Gamma
    ["summary", "--set", "gain_threshold=1e-3"],
    ["solve", "--set", "frame_length=3"],  # T not a multiple of T_f
    ["solve", "--set", "start=5000"],  # start out of reach
    ["solve", "--config", "does-not-exist.toml"],  # unreadable config
    ["solve", "--set", "duration"],  # bad --set syntax
    ["solve", "--set", "=3"],
    ["solve", "--option", "time_step=0.1"],  # proposed takes no options
    ["solve", "--scheme", "optimal", "--option", "bogus=1"],
    ["solve", "--frames", "x"],
    ["solve", "--no-such-flag"],  # argparse error
    ["frobnicate"],
    [],
    ["sweep", "--vary", "frame_length=2.5"],  # --out missing
    ["sweep", "--vary", "nope=1,2", "--out", "x.csv"],
    ["sweep", "--vary", "frame_length", "--out", "x.csv"],
    ["sweep", "--vary", "target_distance,start=1:2,3", "--out", "x.csv"],
    ["sweep", "--vary", "frame_length=3", "--out", "x.csv"],
    ["sweep", "--scheme", "proposed,nope", "--out", "x.csv"],
    ["sweep", "--option", "time_step=1", "--scheme", "optimal", "--out", "x.csv"],
    ["sweep", "--workers", "0", "--scheme", "proposed", "--out", "x.csv"],
    ["sweep", "--workers", "two", "--out", "x.csv"],
    ["figures", "--only", "2d"],
]


@pytest.mark.parametrize("argv", BAD_INPUT, ids=lambda a: " ".join(a) or "(no args)")
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("ipsac: error: ")
    assert not (tmp_path / "x.csv").exists()


def test_plot_to_missing_directory_is_bad_input(capsys, tmp_path):
    code, out, err = run(capsys, "solve", *SMALL, "--plot", str(tmp_path / "no" / "x.png"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--plot" in err


def test_unexpected_error_is_one_line_exit_1(capsys, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("kaboom\nsecond line")

    monkeypatch.setattr(ipsac.letter.dispatch, "solve", boom)
    code, out, err = run(capsys, "solve")
    assert code == 1
    assert err.strip().splitlines() == [
        "ipsac: error: internal error: RuntimeError: kaboom second line "
        "(rerun with --debug for the traceback)"
    ]
    with pytest.raises(RuntimeError):
        main(["--debug", "solve"])


# -------------------------------------------------------------------- sweep
def test_sweep_to_csv(capsys, tmp_path):
    from ipsac.engine.run import SweepResult

    path = tmp_path / "s.csv"
    code, out, err = run(
        capsys,
        "sweep",
        "--vary",
        "frame_length=2.5,5",
        "--vary",
        "gain_threshold=4e-5,6e-5",
        "--scheme",
        "proposed,upper-bound",
        *SMALL,
        "--workers",
        "1",
        "--out",
        str(path),
    )
    assert code == 0, err
    res = SweepResult.from_csv(path)
    assert len(res) == 2 * 2 * 2
    assert set(res.column("scheme")) == {"proposed", "upper-bound"}
    assert set(res.column("frame_length")) == {2.5, 5.0}
    assert all(res.column("valid"))
    assert "wrote 8 rows" in out and "proposed" in out
    # quiet: nothing on stdout, file rewritten
    code, out, err = run(
        capsys,
        "sweep",
        "--vary",
        "frame_length=5",
        "--scheme",
        "proposed",
        *SMALL,
        "--workers",
        "1",
        "--out",
        str(path),
        "--quiet",
    )
    assert code == 0 and out == "" and err == ""
    assert len(SweepResult.from_csv(path)) == 1


def test_sweep_zipped_fields(capsys, tmp_path):
    from ipsac.engine.run import SweepResult

    path = tmp_path / "z.csv"
    code, out, err = run(
        capsys,
        "sweep",
        "--vary",
        "target_distance,start,end=100:100:100,200:150:none",
        "--scheme",
        "proposed",
        *SMALL,
        "--workers",
        "1",
        "--out",
        str(path),
        "--quiet",
    )
    assert code == 0, err
    res = SweepResult.from_csv(path)
    assert list(res.column("target_distance")) == [100.0, 200.0]
    assert list(res.column("start")) == [100.0, 150.0]
    assert list(res.column("end")) == [100.0, 200.0]  # none follows D


def test_sweep_infeasible_points_are_rows(capsys, tmp_path):
    from ipsac.engine.run import SweepResult

    path = tmp_path / "i.csv"
    code, out, err = run(
        capsys,
        "sweep",
        "--vary",
        "gain_threshold=6e-5,1e-3",
        "--scheme",
        "proposed",
        *SMALL,
        "--workers",
        "1",
        "--out",
        str(path),
    )
    assert code == 0, err
    status = list(SweepResult.from_csv(path).column("status"))
    assert status[0] == "ok" and status[1].startswith("infeasible")
    assert "1 infeasible" in out


# ------------------------------------------------------------------ figures
@pytest.mark.slow
def test_figures_quick_writes_every_file(capsys, tmp_path):
    from ipsac.letter.figures.make import FIGURES, TRAJECTORY

    out_dir = tmp_path / "figs"
    code, out, err = run(capsys, "figures", "--out", str(out_dir), "--quick", "--workers", "1")
    assert code == 0, err
    stems = [f.stem for f in FIGURES] + [TRAJECTORY["stem"]]
    assert {"fig2a_rate_vs_frequency", "fig3_rate_vs_speed", "trajectory"} <= set(stems)
    for stem in stems:
        for suffix in (".csv", ".png", ".pdf"):
            path = out_dir / f"{stem}{suffix}"
            assert path.is_file() and path.stat().st_size > 200, path
            assert str(path) in out
    assert (out_dir / "fig2a_rate_vs_frequency.png").read_bytes()[:4] == b"\x89PNG"
    assert (out_dir / "fig2a_rate_vs_frequency.pdf").read_bytes()[:5] == b"%PDF-"


def test_figures_only_subset(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "figures",
        "--out",
        str(tmp_path),
        "--quick",
        "--only",
        "trajectory",
        "--quiet",
        "--scheme",
        "proposed,upper-bound",
    )
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "trajectory.csv",
        "trajectory.pdf",
        "trajectory.png",
    ]


# ------------------------------------------- empty paths and --plot (issue 18, item 3)
@pytest.mark.parametrize(
    "argv, needle",
    [
        (["solve", *SMALL, "--config", ""], "--config"),  # before: ignored, exit 0
        (["summary", "--config", " "], "--config"),
        (["solve", *SMALL, "--plot", ""], "--plot"),  # before: ignored, exit 0
        (["solve", *SMALL, "--plot", "noext"], "suffix"),
        (
            ["sweep", "--scheme", "proposed", *SMALL, "--out", "x.csv", "--cache", ""],
            "--cache",
        ),  # before: x.cache
        (
            ["figures", "--out", "", "--quick", "--only", "2a"],
            "--out",
        ),  # before: figures in the working directory
    ],
)
def test_empty_or_suffixless_paths_are_one_line_errors(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    assert err.startswith("ipsac: error: ") and err.count("\n") == 1 and needle in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written, no cache directory made


def test_solve_plot_reports_the_file_written(capsys, tmp_path):
    path = tmp_path / "sol.SVG"
    code, out, err = run(capsys, "solve", *SMALL, "--plot", str(path))
    assert code == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["sol.SVG"]
    assert path.read_bytes().lstrip().startswith(b"<?xml")
    (line,) = [ln for ln in out.splitlines() if ln.strip().startswith("plot ")]
    assert line.split()[1] == str(path)


# ------------------------------------------------------------- evaluate (issue 20)
EVAL = ["--set", "duration=20"]  # four frames of 5 s; x_I = x_F = D = 400 m


def _hover_csv(path, starts=(1.0, 6.0, 11.0, 16.0), x=400.0) -> str:
    rows = [f"0,{x},{starts[0]}", f"20,{x},{starts[1]}"] + [f",,{s}" for s in starts[2:]]
    path.write_text("t,x,sensing\n" + "\n".join(rows) + "\n")
    return str(path)


def test_evaluate_a_valid_trajectory_exits_0(capsys, tmp_path):
    traj = _hover_csv(tmp_path / "t.csv")
    code, out, err = run(capsys, "evaluate", *EVAL, "--trajectory", traj, "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert set(data) == {"ok", "rate", "upper_bound", "gap", "violations", "validation", "solution"}
    assert data["ok"] is True and data["validation"]["ok"] is True
    assert data["solution"]["scheme"] == "user"
    code, out, err = run(capsys, "evaluate", *EVAL, "--trajectory", traj)
    assert code == 0 and "verdict       valid" in out


def test_evaluate_an_invalid_trajectory_exits_1_naming_the_violations(capsys, tmp_path):
    traj = _hover_csv(tmp_path / "t.csv", x=350.0)
    code, out, err = run(capsys, "evaluate", *EVAL, "--trajectory", traj)
    assert code == 1 and err == ""
    assert "VIOLATION start at t = 0 s" in out and "VIOLATION end at t = 20 s" in out


def test_evaluate_with_a_separate_sensing_file_and_certify(capsys, tmp_path):
    traj = tmp_path / "t.csv"
    traj.write_text("t,x\n0,400\n5,400\n")
    sensing = tmp_path / "s.csv"
    sensing.write_text("sensing\n1\n")
    argv = ["evaluate", "--set", "duration=5", "--trajectory", str(traj)]
    code, out, err = run(capsys, *argv, "--sensing", str(sensing), "--certify", "--json")
    data = json.loads(out)
    assert code == 0 and data["upper_bound"] >= data["rate"] > 0
    code, out, err = run(capsys, *argv)
    assert code == 2 and "no sensing instants" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    "text, needle",
    [
        ("t,x,sensing\n0,400,1\n10,400,6\n", "must start at 0 and end at T = 20"),
        ("t,x,sensing\n0,400,1\n20,400,6\n", "need one per frame"),
        ("x,y\n0,1\n", "holds a network trajectory q"),
        ("t,x,sensing\n0,400,1\n20,nan?,6\n", "'nan?' is not a number"),
    ],
)
def test_evaluate_bad_input_is_one_line_exit_2(capsys, tmp_path, text, needle):
    path = tmp_path / "t.csv"
    path.write_text(text)
    code, out, err = run(capsys, "evaluate", *EVAL, "--trajectory", str(path))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("ipsac: error: ") and needle in err


def test_solve_mat_round_trips_through_evaluate(capsys, tmp_path):
    import scipy.io

    mat, plot = tmp_path / "sol.mat", tmp_path / "e.png"
    code, out, err = run(capsys, "solve", *EVAL, "--mat", str(mat))
    assert code == 0 and f"mat           {mat}" in out
    assert set(scipy.io.loadmat(mat)) >= {"t", "x", "W", "rate", "sensing"}
    code, out, err = run(
        capsys, "evaluate", *EVAL, "--trajectory", str(mat), "--plot", str(plot), "--json"
    )
    assert code == 0 and plot.stat().st_size > 0
    assert json.loads(out)["rate"] == pytest.approx(
        ipsac.solve(SystemParams(duration=20)).average_rate
    )
