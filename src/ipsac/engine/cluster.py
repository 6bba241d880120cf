"""A sweep's tasks on a Dask cluster, and the cluster's faults as one-line errors.

:func:`_run_dask` submits the tasks of :func:`ipsac.engine.run.sweep` to a scheduler and
yields their records as they finish. A worker lost mid-task is survived (the
scheduler reruns its tasks elsewhere); what cannot be survived ends the sweep with
:class:`~ipsac.core.errors.ClusterError`, whose message says what happened and how many
tasks had finished:

* the scheduler is lost (distributed cancels every future at once);
* no worker has been connected for :func:`worker_timeout` seconds (a safety stop:
  distributed would wait forever; it shapes no result);
* a task was running on every worker that died (``KilledWorker``).

With a sweep's own client (an address), distributed's log records are silenced
while the sweep runs, so that the CLI's one line is all that is printed.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from typing import Any

from ipsac.core.errors import ClusterError, IpsacError, ParameterError
from ipsac.engine.spec import _import_distributed, check_dask_address

__all__: list[str] = []  # private machinery of ipsac.sweep

#: Seconds to wait for a Dask scheduler to answer before giving up.
DASK_CONNECT_TIMEOUT = 10.0

#: Seconds a sweep waits while no worker is connected before it gives up
#: (:func:`worker_timeout`; the environment variable ``IPSAC_DASK_WORKER_TIMEOUT``
#: overrides it). A safety stop, not a budget: no result depends on it.
DASK_WORKER_TIMEOUT = 120.0

#: Seconds between two looks at the scheduler's list of workers.
DASK_POLL_INTERVAL = 1.0

_WORKER_TIMEOUT_ENV = "IPSAC_DASK_WORKER_TIMEOUT"


def worker_timeout() -> float:
    """Seconds without any worker after which a Dask sweep gives up [s].

    ``IPSAC_DASK_WORKER_TIMEOUT`` if set (a positive number), else
    :data:`DASK_WORKER_TIMEOUT`.

    Raises
    ------
    ParameterError
        The environment variable is not a positive finite number.
    """
    text = os.environ.get(_WORKER_TIMEOUT_ENV)
    if text is None:
        return float(DASK_WORKER_TIMEOUT)
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (value > 0 and math.isfinite(value)):
        raise ParameterError(
            f"{_WORKER_TIMEOUT_ENV}: got {text!r}; must be a positive number of seconds"
        )
    return value


def _connect(distributed: Any, address: str) -> Any:
    check_dask_address(address)
    try:
        return distributed.Client(address, set_as_default=False, timeout=DASK_CONNECT_TIMEOUT)
    except Exception as exc:
        text = str(exc).strip().splitlines()
        raise IpsacError(
            f"dask: cannot connect to the scheduler at {address!r}: "
            f"{type(exc).__name__}: {text[0] if text else 'no answer'}"
        ) from exc


class _Watch:
    """Counts finished tasks and looks at the cluster between them."""

    def __init__(self, client: Any, total: int, timeout: float) -> None:
        self.client, self.total, self.timeout = client, total, timeout
        self.done = 0
        self.where = f"the scheduler at {getattr(client.scheduler, 'address', '?')!r}"
        self.last_worker = time.monotonic()
        self.next_look = 0.0

    def progress(self) -> str:
        """How many tasks had finished, for an error message."""
        return (
            f"{self.done} of {self.total} task(s) had finished (kept in the cache, if the sweep "
            "has one: a rerun resumes)"
        )

    def lost(self) -> ClusterError:
        """The error of a scheduler lost mid-sweep."""
        return ClusterError(
            f"dask: lost the connection to {self.where} mid-sweep; {self.progress()}"
        )

    def look(self) -> None:
        """Raise if the scheduler is gone, or if no worker has been seen for ``timeout`` s."""
        if self.client.status != "running":
            raise self.lost()
        now = time.monotonic()
        if now < self.next_look:
            return
        self.next_look = now + DASK_POLL_INTERVAL
        try:
            workers = len(self.client.nthreads(callback_timeout=max(DASK_POLL_INTERVAL, 5.0)))
        except Exception:
            return
        if workers:
            self.last_worker = now
        elif now - self.last_worker >= self.timeout:
            raise ClusterError(
                f"dask: no worker connected to {self.where} for {self.timeout:g} s "
                f"(the limit; {_WORKER_TIMEOUT_ENV} changes it); {self.progress()}"
            )


def _result(future: Any, watch: _Watch, distributed: Any) -> Any:
    """A finished future's record; the cluster's faults as :class:`ClusterError`."""
    if future.status == "cancelled" or future.cancelled():
        raise watch.lost()
    try:
        return future.result()
    except RuntimeError as exc:
        if "deserializ" not in str(exc):
            raise
        raise IpsacError(
            "dask: the scheduler could not load the tasks; ipsac must be "
            "importable where the scheduler and the workers run (the same "
            "environment as this client)"
        ) from exc
    except distributed.KilledWorker as exc:
        raise ClusterError(
            f"dask: the workers running one task kept dying ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else 'no detail'}); {watch.progress()}"
        ) from exc


@contextlib.contextmanager
def _quiet(own: bool) -> Iterator[None]:
    """Silence distributed's log records (reconnect tracebacks) for a client of our
    own: every ``distributed*`` logger has its own level and handler."""
    if not own:
        yield
        return
    loggers = [logging.getLogger("distributed")]
    loggers += [
        lg
        for name, lg in logging.Logger.manager.loggerDict.items()
        if name.startswith("distributed.") and isinstance(lg, logging.Logger)
    ]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


def _run_dask(
    pending: Sequence[tuple[str, Any]], dask: Any, run: Callable[[Any], dict[str, Any]]
) -> Generator[tuple[str, dict[str, Any]], None, None]:
    """Run ``run(task)`` for ``(key, task)`` pairs on a cluster (an address or a
    ``distributed.Client``); yield ``(key, record)`` as they finish.

    Raises
    ------
    IpsacError
        The scheduler cannot be reached or cannot load the tasks.
    ClusterError
        The scheduler was lost, no worker was left for :func:`worker_timeout` seconds,
        or the workers running a task kept dying.
    """
    distributed = _import_distributed()
    timeout = worker_timeout()
    own = isinstance(dask, str)
    with _quiet(own):
        client = _connect(distributed, dask) if own else dask
        try:
            yield from _collect(client, pending, distributed, timeout, run)
        finally:
            if own:
                with contextlib.suppress(Exception):
                    client.close(timeout=DASK_CONNECT_TIMEOUT)


def _collect(
    client: Any,
    pending: Sequence[tuple[str, Any]],
    distributed: Any,
    timeout: float,
    run: Callable[[Any], dict[str, Any]],
) -> Iterator[tuple[str, dict[str, Any]]]:
    futures = client.map(
        run, [task for _, task in pending], key=[f"ipsac-sweep-{key}" for key, _ in pending]
    )
    keys = {future.key: key for future, (key, _) in zip(futures, pending)}
    watch = _Watch(client, len(futures), timeout)
    try:
        # The client's own loop: as_completed would otherwise look for a default
        # client, and there is none when this sweep opened its own.
        finished = distributed.as_completed(futures, loop=client.loop)
        while not finished.is_empty():
            batch = finished.next_batch(block=False)
            if not batch:
                watch.look()
                time.sleep(0.05)
                continue
            for future in batch:
                result = _result(future, watch, distributed)
                watch.done += 1
                yield keys[future.key], result
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(futures)
        raise
