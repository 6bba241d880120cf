"""No orphans: SIGTERM or SIGKILL to ``ipsac sweep`` ends its worker processes.

Each sweep runs two long tasks (an ``optimal`` solve on a fine lattice, about a
minute each) on two worker processes; the parent is signalled a moment after its
workers started. Before the fix a SIGKILLed or SIGTERMed parent left the workers
computing their task to the end, holding memory and the caller's pipes (so
``communicate`` below would hang); now SIGTERM stops them and exits 143, and a
killed parent's workers notice within a second and exit.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ipsac

pytestmark = pytest.mark.skipif(
    not Path("/proc/self/task").is_dir(), reason="inspects the process tree through Linux procfs"
)

SRC = str(Path(ipsac.__file__).resolve().parents[1])


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out.update(int(c) for c in (task / "children").read_text().split())
        except OSError:
            pass
    return out


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        for c in _children(todo.pop()):
            if c not in found:
                found.add(c)
                todo.append(c)
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")  # a zombie has exited


def _start_sweep(tmp_path: Path) -> tuple[subprocess.Popen, set[int]]:
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ipsac",
            "sweep",
            "--scheme",
            "optimal",
            "--set",
            "duration=50",
            "--vary",
            "target_distance=300,500",
            "--option",
            "optimal.time_step=0.0125",
            "--workers",
            "2",
            "--no-cache",
            "--quiet",
            "--out",
            str(tmp_path / "d.csv"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        start_new_session=True,
    )
    deadline = time.monotonic() + 60
    kids: set[int] = set()
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _descendants(proc.pid)
        if len(kids) >= 3:  # two workers and the resource tracker
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    time.sleep(2.0)  # the workers import numpy and start their tasks
    kids = _descendants(proc.pid)
    assert len(kids) >= 3, kids
    return proc, kids


def _wait_gone(pids: set[int], seconds: float) -> set[int]:
    deadline = time.monotonic() + seconds
    left = {p for p in pids if _alive(p)}
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        left = {p for p in left if _alive(p)}
    return left


def _cleanup(pids: set[int]) -> None:
    for pid in pids:  # only processes this test started
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


@pytest.mark.slow
def test_sigterm_stops_the_workers(tmp_path):
    proc, kids = _start_sweep(tmp_path)
    try:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)  # returns once every holder of the pipes is gone
        assert proc.returncode == 143, err
        assert b"terminated" in err
        assert not _wait_gone(kids, 10)
    finally:
        if proc.poll() is None:
            proc.kill()
        _cleanup(kids)


@pytest.mark.slow
def test_workers_of_a_killed_parent_exit(tmp_path):
    proc, kids = _start_sweep(tmp_path)
    try:
        proc.kill()
        proc.communicate(timeout=20)  # EOF on the pipes: the workers have closed them
        assert not _wait_gone(kids, 10)
    finally:
        _cleanup(kids)
