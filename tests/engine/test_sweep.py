"""Parameter sweeps: rows equal direct solves whoever runs them; cache, CSV, bad specs."""

from __future__ import annotations

import dataclasses
import importlib
import json
import math

import numpy as np
import pytest

import ipsac
from ipsac import InfeasibleError, ParameterError, SystemParams
from ipsac.core.progress import progress_bar
from ipsac.engine.run import SweepResult, sweep, worker_pool
from ipsac.letter.dispatch import solve
from ipsac.letter.sweep import RESULT_COLUMNS

# The module whose ``solve`` the letter's tasks call (its adapter, ipsac.letter.sweep).
sweep_module = importlib.import_module("ipsac.letter.sweep")

BASE = SystemParams(duration=50.0)
GRID = {"frame_length": [2.5, 5.0], "gain_threshold": [4e-5, 6e-5]}
SCHEMES = ("proposed", "upper-bound", "precoder-only")
N_TASKS = 2 * 2 * len(SCHEMES)


def _without_seconds(res: SweepResult) -> SweepResult:
    """The result with the wall times zeroed: the only column allowed to differ."""
    rows = tuple({**row, "seconds": 0.0} for row in res.rows)
    return dataclasses.replace(res, rows=rows)


@pytest.fixture(scope="module")
def serial() -> SweepResult:
    return sweep(BASE, GRID, SCHEMES, workers=1, progress=False)


@pytest.fixture
def count_solves(monkeypatch):
    """Count the solves the sweep's tasks make (serial mode: tasks run in this process)."""
    calls = []

    def counting(params, scheme, **options):
        calls.append((scheme, options))
        return solve(params, scheme, **options)

    monkeypatch.setattr(sweep_module, "solve", counting)
    return calls


# ----------------------------------------------------------------- correctness
def test_rows_equal_direct_solves(serial):
    assert len(serial) == N_TASKS
    assert serial.columns == SystemParams.field_names() + RESULT_COLUMNS
    i = 0
    for tf in GRID["frame_length"]:  # first key varies slowest, then schemes in order
        for gamma in GRID["gain_threshold"]:
            params = BASE.replace(frame_length=tf, gain_threshold=gamma)
            for scheme in SCHEMES:
                row = serial.rows[i]
                assert row["frame_length"] == tf and row["gain_threshold"] == gamma
                assert row["scheme"] == scheme and row["status"] == "ok"
                assert row["start"] == row["end"] == params.target_distance
                sol = solve(params, scheme)
                assert row["average_rate"] == sol.average_rate  # same deterministic solve
                assert row["seconds"] >= 0 and row["valid"] is True
                i += 1


def test_column_and_filter(serial):
    proposed = serial.filter(scheme="proposed")
    assert len(proposed) == 4
    assert proposed.column("scheme").tolist() == ["proposed"] * 4
    rates = serial.column("average_rate")
    assert rates.dtype == np.float64 and rates.shape == (N_TASKS,)
    assert serial.column("antennas").dtype.kind == "i"
    assert serial.column("valid").dtype == bool
    one = serial.filter(scheme="upper-bound", frame_length=5, gain_threshold=6e-5)
    assert len(one) == 1
    assert one.rows[0]["average_rate"] == solve(BASE, "upper-bound").average_rate
    # The upper bound of (SP2) is above the proposed design at every point.
    assert np.all(
        serial.filter(scheme="upper-bound").column("average_rate")
        >= proposed.column("average_rate")
    )
    with pytest.raises(KeyError, match="nope"):
        serial.column("nope")
    with pytest.raises(KeyError, match="nope"):
        serial.filter(nope=1)


def test_zipped_fields_and_start_end_follow_target():
    res = sweep(
        BASE,
        {("target_distance", "start", "end"): [(100, 100, 100), (200, 150, 250)]},
        "precoder-only",
        workers=1,
        progress=False,
    )
    assert [(r["target_distance"], r["start"], r["end"]) for r in res] == [
        (100.0, 100.0, 100.0),
        (200.0, 150.0, 250.0),
    ]
    direct = solve(BASE.replace(target_distance=200, start=150, end=250), "precoder-only")
    assert res.rows[1]["average_rate"] == direct.average_rate
    # start/end left at None follow target_distance; a set one stays put.
    moved = sweep(BASE, {"target_distance": [100, 300]}, "proposed", workers=1, progress=False)
    assert [(r["start"], r["end"]) for r in moved] == [(100.0, 100.0), (300.0, 300.0)]
    fixed = sweep(
        BASE.replace(start=350), {"target_distance": [300]}, "proposed", workers=1, progress=False
    )
    assert (fixed.rows[0]["start"], fixed.rows[0]["end"]) == (350.0, 300.0)


def test_infeasible_point_is_a_row_not_an_abort():
    res = sweep(
        BASE,
        {"gain_threshold": [6e-5, 1e-3]},
        ["proposed", "upper-bound"],
        workers=1,
        progress=False,
    )
    ok, bad = res.filter(gain_threshold=6e-5), res.filter(gain_threshold=1e-3)
    assert [r["status"] for r in ok] == ["ok", "ok"]
    for row in bad:
        assert math.isnan(row["average_rate"]) and row["valid"] is False
        assert row["status"].startswith("infeasible: ")
        assert "\n" not in row["status"]
    with pytest.raises(InfeasibleError) as direct:
        solve(BASE.replace(gain_threshold=1e-3), "proposed")
    assert bad.rows[0]["status"] == f"infeasible: {direct.value}"


# ------------------------------------------------------------------ executors
def test_process_pool_equals_serial(serial):
    pooled = sweep(BASE, GRID, SCHEMES, workers=2, progress=False)
    assert _without_seconds(pooled) == _without_seconds(serial)


def test_shared_worker_pool_equals_serial(serial):
    with worker_pool(2):
        first = sweep(BASE, GRID, SCHEMES, workers=2, progress=False)
        second = sweep(BASE, GRID, SCHEMES, workers=2, progress=False)
    assert _without_seconds(first) == _without_seconds(serial) == _without_seconds(second)


@pytest.mark.slow
def test_dask_cluster_equals_serial(serial):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        by_client = sweep(BASE, GRID, SCHEMES, dask=client, progress=False)
        by_address = sweep(BASE, GRID, SCHEMES, dask=cluster.scheduler_address, progress=False)
        assert client.status == "running"  # a client we were given is left open
    assert _without_seconds(by_client) == _without_seconds(serial)
    assert _without_seconds(by_address) == _without_seconds(serial)


# -------------------------------------------------------------- cache, resume
def test_cache_reruns_only_missing_tasks(tmp_path, count_solves, serial):
    first = sweep(BASE, GRID, SCHEMES, workers=1, cache_dir=tmp_path, progress=False)
    assert len(count_solves) == N_TASKS
    files = sorted(tmp_path.glob("*.json"))
    assert len(files) == N_TASKS
    assert all(len(f.stem) == 64 for f in files)  # sha256 hex

    count_solves.clear()
    again = sweep(BASE, GRID, SCHEMES, workers=1, cache_dir=tmp_path, progress=False)
    assert count_solves == []
    assert again == first  # cached records keep their wall times too

    for f in files[:3]:
        f.unlink()
    files[3].write_text("{ truncated")  # an unreadable file is recomputed, not trusted
    resumed = sweep(BASE, GRID, SCHEMES, workers=1, cache_dir=tmp_path, progress=False)
    assert len(count_solves) == 4
    assert _without_seconds(resumed) == _without_seconds(serial)
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*"))

    # A different scheme option set, version or parameter is a different task.
    count_solves.clear()
    sweep(BASE.replace(max_speed=25), GRID, SCHEMES, workers=1, cache_dir=tmp_path, progress=False)
    assert len(count_solves) == N_TASKS


def test_interrupted_sweep_resumes(tmp_path, monkeypatch, serial):
    done = 5
    calls = []

    def interrupt_after(params, scheme, **options):
        if len(calls) == done:
            raise KeyboardInterrupt
        calls.append(scheme)
        return solve(params, scheme, **options)

    monkeypatch.setattr(sweep_module, "solve", interrupt_after)
    with pytest.raises(KeyboardInterrupt):
        sweep(BASE, GRID, SCHEMES, workers=1, cache_dir=tmp_path, progress=False)
    assert len(list(tmp_path.glob("*.json"))) == done
    assert [p.name for p in tmp_path.iterdir() if not p.name.endswith(".json")] == []

    calls.clear()
    monkeypatch.setattr(
        sweep_module, "solve", lambda p, s, **o: calls.append(s) or solve(p, s, **o)
    )
    resumed = sweep(BASE, GRID, SCHEMES, workers=1, cache_dir=tmp_path, progress=False)
    assert len(calls) == N_TASKS - done
    assert _without_seconds(resumed) == _without_seconds(serial)


def test_identical_tasks_are_solved_once(count_solves):
    res = sweep(BASE, {"frame_length": [5.0, 5]}, "proposed", workers=1, progress=False)
    assert len(res) == 2 and len(count_solves) == 1
    assert res.rows[0] == res.rows[1]


# ------------------------------------------------------------------------ CSV
def test_csv_round_trip_and_header(tmp_path):
    res = sweep(
        BASE,
        {"gain_threshold": [4e-5, 1e-3], ("start", "end"): [(400, 380)]},
        ["proposed", "time-division"],
        workers=1,
        progress=False,
    )
    path = res.to_csv(tmp_path / "sweep.csv")
    assert [p.name for p in tmp_path.iterdir()] == ["sweep.csv"]  # no temporary left
    back = SweepResult.from_csv(path)
    assert back == res
    assert back.created == res.created and back.version == ipsac.__version__
    assert back.rows[0]["antennas"] == 10 and isinstance(back.rows[0]["antennas"], int)
    assert math.isnan(back.filter(gain_threshold=1e-3).rows[0]["average_rate"])

    text = path.read_text()
    header = [line for line in text.splitlines() if line.startswith("# ")]
    meta = {k: json.loads(v) for k, _, v in (line[2:].partition(": ") for line in header)}
    assert meta["ipsac_version"] == ipsac.__version__
    assert meta["vary"] == {"gain_threshold": [4e-5, 1e-3], "start,end": [[400, 380]]}
    assert meta["schemes"] == ["proposed", "time-division"]
    assert meta["params"] == BASE.to_dict() and meta["options"] == {}
    assert meta["created"] == res.created
    assert back.metadata == meta
    assert text.splitlines()[len(header)].split(",") == list(res.columns)

    path.write_text(text)  # overwriting works and stays atomic
    assert SweepResult.from_csv(path) == res


def test_from_csv_rejects_other_files(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text('# format: "other/9"\na,b\n1,2\n')
    with pytest.raises(ParameterError, match="format"):
        SweepResult.from_csv(bad)
    with pytest.raises(ParameterError, match="cannot read"):
        SweepResult.from_csv(tmp_path / "missing.csv")


# ------------------------------------------------------------------ bad specs
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"vary": {"speed": [1, 2]}}, "speed"),
        ({"vary": {("target_distance", "strat"): [(1, 1)]}}, "strat"),
        ({"vary": {"max_speed": []}}, "max_speed.*empty"),
        ({"vary": {"max_speed": 30}}, "max_speed"),
        ({"vary": {"max_speed": "30"}}, "max_speed"),
        ({"vary": {("start", "end"): [(1, 2, 3)]}}, "start,end"),
        ({"vary": {"start": [1], ("start", "end"): [(1, 2)]}}, "start.*more than once"),
        ({"vary": {"altitude": [50, -1]}}, r"point 2 \(altitude=-1\): altitude"),
        ({"vary": {"frame_length": [5, 3]}}, r"point 2 \(frame_length=3\): duration"),
        ({"schemes": ["proposed", "best"]}, "best"),
        ({"schemes": []}, "schemes"),
        ({"schemes": ["proposed", "proposed"]}, "more than once"),
        ({"options": {"upper-bound": {"x": 1}}}, "upper-bound.*not swept"),
        ({"options": {"proposed": {"x": object()}}}, "options"),
        ({"workers": 0}, "workers"),
        ({"workers": 2, "dask": "tcp://127.0.0.1:1"}, "workers and dask"),
        ({"dask": 42}, "dask"),
    ],
)
def test_bad_spec_raises_before_running(kwargs, match, count_solves, tmp_path):
    spec = {"vary": {"max_speed": [30]}, "schemes": ["proposed"], **kwargs}
    with pytest.raises(ParameterError, match=match):
        sweep(
            BASE,
            workers=kwargs.get("workers", None if "dask" in kwargs else 1),
            cache_dir=tmp_path / "cache",
            progress=False,
            **{k: v for k, v in spec.items() if k != "workers"},
        )
    assert count_solves == []
    assert not (tmp_path / "cache").exists()


def test_option_a_scheme_rejects_is_an_error():
    with pytest.raises(ParameterError, match="proposed.*takes no options"):
        sweep(BASE, None, "proposed", options={"proposed": {"grid": 3}}, workers=1, progress=False)


def test_empty_vary_is_the_base_point():
    res = sweep(BASE.to_dict(), {}, "upper-bound", workers=1, progress=False)
    assert len(res) == 1 and res.rows[0]["average_rate"] == solve(BASE, "upper-bound").average_rate


# --------------------------------------------------------------- progress bar
def test_progress_bar(capsys):
    with progress_bar(3, "work", enabled=False) as bar:
        bar.advance(3)
    assert not bar.enabled
    assert capsys.readouterr().err == ""
    with progress_bar(3, "work", enabled=True, completed=1) as bar:
        bar.advance(2)
    assert bar.enabled
    captured = capsys.readouterr()
    assert "3/3" in captured.err and captured.out == ""


def test_sweep_progress_on_stderr(capsys):
    sweep(BASE, {"frame_length": [5.0]}, "proposed", workers=1, progress=True)
    captured = capsys.readouterr()
    assert "1/1" in captured.err and captured.out == ""


def test_scheme_options_reach_their_scheme_only(count_solves):
    pytest.importorskip("ipsac.letter.schemes.optimal")
    opts = {"refine": False}
    res = sweep(
        BASE,
        {"frame_length": [5.0]},
        ["optimal", "proposed"],
        options={"optimal": opts},
        workers=1,
        progress=False,
    )
    assert count_solves == [("optimal", opts), ("proposed", {})]
    assert res.rows[0]["average_rate"] == solve(BASE, "optimal", **opts).average_rate
    assert res.rows[0]["valid"] is True
    assert res.inputs["options"] == {"optimal": opts}
