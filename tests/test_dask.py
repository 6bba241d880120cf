"""Sweeps on a real Dask cluster: a ``dask scheduler`` and ``dask worker`` processes
started here on 127.0.0.1 (free ports), stopped by the fixture's finalizer.

Nothing here opens a default client in this process: the old code only worked when
one was open (``as_completed`` looked for it), so these tests would have failed.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import ipsac
from ipsac import SystemParams
from ipsac.cli import main
from ipsac.sweep import sweep

distributed = pytest.importorskip("distributed")

SRC = str(Path(ipsac.__file__).resolve().parents[1])


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    fh = open(log, "wb")
    try:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=fh, stderr=subprocess.STDOUT,
                                env=_env(), start_new_session=True)
    finally:
        fh.close()


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


class Cluster:
    def __init__(self, tmp: Path, n_workers: int) -> None:
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        port = self.address.rsplit(":", 1)[1]
        self.procs: list[subprocess.Popen] = []
        self.workers: dict[str, subprocess.Popen] = {}
        self.procs.append(_start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", port, "--dashboard-address", ":0"],
                                 tmp / "scheduler.log"))
        for i in range(n_workers):
            name = f"w{i}"
            proc = _start(["distributed.cli.dask_worker", self.address, "--name", name,
                           "--nthreads", "1", "--no-nanny", "--dashboard-address", ":0",
                           "--host", "127.0.0.1", "--death-timeout", "60"],
                          tmp / f"{name}.log")
            self.procs.append(proc)
            self.workers[name] = proc
        self.client = distributed.Client(self.address, set_as_default=False, timeout=60)
        self.client.wait_for_workers(n_workers, timeout=60)

    def worker_names(self) -> dict[str, str]:
        """address -> name"""
        return {a: w["name"] for a, w in self.client.scheduler_info()["workers"].items()}

    def close(self) -> None:
        self.client.close()
        for proc in reversed(self.procs):
            _stop(proc)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask"), n_workers=2)
    yield c
    c.close()


def test_cli_sweep_on_a_scheduler_address(cluster, tmp_path, capsys):
    out = tmp_path / "d.csv"
    code = main(["sweep", "--scheme", "proposed", "--set", "duration=50", "--dask", cluster.address,
                 "--out", str(out), "--no-cache", "--quiet"])
    assert code == 0, capsys.readouterr().err
    res = ipsac.SweepResult.from_csv(out)
    ref = ipsac.solve(SystemParams(duration=50), "proposed")
    assert res.rows[0]["status"] == "ok"
    assert res.rows[0]["average_rate"] == ref.average_rate  # same deterministic solve


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_is_survived(cluster):
    """SIGKILL the worker that is running a task: the scheduler reruns its tasks on the
    other worker and the sweep returns every row, equal to the serial solves."""
    base = SystemParams(duration=400, frame_length=1.0)
    grid = {"target_distance": [300.0, 400.0, 500.0, 550.0]}
    box: dict[str, object] = {}

    def run() -> None:
        try:
            box["result"] = sweep(base, grid, ["optimal"], dask=cluster.address, progress=False,
                                  options={"optimal": {"certify_time": 0.3}})
        except BaseException as exc:  # noqa: BLE001 - reported below
            box["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline and thread.is_alive():
        busy = {a: keys for a, keys in cluster.client.processing().items()
                if any(str(k).startswith("ipsac-sweep-") for k in keys)}
        if len(busy) == 2 or (busy and time.monotonic() > deadline - 55):
            victim = cluster.worker_names()[next(iter(busy))]
        else:
            time.sleep(0.02)
    assert victim is not None, "no worker was seen running a task"
    os.killpg(cluster.workers[victim].pid, signal.SIGKILL)
    thread.join(120)
    assert not thread.is_alive()
    assert "error" not in box, box.get("error")
    res = box["result"]
    assert [r["status"] for r in res.rows] == ["ok"] * 4
    # An independent serial solve, in this process, of one point.
    ref = ipsac.solve(base.replace(target_distance=300.0), "optimal", certify_time=0.3)
    assert res.filter(target_distance=300.0).rows[0]["average_rate"] == ref.average_rate


def test_address_without_port_is_exit_2_at_once(capsys, tmp_path):
    t0 = time.monotonic()
    code = main(["sweep", "--scheme", "proposed", "--set", "duration=50", "--dask", "tcp://127.0.0.1",
                 "--out", str(tmp_path / "d.csv"), "--no-cache"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "port" in err
    assert time.monotonic() - t0 < 30  # not distributed's 60 s connect timeout


def test_unreachable_scheduler_is_exit_2(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules["ipsac.sweep"], "DASK_CONNECT_TIMEOUT", 2.0)
    code = main(["sweep", "--scheme", "proposed", "--set", "duration=50", "--dask",
                 f"tcp://127.0.0.1:{_free_port()}", "--out", str(tmp_path / "d.csv"), "--no-cache"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "cannot connect" in err


def test_cli_figures_on_a_scheduler_address(cluster, tmp_path, capsys):
    # figures --dask goes through the same sweep path (failed with "No clients found").
    code = main(["figures", "--out", str(tmp_path), "--quick", "--only", "2b", "--scheme",
                 "proposed,upper-bound", "--dask", cluster.address, "--no-cache", "--quiet"])
    assert code == 0, capsys.readouterr().err
    (csv,) = tmp_path.glob("fig2b*.csv")
    res = ipsac.SweepResult.from_csv(csv)
    assert len(res) > 0 and set(res.column("status")) == {"ok"}
