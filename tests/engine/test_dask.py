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
import types
from pathlib import Path

import pytest

import ipsac
from ipsac import SystemParams
from ipsac.cli.main import main
from ipsac.engine.run import sweep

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
        return subprocess.Popen(
            [sys.executable, "-m", *args],
            stdout=fh,
            stderr=subprocess.STDOUT,
            env=_env(),
            start_new_session=True,
        )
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
        self.procs.append(
            _start(
                [
                    "distributed.cli.dask_scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    port,
                    "--dashboard-address",
                    ":0",
                ],
                tmp / "scheduler.log",
            )
        )
        for i in range(n_workers):
            name = f"w{i}"
            proc = _start(
                [
                    "distributed.cli.dask_worker",
                    self.address,
                    "--name",
                    name,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--dashboard-address",
                    ":0",
                    "--host",
                    "127.0.0.1",
                    "--death-timeout",
                    "60",
                ],
                tmp / f"{name}.log",
            )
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
    code = main(
        [
            "sweep",
            "--scheme",
            "proposed",
            "--set",
            "duration=50",
            "--dask",
            cluster.address,
            "--out",
            str(out),
            "--no-cache",
            "--quiet",
        ]
    )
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
            box["result"] = sweep(
                base,
                grid,
                ["optimal"],
                dask=cluster.address,
                progress=False,
                options={"optimal": {"certify_time": 0.3}},
            )
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline and thread.is_alive():
        busy = {
            a: keys
            for a, keys in cluster.client.processing().items()
            if any(str(k).startswith("ipsac-sweep-") for k in keys)
        }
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
    code = main(
        [
            "sweep",
            "--scheme",
            "proposed",
            "--set",
            "duration=50",
            "--dask",
            "tcp://127.0.0.1",
            "--out",
            str(tmp_path / "d.csv"),
            "--no-cache",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "port" in err
    assert time.monotonic() - t0 < 30  # not distributed's 60 s connect timeout


def test_unreachable_scheduler_is_exit_2(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules["ipsac.engine.cluster"], "DASK_CONNECT_TIMEOUT", 2.0)
    code = main(
        [
            "sweep",
            "--scheme",
            "proposed",
            "--set",
            "duration=50",
            "--dask",
            f"tcp://127.0.0.1:{_free_port()}",
            "--out",
            str(tmp_path / "d.csv"),
            "--no-cache",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "cannot connect" in err


def test_cli_figures_on_a_scheduler_address(cluster, tmp_path, capsys):
    # figures --dask goes through the same sweep path (failed with "No clients found").
    code = main(
        [
            "figures",
            "--out",
            str(tmp_path),
            "--quick",
            "--only",
            "2b",
            "--scheme",
            "proposed,upper-bound",
            "--dask",
            cluster.address,
            "--no-cache",
            "--quiet",
        ]
    )
    assert code == 0, capsys.readouterr().err
    (csv,) = tmp_path.glob("fig2b*.csv")
    res = ipsac.SweepResult.from_csv(csv)
    assert len(res) > 0 and set(res.column("status")) == {"ok"}


# ------------------------------------------- cluster faults (issue 18, item 2)
def _sweep_cli(address: str, out: Path, env: dict[str, str]) -> subprocess.Popen:
    """`ipsac sweep` of four optimal solves (seconds each) on ``address``, as a process of its
    own, so that everything it prints on stderr is seen."""
    argv = [
        sys.executable,
        "-m",
        "ipsac",
        "sweep",
        "--scheme",
        "optimal",
        "--set",
        "duration=400",
        "--set",
        "frame_length=1",
        "--option",
        "optimal.certify_time=0.3",
        "--vary",
        "target_distance=300,400,500,550",
        "--dask",
        address,
        "--out",
        str(out),
        "--no-cache",
        "--quiet",
    ]
    return subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, start_new_session=True
    )


def _wait_until_running(cluster: Cluster, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if any(
            str(k).startswith("ipsac-sweep-")
            for keys in cluster.client.processing().values()
            for k in keys
        ):
            return
        time.sleep(0.05)
    raise AssertionError(f"no task was seen running (sweep exit {proc.poll()})")


def _finish(proc: subprocess.Popen, bound: float) -> tuple[int, str]:
    """Exit code and stderr; a sweep still running after ``bound`` seconds fails the test
    (before the fix it waited forever)."""
    try:
        _, err = proc.communicate(timeout=bound)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise AssertionError(f"the sweep was still waiting {bound:g} s after the fault") from None
    return proc.returncode, err.decode()


@pytest.mark.slow
def test_scheduler_lost_mid_sweep_is_one_line_and_exit_2(tmp_path):
    # Before: exit 1 and a 24-line traceback (FutureCancelledError, scheduler-connection-lost).
    cluster = Cluster(tmp_path, n_workers=1)
    try:
        proc = _sweep_cli(cluster.address, tmp_path / "s.csv", _env())
        _wait_until_running(cluster, proc)
        os.killpg(cluster.procs[0].pid, signal.SIGKILL)  # the scheduler
        code, err = _finish(proc, 120)
    finally:
        cluster.close()
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("ipsac: error: dask: lost the connection"), err
    assert "of 4 task(s) had finished" in err
    assert not (tmp_path / "s.csv").exists()


@pytest.mark.slow
def test_every_worker_lost_gives_up_after_the_timeout(tmp_path):
    # Before: the sweep waited forever, silently.
    cluster = Cluster(tmp_path, n_workers=1)
    try:
        env = {**_env(), "IPSAC_DASK_WORKER_TIMEOUT": "3"}
        proc = _sweep_cli(cluster.address, tmp_path / "s.csv", env)
        _wait_until_running(cluster, proc)
        for worker in cluster.workers.values():
            os.killpg(worker.pid, signal.SIGKILL)
        code, err = _finish(proc, 120)
    finally:
        cluster.close()
    assert code == 2, err
    assert err.count("\n") == 1 and "no worker connected" in err and "for 3 s" in err, err
    assert "IPSAC_DASK_WORKER_TIMEOUT" in err


def test_a_cluster_without_workers_gives_up_after_the_timeout(monkeypatch):
    # In-process scheduler with no worker at all; before: sweep() never returned.
    monkeypatch.setattr(sys.modules["ipsac.engine.cluster"], "DASK_WORKER_TIMEOUT", 1.0)
    monkeypatch.delenv("IPSAC_DASK_WORKER_TIMEOUT", raising=False)
    cluster = distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0")
    client = distributed.Client(cluster, set_as_default=False)
    box: dict[str, object] = {}

    def run() -> None:
        try:
            box["result"] = sweep(SystemParams(duration=50), dask=client, progress=False)
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(60)  # a bound on a hang, not a measured time
    try:
        assert not thread.is_alive(), "sweep() still waiting for a worker"
        assert isinstance(box.get("error"), ipsac.ClusterError), box
        assert "no worker connected" in str(box["error"]) and "for 1 s" in str(box["error"])
    finally:
        client.close()
        cluster.close()


@pytest.mark.parametrize("value", ["abc", "0", "-1", "inf"])
def test_bad_worker_timeout_variable_is_exit_2(capsys, tmp_path, monkeypatch, value):
    monkeypatch.setenv("IPSAC_DASK_WORKER_TIMEOUT", value)
    code = main(
        [
            "sweep",
            "--scheme",
            "proposed",
            "--set",
            "duration=50",
            "--dask",
            f"tcp://127.0.0.1:{_free_port()}",
            "--out",
            str(tmp_path / "d.csv"),
            "--no-cache",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "IPSAC_DASK_WORKER_TIMEOUT" in err, err


def test_killed_worker_is_a_cluster_error():
    # The scheduler gives up on a task whose workers kept dying: one line, not an internal error.
    from ipsac.engine.cluster import _result, _Watch

    class Fake:
        status = "error"
        key = "ipsac-sweep-x"

        def cancelled(self):
            return False

        def result(self):
            worker = types.SimpleNamespace(address="tcp://127.0.0.1:1")
            raise distributed.KilledWorker("ipsac-sweep-x", worker, allowed_failures=3)

    class Client:
        class scheduler:
            address = "tcp://127.0.0.1:2"

    watch = _Watch(Client(), total=3, timeout=10.0)
    watch.done = 1
    with pytest.raises(ipsac.ClusterError, match="kept dying.*1 of 3 task"):
        _result(Fake(), watch, distributed)
