"""Progress on stderr for long computations: a bar for many tasks, a status line for one solve.

:func:`progress_bar` is shared by the parameter sweeps (:mod:`ipsac.sweep`) and the
figure commands, so every long run reports progress the same way: description,
bar, ``completed/total``, elapsed time and ETA, on stderr so that stdout stays
clean for results.

:func:`solve_progress` installs a reporter for one long solve (``ipsac network solve
--scheme optimal``); the schemes call :func:`report` with their phase, iteration,
rate, bound and gap, which does nothing when no reporter is installed (the Python
API and the sweeps stay silent). Reporting never changes a result.
"""

from __future__ import annotations

import math
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

__all__ = [
    "ProgressBar",
    "SolveReporter",
    "progress_bar",
    "report",
    "solve_progress",
    "stderr_is_terminal",
]


class ProgressBar:
    """Handle yielded by :func:`progress_bar`; does nothing when the bar is disabled."""

    def __init__(self, progress: Any = None, task: Any = None) -> None:
        self._progress = progress
        self._task = task

    @property
    def enabled(self) -> bool:
        """Whether a bar is being drawn."""
        return self._progress is not None

    def advance(self, n: int = 1) -> None:
        """Mark ``n`` more items done."""
        if self._progress is not None:
            self._progress.advance(self._task, n)


def stderr_is_terminal() -> bool:
    """True if ``sys.stderr`` is an interactive terminal."""
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


@contextmanager
def progress_bar(
    total: int, description: str = "", enabled: bool | None = None, *, completed: int = 0
) -> Iterator[ProgressBar]:
    """Show a progress bar on stderr while the ``with`` block runs.

    Parameters
    ----------
    total : int
        Number of items to do.
    description : str, optional
        Text shown left of the bar.
    enabled : bool or None, optional
        ``True``: always draw; ``False``: silent; ``None`` (default): draw only if
        stderr is a terminal.
    completed : int, optional
        Items already done when the bar starts (e.g. cached results); they count
        toward ``completed/total`` but not toward the speed behind the ETA.

    Yields
    ------
    ProgressBar
        Call ``bar.advance(n)`` as items finish.

    Examples
    --------
    >>> with progress_bar(3, "work", enabled=False) as bar:
    ...     for _ in range(3):
    ...         bar.advance()
    """
    if enabled is None:
        enabled = stderr_is_terminal()
    if not enabled:
        yield ProgressBar()
        return
    # rich takes a noticeable part of a second to import: only when a bar is shown.
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True)) as progress:
        task = progress.add_task(description, total=total, completed=completed)
        yield ProgressBar(progress, task)


# ---------------------------------------------------------------- single solves
#: Seconds between two updates of the same phase (a new phase is always shown).
REPORT_INTERVAL = 0.25

_reporter: SolveReporter | None = None
_reporter_lock = threading.Lock()


def _format_field(key: str, value: Any) -> str:
    """``key value``: floats to 6 digits, ``gap`` in percent, ``None`` as ``-``."""
    if value is None:
        text = "-"
    elif key == "gap" and isinstance(value, float):
        text = f"{100 * value:.4g}%"
    elif isinstance(value, float):
        text = f"{value:.6g}"
    else:
        text = str(value)
    return f"{key} {text}"


class SolveReporter:
    """Formats :func:`report` calls as lines and passes them to ``emit``, throttled.

    Parameters
    ----------
    emit : callable
        Called with each line (str, no newline).
    label : str
        Shown first on every line, e.g. the scheme.
    interval : float
        Least seconds between two lines of the same phase; a new phase is always shown.
    clock : callable
        Monotonic seconds (``time.monotonic``).
    """

    def __init__(
        self,
        emit: Callable[[str], None],
        label: str = "",
        interval: float = REPORT_INTERVAL,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._emit, self._label = emit, label
        self._interval, self._clock = interval, clock
        self._start = clock()
        self._phase: str | None = None
        self._last = -math.inf

    def update(self, phase: str, fields: dict[str, Any]) -> None:
        """Emit one line for ``phase`` unless the same phase was shown under ``interval`` ago."""
        now = self._clock()
        if phase == self._phase and now - self._last < self._interval:
            return
        self._phase, self._last = phase, now
        parts = [f"[{now - self._start:6.1f} s]"] + ([self._label] if self._label else [])
        parts.append(phase)
        parts += [_format_field(k, v) for k, v in fields.items()]
        self._emit("  ".join(parts))


class _StatusLine:
    """One status line on a stream, rewritten in place (``\\r``) and ended on close.

    A line is cut to the terminal's width, so that it never wraps (``\\r`` only
    returns to the start of the last row).
    """

    def __init__(self, stream: TextIO) -> None:
        self._stream, self._open = stream, False

    def __call__(self, line: str) -> None:
        width = shutil.get_terminal_size().columns - 1
        self._stream.write("\r\x1b[K" + line[: max(width, 20)])
        self._stream.flush()
        self._open = True

    def close(self) -> None:
        if self._open:
            self._stream.write("\n")
            self._stream.flush()


def report(phase: str, **fields: Any) -> None:
    """Tell the installed :func:`solve_progress` reporter where a solve is; else nothing.

    Parameters
    ----------
    phase : str
        The step running, e.g. ``"polish"``.
    **fields
        What to show, in order, e.g. ``iteration=3, rate=9.8, bound=10.2, gap=0.04``
        (floats to 6 digits, ``gap`` as a fraction shown in percent). Reporting only
        reads these values.
    """
    reporter = _reporter
    if reporter is not None:
        with _reporter_lock:  # the schemes may report from worker threads
            reporter.update(phase, fields)


@contextmanager
def solve_progress(
    enabled: bool | None = None,
    label: str = "",
    *,
    emit: Callable[[str], None] | None = None,
    interval: float = REPORT_INTERVAL,
    clock: Callable[[], float] = time.monotonic,
) -> Iterator[SolveReporter | None]:
    """Show the :func:`report` calls of one long solve while the ``with`` block runs.

    Parameters
    ----------
    enabled : bool or None, optional
        ``True``: report; ``False``: silent; ``None`` (default): report only if
        stderr is a terminal (:func:`stderr_is_terminal`).
    label : str, optional
        Shown first on every line (e.g. the scheme).
    emit : callable, optional
        Receives each line; default one status line on stderr, rewritten in place.
    interval : float, optional
        Least seconds between two updates of the same phase.
    clock : callable, optional
        Monotonic seconds, for the throttle and the elapsed time shown.

    Yields
    ------
    SolveReporter or None
        The reporter installed (None when silent); the previous one is restored after.
    """
    global _reporter
    if enabled is None:
        enabled = stderr_is_terminal()
    if not enabled:
        yield None
        return
    line = None
    if emit is None:
        line = _StatusLine(sys.stderr)
        emit = line
    reporter = SolveReporter(emit, label, interval, clock)
    with _reporter_lock:
        previous, _reporter = _reporter, reporter
    try:
        yield reporter
    finally:
        with _reporter_lock:
            _reporter = previous
        if line is not None:
            line.close()
