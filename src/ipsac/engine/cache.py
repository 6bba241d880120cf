"""Tasks and the on-disk cache of :func:`ipsac.engine.run.sweep`.

A task (``_Task``: a point's parameters, a scheme, its options, its model's
adapter) has a canonical JSON form keyed by the package version and a fingerprint
of the package's source (``_code_fingerprint``); a cache entry is a checksummed
record under the sha256 of that form, written atomically
(``ipsac.core.files.atomic_write_text``) and reused only if its checksum and key
match and its cells have the model's column types (``_read_cache``,
``_write_cache``, ``_check_cache_dir``). Solving a task and running tasks on
processes or Dask are in :mod:`ipsac.engine.run`.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ipsac.core.errors import ParameterError
from ipsac.core.files import atomic_write_text, check_output_dir
from ipsac.engine.adapter import ModelAdapter

__all__: list[str] = []  # private machinery of ipsac.engine.run

# Bump when the cached record or its key changes meaning.
_CACHE_FORMAT = 2


# ------------------------------------------------------------------------ tasks
@dataclass(frozen=True)
class _Task:
    """One solve: a point's parameters, a scheme and its model (picklable: the
    adapter's functions are module-level). ``model`` is the name recorded in the
    canonical form, ``None`` for the default model."""

    params: Any  # an instance of adapter.params_type
    scheme: str
    options: dict[str, Any]
    adapter: ModelAdapter
    model: str | None = None

    def canonical(self, version: str) -> str:
        """Sorted JSON of everything that determines the result; hashed for the cache."""
        spec = {
            "format": _CACHE_FORMAT,
            "version": version,
            "code": _code_fingerprint(),
            "params": self.params.to_dict(),
            "scheme": self.scheme,
            "options": self.options,
        }
        if self.model is not None:
            spec["model"] = self.model
        return json.dumps(spec, sort_keys=True)


@functools.lru_cache(maxsize=1)
def _code_fingerprint() -> str:
    """sha256 of the package's source files (every subpackage): a cache entry is
    reused only by the very code that computed it, even between releases (a
    development checkout)."""
    digest = hashlib.sha256()
    root = Path(__file__).parents[1]  # the package ipsac, not only the engine
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _cacheable(record: Mapping[str, Any]) -> bool:
    """Solver failures are not kept: a rerun tries them again."""
    return not record["status"].startswith("failed")


# ------------------------------------------------------------------------ files
def _record_checksum(task: Any, result: Any) -> str:
    """sha256 of a cache record's task and result, as canonical JSON."""
    text = json.dumps({"task": task, "result": result}, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _read_cache(
    path: Path, canonical: str, columns: Sequence[str], types: Mapping[str, Any]
) -> dict[str, Any] | None:
    """The cached record of a task, or None if absent, unreadable, not this task's, not
    verified by its checksum (an edited or truncated record is recomputed) or with a
    cell not of its column's type (``types``: the model's column types)."""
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
        kinds = {c: types[c] for c in columns[1:]}
        if not all(
            type(record[c]) is k or (k is float and type(record[c]) is int)
            for c, k in kinds.items()
        ):
            return None
        return record
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write_cache(path: Path, canonical: str, record: Mapping[str, Any]) -> bool:
    """Keep a record; False (nothing kept) if the file cannot be written, e.g. because a
    directory, a FIFO or a device sits where the record belongs (it is left as it is).
    The cache only saves time."""
    task, result = json.loads(canonical), dict(record)
    data = {"task": task, "result": result, "sha256": _record_checksum(task, result)}
    try:
        if path.is_dir():
            with contextlib.suppress(OSError):
                path.rmdir()  # an empty directory in the way; anything else is left alone
        atomic_write_text(path, json.dumps(data), "cache_dir")
    except (OSError, ParameterError):
        return False
    return True


def _check_cache_dir(cache: Path) -> None:
    """Create the cache directory and prove it writable, before any work; refuse a
    file, a device or a FIFO in its place (:func:`ipsac.core.files.check_output_dir`)."""
    check_output_dir("cache_dir", cache)
