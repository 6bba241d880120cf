"""Reliability of the letter layer: bad input, the package's own edge output, corrupt
caches, and the CLI's rough edges. One test (or a few) per item of the reliability
issue; each failed on the code before the fix (noted per test)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import ipsac
from ipsac import ParameterError, Solution, SystemParams, validate
from ipsac.cli.main import main
from ipsac.engine.run import sweep
from ipsac.letter.solution import SensingInterval

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
SRC = str(Path(ipsac.__file__).resolve().parents[1])
SMALL = ["--set", "duration=50"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code, err, *needles):
    assert code == 2, err
    assert err.startswith("ipsac: error: ") and err.count("\n") == 1, err
    assert "internal error" not in err
    for needle in needles:
        assert needle in err, err


# ------------------------------------------------- item 1: dask is an extra
def test_dask_is_an_extra_covered_by_the_test_extra():
    path = ROOT / "pyproject.toml"
    if not path.is_file():
        pytest.skip("not run from a source checkout")
    project = tomllib.loads(path.read_text(encoding="utf-8"))["project"]
    assert not any("dask" in d or "distributed" in d for d in project["dependencies"])
    extras = project["optional-dependencies"]
    assert any("distributed" in d for d in extras["dask"])
    assert any("distributed" in d for d in extras["test"])


def test_dask_option_without_distributed_is_exit_2(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    code, out, err = run(
        capsys,
        "sweep",
        "--scheme",
        "proposed",
        *SMALL,
        "--dask",
        "tcp://127.0.0.1:8786",
        "--out",
        str(tmp_path / "d.csv"),
        "--no-cache",
    )
    one_line_error(code, err, "ipsac[dask]")


# ---------------------------------------- item 5: the package accepts its own output
def test_breakpoint_one_float_step_past_T_is_snapped(capsys):
    # Before: the last breakpoint was 13.000000000000002 and validate failed (exit 1).
    code, out, err = run(
        capsys,
        "solve",
        "--scheme",
        "proposed",
        "--set",
        "frame_length=1.3",
        "--set",
        "sensing_time=1.3",
        "--set",
        "duration=13",
    )
    assert code == 0, out + err
    sol = ipsac.solve(SystemParams(frame_length=1.3, sensing_time=1.3, duration=13), "proposed")
    assert sol.times[-1] == 13.0 and np.all(np.diff(sol.times) > 0)


def test_time_division_without_cancellation(capsys):
    # Before: flight throughput = all - hover integrals cancelled to 1e-8 relative (exit 1).
    code, out, err = run(
        capsys,
        "solve",
        "--scheme",
        "time-division",
        "--set",
        "sensing_time=4.9999999",
        "--set",
        "duration=50",
    )
    assert code == 0, out + err
    p = SystemParams(sensing_time=4.9999999, duration=50)
    sol = ipsac.solve(p, "time-division")
    report = validate(sol)
    assert report.ok and sol.average_rate > 0
    # Independent: the UAV hovers over D except for 1e-7 s per frame, during which it
    # moves at most 1.5e-6 m; no data while sensing. So the throughput is
    # L (T_f - tau0) f(D) to first order.
    approx = (
        p.frames
        * (p.frame_length - p.sensing_time)
        * float(ipsac.letter.model.communication_rate(p, 400.0))
    )
    assert sol.throughput == pytest.approx(approx, rel=1e-6)


def test_tiny_pieces_are_merged():
    p = SystemParams(duration=10, frame_length=10, sensing_time=1.0, end=310.0)
    w = ipsac.optimal_precoder(p, 400.0)
    snr = float(ipsac.sensing_snr(p, 400.0))
    sensing = [SensingInterval(1, 0.0, 1.0, 400.0, w, snr)]
    base_t, base_x = [0.0, 1.0, 4.0, 10.0], [400.0, 400.0, 310.0, 310.0]
    clean = Solution.build(p, "test", base_t, base_x, sensing)
    # A 1e-15 s piece after the hover and another one before T (rounding debris).
    t = [0.0, 1.0, 1.0 + 1e-15, 4.0, 10.0 - 1e-15, 10.0]
    x = [400.0, 400.0, 400.0 - 3e-14, 310.0, 310.0, 310.0]
    sol = Solution.build(p, "test", t, x, sensing)
    assert np.min(np.diff(sol.times)) > 1e-9
    assert sol.times.size == clean.times.size
    assert sol.average_rate == pytest.approx(clean.average_rate, rel=1e-13)
    assert validate(sol).ok


# --------------------------------------------------- item 6: clear exit 2, not exit 1
@pytest.mark.parametrize(
    "content", [b"\x00\x01\x02\xff\xfe binary", "antennas = 8\n".encode("utf-16")]
)
def test_binary_or_utf16_config(capsys, tmp_path, content):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    code, out, err = run(capsys, "solve", "--config", str(path))
    one_line_error(code, err, "UTF-8")
    with pytest.raises(ParameterError, match="UTF-8"):
        SystemParams.from_toml(path)


def test_binary_csv_is_a_parameter_error(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_bytes("# format: x\n".encode("utf-16"))
    with pytest.raises(ParameterError, match="UTF-8"):
        ipsac.SweepResult.from_csv(path)


def test_cache_that_is_a_file(capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    code, out, err = run(
        capsys,
        "sweep",
        "--scheme",
        "proposed",
        *SMALL,
        "--out",
        str(tmp_path / "d.csv"),
        "--cache",
        str(tmp_path / "file"),
    )
    one_line_error(code, err, "--cache", "not a directory")
    code, out, err = run(
        capsys,
        "sweep",
        "--scheme",
        "proposed",
        *SMALL,
        "--out",
        str(tmp_path / "d.csv"),
        "--cache",
        str(tmp_path / "file" / "sub"),
    )
    one_line_error(code, err, "--cache")
    with pytest.raises(ParameterError, match="cache_dir"):
        sweep(SystemParams(duration=50), workers=1, cache_dir=tmp_path / "file", progress=False)


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() == 0, reason="permission bits do not stop root"
)
def test_unwritable_out_and_cache_directories(capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code, out, err = run(
            capsys, "sweep", "--scheme", "proposed", *SMALL, "--out", str(locked / "d.csv")
        )
        one_line_error(code, err, "--out")
        code, out, err = run(
            capsys,
            "sweep",
            "--scheme",
            "proposed",
            *SMALL,
            "--out",
            str(tmp_path / "d.csv"),
            "--cache",
            str(locked),
        )
        one_line_error(code, err, "--cache")
    finally:
        locked.chmod(0o700)


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux procfs")
def test_out_where_nothing_can_be_created(capsys):
    # procfs takes no new files, not even from root: before, the default cache
    # directory beside --out failed with an internal error (exit 1).
    code, out, err = run(
        capsys, "sweep", "--scheme", "proposed", *SMALL, "--out", "/proc/ipsac-d.csv"
    )
    one_line_error(code, err, "--out")


# --------------------------------------------------------- item 8: nonsense rejected
@pytest.mark.parametrize(
    "field, value",
    [
        ("antennas", 1e8),
        ("duration", 5e9),
        ("altitude", 1e308),
        ("beta0_db", 5000),
        ("max_speed", 1e300),
        ("noise_db", -1e6),
        ("target_distance", 1e12),
        ("start", -1e200),
        ("max_power", 1e30),
    ],
)
def test_unphysical_values_name_field_and_range(field, value):
    with pytest.raises(
        ParameterError, match=rf"^{field}: got .*must (lie in|be an integer in) [\[(]"
    ):
        SystemParams(**{field: value})


def test_too_many_frames():
    with pytest.raises(ParameterError, match="100000"):
        SystemParams(duration=2e5, frame_length=1.0)


def test_generous_bounds_still_solve():
    # Near the ends of the ranges the solutions are still valid.
    p = SystemParams(
        antennas=256,
        altitude=5000.0,
        target_distance=50_000.0,
        max_speed=300.0,
        gain_threshold=1e-6,
        duration=200.0,
        frame_length=20.0,
        sensing_time=1.0,
    )
    for scheme in ("proposed", "upper-bound", "precoder-only"):
        try:
            sol = ipsac.solve(p, scheme)
        except ipsac.InfeasibleError:
            continue
        assert validate(sol).ok, scheme


def test_workers_100000_is_exit_2(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "sweep",
        "--scheme",
        "proposed",
        *SMALL,
        "--out",
        str(tmp_path / "d.csv"),
        "--workers",
        "100000",
    )
    one_line_error(code, err, "workers", "100000")


@pytest.mark.parametrize("option", ["free_endpoints=maybe", "refine=1", "time_step=fast"])
def test_option_values_are_checked(capsys, option):
    code, out, err = run(capsys, "solve", "--scheme", "optimal", *SMALL, "--option", option)
    one_line_error(code, err, option.split("=")[0])


def test_sweep_option_values_are_checked(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "sweep",
        "--scheme",
        "optimal",
        *SMALL,
        "--out",
        str(tmp_path / "d.csv"),
        "--option",
        "optimal.free_endpoints=maybe",
    )
    one_line_error(code, err, "free_endpoints")


# ---------------------------------------------------- item 9: the cache verifies records
def _records(cache: Path) -> list[Path]:
    return sorted(p for p in cache.iterdir() if p.suffix == ".json")


def test_edited_cache_record_is_recomputed(tmp_path):
    base, grid = SystemParams(duration=50), {"frame_length": [2.5, 5.0]}
    first = sweep(base, grid, ["proposed"], workers=1, cache_dir=tmp_path, progress=False)
    assert first.cached == 0 and first.tasks == 2
    for path in _records(tmp_path):
        data = json.loads(path.read_text())
        data["result"]["average_rate"] = 99.0  # tampered, checksum left as it was
        path.write_text(json.dumps(data))
    again = sweep(base, grid, ["proposed"], workers=1, cache_dir=tmp_path, progress=False)
    assert again.cached == 0
    fresh = [ipsac.solve(base.replace(frame_length=f), "proposed").average_rate for f in (2.5, 5.0)]
    assert list(again.column("average_rate")) == fresh
    third = sweep(base, grid, ["proposed"], workers=1, cache_dir=tmp_path, progress=False)
    assert third.cached == 2 and list(third.column("average_rate")) == fresh


def test_directory_in_place_of_a_record(tmp_path):
    base = SystemParams(duration=50)
    sweep(base, None, ["proposed"], workers=1, cache_dir=tmp_path, progress=False)
    (record,) = _records(tmp_path)
    record.unlink()
    record.mkdir()
    (record / "keep").write_text("not ours")  # a non-empty directory is left alone
    with pytest.warns(RuntimeWarning, match="could not be written"):
        res = sweep(base, None, ["proposed"], workers=1, cache_dir=tmp_path, progress=False)
    assert res.rows[0]["average_rate"] == ipsac.solve(base, "proposed").average_rate
    assert (record / "keep").read_text() == "not ours"


def test_cli_reports_cache_reuse(capsys, tmp_path):
    argv = [
        "sweep",
        "--scheme",
        "proposed,upper-bound",
        "--vary",
        "frame_length=2.5,5",
        *SMALL,
        "--out",
        str(tmp_path / "d.csv"),
    ]
    code, out, err = run(capsys, *argv)
    assert code == 0 and "0 of 4 tasks from cache" in out
    code, out, err = run(capsys, *argv)
    assert code == 0 and "4 of 4 tasks from cache" in out


# ------------------------------------------------------------------- item 10: API errors
def test_unknown_constructor_argument_is_parameter_error():
    with pytest.raises(ParameterError, match="foo"):
        SystemParams(foo=1)
    with pytest.raises(ParameterError, match="positional"):
        SystemParams(*range(15))


def test_validate_rejects_non_solutions():
    with pytest.raises(ParameterError, match="Solution"):
        validate("x")


@pytest.mark.parametrize("text", ["{}", "[]", "not json", '{"scheme": "proposed", "params": {}}'])
def test_from_json_rejects_bad_input(text):
    with pytest.raises(ParameterError, match="solution"):
        Solution.from_json(text)


def test_position_outside_the_flight_is_an_error():
    sol = ipsac.solve(SystemParams(duration=50), "proposed")
    for t in (-5.0, 50.1, math.nan):
        with pytest.raises(ParameterError, match=r"\[0, T\]"):
            sol.position(t)
        with pytest.raises(ParameterError, match=r"\[0, T\]"):
            sol.rate([1.0, t])
    # Rounding at the ends is not an error: x(T + 1e-12) = x(T).
    assert sol.position(50.0 + 1e-12) == sol.position(50.0) == sol.positions[-1]


# --------------------------------------------------------------- the new-user issue
def test_sweep_lists_every_invalid_point_1_based():
    with pytest.raises(ParameterError) as info:
        sweep(SystemParams(), {"frame_length": [5.0, 3.0, 7.0]}, workers=1, progress=False)
    msg = str(info.value)
    assert "2 of 3 point(s)" in msg and "point 2 (frame_length=3.0)" in msg
    assert "point 3 (frame_length=7.0)" in msg and "point 1 " not in msg


def test_duration_error_suggests_valid_values():
    # 500 / 3 = 166.7 frames: 166 or 167 frames, i.e. T = 498 or 501 s, or
    # T_f = 500/167 = 2.994... or 500/166 = 3.012... s.
    with pytest.raises(ParameterError) as info:
        SystemParams(frame_length=3)
    msg = str(info.value)
    assert "duration=498 or 501" in msg
    assert f"{500 / 167:.10g}" in msg and f"{500 / 166:.10g}" in msg


def test_summary_marks_its_own_interval_ends_feasible(capsys):
    code, out, err = run(
        capsys,
        "summary",
        "--set",
        "antennas=16",
        "--set",
        "altitude=80",
        "--set",
        "gain_threshold=8e-5",
    )
    assert code == 0
    edge_rows = [
        line.split() for line in out.splitlines() if line.rstrip().endswith("r") and "D " in line
    ]
    assert len(edge_rows) == 2 and all(r[1] == "yes" for r in edge_rows)


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["--plot", "PLOT", "--frames", "5,200"], ["100 frame(s)", "LAST <= 100"]),
        (["--frames", "1,2"], ["--plot"]),
        (["--plot", "out.jpg"], [".png", ".pdf", ".svg"]),
    ],
)
def test_solve_plot_options_checked(capsys, tmp_path, argv, needles):
    argv = [
        str(tmp_path / "p.png") if a == "PLOT" else (str(tmp_path / a) if a.endswith(".jpg") else a)
        for a in argv
    ]
    code, out, err = run(capsys, "solve", *argv)
    one_line_error(code, err, *needles)


def test_solve_plot_defaults_to_a_readable_window(capsys, tmp_path):
    code, out, err = run(capsys, "solve", "--plot", str(tmp_path / "p.png"))
    assert code == 0, err
    assert "frames 1-3 of 100" in out and (tmp_path / "p.png").is_file()


def test_solve_prints_units_of_info(capsys):
    code, out, err = run(capsys, "solve", *SMALL)
    (line,) = [ln for ln in out.splitlines() if ln.strip().startswith("info")]
    assert line.rstrip().endswith(" m") and "x_r=" in line


def test_python_dash_m_ipsac():
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [sys.executable, "-m", "ipsac", "--version"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert done.returncode == 0 and done.stdout.strip() == f"ipsac {ipsac.__version__}"
