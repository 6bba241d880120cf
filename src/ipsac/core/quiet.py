"""Keep native solver output (HiGHS, Clarabel, SCS) off the process's stdout and stderr.

HiGHS prints some messages from its C++ core whatever its options say (for example
``HighsMipSolverData::transformNewIntegerFeasibleSolution tmpSolver.run();`` during a
MIP), straight to file descriptor 1, so ``print``-level redirection cannot catch
them and ``ipsac ... --json`` would emit lines before its JSON. :func:`native_quiet`
points file descriptors 1 and 2 at a temporary file for the duration of a native
call and restores them afterwards.

The descriptors belong to the whole process, so the guard is reference counted:
the first thread to enter redirects, the last to leave restores, and threads that
solve at the same time (``optimal`` runs its bound beside its lattice DPs) neither
wait for each other nor restore too early. Python output written by *another*
thread while a guard is active lands in the temporary file too; the callers only
solve inside the guard.

Set the environment variable ``IPSAC_SOLVER_OUTPUT=1`` to let native output through
(for debugging a solver).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["native_quiet", "solver_output_enabled"]

_LOCK = threading.Lock()
_DEPTH = 0
_SAVED: tuple[int, int] | None = None
_SINK = None


def solver_output_enabled() -> bool:
    """True when ``IPSAC_SOLVER_OUTPUT`` asks for native solver output (``1``, ``true``, ``yes``)."""
    return os.environ.get("IPSAC_SOLVER_OUTPUT", "").strip().lower() in ("1", "true", "yes")


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
        with contextlib.suppress(Exception):
            if stream is not None:
                stream.flush()


def _enter() -> None:
    global _DEPTH, _SAVED, _SINK
    with _LOCK:
        if _DEPTH == 0:
            _flush()
            sink = tempfile.TemporaryFile(mode="w+b")
            saved = (os.dup(1), os.dup(2))
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            _SAVED, _SINK = saved, sink
        _DEPTH += 1


def _leave() -> None:
    global _DEPTH, _SAVED, _SINK
    with _LOCK:
        _DEPTH -= 1
        if _DEPTH == 0 and _SAVED is not None:
            _flush()
            out, err = _SAVED
            os.dup2(out, 1)
            os.dup2(err, 2)
            os.close(out)
            os.close(err)
            if _SINK is not None:
                _SINK.close()
            _SAVED, _SINK = None, None


@contextlib.contextmanager
def native_quiet() -> Iterator[None]:
    """Context manager: file descriptors 1 and 2 go to a discarded temporary file inside.

    A no-op when ``IPSAC_SOLVER_OUTPUT`` is set, or when the descriptors cannot be
    duplicated (no fd 1 or 2, as under some embedders).
    """
    if solver_output_enabled():
        yield
        return
    try:
        _enter()
    except OSError:
        yield
        return
    try:
        yield
    finally:
        _leave()
