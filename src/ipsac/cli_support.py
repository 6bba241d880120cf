"""Helpers of the ``ipsac`` command line (:mod:`ipsac.cli`): argument parsing, checks, output.

Holds the parsing of ``--set``/``--vary``/``--scheme``/``--frames`` values, the checks
of options and of output/cache directories that run before any solve, and the plain
or rich tables the commands print. The commands themselves are in
:mod:`ipsac.cli_commands`; :mod:`ipsac.cli` builds the parser and runs ``main``.
Imports run one way: ``cli`` -> ``cli_commands`` -> ``cli_support``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from .errors import ParameterError
from .params import SystemParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


_PROG = "ipsac"

#: Scheme options that take a boolean / a number (checked here, before any solve).
_BOOL_OPTIONS = {"refine", "free_endpoints"}
_NUMBER_OPTIONS = {"time_step"}


# --------------------------------------------------------------------- parsing
def parse_value(text: str) -> Any:
    """A TOML-ish literal: ``none`` -> None, ``true``/``false``, int, float, else str.

    >>> parse_value("6e-5"), parse_value("10"), parse_value("none"), parse_value("vertical")
    (6e-05, 10, None, 'vertical')
    """
    s = text.strip()
    low = s.lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        value = tomllib.loads(f"v = {s}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    else:
        if isinstance(value, (bool, int, float, str)):
            return value
    try:
        return float(s)
    except ValueError:
        return s


def parse_assignment(text: str, what: str = "--set") -> tuple[str, Any]:
    """``"FIELD=VALUE"`` -> ``(FIELD, parse_value(VALUE))``.

    Raises
    ------
    ParameterError
        If there is no ``=`` or the name is empty.
    """
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep or not name or not value.strip():
        raise ParameterError(f"{what}: expected NAME=VALUE, got {text!r}")
    return name, parse_value(value)


def parse_vary(text: str) -> tuple[str | tuple[str, ...], list[Any]]:
    """A ``--vary`` spec -> ``(key, values)`` for :func:`ipsac.sweep.sweep`.

    ``FIELD=V1,V2,...`` varies one field. ``F1,F2,...=A1:A2:...,B1:B2:...`` zips
    fields: each comma-separated value holds one colon-separated entry per field.

    >>> parse_vary("frame_length=2.5,5")
    ('frame_length', [2.5, 5])
    >>> parse_vary("target_distance,start,end=50:50:50,100:none:none")
    (('target_distance', 'start', 'end'), [(50, 50, 50), (100, None, None)])
    """
    names_text, sep, values_text = text.partition("=")
    names = [n.strip() for n in names_text.split(",")]
    items = [v.strip() for v in values_text.split(",")]
    if not sep or not all(names) or not all(items):
        raise ParameterError(f"--vary: expected FIELD=V1,V2,... or F1,F2=A1:A2,B1:B2, got {text!r}")
    if len(names) == 1:
        return names[0], [parse_value(v) for v in items]
    values = []
    for item in items:
        parts = item.split(":")
        if len(parts) != len(names):
            raise ParameterError(f"--vary {names_text}: value {item!r} has {len(parts)} "
                                 f"colon-separated entr{'y' if len(parts) == 1 else 'ies'}, "
                                 f"expected {len(names)} (one per field)")
        values.append(tuple(parse_value(p) for p in parts))
    return tuple(names), values


def _scheme_list(text: str) -> list[str]:
    from .dispatch import SCHEMES

    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise ParameterError(f"--scheme: no scheme given; choose from {', '.join(SCHEMES)}")
    bad = [s for s in names if s not in SCHEMES]
    if bad:
        raise ParameterError(f"--scheme: unknown scheme {bad[0]!r}; must be one of {', '.join(SCHEMES)}")
    return names


def _scenario(args: argparse.Namespace) -> SystemParams:
    params = SystemParams.from_toml(args.config) if args.config else SystemParams()
    changes: dict[str, Any] = {}
    for item in args.set or ():
        name, value = parse_assignment(item)
        changes[name] = value
    return params.replace(**changes) if changes else params


def _jsonable(obj: Any) -> Any:
    """Strict JSON: NaN and infinities become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj



def _save_plot(draw: Callable[[], Any], path: str) -> None:
    """Run ``draw()`` (a plot function that writes ``path`` and returns its figure) and
    close the figure; unwritable paths and unknown formats become ``--plot`` errors."""
    import matplotlib.pyplot as plt

    try:
        fig = draw()
    except OSError as exc:
        raise ParameterError(f"--plot: cannot write {path!r}: {exc.strerror or exc}") from exc
    except ValueError as exc:  # e.g. an unknown image format
        raise ParameterError(f"--plot: {exc}") from exc
    plt.close(fig)


def _print_json_solution(data: dict[str, Any], report: Any,
                         jsonable: Callable[[Any], Any] = _jsonable) -> int:
    """Print a solution's dict with its ``validation`` as one strict JSON object; the
    exit code is 0 if the validation passed, else 1."""
    data["validation"] = report.to_dict()
    print(json.dumps(jsonable(data), allow_nan=False))
    return 0 if report.ok else 1


# ---------------------------------------------------------------------- output
def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _print_table(headers: Sequence[str], rows: Sequence[Sequence[str]], title: str | None = None,
                 out: TextIO | None = None) -> None:
    """A table: rich on a terminal, aligned plain text otherwise (right-aligned cells)."""
    out = sys.stdout if out is None else out
    if _is_terminal(out):
        from rich.console import Console
        from rich.table import Table

        table = Table(title=title, title_justify="left", header_style="bold")
        for h in headers:
            table.add_column(h, justify="right")
        for r in rows:
            table.add_row(*r)
        Console(file=out).print(table)
        return
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    if title:
        print(title, file=out)
    print("  ".join(h.rjust(w) for h, w in zip(headers, widths)), file=out)
    print("  ".join("-" * w for w in widths), file=out)
    for r in rows:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)), file=out)


def _print_pairs(pairs: Sequence[tuple[str, str]], out: TextIO | None = None) -> None:
    out = sys.stdout if out is None else out
    width = max(len(k) for k, _ in pairs)
    for k, v in pairs:
        print(f"  {k.ljust(width)}  {v}", file=out)


def _fmt(value: float, spec: str = ".6g", none: str = "-") -> str:
    return none if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def _parse_frames(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    parts = text.replace(":", ",").split(",")
    try:
        first, last = (int(s) for s in parts)
    except ValueError:
        raise ParameterError(f"--frames: expected FIRST,LAST (1-based frame numbers), got {text!r}") from None
    if not 1 <= first <= last:
        raise ParameterError(f"--frames: got {text!r}; need 1 <= FIRST <= LAST")
    return first, last


def _check_cache_option(cache: Path, create: bool = True) -> None:
    """``--cache`` (or its default) is a directory this process can write in."""
    if cache.exists() and not cache.is_dir():
        raise ParameterError(f"--cache: {str(cache)!r} exists and is not a directory")
    if not create:
        if cache.is_dir():
            _probe_directory("--cache", cache)
        return
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--cache: cannot create {str(cache)!r}: {exc.strerror or exc}") from None
    _probe_directory("--cache", cache)


def _require_writable_parent(what: str, path: Path) -> None:
    """The directory that will hold ``path`` exists and takes a new file (checked by
    creating one: permission bits say nothing to root or on read-only mounts)."""
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ParameterError(f"{what}: directory {str(parent)!r} does not exist")
    _probe_directory(what, parent)


def _probe_directory(what: str, directory: Path) -> None:
    import os
    import secrets

    probe = directory / f".ipsac-probe.{os.getpid()}.{secrets.token_hex(4)}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ParameterError(f"{what}: cannot write in {str(directory)!r}: {exc.strerror or exc}") from None


def _check_option_values(where: str, options: dict[str, Any]) -> None:
    """Booleans must be true/false and numbers numbers: ``--option free_endpoints=maybe``
    is an error here, not a truthy string for the solver."""
    for key, value in options.items():
        if key in _BOOL_OPTIONS and not isinstance(value, bool):
            raise ParameterError(f"{where} {key}: got {value!r}; must be true or false")
        if key in _NUMBER_OPTIONS and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise ParameterError(f"{where} {key}: got {value!r}; must be a number")


def _check_option_names(scheme: str, options: dict[str, Any]) -> None:
    """Reject option names the scheme does not take (before any solve starts)."""
    if not options:
        return
    from .dispatch import SCHEME_OPTIONS

    known = SCHEME_OPTIONS[scheme]
    if not known:
        raise ParameterError(f"--option: scheme {scheme!r} takes no options; got {', '.join(options)}")
    bad = [n for n in options if n not in known]
    if bad:
        raise ParameterError(f"--option: scheme {scheme!r} has no option {bad[0]!r}; "
                             f"its options are {', '.join(known)}")


def _sweep_options(items: Sequence[str], schemes: Sequence[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        name, value = parse_assignment(item, "--option")
        scheme, dot, key = name.partition(".")
        if not dot or not key:
            raise ParameterError(f"--option: expected SCHEME.KEY=VALUE in a sweep, got {item!r}")
        if scheme not in schemes:
            raise ParameterError(f"--option {name}: scheme {scheme!r} is not swept "
                                 f"(schemes: {', '.join(schemes)})")
        out.setdefault(scheme, {})[key] = value
    for scheme, opts in out.items():
        _check_option_names(scheme, opts)
        _check_option_values("--option", opts)
    return out


def _progress(args: argparse.Namespace) -> bool | None:
    return False if args.quiet else None  # None: only if stderr is a terminal
