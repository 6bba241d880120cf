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
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import secrets
import signal
import threading
import time
import typing
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from datetime import datetime, timezone
from os import PathLike
from pathlib import Path
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from .errors import InfeasibleError, IpsacError, ParameterError, SolverError
from .params import SystemParams
from .progress import progress_bar
from .dispatch import SCHEMES, solve
from .validate import validate

__all__ = ["RESULT_COLUMNS", "NETWORK_RESULT_COLUMNS", "SweepResult", "sweep", "worker_pool",
           "max_workers", "check_dask_address", "ConfidenceInterval", "confidence_interval",
           "seed_summary"]

#: Columns that follow the :class:`~ipsac.SystemParams` fields in every row.
RESULT_COLUMNS = ("scheme", "average_rate", "valid", "seconds", "status")
#: Columns that follow the :class:`ipsac.network.Scenario` fields (and ``seed``, when
#: swept) in every row of a network sweep; ``upper_bound`` is the certificate's bound
#: [bit/s/Hz] when the scheme gives one (``optimal``), NaN otherwise.
NETWORK_RESULT_COLUMNS = ("scheme", "average_rate", "upper_bound", "valid", "seconds", "status")

# Bump when the cached record or its key changes meaning.
_CACHE_FORMAT = 2
_CSV_FORMAT = "ipsac-sweep/1"
# Header keys of a sweep CSV, in the order they are written.
_INPUT_KEYS = ("model", "params", "vary", "schemes", "options", "placement")

VaryKey = Union[str, tuple[str, ...]]


# ------------------------------------------------------------------ column types
def _field_types() -> dict[str, type]:
    """Python type of each SystemParams column; optional fields are stored resolved."""
    hints = typing.get_type_hints(SystemParams)
    out: dict[str, type] = {}
    for name in SystemParams.field_names():
        hint = hints[name]
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:  # Optional[X]: start/end are written as x_start/x_end
            hint = args[0]
        out[name] = hint if hint in (int, float, str, bool) else str
    return out


_COLUMN_TYPES: dict[str, type] = {**_field_types(), "scheme": str, "average_rate": float,
                                  "valid": bool, "seconds": float, "status": str}


#: Kind of a column whose cells are JSON (the network model's points and lists).
_JSON = "json"


def _network_types() -> dict[str, Any]:
    """Column types of a network sweep: every scenario field as JSON (points, lists)."""
    from .network.scenario import Scenario

    return {**{name: _JSON for name in Scenario.field_names()}, "seed": int, "scheme": str,
            "average_rate": float, "upper_bound": float, "valid": bool, "seconds": float,
            "status": str}


def _types(inputs: Mapping[str, Any]) -> dict[str, Any]:
    return _network_types() if inputs.get("model") == "network" else _COLUMN_TYPES


def _format_cell(value: Any) -> str:
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(_plain(value))
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)  # shortest string that reads back to the same float
    return str(value)


def _parse_cell(kind: Any, text: str) -> Any:
    if kind == _JSON:
        return json.loads(text)
    if kind is bool:
        if text not in ("True", "False"):
            raise ValueError(f"expected True or False, got {text!r}")
        return text == "True"
    if kind is float:
        return float(text)
    if kind is int:
        return int(text)
    return text


def _same(a: Any, b: Any) -> bool:
    """Equality that treats NaN as equal to NaN."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


# ----------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class SweepResult:
    """Results of :func:`sweep`: a tidy table, one row per (point, scheme).

    Attributes
    ----------
    rows : tuple of dict
        One dict per row, keyed by :attr:`columns`. Rows are ordered point by point
        (the first ``vary`` key varies slowest), schemes in the order requested.
    columns : tuple of str
        Every :class:`~ipsac.SystemParams` field by name, with ``start`` and ``end``
        resolved to the positions used (``x_start``, ``x_end`` [m]); then
        ``scheme``; ``average_rate`` [bit/s/Hz] (NaN unless ``status == "ok"``);
        ``valid`` (``ipsac.validate(solution).ok``; False for a row without a
        solution); ``seconds`` (wall time of
        the solve); ``status`` (``"ok"``, ``"infeasible: <reason>"`` or
        ``"failed: <solver error>"``).
    inputs : dict
        The sweep's specification, JSON-ready: ``params`` (base parameters),
        ``vary`` (zipped fields joined by commas, e.g. ``"target_distance,start"``),
        ``schemes``, ``options``.
    version : str
        ``ipsac.__version__`` of the code that computed the rows.
    created : str
        When the sweep finished (ISO 8601, UTC).
    tasks : int
        Distinct solves behind the rows (identical (point, scheme) rows share one);
        0 for a table read from CSV.
    cached : int
        How many of those were read from the cache rather than computed.

    Notes
    -----
    Two results are equal if their columns, rows (NaN equal to NaN), inputs and
    version are; ``created``, ``tasks`` and ``cached`` are not compared.
    """

    rows: tuple[dict[str, Any], ...]
    columns: tuple[str, ...]
    inputs: dict[str, Any]
    version: str
    created: str = ""
    tasks: int = 0
    cached: int = 0

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.rows)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SweepResult):
            return NotImplemented
        return (self.columns == other.columns and self.inputs == other.inputs
                and self.version == other.version and len(self.rows) == len(other.rows)
                and all(a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
                        for a, b in zip(self.rows, other.rows)))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (f"SweepResult({len(self.rows)} rows, schemes={self.inputs.get('schemes')}, "
                f"vary={list(self.inputs.get('vary', {}))}, version={self.version!r})")

    @property
    def metadata(self) -> dict[str, Any]:
        """What the CSV header records: format, ipsac version, date and :attr:`inputs`."""
        return {"format": _CSV_FORMAT, "ipsac_version": self.version, "created": self.created,
                **self.inputs}

    def column(self, name: str) -> NDArray[Any]:
        """The values of one column, as an array.

        Parameters
        ----------
        name : str
            One of :attr:`columns`.

        Returns
        -------
        ndarray, shape (len(self),)
            float, int, bool or str dtype, after the column's type.

        Raises
        ------
        KeyError
            If there is no column ``name``.
        """
        self._check_columns([name])
        kind = _types(self.inputs).get(name, object)
        return np.array([row[name] for row in self.rows],
                        dtype=object if kind == _JSON else kind)

    def filter(self, **equal: Any) -> "SweepResult":
        """The rows whose columns equal the given values, e.g. ``filter(scheme="proposed")``.

        Parameters
        ----------
        **equal
            ``column=value`` pairs; values compare with ``==`` (so ``5`` matches
            ``5.0``; NaN matches NaN).

        Returns
        -------
        SweepResult
            The matching rows, in order, with the same inputs and metadata.

        Raises
        ------
        KeyError
            If a name is not a column.
        """
        self._check_columns(equal)
        rows = tuple(row for row in self.rows
                     if all(_same(row[k], v) for k, v in equal.items()))
        return SweepResult(rows=rows, columns=self.columns, inputs=self.inputs,
                           version=self.version, created=self.created)  # counts: of the whole sweep only

    def _check_columns(self, names: Iterable[str]) -> None:
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise KeyError(f"no column {', '.join(map(repr, missing))}; columns are "
                           f"{', '.join(self.columns)}")

    # ------------------------------------------------------------------------ CSV
    def to_csv(self, path: str | PathLike[str]) -> Path:
        """Write the table to ``path`` as CSV, atomically; return the path.

        Leading ``# key: <json>`` lines record what made it (:attr:`metadata`:
        format, ipsac version, date, base parameters, vary spec, schemes, options);
        then a header row and one line per row. Floats are written exactly
        (``repr``), so :meth:`from_csv` reads back an equal result.
        """
        buf = io.StringIO()
        for key, value in self.metadata.items():
            buf.write(f"# {key}: {json.dumps(value, sort_keys=False)}\n")
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        for row in self.rows:
            writer.writerow([_format_cell(row[c]) for c in self.columns])
        path = Path(path)
        _atomic_write_text(path, buf.getvalue())
        return path

    @classmethod
    def from_csv(cls, path: str | PathLike[str]) -> "SweepResult":
        """Read a table written by :meth:`to_csv`, with typed columns and its metadata.

        Raises
        ------
        ParameterError
            If the file cannot be read or is not a sweep table.
        """
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise ParameterError(f"sweep CSV: cannot read {str(path)!r}: {exc.strerror or exc}") from exc
        except UnicodeDecodeError as exc:
            raise ParameterError(f"sweep CSV: {str(path)!r} is not UTF-8 text (binary or UTF-16?): "
                                 f"{exc.reason} at byte {exc.start}") from exc
        lines = text.splitlines(keepends=True)
        meta: dict[str, Any] = {}
        n = 0
        while n < len(lines) and lines[n].startswith("#"):
            key, sep, value = lines[n][1:].strip().partition(": ")
            try:
                meta[key] = json.loads(value) if sep else None
            except ValueError as exc:
                raise ParameterError(f"sweep CSV {str(path)!r}: bad header line {n + 1}: "
                                     f"{lines[n].strip()!r}") from exc
            n += 1
        if meta.get("format", _CSV_FORMAT) != _CSV_FORMAT:
            raise ParameterError(f"sweep CSV {str(path)!r}: format {meta['format']!r} is not "
                                 f"{_CSV_FORMAT!r}")
        reader = csv.reader(io.StringIO("".join(lines[n:])))
        try:
            columns = tuple(next(reader))
        except StopIteration:
            raise ParameterError(f"sweep CSV {str(path)!r}: no header row") from None
        kinds = [_types(meta).get(c, str) for c in columns]
        rows = []
        for lineno, cells in enumerate(reader, start=n + 2):
            if len(cells) != len(columns):
                raise ParameterError(f"sweep CSV {str(path)!r} line {lineno}: {len(cells)} "
                                     f"cells, expected {len(columns)}")
            try:
                rows.append({c: _parse_cell(k, s) for c, k, s in zip(columns, kinds, cells)})
            except ValueError as exc:
                raise ParameterError(f"sweep CSV {str(path)!r} line {lineno}: {exc}") from exc
        return cls(rows=tuple(rows), columns=columns,
                   inputs={k: meta[k] for k in _INPUT_KEYS if k in meta},
                   version=str(meta.get("ipsac_version", "")), created=str(meta.get("created", "")))


# ------------------------------------------------------------------------ tasks
@dataclass(frozen=True)
class _Task:
    """One solve: a point's parameters and a scheme (picklable, module-level)."""

    params: Any  # SystemParams, or ipsac.network.Scenario when model == "network"
    scheme: str
    options: dict[str, Any]
    model: str = "letter"

    def canonical(self, version: str) -> str:
        """Sorted JSON of everything that determines the result; hashed for the cache."""
        spec = {"format": _CACHE_FORMAT, "version": version, "code": _code_fingerprint(),
                "params": self.params.to_dict(), "scheme": self.scheme, "options": self.options}
        if self.model != "letter":
            spec["model"] = self.model
        return json.dumps(spec, sort_keys=True)


@functools.lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    """sha256 of the package's source files (subpackages included): a cache entry is
    reused only by the very code that computed it, even between releases (a
    development checkout)."""
    digest = hashlib.sha256()
    root = Path(__file__).parent
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


# Rough relative cost per slot of the network schemes (measured on the defaults).
_NETWORK_COST = {"straight-flight": 1.0, "fly-hover-fly": 3.0, "low-complexity": 10.0,
                 "penalty-sca": 30.0, "optimal": 100.0}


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
        from .network.sweep import run_network_task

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
        return {"average_rate": float(sol.average_rate), "valid": bool(validate(sol).ok),
                "seconds": float(sol.info.get("seconds", time.perf_counter() - t0)),
                "status": "ok"}
    return {"average_rate": math.nan, "valid": False,
            "seconds": time.perf_counter() - t0, "status": status}


def _cacheable(record: Mapping[str, Any]) -> bool:
    """Solver failures are not kept: a rerun tries them again."""
    return not record["status"].startswith("failed")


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
    return ProcessPoolExecutor(max_workers=workers, initializer=_worker_init,
                               initargs=(os.getpid(),),
                               mp_context=multiprocessing.get_context("spawn"))


# The pool of an enclosing `worker_pool` block, reused by every sweep inside it.
_shared_pool: list[ProcessPoolExecutor] = []


@contextlib.contextmanager
def worker_pool(workers: int | None = None) -> Iterator[None]:
    """Let every local-process sweep inside the block share one pool of workers.

    Starting worker processes costs about a second (a fresh interpreter importing
    numpy and scipy); a sequence of sweeps, such as :func:`ipsac.figures.make_figures`,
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


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ParameterError("dask: the 'distributed' package is not installed; install the "
                             "extra with pip install 'ipsac[dask]' (or pip install "
                             "'dask[distributed]')") from exc
    return distributed


def check_dask_address(address: str) -> str:
    """Check a scheduler address such as ``tcp://127.0.0.1:8786`` before connecting.

    Raises
    ------
    ParameterError
        If the address has no protocol or host, or no port for a network protocol
        (``tcp``, ``tls``, ``ws``, ``wss``, ``ucx``), which distributed would otherwise
        try to reach for a minute before failing.
    """
    from urllib.parse import urlsplit

    proto, sep, rest = address.partition("://")
    if not sep:
        proto, rest = "tcp", address
    if proto not in ("tcp", "tls", "ws", "wss", "ucx", "inproc"):
        raise ParameterError(f"dask: unknown protocol {proto!r} in {address!r}; expected e.g. "
                             "tcp://host:8786")
    if proto == "inproc":
        return address
    try:
        parts = urlsplit(f"{proto}://{rest}")
        port = parts.port
    except ValueError as exc:
        raise ParameterError(f"dask: bad scheduler address {address!r}: {exc}") from exc
    if not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ParameterError(f"dask: scheduler address {address!r} needs a host and a port, "
                             "e.g. tcp://127.0.0.1:8786")
    return address


#: Seconds to wait for a Dask scheduler to answer before giving up.
DASK_CONNECT_TIMEOUT = 10.0


def _run_dask(pending: Pending, dask: Any) -> Iterator[tuple[str, dict[str, Any]]]:
    distributed = _import_distributed()
    own = isinstance(dask, str)
    if own:
        check_dask_address(dask)
        try:
            client = distributed.Client(dask, set_as_default=False, timeout=DASK_CONNECT_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, CommClosedError, ...
            raise IpsacError(f"dask: cannot connect to the scheduler at {dask!r}: "
                             f"{type(exc).__name__}: {_one_line(exc) if str(exc) else 'no answer'}") from exc
    else:
        client = dask
    try:
        futures = client.map(_run_task, [task for _, task in pending],
                             key=[f"ipsac-sweep-{key}" for key, _ in pending])
        keys = {future.key: key for future, (key, _) in zip(futures, pending)}
        try:
            # The client's own loop: as_completed would otherwise look for a default
            # client, and there is none when this sweep opened its own.
            for future in distributed.as_completed(futures, loop=client.loop):
                try:
                    result = future.result()
                except RuntimeError as exc:
                    if "deserializ" not in str(exc):
                        raise
                    raise IpsacError("dask: the scheduler could not load the tasks; ipsac must be "
                                     "importable where the scheduler and the workers run (the same "
                                     "environment as this client)") from exc
                yield keys[future.key], result
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()


# ---------------------------------------------------------------- spec checking
def _plain(value: Any) -> Any:
    """numpy scalars and arrays to Python values (JSON-ready, canonical for hashing)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _is_sequence(value: Any) -> bool:
    return isinstance(value, Iterable) and not isinstance(value, (str, bytes, Mapping))


def _check_vary(vary: Mapping[VaryKey, Any] | None,
                known: Sequence[str] | None = None) -> list[tuple[tuple[str, ...], list[tuple[Any, ...]]]]:
    """``vary`` as a list of axes ``(fields, [value tuple, ...])``; ``known``: the names
    accepted (default: the letter's fields)."""
    if vary is None:
        return []
    if not isinstance(vary, Mapping):
        raise ParameterError(f"vary: expected a mapping FIELD -> values, got {type(vary).__name__}")
    known = SystemParams.field_names() if known is None else tuple(known)
    seen: set[str] = set()
    axes = []
    for key, values in vary.items():
        names = (key,) if isinstance(key, str) else key
        if not isinstance(names, tuple) or not names:
            raise ParameterError(f"vary: key {key!r} must be a field name or a non-empty tuple of them")
        for name in names:
            if name not in known:
                raise ParameterError(f"vary: unknown parameter {name!r}; known fields are "
                                     f"{', '.join(known)}")
            if name in seen:
                raise ParameterError(f"vary: parameter {name!r} is varied more than once")
            seen.add(name)
        label = ",".join(names)
        if not _is_sequence(values):
            raise ParameterError(f"vary[{label}]: expected a sequence of values, got {values!r}")
        values = list(values)
        if not values:
            raise ParameterError(f"vary[{label}]: empty list of values")
        if "seed" in names and (len(names) > 1 or not all(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 0 for v in values)):
            raise ParameterError(f"vary[{label}]: seed is an axis of its own with integer values "
                                 f">= 0, got {values!r}")
        if len(names) == 1:
            items = [(_plain(v),) for v in values]
        else:
            items = []
            for v in values:
                if not _is_sequence(v) or len(v := tuple(v)) != len(names):
                    raise ParameterError(f"vary[{label}]: each value must be a tuple of "
                                         f"{len(names)} values ({label}), got {v!r}")
                items.append(tuple(_plain(x) for x in v))
        axes.append((names, items))
    return axes


def _check_schemes(schemes: str | Sequence[str], registry: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """Scheme names checked against ``registry`` (default: the letter's schemes)."""
    known = SCHEMES if registry is None else registry
    names = (schemes,) if isinstance(schemes, str) else tuple(schemes)
    if not names:
        raise ParameterError("schemes: empty; give one or more of " + ", ".join(known))
    for name in names:
        if name not in known:
            raise ParameterError(f"schemes: unknown scheme {name!r}; must be one of {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ParameterError(f"schemes: {', '.join(names)} lists a scheme more than once")
    return names


def _check_options(options: Mapping[str, Mapping[str, Any]] | None,
                   schemes: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ParameterError("options: expected a mapping SCHEME -> {option: value}, "
                             f"got {type(options).__name__}")
    out = {}
    for scheme, opts in options.items():
        if scheme not in schemes:
            raise ParameterError(f"options: scheme {scheme!r} is not swept (schemes: {', '.join(schemes)})")
        if not isinstance(opts, Mapping) or not all(isinstance(k, str) for k in opts):
            raise ParameterError(f"options[{scheme!r}]: expected a mapping of option names to values")
        opts = _plain(opts)
        try:
            json.dumps(opts)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"options[{scheme!r}]: values must be numbers, strings, booleans "
                                 f"or lists of them (they are recorded and hashed): {exc}") from exc
        if opts:
            out[scheme] = opts
    return out


def _check_workers(workers: int | None, dask: Any) -> int:
    if dask is not None:
        if workers is not None:
            raise ParameterError("workers and dask: give one or the other (a Dask cluster's "
                                 "workers are set when the cluster is started)")
        if not (isinstance(dask, str) or (hasattr(dask, "map") and hasattr(dask, "cancel"))):
            raise ParameterError(f"dask: expected a scheduler address such as 'tcp://host:8786' or "
                                 f"a distributed.Client, got {type(dask).__name__}")
        if isinstance(dask, str):
            check_dask_address(dask)
            _import_distributed()
        return 0
    if workers is None:
        return _cpus()
    limit = max_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= limit:
        raise ParameterError(f"workers: got {workers!r}; must be an integer in [1, {limit}] "
                             "(4 x the CPUs, at least 32) or None (all CPUs)")
    return workers


def _cpus() -> int:
    if hasattr(os, "process_cpu_count"):  # Python >= 3.13
        return os.process_cpu_count() or 1
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


def max_workers() -> int:
    """Most local worker processes a sweep accepts: 4 x the CPUs, at least 32 (more only
    cost memory and start-up time; a process per task of a large grid is a mistake)."""
    return max(32, 4 * _cpus())


def _points(base: Any, axes: list[tuple[tuple[str, ...], list[tuple[Any, ...]]]],
            seeds: list[int | None] | None = None) -> list[Any]:
    """Every grid point, validated before any work; all invalid points in one error
    (numbered from 1, like the rows of the result). A ``seed`` axis is not a field:
    its value goes to ``seeds`` (one per point) and is left out of the changes."""
    points, bad = [], []
    for i, combo in enumerate(itertools.product(*(items for _, items in axes)), start=1):
        changes = {name: value for (names, _), values in zip(axes, combo)
                   for name, value in zip(names, values)}
        if seeds is not None:
            seeds.append(changes.pop("seed", None))
        try:
            points.append(base.replace(**changes))
        except ParameterError as exc:
            where = ", ".join(f"{k}={v!r}" for k, v in changes.items())
            bad.append(f"point {i} ({where}): {exc}")
    if bad:
        shown = bad if len(bad) <= 5 else bad[:5] + [f"... and {len(bad) - 5} more"]
        raise ParameterError(f"vary: {len(bad)} of {len(bad) + len(points)} point(s) are invalid: "
                             + "; ".join(shown))
    return points


def _ipsac_version() -> str:
    from ._version import __version__

    return __version__


# ------------------------------------------------------------------------ sweep
def _check_model(params: Any, model: str | None) -> str:
    """Which model a sweep runs: ``model`` if given, else the type of ``params``."""
    if model is not None:
        if model not in ("letter", "network"):
            raise ParameterError(f"model: got {model!r}; must be 'letter' or 'network'")
        if model == "letter" and not (params is None or isinstance(params, (SystemParams, Mapping))):
            raise ParameterError(f"params: expected SystemParams for the letter's model, got "
                                 f"{type(params).__name__}")
        return model
    if params is None or isinstance(params, (SystemParams, Mapping)):
        return "letter"
    from .network.scenario import Scenario

    if isinstance(params, Scenario):
        return "network"
    raise ParameterError(f"params: expected SystemParams, ipsac.network.Scenario or a mapping, "
                         f"got {type(params).__name__}")


def sweep(params: Any = None,
          vary: Mapping[VaryKey, Any] | None = None,
          schemes: str | Sequence[str] | None = None, *,
          options: Mapping[str, Mapping[str, Any]] | None = None,
          workers: int | None = None,
          dask: Any = None,
          cache_dir: str | PathLike[str] | None = None,
          progress: bool | None = None,
          model: str | None = None,
          placement: Mapping[str, Any] | None = None) -> SweepResult:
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
        Names from :data:`ipsac.schemes.SCHEMES` (network:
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
        from .network import sweep as net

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
        results = _run_dask(pending, dask)
    elif dask is not None or workers == 1 or len(pending) <= 1:
        results = _run_serial(pending)
    else:
        results = _run_processes(pending, min(workers, len(pending)))

    from_cache = len(records)
    unwritten = 0
    description = f"sweep: {len(points)} point(s) x {len(names)} scheme(s)"
    with progress_bar(len(tasks), description, progress, completed=len(records)) as bar, \
            contextlib.closing(results):
        for key, record in results:
            records[key] = record
            if cache is not None and _cacheable(record):
                if not _write_cache(cache / f"{key}.json", tasks[key][1], record):
                    unwritten += 1
            bar.advance()
    if unwritten:
        warnings.warn(f"sweep: {unwritten} finished task(s) could not be written to the cache "
                      f"{str(cache)!r}; a rerun computes them again", RuntimeWarning, stacklevel=2)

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
    inputs = {"params": base.to_dict(),
              "vary": {",".join(fields): [list(v) if len(fields) > 1 else v[0] for v in items]
                       for fields, items in axes},
              "schemes": list(names), "options": opts}
    columns = type(base).field_names() + (("seed",) if seeded else ()) + result_columns
    if kind == "network":
        inputs = {"model": "network", **inputs}
        if place is not None:
            inputs["placement"] = place
    return SweepResult(rows=tuple(rows), columns=columns,
                       inputs=inputs, version=version,
                       created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                       tasks=len(tasks), cached=from_cache)


# ------------------------------------------------------------------------ files
def _atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same directory."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _record_checksum(task: Any, result: Any) -> str:
    """sha256 of a cache record's task and result, as canonical JSON."""
    text = json.dumps({"task": task, "result": result}, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _read_cache(path: Path, canonical: str,
                columns: Sequence[str] = RESULT_COLUMNS) -> dict[str, Any] | None:
    """The cached record of a task, or None if absent, unreadable, not this task's or
    not verified by its checksum (an edited or truncated record is recomputed)."""
    try:
        if not path.is_file():
            return None
        data = json.loads(path.read_text(encoding="utf-8"))
        task, result = data["task"], data["result"]
        if json.dumps(task, sort_keys=True) != canonical:
            return None
        if data["sha256"] != _record_checksum(task, result):
            return None
        record = {c: result[c] for c in columns[1:]}
        kinds = {"average_rate": float, "upper_bound": float, "valid": bool, "seconds": float,
                 "status": str}
        kinds = {c: kinds[c] for c in columns[1:]}
        if not all(type(record[c]) is k or (k is float and type(record[c]) is int)
                   for c, k in kinds.items()):
            return None
        return record
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write_cache(path: Path, canonical: str, record: Mapping[str, Any]) -> bool:
    """Keep a record; False (nothing kept) if the file cannot be written, e.g. because a
    directory sits where the record belongs. The cache only saves time."""
    task, result = json.loads(canonical), dict(record)
    data = {"task": task, "result": result, "sha256": _record_checksum(task, result)}
    try:
        if path.is_dir():
            with contextlib.suppress(OSError):
                path.rmdir()  # an empty directory in the way; anything else is left alone
        _atomic_write_text(path, json.dumps(data))
    except OSError:
        return False
    return True


def _check_cache_dir(cache: Path) -> None:
    """Create the cache directory and prove it writable, before any work."""
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ParameterError(f"cache_dir: {str(cache)!r} exists and is not a directory") from None
    except OSError as exc:
        raise ParameterError(f"cache_dir: cannot create {str(cache)!r}: {exc.strerror or exc}") from exc
    if not cache.is_dir():
        raise ParameterError(f"cache_dir: {str(cache)!r} is not a directory")
    probe = cache / f".probe.{os.getpid()}.{secrets.token_hex(4)}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ParameterError(f"cache_dir: {str(cache)!r} is not writable: {exc.strerror or exc}") from exc


# ------------------------------------------------------------------ Monte Carlo
@dataclass(frozen=True)
class ConfidenceInterval:
    """Mean of a sample and its two-sided confidence interval (Student's t).

    Attributes
    ----------
    mean : float
        Sample mean (NaN for an empty sample).
    low, high : float
        ``mean -/+ t_{(1+level)/2, n-1} s / sqrt(n)``, ``s`` the sample standard
        deviation (``ddof = 1``); equal to ``mean`` for ``n = 1``.
    n : int
        Sample size (finite values only).
    level : float
        Confidence level, e.g. 0.95.
    """

    mean: float
    low: float
    high: float
    n: int
    level: float

    @property
    def half_width(self) -> float:
        """``(high - low) / 2``."""
        return (self.high - self.low) / 2.0


def confidence_interval(values: Any, level: float = 0.95) -> ConfidenceInterval:
    """Mean and Student-t confidence interval of the finite entries of ``values``.

    Parameters
    ----------
    values : array_like, shape (n,)
        NaN entries (infeasible rows) are left out.
    level : float
        In (0, 1).

    Returns
    -------
    ConfidenceInterval
    """
    if not 0.0 < float(level) < 1.0:
        raise ParameterError(f"level: got {level!r}; must be in (0, 1)")
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return ConfidenceInterval(math.nan, math.nan, math.nan, 0, float(level))
    mean = float(np.mean(x))
    if n == 1:
        return ConfidenceInterval(mean, mean, mean, 1, float(level))
    from scipy.stats import t as student_t

    half = float(student_t.ppf(0.5 + float(level) / 2.0, n - 1) * np.std(x, ddof=1) / math.sqrt(n))
    return ConfidenceInterval(mean, mean - half, mean + half, n, float(level))


def seed_summary(result: SweepResult, value: str = "average_rate",
                 level: float = 0.95) -> list[dict[str, Any]]:
    """Reduce a sweep with a ``seed`` axis to one row per (point, scheme) over the seeds.

    Parameters
    ----------
    result : SweepResult
        With a ``seed`` column (network sweep with ``vary={"seed": [...], ...}``).
    value : str
        Column averaged, default ``"average_rate"``.
    level : float
        Confidence level of the interval.

    Returns
    -------
    list of dict
        Rows in the order of their first appearance, with every field that varies
        other than ``seed``, ``users`` and ``targets`` (the placement), ``scheme``,
        and ``mean``, ``ci_low``, ``ci_high`` (:func:`confidence_interval` over the
        seeds with a finite value), ``n`` (those seeds) and ``n_missing`` (seeds
        whose row has no value: infeasible or failed).
    """
    if "seed" not in result.columns:
        raise ParameterError("seed_summary: the result has no 'seed' column (sweep a 'seed' axis)")
    skip = {"seed", "users", "targets", *NETWORK_RESULT_COLUMNS}
    keys = [c for c in result.columns if c not in skip]
    groups: dict[str, tuple[dict[str, Any], list[float]]] = {}
    for row in result.rows:
        ident = json.dumps([_plain(row[k]) for k in keys] + [row["scheme"]])
        head = groups.setdefault(ident, ({**{k: row[k] for k in keys}, "scheme": row["scheme"]}, []))
        head[1].append(float(row[value]))
    out = []
    for head, vals in groups.values():
        ci = confidence_interval(vals, level)
        out.append({**head, "mean": ci.mean, "ci_low": ci.low, "ci_high": ci.high, "n": ci.n,
                    "n_missing": len(vals) - ci.n})
    return out
