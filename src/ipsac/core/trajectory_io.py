"""Trajectories in, solutions out: CSV, ``.npy``, ``.npz`` and MATLAB ``.mat`` files.

:func:`read_trajectory` returns the arrays a file holds, by name:

- network: ``q`` (N, 2) [m], one position per slot;
- letter: ``t`` (K,) [s] and ``x`` (K,) [m], the breakpoints, and ``sensing`` (L,) [s],
  the sensing start of each frame (it may also come from a file of its own).

Formats (the suffix decides):

``.csv``
    A header row names the columns: ``x,y`` (and optionally ``z``, the altitude) for
    the network; ``t,x`` and optionally ``sensing`` for the letter, the ``sensing``
    column holding the L instants in its first L rows, its cells below left empty
    (a file with a ``sensing`` column alone is a sensing file). Lines starting with
    ``#`` are comments.
``.npy``
    One array: the network's ``q``, shape (N, 2) or (N, 3).
``.npz``, ``.mat``
    Variables ``q``, or ``t``, ``x`` and ``sensing`` (MATLAB row or column vectors).

:func:`save_mat` writes a solution to ``.mat`` with the names a MATLAB user expects
(:func:`mat_variables`), atomically (:func:`ipsac.core.files.atomic_write_bytes`).
"""

from __future__ import annotations

import csv
import io
import zipfile
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.core.files import atomic_write_bytes, check_input_file, check_output_file

__all__ = ["TRAJECTORY_FORMATS", "read_trajectory", "mat_variables", "save_mat"]

#: File suffixes :func:`read_trajectory` reads.
TRAJECTORY_FORMATS = (".csv", ".npy", ".npz", ".mat")

#: Column sets a CSV may have (lower-case header names, in any order).
_CSV_COLUMNS = ({"x", "y"}, {"x", "y", "z"}, {"t", "x"}, {"t", "x", "sensing"}, {"sensing"})


def read_trajectory(path: str | PathLike[str]) -> dict[str, NDArray[np.float64]]:
    """The trajectory arrays in ``path``: ``{"q"}`` or ``{"t", "x"[, "sensing"]}`` (or
    ``{"sensing"}`` alone), float arrays as described in the module docstring.

    Raises
    ------
    ParameterError
        Naming the file and what is wrong: an unknown suffix, a file that cannot be
        read, a CSV without a known header or with a cell that is not a number, an
        archive without ``q`` nor ``t`` and ``x``, a value that is not numeric.
    """
    file = check_input_file("trajectory", path)
    name = str(path)
    if not file.is_file():
        raise ParameterError(f"trajectory {name!r}: the file does not exist")
    suffix = file.suffix.lower()
    if suffix not in TRAJECTORY_FORMATS:
        raise ParameterError(
            f"trajectory {name!r}: unknown suffix {file.suffix!r}; use one of "
            + ", ".join(TRAJECTORY_FORMATS)
        )
    try:
        if suffix == ".csv":
            return _read_csv(name, file.read_text(encoding="utf-8"))
        if suffix == ".npy":
            return {"q": _numeric(name, "the array", np.load(file, allow_pickle=False))}
        if suffix == ".npz":
            with np.load(file, allow_pickle=False) as data:
                return _variables(name, {k: data[k] for k in data.files})
        return _variables(name, _loadmat(name, file))
    except (OSError, ValueError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(f"trajectory {name!r}: cannot read it as {suffix} ({exc})") from exc


def _loadmat(name: str, file: Path) -> dict[str, Any]:
    import scipy.io
    from scipy.io.matlab import MatReadError

    try:
        data = scipy.io.loadmat(file)
    except MatReadError as exc:
        raise ParameterError(f"trajectory {name!r}: not a MATLAB .mat file ({exc})") from exc
    except (NotImplementedError, TypeError) as exc:  # MATLAB v7.3 (HDF5) files
        raise ParameterError(
            f"trajectory {name!r}: not a MATLAB v5/v7 .mat file ({exc}); save it with "
            "save(..., '-v7')"
        ) from exc
    return {k: v for k, v in data.items() if not k.startswith("__")}


def _numeric(name: str, what: str, value: Any) -> NDArray[np.float64]:
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ParameterError(
            f"trajectory {name!r}: {what} holds {arr.dtype} values, not real numbers"
        )
    return arr.astype(float)


def _variables(name: str, data: dict[str, Any]) -> dict[str, NDArray[np.float64]]:
    """``q``, or ``t`` and ``x`` (and ``sensing``), or ``sensing`` alone, from an archive."""
    if "q" in data:
        return {"q": _numeric(name, "variable q", data["q"])}
    keys = [k for k in ("t", "x", "sensing") if k in data]
    if not ({"t", "x"} <= set(keys) or keys == ["sensing"]):
        raise ParameterError(
            f"trajectory {name!r}: holds {', '.join(sorted(data)) or 'no variables'}; "
            "expected q (network) or t, x and sensing (letter)"
        )
    return {k: _numeric(name, f"variable {k}", data[k]).ravel() for k in keys}


def _read_csv(name: str, text: str) -> dict[str, NDArray[np.float64]]:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    if not rows:
        raise ParameterError(f"trajectory {name!r}: empty; expected a header row and data rows")
    header = [h.strip().lower() for h in rows[0]]
    if len(set(header)) != len(header) or set(header) not in _CSV_COLUMNS:
        raise ParameterError(
            f"trajectory {name!r}: header {','.join(rows[0])!r}; expected x,y (network), "
            "t,x or t,x,sensing (letter), or sensing"
        )
    cols: dict[str, list[float]] = {h: [] for h in header}
    ended: dict[str, int] = {}
    for number, row in enumerate(rows[1:], start=2):
        if len(row) > len(header):
            raise ParameterError(
                f"trajectory {name!r}: data row {number} has {len(row)} cells; the header "
                f"has {len(header)}"
            )
        for h, cell in zip(header, row + [""] * (len(header) - len(row))):
            _cell(name, number, h, cell.strip(), cols[h], ended)
    out = {h: np.asarray(v, dtype=float) for h, v in cols.items()}
    if "y" in out:
        q = np.column_stack([out["x"], out["y"]] + ([out["z"]] if "z" in out else []))
        return {"q": q}
    if "t" in out and out["t"].size != out["x"].size:
        raise ParameterError(
            f"trajectory {name!r}: {out['t'].size} values of t and {out['x'].size} of x; "
            "need one x per t"
        )
    return out


def _cell(
    name: str, number: int, column: str, cell: str, values: list[float], ended: dict[str, int]
) -> None:
    """One CSV cell: a number, or empty to end its column (nothing may follow)."""
    if not cell:
        ended.setdefault(column, number)
        return
    if column in ended:
        raise ParameterError(
            f"trajectory {name!r}: column {column} has an empty cell in row {ended[column]} "
            f"and a value in row {number}; a column may only end early, not have holes"
        )
    try:
        values.append(float(cell))
    except ValueError:
        raise ParameterError(
            f"trajectory {name!r}: row {number}, column {column}: {cell!r} is not a number"
        ) from None


def mat_variables(solution: Any) -> dict[str, Any]:
    """The ``.mat`` variables of a solution (a duck type: network or letter).

    Network (:class:`~ipsac.network.NetworkSolution`): ``q`` (N x 2) [m], ``user`` and
    ``target`` (N x 1, the served user and sensed target per slot counted from 1, 0 for
    none), ``W`` (N x M complex precoders [sqrt(W)]), ``rate`` (N x 1 per slot
    [bit/s/Hz]), ``average_rate``, ``slot`` (dt [s]).

    Letter (:class:`~ipsac.Solution`): ``t`` and ``x`` (K x 1 breakpoints [s], [m]),
    ``sensing`` (L x 1 sensing starts [s]), ``sensing_x`` (L x 1 positions [m]), ``W``
    (L x M complex sensing precoders), ``sensing_rate`` (L x 1 [bit/s/Hz]), ``rate``
    (the average rate [bit/s/Hz], as ``average_rate``).
    """
    head = {"scheme": str(solution.scheme), "average_rate": float(solution.average_rate)}
    if hasattr(solution, "q"):
        return dict(
            head,
            q=np.asarray(solution.q, dtype=float),
            user=(np.asarray(solution.user) + 1).astype(float),
            target=(np.asarray(solution.target) + 1).astype(float),
            W=np.asarray(solution.precoder, dtype=complex),
            rate=np.asarray(solution.rate, dtype=float),
            slot=float(solution.scenario.slot),
        )
    sens = solution.sensing
    m = solution.params.antennas
    return dict(
        head,
        t=np.asarray(solution.times, dtype=float),
        x=np.asarray(solution.positions, dtype=float),
        sensing=np.array([s.start for s in sens], dtype=float),
        sensing_x=np.array([s.position for s in sens], dtype=float),
        W=np.array([s.precoder for s in sens], dtype=complex).reshape(len(sens), m),
        sensing_rate=np.array([s.rate for s in sens], dtype=float),
        rate=float(solution.average_rate),
    )


def save_mat(solution: Any, path: str | PathLike[str], what: str = "--mat") -> Path:
    """Write :func:`mat_variables` of ``solution`` to the MATLAB file ``path`` (v5,
    vectors as columns), atomically; the path written.

    Raises
    ------
    ParameterError
        ``path`` does not end in ``.mat``, or cannot be written (named as ``what``).
    """
    import scipy.io

    target = check_output_file(what, path, (".mat",))
    buf = io.BytesIO()
    scipy.io.savemat(buf, mat_variables(solution), oned_as="column")
    try:
        return atomic_write_bytes(target, buf.getvalue(), what)
    except OSError as exc:
        raise ParameterError(f"{what}: cannot write {str(path)!r}: {exc.strerror or exc}") from exc
