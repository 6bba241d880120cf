"""The single-solve reporter of :mod:`ipsac.core.progress`: lines, throttle, silence.

References: the lines are written out by hand from the calls made; the clock is a
counter the test advances, so the throttle is checked without timing anything.
"""

from __future__ import annotations

import io
import threading

from ipsac.core import progress
from ipsac.core.progress import report, solve_progress


class FakeClock:
    """Seconds that move only when the test says so."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_report_without_a_reporter_prints_nothing(capsys):
    report("polish", iteration=1, rate=1.0)
    out, err = capsys.readouterr()
    assert (out, err) == ("", "")


def test_lines_show_label_phase_and_fields_in_order():
    lines: list[str] = []
    clock = FakeClock()
    with solve_progress(True, "optimal", emit=lines.append, clock=clock):
        clock.now += 1.5
        report("polish", iteration=3, rate=9.87654321, bound=None)
        clock.now += 1.0
        report("done", rate=10.0, bound=10.5, gap=0.05)
    assert lines == [
        "[   1.5 s]  optimal  polish  iteration 3  rate 9.87654  bound -",
        "[   2.5 s]  optimal  done  rate 10  bound 10.5  gap 5%",
    ]


def test_throttle_drops_updates_of_one_phase_but_never_a_new_phase():
    lines: list[str] = []
    clock = FakeClock()
    with solve_progress(True, emit=lines.append, interval=1.0, clock=clock):
        for i in range(10):  # 10 updates 0.3 s apart: shown at 0, 1.2, 2.4 s
            report("sweep", sweep=i)
            clock.now += 0.3
        report("done", rate=1.0)  # 0.0 s after the last shown "sweep": still shown
    shown = [line.split("]  ", 1)[1] for line in lines]
    assert shown == ["sweep  sweep 0", "sweep  sweep 4", "sweep  sweep 8", "done  rate 1"]


def test_disabled_and_not_a_terminal_install_nothing(capsys, monkeypatch):
    lines: list[str] = []
    with solve_progress(False, emit=lines.append) as rep:
        report("polish", rate=1.0)
    assert rep is None and lines == []
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: False)
    with solve_progress(None) as rep:
        report("polish", rate=1.0)
    assert rep is None
    assert capsys.readouterr() == ("", "")


def test_terminal_default_writes_one_status_line_on_stderr(capsys, monkeypatch):
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    with solve_progress(None, "penalty-sca", interval=0.0):
        report("sweep", sweep=1)
        report("sweep", sweep=2)
    out, err = capsys.readouterr()
    assert out == ""
    updates = err.split("\r\x1b[K")
    assert updates[0] == "" and len(updates) == 3
    assert updates[1].endswith("penalty-sca  sweep  sweep 1")
    assert updates[2].endswith("penalty-sca  sweep  sweep 2\n")  # ended on exit


def test_the_previous_reporter_is_restored_and_threads_report_to_it():
    outer: list[str] = []
    inner: list[str] = []
    with solve_progress(True, "a", emit=outer.append, interval=0.0):
        with solve_progress(True, "b", emit=inner.append, interval=0.0):
            report("x")
        worker = threading.Thread(target=report, args=("y",))
        worker.start()
        worker.join()
    report("z")  # none installed any more
    assert [line.split("]  ", 1)[1] for line in inner] == ["b  x"]
    assert [line.split("]  ", 1)[1] for line in outer] == ["a  y"]


def test_terminal_line_is_ended_even_when_the_solve_raises(monkeypatch):
    stream = io.StringIO()
    monkeypatch.setattr(progress.sys, "stderr", stream)
    try:
        with solve_progress(True, interval=0.0):
            report("polish", rate=2.0)
            raise RuntimeError("solver failed")
    except RuntimeError:
        pass
    written = stream.getvalue()
    assert written.endswith("polish  rate 2\n")
    report("later", rate=3.0)  # the reporter is gone with the block
    assert stream.getvalue() == written


def test_terminal_line_is_cut_to_the_terminal_width(capsys, monkeypatch):
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    monkeypatch.setenv("COLUMNS", "41")  # read first by shutil.get_terminal_size
    with solve_progress(None, "optimal"):
        report("polish", start="lattice 3.3541 m 22.5 deg", rate=12.6321)
    err = capsys.readouterr().err
    assert err.startswith("\r\x1b[K[") and err.endswith("\n")
    line = err[len("\r\x1b[K") : -1]  # uncut: 74 characters, ending in "rate 12.6321"
    assert len(line) == 40 and "optimal  polish  start" in line and "rate" not in line
