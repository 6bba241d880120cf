"""Checking the specification of :func:`ipsac.engine.run.sweep` before any work.

The varied fields and zipped axes (``_check_vary``, ``VaryKey``), the schemes and
their options (``_check_schemes``, ``_check_options``), the workers
(``_check_workers``, :func:`max_workers`, :func:`check_dask_address`), and the grid
of points (``_points``). Each raises :class:`~ipsac.core.errors.ParameterError`
naming the offending field. The model itself is chosen by
:func:`ipsac.engine.adapter.adapter_for`. :func:`max_workers` is re-exported by
:mod:`ipsac.sweep`.
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from ipsac._version import __version__
from ipsac.core.errors import ParameterError

__all__ = ["max_workers", "check_dask_address", "plain"]

VaryKey = str | tuple[str, ...]


# ---------------------------------------------------------------- spec checking
def plain(value: Any) -> Any:
    """numpy scalars and arrays to Python values (JSON-ready, canonical for hashing)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def _is_sequence(value: Any) -> bool:
    return isinstance(value, Iterable) and not isinstance(value, (str, bytes, Mapping))


Axes = list[tuple[tuple[str, ...], list[tuple[Any, ...]]]]


def _check_vary(vary: Mapping[VaryKey, Any] | None, known: Sequence[str]) -> Axes:
    """``vary`` as a list of axes ``(fields, [value tuple, ...])``; ``known``: the names
    accepted."""
    if vary is None:
        return []
    if not isinstance(vary, Mapping):
        raise ParameterError(f"vary: expected a mapping FIELD -> values, got {type(vary).__name__}")
    known = tuple(known)
    seen: set[str] = set()
    axes = []
    for key, values in vary.items():
        names = (key,) if isinstance(key, str) else key
        if not isinstance(names, tuple) or not names:
            raise ParameterError(
                f"vary: key {key!r} must be a field name or a non-empty tuple of them"
            )
        for name in names:
            if name not in known:
                raise ParameterError(
                    f"vary: unknown parameter {name!r}; known fields are {', '.join(known)}"
                )
            if name in seen:
                raise ParameterError(f"vary: parameter {name!r} is varied more than once")
            seen.add(name)
        label = ",".join(names)
        if not _is_sequence(values):
            raise ParameterError(f"vary[{label}]: expected a sequence of values, got {values!r}")
        values = list(values)
        if not values:
            raise ParameterError(f"vary[{label}]: empty list of values")
        if "seed" in names and (
            len(names) > 1
            or not all(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 0
                for v in values
            )
        ):
            raise ParameterError(
                f"vary[{label}]: seed is an axis of its own with integer values "
                f">= 0, got {values!r}"
            )
        if len(names) == 1:
            items = [(plain(v),) for v in values]
        else:
            items = []
            for v in values:
                if not _is_sequence(v) or len(v := tuple(v)) != len(names):
                    raise ParameterError(
                        f"vary[{label}]: each value must be a tuple of "
                        f"{len(names)} values ({label}), got {v!r}"
                    )
                items.append(tuple(plain(x) for x in v))
        axes.append((names, items))
    return axes


def _check_schemes(schemes: str | Sequence[str], known: Sequence[str]) -> tuple[str, ...]:
    """Scheme names checked against ``known``."""
    names = (schemes,) if isinstance(schemes, str) else tuple(schemes)
    if not names:
        raise ParameterError("schemes: empty; give one or more of " + ", ".join(known))
    for name in names:
        if name not in known:
            raise ParameterError(
                f"schemes: unknown scheme {name!r}; must be one of {', '.join(known)}"
            )
    if len(set(names)) != len(names):
        raise ParameterError(f"schemes: {', '.join(names)} lists a scheme more than once")
    return names


def _check_options(
    options: Mapping[str, Mapping[str, Any]] | None, schemes: tuple[str, ...]
) -> dict[str, dict[str, Any]]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ParameterError(
            f"options: expected a mapping SCHEME -> {{option: value}}, got {type(options).__name__}"
        )
    out = {}
    for scheme, opts in options.items():
        if scheme not in schemes:
            raise ParameterError(
                f"options: scheme {scheme!r} is not swept (schemes: {', '.join(schemes)})"
            )
        if not isinstance(opts, Mapping) or not all(isinstance(k, str) for k in opts):
            raise ParameterError(
                f"options[{scheme!r}]: expected a mapping of option names to values"
            )
        opts = plain(opts)
        try:
            json.dumps(opts)
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"options[{scheme!r}]: values must be numbers, strings, booleans "
                f"or lists of them (they are recorded and hashed): {exc}"
            ) from exc
        if opts:
            out[scheme] = opts
    return out


def _check_workers(workers: int | None, dask: Any) -> int:
    if dask is not None:
        if workers is not None:
            raise ParameterError(
                "workers and dask: give one or the other (a Dask cluster's "
                "workers are set when the cluster is started)"
            )
        if not (isinstance(dask, str) or (hasattr(dask, "map") and hasattr(dask, "cancel"))):
            raise ParameterError(
                f"dask: expected a scheduler address such as 'tcp://host:8786' or "
                f"a distributed.Client, got {type(dask).__name__}"
            )
        if isinstance(dask, str):
            check_dask_address(dask)
            _import_distributed()
        return 0
    if workers is None:
        return _cpus()
    limit = max_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= limit:
        raise ParameterError(
            f"workers: got {workers!r}; must be an integer in [1, {limit}] "
            "(4 x the CPUs, at least 32) or None (all CPUs)"
        )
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


def _points(
    base: Any,
    axes: Axes,
    seeds: list[int | None] | None = None,
) -> list[Any]:
    """Every grid point, validated before any work; all invalid points in one error
    (numbered from 1, like the rows of the result). A ``seed`` axis is not a field:
    its value goes to ``seeds`` (one per point) and is left out of the changes."""
    points, bad = [], []
    for i, combo in enumerate(itertools.product(*(items for _, items in axes)), start=1):
        changes = {
            name: value
            for (names, _), values in zip(axes, combo)
            for name, value in zip(names, values)
        }
        if seeds is not None:
            seeds.append(changes.pop("seed", None))
        try:
            points.append(base.replace(**changes))
        except ParameterError as exc:
            where = ", ".join(f"{k}={v!r}" for k, v in changes.items())
            bad.append(f"point {i} ({where}): {exc}")
    if bad:
        shown = bad if len(bad) <= 5 else bad[:5] + [f"... and {len(bad) - 5} more"]
        raise ParameterError(
            f"vary: {len(bad)} of {len(bad) + len(points)} point(s) are invalid: "
            + "; ".join(shown)
        )
    return points


def _ipsac_version() -> str:
    return __version__


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ParameterError(
            "dask: the 'distributed' package is not installed; install the "
            "extra with pip install 'ipsac[dask]' (or pip install "
            "'dask[distributed]')"
        ) from exc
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
    proto, sep, rest = address.partition("://")
    if not sep:
        proto, rest = "tcp", address
    if proto not in ("tcp", "tls", "ws", "wss", "ucx", "inproc"):
        raise ParameterError(
            f"dask: unknown protocol {proto!r} in {address!r}; expected e.g. tcp://host:8786"
        )
    if proto == "inproc":
        return address
    try:
        parts = urlsplit(f"{proto}://{rest}")
        port = parts.port
    except ValueError as exc:
        raise ParameterError(f"dask: bad scheduler address {address!r}: {exc}") from exc
    if not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ParameterError(
            f"dask: scheduler address {address!r} needs a host and a port, "
            "e.g. tcp://127.0.0.1:8786"
        )
    return address
