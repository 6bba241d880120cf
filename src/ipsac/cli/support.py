"""Helpers of the ``ipsac`` command line (:mod:`ipsac.cli.main`): argument parsing, checks, output.

Holds the parsing of ``--set``/``--vary``/``--scheme``/``--frames`` values, the checks
of options and of output/cache directories that run before any solve, and the plain
or rich tables the commands print. The commands themselves are in
:mod:`ipsac.cli.letter`; :mod:`ipsac.cli.main` builds the parser and runs ``main``.
Imports run one way: :mod:`~ipsac.cli.main` -> the command modules -> this one.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from ipsac.core.errors import ParameterError
from ipsac.core.files import (
    FIGURE_FORMATS,
    check_dir_entries,
    check_input_file,
    check_output_dir,
    check_output_file,
    save_figure,
)
from ipsac.letter.dispatch import SCHEME_OPTIONS, SCHEMES
from ipsac.letter.params import SystemParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


_PROG = "ipsac"

#: Scheme options that take a boolean / a number (checked here, before any solve).
_BOOL_OPTIONS = {"refine", "free_endpoints"}
_NUMBER_OPTIONS = {"time_step"}


# --------------------------------------------------------------------- parsing
def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """``--config`` and ``--set`` of a letter command (group "scenario")."""
    g = p.add_argument_group("scenario")
    g.add_argument(
        "--config",
        metavar="FILE.toml",
        help="TOML file with parameter fields (top level or a [params] table)",
    )
    g.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="override a parameter (repeatable); VALUE is a TOML-ish literal: "
        "int, float, true/false, none (start=none follows D), or a string",
    )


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
    """A ``--vary`` spec -> ``(key, values)`` for :func:`ipsac.engine.run.sweep`.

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
            raise ParameterError(
                f"--vary {names_text}: value {item!r} has {len(parts)} "
                f"colon-separated entr{'y' if len(parts) == 1 else 'ies'}, "
                f"expected {len(names)} (one per field)"
            )
        values.append(tuple(parse_value(p) for p in parts))
    return tuple(names), values


def _scheme_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise ParameterError(f"--scheme: no scheme given; choose from {', '.join(SCHEMES)}")
    bad = [s for s in names if s not in SCHEMES]
    if bad:
        raise ParameterError(
            f"--scheme: unknown scheme {bad[0]!r}; must be one of {', '.join(SCHEMES)}"
        )
    return names


def _scenario(args: argparse.Namespace) -> SystemParams:
    _check_config(args.config)
    params = SystemParams.from_toml(args.config) if args.config is not None else SystemParams()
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


def _save_plot(draw: Callable[[], Any], path: str) -> Path:
    """Draw the figure (``draw()`` returns it, unsaved), write it to ``path`` with
    :func:`ipsac.core.files.save_figure` in the plotting style, close it; the file written.

    ``path`` was checked by :func:`_check_plot` before the solve; it is checked again
    here, and an unwritable path becomes a ``--plot`` error."""
    import matplotlib.pyplot as plt

    from ipsac.plotting.style import style  # matplotlib

    fig = draw()
    try:
        with style():
            return save_figure(fig, path, "--plot")
    except OSError as exc:
        raise ParameterError(f"--plot: cannot write {path!r}: {exc.strerror or exc}") from exc
    finally:
        plt.close(fig)


def _check_mat(path: str | None) -> Path | None:
    """``--mat``, before any solve: a ``.mat`` file that can be written; None if not given."""
    if path is None:
        return None
    return check_output_file("--mat", path, (".mat",))


def _check_plot(path: str | None) -> Path | None:
    """``--plot``, before any solve: a known suffix (the format), a writable directory,
    and nothing but a regular file in its place. None if not given."""
    if path is None:
        return None
    return check_output_file("--plot", path, FIGURE_FORMATS)


def _print_json_solution(
    data: dict[str, Any], report: Any, jsonable: Callable[[Any], Any] = _jsonable
) -> int:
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


def _print_table(
    headers: Sequence[str],
    rows: Sequence[Sequence[str]],
    title: str | None = None,
    out: TextIO | None = None,
) -> None:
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
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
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
    return (
        none
        if value is None or (isinstance(value, float) and math.isnan(value))
        else format(value, spec)
    )


def _parse_frames(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    parts = text.replace(":", ",").split(",")
    try:
        first, last = (int(s) for s in parts)
    except ValueError:
        raise ParameterError(
            f"--frames: expected FIRST,LAST (1-based frame numbers), got {text!r}"
        ) from None
    if not 1 <= first <= last:
        raise ParameterError(f"--frames: got {text!r}; need 1 <= FIRST <= LAST")
    return first, last


def _check_cache_option(cache: Path, create: bool = True) -> None:
    """``--cache`` (or its default) is a directory this process can write in (created
    unless ``create`` is False), not a file, a device or a FIFO."""
    check_output_dir("--cache", cache, create)


def _cache_path(args: argparse.Namespace, default: Path) -> Path | None:
    """``--cache DIR`` (``--cache ""`` is an error), ``default``, or None with ``--no-cache``."""
    if args.cache is not None and not args.cache.strip():
        raise ParameterError("--cache: the path is empty; give a directory, or --no-cache")
    if args.no_cache:
        return None
    return Path(args.cache) if args.cache is not None else default


def _check_config(path: str | None) -> None:
    """``--config ""`` is an error, not "no config"; a FIFO or a device would be read
    forever."""
    if path is None:
        return
    if not path.strip():
        raise ParameterError("--config: the path is empty; give a TOML file or leave --config out")
    check_input_file("--config", path)


def _require_writable_parent(what: str, path: Path) -> None:
    """``path`` can be written as a file: its directory exists and takes a new file,
    and nothing but a regular file sits at ``path`` (:func:`ipsac.core.files.check_output_file`)."""
    check_output_file(what, path)


def _check_out_dir(what: str, path: str, stems: Sequence[str], suffixes: Sequence[str]) -> Path:
    """A figures directory, before any work: created and writable, and none of the
    files ``stem + suffix`` (and ``claims.md``) it will hold is a device, FIFO or directory."""
    out = check_output_dir(what, path)
    check_dir_entries(what, out, ["claims.md", *(s + x for s in stems for x in suffixes)])
    return out


def _check_option_values(where: str, options: dict[str, Any]) -> None:
    """Booleans must be true/false and numbers numbers: ``--option free_endpoints=maybe``
    is an error here, not a truthy string for the solver."""
    for key, value in options.items():
        if key in _BOOL_OPTIONS and not isinstance(value, bool):
            raise ParameterError(f"{where} {key}: got {value!r}; must be true or false")
        if key in _NUMBER_OPTIONS and (
            isinstance(value, bool) or not isinstance(value, (int, float))
        ):
            raise ParameterError(f"{where} {key}: got {value!r}; must be a number")


def _check_option_names(scheme: str, options: dict[str, Any]) -> None:
    """Reject option names the scheme does not take (before any solve starts)."""
    if not options:
        return
    known = SCHEME_OPTIONS[scheme]
    if not known:
        raise ParameterError(
            f"--option: scheme {scheme!r} takes no options; got {', '.join(options)}"
        )
    bad = [n for n in options if n not in known]
    if bad:
        raise ParameterError(
            f"--option: scheme {scheme!r} has no option {bad[0]!r}; "
            f"its options are {', '.join(known)}"
        )


def _sweep_options(items: Sequence[str], schemes: Sequence[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        name, value = parse_assignment(item, "--option")
        scheme, dot, key = name.partition(".")
        if not dot or not key:
            raise ParameterError(f"--option: expected SCHEME.KEY=VALUE in a sweep, got {item!r}")
        if scheme not in schemes:
            raise ParameterError(
                f"--option {name}: scheme {scheme!r} is not swept (schemes: {', '.join(schemes)})"
            )
        out.setdefault(scheme, {})[key] = value
    for scheme, opts in out.items():
        _check_option_names(scheme, opts)
        _check_option_values("--option", opts)
    return out


def _progress(args: argparse.Namespace) -> bool | None:
    return False if args.quiet else None  # None: only if stderr is a terminal
