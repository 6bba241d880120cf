"""Parameter sweeps: solve a grid of scenarios with several schemes, tidily.

One engine for both models. :func:`sweep` varies the fields of a frozen scenario,
:class:`~ipsac.SystemParams` (the letter) or :class:`ipsac.network.Scenario` (the
journal's network model), over a Cartesian grid (optionally with fields zipped
together), solves every point with every requested scheme (:func:`ipsac.solve` or
:func:`ipsac.network.solve`), checks each solution (:func:`ipsac.validate` or
:func:`ipsac.network.validate_network`) and returns a :class:`SweepResult`: a tidy
table with one row per (point, scheme). It runs serially, on local processes or on
a Dask cluster, with the same results whichever runs it, and it can resume: with a
``cache_dir`` every finished task is kept on disk and a rerun computes only what
is missing.

The network model has one more axis, ``seed``: each seed draws random user and
target placements in an area (:func:`ipsac.network.sweep.random_placement`), for
Monte Carlo curves; :func:`seed_summary` reduces them to a mean and a 95%
confidence interval per point.

The sweep computes; plotting its result is the business of the figure code.

Layout: this module holds solving one task (``_run_task``), the executors (serial,
local processes with a parent watchdog and :func:`worker_pool`) and :func:`sweep`
itself; the Dask executor and its fault handling are in :mod:`ipsac.engine.cluster`; the
result table and the seed statistics (:class:`SweepResult`, :func:`confidence_interval`,
:func:`seed_summary`) live in :mod:`ipsac.engine.result`, the tasks and the checksummed
cache in :mod:`ipsac.engine.cache`, the checks of a sweep's specification
(:func:`max_workers`, :func:`check_dask_address`) in :mod:`ipsac.engine.spec`. Every
public name is re-exported here.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import multiprocessing
import os
import signal
import threading
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import datetime, timezone
from os import PathLike
from pathlib import Path
from typing import Any

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.core.progress import progress_bar

# The parts of the sweep live in the modules named in the Layout paragraph above;
# their public names (and the private ones other modules import) are re-exported.
from ipsac.engine.cache import _cacheable, _check_cache_dir, _read_cache, _Task, _write_cache
from ipsac.engine.cluster import _run_dask
from ipsac.engine.result import (
    NETWORK_RESULT_COLUMNS,
    RESULT_COLUMNS,
    ConfidenceInterval,
    SweepResult,
    confidence_interval,
    seed_summary,
)
from ipsac.engine.spec import (
    VaryKey,
    _check_model,
    _check_options,
    _check_schemes,
    _check_vary,
    _check_workers,
    _ipsac_version,
    _points,
    check_dask_address,
    max_workers,
)
from ipsac.letter.dispatch import SCHEMES, solve
from ipsac.letter.params import SystemParams
from ipsac.letter.validate import validate

__all__ = [
    "RESULT_COLUMNS",
    "NETWORK_RESULT_COLUMNS",
    "SweepResult",
    "sweep",
    "worker_pool",
    "max_workers",
    "check_dask_address",
    "ConfidenceInterval",
    "confidence_interval",
    "seed_summary",
]


# Rough relative cost per slot of the network schemes (measured on the defaults).
_NETWORK_COST = {
    "straight-flight": 1.0,
    "fly-hover-fly": 3.0,
    "low-complexity": 10.0,
    "penalty-sca": 30.0,
    "optimal": 100.0,
}


def _cost(task: _Task) -> float:
    """Rough relative cost of a task: the optimal scheme's DP and refinement grow with
    the number of frames; every other scheme is nearly free. Network tasks grow with
    the number of slots."""
    if task.model == "network":
        return float(task.params.num_slots) * _NETWORK_COST.get(task.scheme, 30.0)
    return float(task.params.frames) * (100.0 if task.scheme == "optimal" else 1.0)


def _one_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _run_task(task: _Task) -> dict[str, Any]:
    """Solve one (point, scheme); the record of its row (without the parameters).

    Infeasibility and solver failures are recorded in ``status``; a bad option is an
    error of the sweep's specification and raises :class:`ParameterError`.
    """
    if task.model == "network":
        from ipsac.network.sweep import run_network_task

        return run_network_task(task.params, task.scheme, task.options)
    t0 = time.perf_counter()
    try:
        sol = solve(task.params, task.scheme, **task.options)
    except InfeasibleError as exc:
        status = f"infeasible: {_one_line(exc)}"
    except SolverError as exc:
        status = f"failed: {type(exc).__name__}: {_one_line(exc)}"
    except ParameterError as exc:
        raise ParameterError(f"scheme {task.scheme!r}: {exc}") from exc
    else:
        return {
            "average_rate": float(sol.average_rate),
            "valid": bool(validate(sol).ok),
            "seconds": float(sol.info.get("seconds", time.perf_counter() - t0)),
            "status": "ok",
        }
    return {
        "average_rate": math.nan,
        "valid": False,
        "seconds": time.perf_counter() - t0,
        "status": status,
    }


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


def _run_serial(pending: Pending) -> Iterator[tuple[str, dict[str, Any]]]:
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
    numpy and scipy); a sequence of sweeps, such as :func:`ipsac.letter.figures.make.make_figures`,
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


def _run_processes(pending: Pending, workers: int) -> Iterator[tuple[str, dict[str, Any]]]:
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
    """Solve every point of a parameter grid with every scheme.

    Parameters
    ----------
    params : SystemParams, ipsac.network.Scenario, mapping or None, optional
        Base scenario. Its type chooses the model: a
        :class:`~ipsac.network.Scenario` sweeps the network model with
        :func:`ipsac.network.solve`. A mapping goes through ``from_dict`` of the
        model's class; ``None`` is the paper's defaults (of ``model``).
    vary : mapping, optional
        ``FIELD -> sequence of values``; the grid is the Cartesian product over the
        keys (the first key varies slowest). A tuple key zips fields together:
        ``{("target_distance", "start", "end"): [(50, 50, 50), (100, 100, 100)]}``
        gives two points, each value a tuple with one entry per field. ``None`` or
        ``{}`` is the single point ``params``. ``start`` and ``end`` default to
        ``None``, which follows ``target_distance``; so varying
        ``target_distance`` alone moves them along unless ``params`` sets them.
        Network fields take their own values: points and lists of points as
        sequences (``{"start": [(270, 200), (300, 200)]}``). The network model also
        takes the axis ``"seed"`` (integers >= 0, an axis of its own): each seed
        replaces ``users`` and ``targets`` by a random placement (see
        ``placement``); rows keep the seed in a ``seed`` column and the placement
        in ``users`` and ``targets``.
    schemes : str or sequence of str, optional
        Names from :data:`ipsac.SCHEMES` (network:
        :data:`ipsac.network.SCHEMES`); default ``("proposed",)`` (network:
        ``("fly-hover-fly",)``).
    options : mapping, optional
        Per-scheme solver options, ``{scheme: {option: value}}``, passed to
        :func:`ipsac.solve` for that scheme only (values JSON-like:
        numbers, strings, booleans, lists).
    workers : int or None, optional
        Local processes: ``1`` runs serially in this process; ``None`` (default)
        uses every available CPU. Give either ``workers`` or ``dask``.
    dask : str or distributed.Client, optional
        Run on a Dask cluster: a scheduler address (``"tcp://host:8786"``; the
        client is opened and closed here) or a connected ``distributed.Client``
        (left open). The scheduler and the workers need ipsac installed (they
        unpickle the tasks). Needs the ``dask`` extra (``pip install "ipsac[dask]"``).
    cache_dir : str or path-like, optional
        Directory keeping one JSON file per finished task, named by the SHA-256 of
        the point's parameters, the scheme, its options and the ipsac version. A
        rerun reads what is there and computes only the missing tasks, so an
        interrupted sweep resumes. Each record carries a SHA-256 checksum of its
        task and result; a record that does not verify (edited, truncated, of
        another task, or a directory in its place) is recomputed. The directory is
        created and checked writable before any work. ``None`` (default): no cache.
    progress : bool or None, optional
        Progress bar on stderr: ``True`` always, ``False`` never, ``None``
        (default) only if stderr is a terminal.
    model : {"letter", "network"} or None, optional
        The model swept; ``None`` (default) follows the type of ``params`` (the
        letter for a mapping or ``None``).
    placement : mapping, optional
        Network model with a ``seed`` axis: ``area`` ``(x_min, y_min, x_max, y_max)``
        [m] (default the journal's 1 km square, ``(0, 0, 1000, 1000)``) and
        ``radius`` [m] (default: 0.9 x the smallest sensing radius over every point
        of the sweep). The rule is :func:`ipsac.network.sweep.random_placement`'s;
        it is recorded in :attr:`SweepResult.inputs` (``"placement"``).

    Returns
    -------
    SweepResult
        One row per (point, scheme), in grid order, schemes in the order given.

    Raises
    ------
    ParameterError
        For a bad specification, before anything runs: an unknown field, an empty
        value list, an unknown or repeated scheme, points whose parameters are
        invalid (all of them in one message, numbered from 1, each with its
        field), bad ``options``, ``workers`` (at most :func:`max_workers`) or
        ``dask`` (an address without a port; distributed not installed), a cache
        directory that cannot be created or written. Also if a scheme rejects its
        options.
    IpsacError
        If the Dask scheduler cannot be reached.
    ClusterError
        On Dask, if the scheduler is lost mid-sweep, if no worker is connected for
        ``IPSAC_DASK_WORKER_TIMEOUT`` seconds (default
        :data:`ipsac.engine.cluster.DASK_WORKER_TIMEOUT`), or if the workers running a
        task keep dying. Finished tasks are in the cache, if there is one.

    Notes
    -----
    * Infeasible points do not stop the sweep: their rows have ``average_rate``
      NaN, ``valid`` False and ``status`` ``"infeasible: <reason>"``, even if every
      point is infeasible (``status`` tells; a figure shows a gap). A
      :class:`~ipsac.SolverError` gives ``status`` ``"failed: ..."`` and is not
      cached, so a rerun tries again. Any other exception aborts the sweep.
    * Results do not depend on how the sweep runs: every task is a deterministic
      solve of one (point, scheme); identical tasks are solved once. Only the
      ``seconds`` column differs between runs.
    * Local processes are started with the ``"spawn"`` method (safe alongside
      threads, the same on every OS); a script calling :func:`sweep` with
      ``workers != 1`` needs the usual ``if __name__ == "__main__":`` guard.
      Starting them costs about a second; ``workers=1`` is faster for a few
      quick solves.
    * Worker processes exit by themselves within a second when the parent dies
      (even by SIGKILL), so a killed sweep leaves no process computing on.
    * Ctrl-C cancels the tasks not yet started and re-raises
      :class:`KeyboardInterrupt`; cache files are written atomically (temporary
      file, then :func:`os.replace`), so no partial file is left and the finished
      tasks are kept for the rerun.

    Examples
    --------
    >>> res = sweep(SystemParams(duration=50), {"frame_length": [2.5, 5]},
    ...             ["proposed", "upper-bound"], workers=1, progress=False)
    >>> len(res), res.columns[-5:]
    (4, ('scheme', 'average_rate', 'valid', 'seconds', 'status'))
    >>> bool(np.all(res.filter(scheme="upper-bound").column("average_rate")
    ...             >= res.filter(scheme="proposed").column("average_rate")))
    True
    """
    kind = _check_model(params, model)
    if kind == "network":
        from ipsac.network import sweep as net

        base = net.base_scenario(params)
        registry: Mapping[str, Any] = net.schemes()
        known: tuple[str, ...] = (*base.field_names(), "seed")
        result_columns = NETWORK_RESULT_COLUMNS
    else:
        if params is None:
            base = SystemParams()
        elif isinstance(params, SystemParams):
            base = params
        else:
            base = SystemParams.from_dict(params)
        registry, known, result_columns = SCHEMES, SystemParams.field_names(), RESULT_COLUMNS
    if schemes is None:
        schemes = ("fly-hover-fly",) if kind == "network" else ("proposed",)
    axes = _check_vary(vary, known)
    if kind != "network" and placement is not None:
        raise ParameterError("placement: only the network model draws placements (a 'seed' axis)")
    names = _check_schemes(schemes, registry)
    opts = _check_options(options, names)
    workers = _check_workers(workers, dask)
    seeds: list[int | None] = []
    points = _points(base, axes, seeds)
    seeded = any(fields == ("seed",) for fields, _ in axes)
    place = None
    if kind == "network":
        if placement is not None and not seeded:
            raise ParameterError("placement: only used with a 'seed' axis (vary={'seed': [...]})")
        if seeded:
            points, place = net.place(points, seeds, placement)
    version = _ipsac_version()

    # One task per row; rows with identical tasks share it.
    row_keys: list[str] = []
    tasks: dict[str, tuple[_Task, str]] = {}
    for point in points:
        for scheme in names:
            task = _Task(point, scheme, opts.get(scheme, {}), kind)
            canonical = task.canonical(version)
            key = hashlib.sha256(canonical.encode()).hexdigest()
            row_keys.append(key)
            tasks.setdefault(key, (task, canonical))

    records: dict[str, dict[str, Any]] = {}
    cache = None if cache_dir is None else Path(cache_dir)
    if cache is not None:
        _check_cache_dir(cache)
        for key, (_, canonical) in tasks.items():
            record = _read_cache(cache / f"{key}.json", canonical, result_columns)
            if record is not None:
                records[key] = record

    pending = [(key, task) for key, (task, _) in tasks.items() if key not in records]
    # Longest first, so that parallel workers finish together (rows keep their order).
    pending.sort(key=lambda item: _cost(item[1]), reverse=True)
    if dask is not None and pending:
        results = _run_dask(pending, dask, _run_task)
    elif dask is not None or workers == 1 or len(pending) <= 1:
        results = _run_serial(pending)
    else:
        results = _run_processes(pending, min(workers, len(pending)))

    from_cache = len(records)
    unwritten = 0
    description = f"sweep: {len(points)} point(s) x {len(names)} scheme(s)"
    with (
        progress_bar(len(tasks), description, progress, completed=len(records)) as bar,
        contextlib.closing(results),
    ):
        for key, record in results:
            records[key] = record
            if cache is not None and _cacheable(record):
                if not _write_cache(cache / f"{key}.json", tasks[key][1], record):
                    unwritten += 1
            bar.advance()
    if unwritten:
        warnings.warn(
            f"sweep: {unwritten} finished task(s) could not be written to the cache "
            f"{str(cache)!r}; a rerun computes them again",
            RuntimeWarning,
            stacklevel=2,
        )

    rows = []
    for i, key in enumerate(row_keys):
        point, scheme = points[i // len(names)], names[i % len(names)]
        row = point.to_dict()
        if kind == "network":
            if seeded:
                row["seed"] = seeds[i // len(names)]
        else:
            row.update(start=point.x_start, end=point.x_end)
        row["scheme"] = scheme
        row.update((c, records[key][c]) for c in result_columns[1:])
        rows.append(row)
    inputs = {
        "params": base.to_dict(),
        "vary": {
            ",".join(fields): [list(v) if len(fields) > 1 else v[0] for v in items]
            for fields, items in axes
        },
        "schemes": list(names),
        "options": opts,
    }
    columns = type(base).field_names() + (("seed",) if seeded else ()) + result_columns
    if kind == "network":
        inputs = {"model": "network", **inputs}
        if place is not None:
            inputs["placement"] = place
    return SweepResult(
        rows=tuple(rows),
        columns=columns,
        inputs=inputs,
        version=version,
        created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        tasks=len(tasks),
        cached=from_cache,
    )
