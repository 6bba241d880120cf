"""Parameter sweeps: solve a grid of points with several schemes, tidily.

:func:`sweep` varies the fields of a model's frozen parameters over a Cartesian
grid (optionally with fields zipped together), solves every point with every
requested scheme, checks each solution and returns a :class:`SweepResult`: a tidy
table with one row per (point, scheme). It runs serially, on local processes or on
a Dask cluster, with the same results whichever runs it, and it can resume: with a
``cache_dir`` every finished task is kept on disk and a rerun computes only what
is missing. A model with a seed axis draws a random placement per seed, for Monte
Carlo curves; :func:`seed_summary` reduces them to a mean and a confidence interval.

The engine knows a model only through its adapter
(:class:`~ipsac.engine.adapter.ModelAdapter`, chosen by
:func:`~ipsac.engine.adapter.adapter_for`): its parameters, schemes, one task's
solve and validation, cost and columns. ``ipsac.sweep`` registers the package's
models; ``docs/engine.md`` describes the design.

Layout: this module holds the steps of :func:`sweep` (check the specification,
plan the tasks, read the cache, run, assemble the table) and the local executors
(serial; processes with a parent watchdog and :func:`worker_pool`); the Dask
executor is in :mod:`ipsac.engine.cluster`, the result table and the seed statistics
in :mod:`ipsac.engine.result`, the tasks and the checksummed cache in
:mod:`ipsac.engine.cache`, the checks of a specification in :mod:`ipsac.engine.spec`.
"""

from __future__ import annotations

import contextlib
import hashlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Generator, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from datetime import datetime, timezone
from os import PathLike
from pathlib import Path
from typing import Any

from ipsac.core.errors import ParameterError
from ipsac.core.progress import progress_bar
from ipsac.engine.adapter import (
    ModelAdapter,
    adapter_for,
    adapter_named,
    recorded_name,
    registered_models,
)
from ipsac.engine.cache import _cacheable, _check_cache_dir, _read_cache, _Task, _write_cache
from ipsac.engine.cluster import _run_dask
from ipsac.engine.result import ConfidenceInterval, SweepResult, confidence_interval, seed_summary
from ipsac.engine.spec import (
    Axes,
    VaryKey,
    _check_options,
    _check_schemes,
    _check_vary,
    _check_workers,
    _ipsac_version,
    _points,
    check_dask_address,
    max_workers,
)

__all__ = [
    "SweepResult",
    "sweep",
    "worker_pool",
    "max_workers",
    "check_dask_address",
    "ConfidenceInterval",
    "confidence_interval",
    "seed_summary",
]


def _run_task(task: _Task) -> dict[str, Any]:
    """Solve one (point, scheme) with its model's ``run``; the record of its row
    (without the parameters). Module-level, so that workers can unpickle it."""
    return task.adapter.run(task.params, task.scheme, task.options)


def _worker_init(parent: int, interval: float = 0.25) -> None:
    """Worker initializer: leave Ctrl-C to the parent (which cancels the pool), and
    exit as soon as the parent is gone.

    A parent killed with SIGKILL cannot stop its workers; without this they would
    finish their queue (minutes of an ``optimal`` sweep) holding memory and the
    caller's pipes. A daemon thread polls the parent's pid (portable: no prctl) and
    ends the process; the resource tracker exits once its last client has.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=watch, name="ipsac-parent-watchdog", daemon=True).start()


# ------------------------------------------------------------------- execution
Pending = Sequence[tuple[str, _Task]]
#: ``(task key, record)`` pairs as the tasks finish.
Records = Generator[tuple[str, dict[str, Any]], None, None]


def _run_serial(pending: Pending) -> Records:
    for key, task in pending:
        yield key, _run_task(task)


def _new_pool(workers: int) -> ProcessPoolExecutor:
    # "spawn": fresh interpreters, safe whatever threads the parent runs (the progress
    # bar's refresh thread, a Dask client, BLAS pools) and the same on every OS.
    return ProcessPoolExecutor(
        max_workers=workers,
        initializer=_worker_init,
        initargs=(os.getpid(),),
        mp_context=multiprocessing.get_context("spawn"),
    )


# The pool of an enclosing `worker_pool` block, reused by every sweep inside it.
_shared_pool: list[ProcessPoolExecutor] = []


@contextlib.contextmanager
def worker_pool(workers: int | None = None) -> Iterator[None]:
    """Let every local-process sweep inside the block share one pool of workers.

    Starting worker processes costs about a second (a fresh interpreter importing
    numpy and scipy); a sequence of sweeps, such as the figures of a paper,
    pays it once. Sweeps with ``workers=1`` or ``dask`` are unaffected.

    Examples
    --------
    >>> with worker_pool(2):  # doctest: +SKIP
    ...     a = sweep(p, {"frame_length": [1.0, 5.0]})
    ...     b = sweep(p, {"max_speed": [10.0, 30.0]})
    """
    n = _check_workers(workers, None)
    pool = _new_pool(n)
    _shared_pool.append(pool)
    try:
        yield
    except BaseException:
        _terminate(pool)
        raise
    finally:
        _shared_pool.remove(pool)
    pool.shutdown(wait=True)


def _run_processes(pending: Pending, workers: int) -> Records:
    shared = bool(_shared_pool)
    executor = _shared_pool[-1] if shared else _new_pool(workers)
    try:
        futures = {executor.submit(_run_task, task): key for key, task in pending}
        for future in as_completed(futures):
            yield futures[future], future.result()
    except BaseException:  # error, Ctrl-C or the consumer stopping: their results are moot
        _terminate(executor)
        raise
    if not shared:
        executor.shutdown(wait=True)


def _terminate(executor: ProcessPoolExecutor) -> None:
    """Cancel the queued tasks and stop the running ones now, not when they finish."""
    if hasattr(executor, "terminate_workers"):  # Python >= 3.14
        executor.terminate_workers()
        return
    processes = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


# ------------------------------------------------------------------------ sweep
@dataclass
class _Spec:
    """A sweep's checked specification: its model, grid and schemes."""

    adapter: ModelAdapter
    base: Any
    axes: Axes
    names: tuple[str, ...]
    options: dict[str, dict[str, Any]]
    workers: int
    points: list[Any]
    seeds: list[int | None]
    seeded: bool
    placement: dict[str, Any] | None
    version: str


def _check_spec(
    params: Any,
    vary: Mapping[VaryKey, Any] | None,
    schemes: str | Sequence[str] | None,
    options: Mapping[str, Mapping[str, Any]] | None,
    workers: int | None,
    dask: Any,
    model: str | None,
    placement: Mapping[str, Any] | None,
) -> _Spec:
    """Step 1: check everything given, before any work (:class:`ParameterError`)."""
    adapter = adapter_for(params, model)
    base = adapter.base(params)
    if schemes is None:
        schemes = adapter.default_schemes
    known = (*type(base).field_names(), *(("seed",) if adapter.seeded else ()))
    axes = _check_vary(vary, known)
    if not adapter.seeded and placement is not None:
        raise ParameterError(f"placement: {_placement_models()} (a 'seed' axis)")
    names = _check_schemes(schemes, adapter.schemes)
    opts = _check_options(options, names)
    n_workers = _check_workers(workers, dask)
    seeds: list[int | None] = []
    points = _points(base, axes, seeds)
    seeded = any(fields == ("seed",) for fields, _ in axes)
    rule = None
    if placement is not None and not seeded:
        raise ParameterError("placement: only used with a 'seed' axis (vary={'seed': [...]})")
    if seeded and adapter.place is not None:
        points, rule = adapter.place(points, [s for s in seeds if s is not None], placement)
    return _Spec(
        adapter, base, axes, names, opts, n_workers, points, seeds, seeded, rule, _ipsac_version()
    )


def _placement_models() -> str:
    """Which registered models draw placements, for an error message."""
    models = [name for name in registered_models() if adapter_named(name).seeded]
    if not models:
        return "no registered model draws placements"
    return f"only the {' or '.join(models)} model draws placements"


@dataclass
class _Plan:
    """One task per distinct (point, scheme): ``row_keys[i]`` is row i's task key,
    ``tasks[key]`` the task and its canonical form."""

    row_keys: list[str]
    tasks: dict[str, tuple[_Task, str]]


def _plan_tasks(spec: _Spec) -> _Plan:
    """Step 2: one task per row; rows with identical tasks share it."""
    model = recorded_name(spec.adapter)
    plan = _Plan([], {})
    for point in spec.points:
        for scheme in spec.names:
            task = _Task(point, scheme, spec.options.get(scheme, {}), spec.adapter, model)
            canonical = task.canonical(spec.version)
            key = hashlib.sha256(canonical.encode()).hexdigest()
            plan.row_keys.append(key)
            plan.tasks.setdefault(key, (task, canonical))
    return plan


def _read_cached(plan: _Plan, adapter: ModelAdapter, cache: Path | None) -> dict[str, Any]:
    """Step 3: the records of the tasks already in the cache (checked writable first)."""
    records: dict[str, dict[str, Any]] = {}
    if cache is None:
        return records
    _check_cache_dir(cache)
    for key, (_, canonical) in plan.tasks.items():
        record = _read_cache(
            cache / f"{key}.json", canonical, adapter.result_columns, adapter.column_types
        )
        if record is not None:
            records[key] = record
    return records


def _execute(
    spec: _Spec,
    plan: _Plan,
    records: dict[str, Any],
    dask: Any,
    cache: Path | None,
    progress: bool | None,
) -> int:
    """Step 4: run the missing tasks into ``records`` (and the cache); return how many
    finished records could not be written to the cache."""
    pending = [(key, task) for key, (task, _) in plan.tasks.items() if key not in records]
    # Longest first, so that parallel workers finish together (rows keep their order).
    pending.sort(
        key=lambda item: item[1].adapter.cost(item[1].params, item[1].scheme), reverse=True
    )
    if dask is not None and pending:
        results = _run_dask(pending, dask, _run_task)
    elif dask is not None or spec.workers == 1 or len(pending) <= 1:
        results = _run_serial(pending)
    else:
        results = _run_processes(pending, min(spec.workers, len(pending)))
    unwritten = 0
    description = f"sweep: {len(spec.points)} point(s) x {len(spec.names)} scheme(s)"
    with (
        progress_bar(len(plan.tasks), description, progress, completed=len(records)) as bar,
        contextlib.closing(results),
    ):
        for key, record in results:
            records[key] = record
            if cache is not None and _cacheable(record):
                if not _write_cache(cache / f"{key}.json", plan.tasks[key][1], record):
                    unwritten += 1
            bar.advance()
    return unwritten


def _assemble(spec: _Spec, plan: _Plan, records: Mapping[str, Any], cached: int) -> SweepResult:
    """Step 5: the table, rows in grid order, with the specification it came from."""
    adapter, names = spec.adapter, spec.names
    rows = []
    for i, key in enumerate(plan.row_keys):
        point, scheme = spec.points[i // len(names)], names[i % len(names)]
        row = adapter.row(point)
        if spec.seeded:
            row["seed"] = spec.seeds[i // len(names)]
        row["scheme"] = scheme
        row.update((c, records[key][c]) for c in adapter.result_columns[1:])
        rows.append(row)
    inputs: dict[str, Any] = {
        "params": spec.base.to_dict(),
        "vary": {
            ",".join(fields): [list(v) if len(fields) > 1 else v[0] for v in items]
            for fields, items in spec.axes
        },
        "schemes": list(names),
        "options": spec.options,
    }
    model = recorded_name(adapter)
    if model is not None:
        inputs = {"model": model, **inputs}
    if spec.placement is not None:
        inputs["placement"] = spec.placement
    seed = ("seed",) if spec.seeded else ()
    return SweepResult(
        rows=tuple(rows),
        columns=type(spec.base).field_names() + seed + adapter.result_columns,
        inputs=inputs,
        version=spec.version,
        created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        tasks=len(plan.tasks),
        cached=cached,
    )


def _caller_stacklevel() -> int:
    """``stacklevel`` of a warning issued by this module that names the first caller
    outside it and outside ``ipsac/sweep.py`` (the public wrapper)."""
    here = (Path(__file__).resolve(), Path(__file__).resolve().parents[1] / "sweep.py")
    frame, level = sys._getframe(1), 1
    while frame.f_back is not None and Path(frame.f_code.co_filename).resolve() in here:
        frame, level = frame.f_back, level + 1
    return level


def sweep(
    params: Any = None,
    vary: Mapping[VaryKey, Any] | None = None,
    schemes: str | Sequence[str] | None = None,
    *,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    workers: int | None = None,
    dask: Any = None,
    cache_dir: str | PathLike[str] | None = None,
    progress: bool | None = None,
    model: str | None = None,
    placement: Mapping[str, Any] | None = None,
) -> SweepResult:
    """Solve every point of a parameter grid with every scheme, for any registered model.

    The engine behind :func:`ipsac.sweep`, whose docstring describes every argument
    for the package's models. Here they are model-agnostic: ``params`` (``None``, a
    mapping or an instance of a registered adapter's ``params_type``) and ``model``
    choose the adapter (:func:`~ipsac.engine.adapter.adapter_for`); ``vary`` maps
    fields (and ``"seed"``, for a model with a placement) to values; ``schemes`` and
    ``options`` are checked against the adapter's schemes; ``workers``, ``dask``,
    ``cache_dir`` and ``progress`` choose how the tasks run.

    Returns
    -------
    SweepResult
        One row per (point, scheme), in grid order, schemes in the order given.

    Raises
    ------
    ParameterError
        For a bad specification, before anything runs, or if a scheme rejects its
        options.
    IpsacError, ClusterError
        On Dask, if the scheduler cannot be reached or the cluster fails mid-sweep.
    """
    spec = _check_spec(params, vary, schemes, options, workers, dask, model, placement)
    plan = _plan_tasks(spec)
    cache = None if cache_dir is None else Path(cache_dir)
    records = _read_cached(plan, spec.adapter, cache)
    cached = len(records)
    unwritten = _execute(spec, plan, records, dask, cache, progress)
    if unwritten:
        warnings.warn(
            f"sweep: {unwritten} finished task(s) could not be written to the cache "
            f"{str(cache)!r}; a rerun computes them again",
            RuntimeWarning,
            stacklevel=_caller_stacklevel(),
        )
    return _assemble(spec, plan, records, cached)
