"""A progress bar for long computations: rich on stderr, or nothing.

:func:`progress_bar` is shared by the parameter sweeps (:mod:`ipsac.sweep`) and the
figure commands, so every long run reports progress the same way: description,
bar, ``completed/total``, elapsed time and ETA, on stderr so that stdout stays
clean for results.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["ProgressBar", "progress_bar", "stderr_is_terminal"]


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
