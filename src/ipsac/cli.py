"""Command line interface: ``ipsac summary | solve | sweep | figures``.

A thin layer over the public API (:class:`~ipsac.SystemParams`,
:func:`ipsac.schemes.solve`, :func:`ipsac.validate`, :func:`ipsac.sweep.sweep`,
:func:`ipsac.figures.make_figures`). Scenarios come from the paper's defaults, a
TOML file (``--config``) and ``--set FIELD=VALUE`` overrides, applied in that order.

Exit codes
----------
0  success.
1  the computation ran but a solution failed validation or a solver failed; or an
   unexpected internal error (one line on stderr; ``--debug`` shows the traceback).
2  bad input: unknown field, scheme or option, bad value, infeasible scenario,
   unreadable config, bad syntax. One line ``ipsac: error: ...`` on stderr.
130  interrupted (Ctrl-C).
143  terminated (SIGTERM); worker processes are stopped first.

Matplotlib is imported only by the commands that draw (``solve --plot``, ``figures``).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

from .errors import IpsacError, ParameterError
from .params import SystemParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["main", "parse_value", "parse_assignment", "parse_vary", "build_parser"]

_PROG = "ipsac"

#: Units and symbols of the parameter fields, for the summary.
_FIELD_INFO: dict[str, tuple[str, str]] = {
    "antennas": ("M", ""),
    "altitude": ("H", "m"),
    "target_distance": ("D", "m"),
    "max_power": ("P_max", "W"),
    "beta0_db": ("beta0", "dB"),
    "noise_db": ("sigma^2", "dB"),
    "gain_threshold": ("Gamma", ""),
    "duration": ("T", "s"),
    "frame_length": ("T_f", "s"),
    "sensing_time": ("tau0", "s"),
    "max_speed": ("V_max", "m/s"),
    "start": ("x_I", "m"),
    "end": ("x_F", "m"),
    "array": ("", ""),
}


#: Units of the diagnostics in ``Solution.info`` that ``solve`` prints.
_INFO_UNITS: dict[str, str] = {
    "x_r": "m", "turn": "m", "frame_throughput": "bit/Hz", "lattice_rate": "bit/s/Hz",
    "time_step": "s", "dx": "m",
}

#: Image formats that ``solve --plot`` writes (by file suffix).
PLOT_FORMATS = (".png", ".pdf", ".svg")

#: Frames drawn by ``solve --plot`` when ``--frames`` is not given and there are more.
DEFAULT_PLOT_FRAMES = 3

#: Scheme options that take a boolean / a number (checked here, before any solve).
_BOOL_OPTIONS = {"refine", "free_endpoints"}
_NUMBER_OPTIONS = {"time_step"}


class _Terminated(BaseException):
    """Raised in the main thread by SIGTERM, so that sweeps stop their workers."""


class _UsageError(Exception):
    """Raised by the argument parser instead of printing usage and exiting."""

    def __init__(self, message: str, prog: str) -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors become one line (``main`` prints it, exit 2)."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(message, self.prog)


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
    from .schemes import SCHEMES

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


# -------------------------------------------------------------------- commands
def _cmd_summary(args: argparse.Namespace) -> int:
    import numpy as np

    from . import model
    from .schemes import require_sensing_region, sensing_location

    p = _scenario(args)
    require_sensing_region(p)
    print("ipsac scenario summary (Meng et al. 2022, Section II; defaults of Section IV)")
    print("parameters:")
    pairs = []
    for name in SystemParams.field_names():
        sym, unit = _FIELD_INFO.get(name, ("", ""))
        value = getattr(p, name)
        if name in ("start", "end"):
            resolved = p.x_start if name == "start" else p.x_end
            text = f"{resolved:g} {unit}" + (" (None: follows D)" if value is None else "")
        else:
            text = f"{value:g} {unit}" if isinstance(value, float) else f"{value} {unit}"
        pairs.append((f"{name}" + (f" ({sym})" if sym else ""), text.rstrip()))
    _print_pairs(pairs)

    lo, hi = p.sensing_interval
    r = p.sensing_radius
    loc = sensing_location(p)
    f0 = float(model.communication_rate(p, 0.0))
    print("derived:")
    _print_pairs([
        ("frames L = T / T_f", f"{p.frames}"),
        ("gamma0 = beta0 / sigma^2", f"{p.gamma0:.6g} ({10 * math.log10(p.gamma0):.4g} dB)"),
        ("largest feasible Gamma", f"M P_max / H^2 = {p.max_gain_threshold:.6g}"),
        ("sensing-feasible interval", f"[D - r, D + r] = [{lo:.6g}, {hi:.6g}] m (r = {r:.6g} m)"
         if math.isfinite(r) else "every position (Gamma = 0)"),
        ("MRT rate over the user f(0)", f"{f0:.6g} bit/s/Hz"),
        ("upper bound x_r*", f"{loc['x_r']:.6g} m (turn point x' = {loc['turn']:.6g} m, "
         f"rate C(x_r*)/T_f = {loc['frame_throughput'] / p.frame_length:.6g} bit/s/Hz)"),
    ])

    top = hi if math.isfinite(hi) else max(p.target_distance, p.x_start, p.x_end) + p.altitude
    bottom = min(0.0, lo) if math.isfinite(lo) else 0.0
    special = {p.target_distance: "D (target)", loc["x_r"]: "x_r*", 0.0: "user"}
    if math.isfinite(r):
        special.setdefault(lo, "D - r")
        special.setdefault(hi, "D + r")
    grid = np.round(np.linspace(bottom, top, 12), 9)
    # The special points exactly: rounded, D - r and D + r fall outside the interval.
    exact = np.array(list(special), dtype=float)
    grid = grid[np.min(np.abs(grid[:, None] - exact[None, :]), axis=1) > 1e-9 * max(1.0, top)]
    xs = np.unique(np.concatenate([grid, exact]))
    feasible = model.sensing_feasible(p, xs)
    rho = model.correlation(p, xs)
    with np.errstate(invalid="ignore"):
        snr = model.sensing_snr(p, xs)
        rs = model.sensing_rate(p, xs)
    f = model.communication_rate(p, xs)
    notes = {float(k): v for k, v in special.items()}
    rows = []
    for i, x in enumerate(xs):
        ok = bool(feasible[i])
        rows.append([f"{x:.2f}", "yes" if ok else "no", f"{rho[i]:.4f}",
                     f"{10 * math.log10(snr[i]):.2f}" if ok and snr[i] > 0 else "-",
                     f"{rs[i]:.4f}" if ok else "-", f"{f[i]:.4f}", notes.get(float(x), "")])
    print()
    _print_table(["x [m]", "feasible", "rho", "SNR* [dB]", "R_s [bit/s/Hz]", "f(x) [bit/s/Hz]", "note"],
                 rows, title="along the axis (R_s: rate while sensing, Proposition 1; f: MRT rate)")
    return 0


def _validation(sol: Any) -> Any:
    from .validate import validate

    return validate(sol)


def _sensing_summary(sol: Any) -> str:
    xs = sol.sensing_positions
    if xs.size == 0:
        return "none"
    first = ", ".join(f"{x:.6g}" for x in xs[:4])
    more = ", ..." if xs.size > 4 else ""
    return (f"{xs.size} intervals; x_l in [{xs.min():.6g}, {xs.max():.6g}] m; "
            f"first: {first}{more} m")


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


def _plot_target(args: argparse.Namespace, p: SystemParams) -> tuple[int, int] | None:
    """Check ``--plot`` and ``--frames`` before solving; the frame window to draw."""
    frames = _parse_frames(args.frames)
    if not args.plot:
        if frames is not None:
            raise ParameterError("--frames: only zooms a plot; give --plot FILE too")
        return None
    suffix = Path(args.plot).suffix.lower()
    if suffix not in PLOT_FORMATS:
        raise ParameterError(f"--plot: {args.plot!r} is not one of the supported formats "
                             f"{', '.join(PLOT_FORMATS)} (chosen by the file suffix)")
    _require_writable_parent("--plot", Path(args.plot))
    if frames is not None and frames[1] > p.frames:
        raise ParameterError(f"--frames: got {args.frames!r}; the scenario has {p.frames} frame(s), "
                             f"so need 1 <= FIRST <= LAST <= {p.frames}")
    if frames is None and p.frames > DEFAULT_PLOT_FRAMES:
        frames = (1, DEFAULT_PLOT_FRAMES)
    return frames


def _cmd_solve(args: argparse.Namespace) -> int:
    from .schemes import solve

    p = _scenario(args)
    scheme = _scheme_list(args.scheme)
    if len(scheme) != 1:
        raise ParameterError(f"--scheme: solve takes one scheme, got {args.scheme!r}")
    options = dict(parse_assignment(o, "--option") for o in args.option or ())
    frames = _plot_target(args, p)
    _check_option_names(scheme[0], options)
    _check_option_values("--option", options)
    sol = solve(p, scheme[0], **options)
    report = _validation(sol)
    if args.plot:
        from .plotting import plot_solution

        import matplotlib.pyplot as plt
        try:
            fig = plot_solution(sol, args.plot, frames=frames)
        except OSError as exc:
            raise ParameterError(f"--plot: cannot write {args.plot!r}: {exc.strerror or exc}") from exc
        except ValueError as exc:  # e.g. an unknown image format
            raise ParameterError(f"--plot: {exc}") from exc
        plt.close(fig)
    if args.json:
        data = sol.to_dict()
        data["validation"] = report.to_dict()
        print(json.dumps(_jsonable(data), allow_nan=False))
        return 0 if report.ok else 1
    info = {k: v for k, v in sol.info.items() if isinstance(v, (int, float, bool, str)) and k != "seconds"}
    pairs = [
        ("scheme", sol.scheme),
        ("average rate", f"{sol.average_rate:.8g} bit/s/Hz (throughput {sol.throughput:.6g} bit/Hz "
                         f"over T = {p.duration:g} s)"),
        ("sensing", _sensing_summary(sol)),
        ("solve time", f"{sol.info.get('seconds', float('nan')):.3g} s"),
    ]
    if info:
        pairs.append(("info", ", ".join(_info_item(k, v) for k, v in info.items())))
    failed = [c for c in report.checks if not c.ok]
    verdict = (f"ok ({len(report.checks)} checks passed; recomputed rate "
               f"{report.recomputed_rate:.10g} bit/s/Hz)" if report.ok
               else f"FAILED ({len(failed)} of {len(report.checks)} checks)")
    pairs.append(("validation", verdict))
    if args.plot:
        window = "" if frames is None else (
            f" (frames {frames[0]}-{frames[1]} of {p.frames}"
            + ("; --frames FIRST,LAST for others)" if args.frames is None else ")"))
        pairs.append(("plot", f"{args.plot}{window}"))
    _print_pairs(pairs)
    for c in failed:
        print(f"    FAIL {c.name}: {c.detail}")
    return 0 if report.ok else 1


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


def _info_item(key: str, value: Any) -> str:
    unit = _INFO_UNITS.get(key, "")
    text = f"{value:.6g}" if isinstance(value, float) else f"{value}"
    return f"{key}={text}" + (f" {unit}" if unit else "")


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
    from .schemes import SCHEME_OPTIONS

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


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .schemes import SCHEMES
    from .sweep import sweep

    p = _scenario(args)
    schemes = _scheme_list(args.scheme) if args.scheme else list(SCHEMES)
    vary: dict[Any, list[Any]] = {}
    for spec in args.vary or ():
        key, values = parse_vary(spec)
        if key in vary:
            raise ParameterError(f"--vary: {key if isinstance(key, str) else ','.join(key)} given twice")
        vary[key] = values
    options = _sweep_options(args.option or (), schemes)
    out = Path(args.out)
    _require_writable_parent("--out", out)
    if out.is_dir():
        raise ParameterError(f"--out: {str(out)!r} is a directory; give a file name such as sweep.csv")
    cache = None if args.no_cache else Path(args.cache or out.with_suffix(".cache"))
    if cache is not None:
        _check_cache_option(cache)
    result = sweep(p, vary, schemes, options=options or None, workers=args.workers,
                   dask=args.dask, cache_dir=cache, progress=_progress(args))
    try:
        result.to_csv(out)
    except OSError as exc:
        raise ParameterError(f"--out: cannot write {str(out)!r}: {exc.strerror or exc}") from exc
    status = [str(s) for s in result.column("status")]
    valid = [row["valid"] for row in result.rows]
    infeasible = sum(s.startswith("infeasible") for s in status)
    failed = sum(s.startswith("failed") for s in status)
    invalid = sum(s == "ok" and v is False for s, v in zip(status, valid))
    if not args.quiet:
        _print_sweep_table(result, vary, schemes)
        print(f"wrote {len(result)} rows ({len(result) // len(schemes)} point(s) x {len(schemes)} "
              f"scheme(s)) to {out}; {infeasible} infeasible, {failed} failed, {invalid} invalid")
        if cache is not None:
            print(f"{result.cached} of {result.tasks} tasks from cache {str(cache)!r}")
    for s, v, row in zip(status, valid, result.rows):
        if s.startswith("failed") or (s == "ok" and v is False):
            print(f"{_PROG}: warning: scheme {row['scheme']!r}: "
                  f"{s if s != 'ok' else 'solution failed validation'}", file=sys.stderr)
    return 1 if failed or invalid else 0


def _print_sweep_table(result: Any, vary: dict[Any, list[Any]], schemes: Sequence[str]) -> None:
    """Rates pivoted: one row per point (the varied fields), one column per scheme."""
    fields: list[str] = []
    for key in vary:
        fields += [key] if isinstance(key, str) else list(key)
    points: dict[tuple[Any, ...], dict[str, str]] = {}
    for row in result.rows:
        point = tuple(row[f] for f in fields)
        rate = row["average_rate"]
        cell = (f"{rate:.6f}" if row["status"] == "ok" else row["status"].split(":")[0])
        if row["status"] == "ok" and row["valid"] is False:
            cell += " (invalid)"
        points.setdefault(point, {})[row["scheme"]] = cell
    if len(points) > 60:
        return
    rows = [[f"{v:g}" if isinstance(v, float) else str(v) for v in point]
            + [cells.get(s, "") for s in schemes] for point, cells in points.items()]
    _print_table(fields + list(schemes), rows, title="average rate [bit/s/Hz]")


def _cmd_figures(args: argparse.Namespace) -> int:
    from .figures import make_figures

    p = _scenario(args)
    schemes = _scheme_list(args.scheme) if args.scheme else None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out: {str(out)!r} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--out: cannot create {str(out)!r}: {exc.strerror or exc}") from None
    _probe_directory("--out", out)
    cache = None if args.no_cache else Path(args.cache or Path(args.out) / ".cache")
    if cache is not None:  # created by the first sweep that needs it
        _check_cache_option(cache, create=False)
    paths = make_figures(args.out, only=args.only, quick=args.quick, workers=args.workers,
                         dask=args.dask, progress=_progress(args), cache_dir=cache,
                         params=p, schemes=schemes)
    if not args.quiet:
        for path in paths:
            print(path)
    return 0


# ---------------------------------------------------------------------- parser
_EPILOG = """\
exit codes: 0 ok; 1 a solution failed validation, a solver failed or an internal
error; 2 bad input (one line on stderr); 130 interrupted; 143 terminated (SIGTERM).

examples:
  ipsac summary --set gain_threshold=1e-4
  ipsac solve --scheme proposed --json
  ipsac solve --scheme optimal --option time_step=0.05 --plot proposed.png
  ipsac sweep --vary frame_length=1,2.5,5 --vary gain_threshold=4e-5,6e-5 \\
              --scheme proposed,upper-bound --set duration=50 --out sweep.csv
  ipsac sweep --vary target_distance,start,end=100:100:100,200:200:200 --out d.csv
  ipsac figures --out figures --only 2a,trajectory
"""


def _add_scenario(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scenario")
    g.add_argument("--config", metavar="FILE.toml",
                   help="TOML file with parameter fields (top level or a [params] table)")
    g.add_argument("--set", action="append", metavar="FIELD=VALUE",
                   help="override a parameter (repeatable); VALUE is a TOML-ish literal: "
                        "int, float, true/false, none (start=none follows D), or a string")


def _add_run(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("execution")
    g.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: all CPUs; 1 = serial; at most 4 x the "
                        "CPUs, at least 32)")
    g.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask scheduler, e.g. tcp://host:8786 (needs pip install "
                        "'ipsac[dask]'; ipsac must be installed where the scheduler and workers run)")
    g.add_argument("--cache", metavar="DIR",
                   help="keep finished tasks in DIR so that a rerun resumes (default: "
                        "FILE.cache beside a sweep's --out, DIR/.cache inside the figures' --out)")
    g.add_argument("--no-cache", action="store_true", help="keep no task cache")
    g.add_argument("--quiet", action="store_true", help="no progress bar and no summary")


def build_parser() -> argparse.ArgumentParser:
    """The ``ipsac`` argument parser (subcommands summary, solve, sweep, figures)."""
    from . import __version__
    from .schemes import SCHEMES

    schemes = ", ".join(SCHEMES)
    parser = _Parser(prog=_PROG, formatter_class=argparse.RawDescriptionHelpFormatter,
                     description="UAV trajectory and beamforming for integrated periodic sensing "
                                 "and communication (Meng et al., IEEE WCL 2022).",
                     epilog=_EPILOG)
    parser.add_argument("--version", action="version", version=f"{_PROG} {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of unexpected errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("summary", help="one-screen summary of a scenario",
                       description="Parameters, sensing-feasible interval, the upper bound's sensing "
                                   "location x_r* and a table along the x-axis of feasibility, "
                                   "correlation rho, optimal sensing SNR and rate R_s, and MRT rate f(x).")
    _add_scenario(p)
    p.set_defaults(func=_cmd_summary)

    p = sub.add_parser("solve", help="solve a scenario with one scheme and validate it",
                       description=f"Solve (P1) with one scheme ({schemes}) and check the "
                                   "solution with ipsac.validate. Exit 1 if validation fails.")
    p.add_argument("--scheme", default="proposed", metavar="NAME",
                   help=f"one of {schemes} (default: proposed)")
    _add_scenario(p)
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="scheme option (repeatable), e.g. time_step=0.05 for optimal")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: the solution (Solution.to_dict) plus 'validation'; "
                        "NaN and infinities are written as null")
    p.add_argument("--plot", metavar="FILE.png", help="write the x(t) and R(t) figure; the suffix picks the format: "
                        + ", ".join(PLOT_FORMATS))
    p.add_argument("--frames", metavar="FIRST,LAST", help="zoom the plot into these frames (1-based; default: the first "
                        f"{DEFAULT_PLOT_FRAMES} when there are more)")
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("sweep", help="solve a parameter grid with several schemes, write a CSV",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Sweep a grid of scenarios (ipsac.sweep): the Cartesian product "
                                   "of the --vary axes, every point solved by every scheme.",
                       epilog="--vary syntax:\n"
                              "  FIELD=V1,V2,...           one field, comma-separated values\n"
                              "  F1,F2,...=A1:A2,B1:B2     zipped fields: each value gives one\n"
                              "                            colon-separated entry per field, e.g.\n"
                              "  target_distance,start,end=50:50:50,100:100:100\n"
                              "values are TOML-ish literals (none, true, 5, 6e-5, vertical).\n"
                              "exit 1 if a solver failed or a solution failed validation;\n"
                              "infeasible points are rows with status 'infeasible: ...'.")
    p.add_argument("--vary", action="append", metavar="SPEC", help="a sweep axis (repeatable)")
    p.add_argument("--scheme", metavar="S1,S2", help=f"comma-separated schemes (default: all: {schemes})")
    _add_scenario(p)
    p.add_argument("--option", action="append", metavar="SCHEME.KEY=VALUE",
                   help="scheme option (repeatable), e.g. optimal.time_step=0.05")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")
    _add_run(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("figures", help="regenerate the paper's Section IV figures",
                       description="Sweep, CSV, PNG and PDF for Figs. 2a, 2b, 2c, 3 and the "
                                   "trajectory figure (ipsac.figures.make_figures).")
    p.add_argument("--out", default="figures", metavar="DIR", help="output directory (default: figures)")
    p.add_argument("--only", metavar="LIST", help="comma-separated subset of 2a,2b,2c,3,trajectory")
    p.add_argument("--quick", action="store_true", help="coarse grids and T = 40 s (seconds, not minutes)")
    p.add_argument("--scheme", metavar="S1,S2", help=f"schemes to draw (default: all: {schemes})")
    _add_scenario(p)
    _add_run(p)
    p.set_defaults(func=_cmd_figures)
    from .network.cli import add_network_parser  # `ipsac network solve|summary`

    add_network_parser(sub)
    return parser


# ------------------------------------------------------------------------ main
def _error(message: str) -> None:
    text = " ".join(str(message).split())  # exactly one line
    print(f"{_PROG}: error: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ipsac`` command line; return the exit code (see the module docstring)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        hint = f" (see '{exc.prog} --help')"
        _error(f"{exc}{hint}")
        return 2
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if getattr(args, "func", None) is None:
        _error("missing command: choose one of summary, solve, sweep, figures (see 'ipsac --help')")
        return 2
    previous = _install_sigterm()
    try:
        return int(args.func(args))
    except IpsacError as exc:
        _error(exc)
        return 2
    except KeyboardInterrupt:
        print(f"{_PROG}: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print(f"{_PROG}: terminated", file=sys.stderr)
        return 143
    except UnicodeDecodeError as exc:  # a file given on the command line that is not text
        _error(f"cannot read a file as UTF-8 text: {exc.reason} at byte {exc.start}")
        return 2
    except Exception as exc:  # noqa: BLE001 - the CLI reports, --debug re-raises
        if args.debug:
            raise
        _error(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)")
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _install_sigterm() -> Any:
    """Make SIGTERM unwind like Ctrl-C (sweeps then stop their worker processes);
    returns the previous handler, or None off the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum: int, frame: Any) -> None:
        raise _Terminated()

    return signal.signal(signal.SIGTERM, handler)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
