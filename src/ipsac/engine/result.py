"""The result table of :func:`ipsac.engine.run.sweep` and its Monte Carlo reduction.

:class:`SweepResult` (one row per (point, scheme), typed columns, CSV written with
its inputs in a header and read back exactly: ``to_csv`` / ``from_csv``), the column
types and cell formatting it uses, and the seed axis's statistics
(:class:`ConfidenceInterval`, :func:`confidence_interval`, :func:`seed_summary`).
A table's model, and with it its column types, is the adapter named by its
``model`` input (:func:`ipsac.engine.adapter.adapter_of`). Every public name is
re-exported by :mod:`ipsac.sweep`.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.core.files import atomic_write_text
from ipsac.engine.adapter import JSON_COLUMN, adapter_of
from ipsac.engine.spec import plain

__all__ = [
    "SweepResult",
    "ConfidenceInterval",
    "confidence_interval",
    "seed_summary",
]

_CSV_FORMAT = "ipsac-sweep/1"
# Header keys of a sweep CSV, in the order they are written.
_INPUT_KEYS = ("model", "params", "vary", "schemes", "options", "placement")


# ------------------------------------------------------------------ column types
def _types(inputs: Mapping[str, Any]) -> Mapping[str, Any]:
    """Column types of a table whose sweep had these ``inputs``."""
    return adapter_of(inputs).column_types


def _format_cell(value: Any) -> str:
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(plain(value))
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value)  # shortest string that reads back to the same float
    return str(value)


def _parse_cell(kind: Any, text: str) -> Any:
    if kind == JSON_COLUMN:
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
        Every parameter field of the model by name (as its adapter's ``row``
        writes it); ``seed`` if swept; then the model's result columns:
        ``scheme``; ``average_rate`` [bit/s/Hz] (NaN unless ``status == "ok"``);
        any of the model's own; ``valid`` (the model's validation; False for a row without a solution);
        ``seconds`` (wall time of the solve); ``status`` (``"ok"``,
        ``"infeasible: <reason>"`` or ``"failed: <solver error>"``).
    inputs : dict
        The sweep's specification, JSON-ready: ``model`` (absent for the default
        model), ``params`` (base parameters), ``vary`` (zipped fields
        joined by commas, e.g. ``"target_distance,start"``), ``schemes``,
        ``options``, ``placement`` (a seed axis's rule).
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
        return (
            self.columns == other.columns
            and self.inputs == other.inputs
            and self.version == other.version
            and len(self.rows) == len(other.rows)
            and all(
                a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
                for a, b in zip(self.rows, other.rows)
            )
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"SweepResult({len(self.rows)} rows, schemes={self.inputs.get('schemes')}, "
            f"vary={list(self.inputs.get('vary', {}))}, version={self.version!r})"
        )

    @property
    def metadata(self) -> dict[str, Any]:
        """What the CSV header records: format, ipsac version, date and :attr:`inputs`."""
        return {
            "format": _CSV_FORMAT,
            "ipsac_version": self.version,
            "created": self.created,
            **self.inputs,
        }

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
        return np.array(
            [row[name] for row in self.rows], dtype=object if kind == JSON_COLUMN else kind
        )

    def filter(self, **equal: Any) -> SweepResult:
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
        rows = tuple(row for row in self.rows if all(_same(row[k], v) for k, v in equal.items()))
        return SweepResult(
            rows=rows,
            columns=self.columns,
            inputs=self.inputs,
            version=self.version,
            created=self.created,
        )  # counts: of the whole sweep only

    def _check_columns(self, names: Iterable[str]) -> None:
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise KeyError(
                f"no column {', '.join(map(repr, missing))}; columns are {', '.join(self.columns)}"
            )

    # ------------------------------------------------------------------------ CSV
    def to_csv(self, path: str | PathLike[str]) -> Path:
        """Write the table to ``path`` as CSV, atomically; return the path.

        Leading ``# key: <json>`` lines record what made it (:attr:`metadata`:
        format, ipsac version, date, base parameters, vary spec, schemes, options);
        then a header row and one line per row. Floats are written exactly
        (``repr``), so :meth:`from_csv` reads back an equal result.

        Raises
        ------
        ParameterError
            ``path`` exists and is not a regular file (a directory, a device, a
            FIFO); it is left as it is.
        """
        buf = io.StringIO()
        for key, value in self.metadata.items():
            buf.write(f"# {key}: {json.dumps(value, sort_keys=False)}\n")
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        for row in self.rows:
            writer.writerow([_format_cell(row[c]) for c in self.columns])
        path = Path(path)
        atomic_write_text(path, buf.getvalue(), "to_csv")
        return path

    @classmethod
    def from_csv(cls, path: str | PathLike[str]) -> SweepResult:
        """Read a table written by :meth:`to_csv`, with typed columns and its metadata.

        Raises
        ------
        ParameterError
            If the file cannot be read or is not a sweep table.
        """
        lines = _read_lines(path)
        meta, n = _read_header(lines, path)
        reader = csv.reader(io.StringIO("".join(lines[n:])))
        try:
            columns = tuple(next(reader))
        except StopIteration:
            raise ParameterError(f"sweep CSV {str(path)!r}: no header row") from None
        try:
            types = _types(meta)
        except ParameterError as exc:
            raise ParameterError(f"sweep CSV {str(path)!r}: {exc}") from None
        kinds = [types.get(c, str) for c in columns]
        rows = []
        for lineno, cells in enumerate(reader, start=n + 2):
            if len(cells) != len(columns):
                raise ParameterError(
                    f"sweep CSV {str(path)!r} line {lineno}: {len(cells)} "
                    f"cells, expected {len(columns)}"
                )
            try:
                rows.append({c: _parse_cell(k, s) for c, k, s in zip(columns, kinds, cells)})
            except ValueError as exc:
                raise ParameterError(f"sweep CSV {str(path)!r} line {lineno}: {exc}") from exc
        return cls(
            rows=tuple(rows),
            columns=columns,
            inputs={k: meta[k] for k in _INPUT_KEYS if k in meta},
            version=str(meta.get("ipsac_version", "")),
            created=str(meta.get("created", "")),
        )


def _read_lines(path: str | PathLike[str]) -> list[str]:
    """The lines of a sweep CSV (ends kept); :class:`ParameterError` if unreadable."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(
            f"sweep CSV: cannot read {str(path)!r}: {exc.strerror or exc}"
        ) from exc
    except UnicodeDecodeError as exc:
        raise ParameterError(
            f"sweep CSV: {str(path)!r} is not UTF-8 text (binary or UTF-16?): "
            f"{exc.reason} at byte {exc.start}"
        ) from exc
    return text.splitlines(keepends=True)


def _read_header(lines: list[str], path: str | PathLike[str]) -> tuple[dict[str, Any], int]:
    """The ``# key: <json>`` lines of a sweep CSV, and how many there are."""
    meta: dict[str, Any] = {}
    n = 0
    while n < len(lines) and lines[n].startswith("#"):
        key, sep, value = lines[n][1:].strip().partition(": ")
        try:
            meta[key] = json.loads(value) if sep else None
        except ValueError as exc:
            raise ParameterError(
                f"sweep CSV {str(path)!r}: bad header line {n + 1}: {lines[n].strip()!r}"
            ) from exc
        n += 1
    if meta.get("format", _CSV_FORMAT) != _CSV_FORMAT:
        raise ParameterError(
            f"sweep CSV {str(path)!r}: format {meta['format']!r} is not {_CSV_FORMAT!r}"
        )
    return meta, n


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


def seed_summary(
    result: SweepResult, value: str = "average_rate", level: float = 0.95
) -> list[dict[str, Any]]:
    """Reduce a sweep with a ``seed`` axis to one row per (point, scheme) over the seeds.

    Parameters
    ----------
    result : SweepResult
        With a ``seed`` column (a sweep with ``vary={"seed": [...], ...}``).
    value : str
        Column averaged, default ``"average_rate"``.
    level : float
        Confidence level of the interval.

    Returns
    -------
    list of dict
        Rows in the order of their first appearance, with every field that varies
        other than ``seed`` and the placement's fields, ``scheme``,
        and ``mean``, ``ci_low``, ``ci_high`` (:func:`confidence_interval` over the
        seeds with a finite value), ``n`` (those seeds) and ``n_missing`` (seeds
        whose row has no value: infeasible or failed).
    """
    if "seed" not in result.columns:
        raise ParameterError("seed_summary: the result has no 'seed' column (sweep a 'seed' axis)")
    adapter = adapter_of(result.inputs)
    skip = {"seed", *adapter.placement_fields, *adapter.result_columns}
    keys = [c for c in result.columns if c not in skip]
    groups: dict[str, tuple[dict[str, Any], list[float]]] = {}
    for row in result.rows:
        ident = json.dumps([plain(row[k]) for k in keys] + [row["scheme"]])
        head = groups.setdefault(
            ident, ({**{k: row[k] for k in keys}, "scheme": row["scheme"]}, [])
        )
        head[1].append(float(row[value]))
    out = []
    for cells, vals in groups.values():
        ci = confidence_interval(vals, level)
        out.append(
            {
                **cells,
                "mean": ci.mean,
                "ci_low": ci.low,
                "ci_high": ci.high,
                "n": ci.n,
                "n_missing": len(vals) - ci.n,
            }
        )
    return out
