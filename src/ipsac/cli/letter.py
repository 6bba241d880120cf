"""The commands of the ``ipsac`` command line: ``summary``, ``solve``, ``sweep``, ``figures``.

Each ``_cmd_*`` takes the parsed :class:`argparse.Namespace` and returns the exit code
(see :mod:`ipsac.cli.main`, which builds the parser and maps errors to exit codes). Parsing,
checks and table output are in :mod:`ipsac.cli.support`. Matplotlib is imported only by
the commands that draw.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from ipsac.cli.support import (
    _PROG,
    _cache_path,
    _check_cache_option,
    _check_mat,
    _check_option_names,
    _check_option_values,
    _check_out_dir,
    _check_plot,
    _parse_frames,
    _print_json_solution,
    _print_pairs,
    _print_table,
    _progress,
    _save_plot,
    _scenario,
    _scheme_list,
    _sweep_options,
    parse_assignment,
    parse_vary,
)
from ipsac.core.errors import ParameterError
from ipsac.core.files import FIGURE_FORMATS, check_output_file
from ipsac.core.progress import solve_progress
from ipsac.core.trajectory_io import save_mat
from ipsac.engine.run import sweep
from ipsac.letter import (
    dispatch,  # dispatch.solve looked up per call (tests replace it)
    model,
)
from ipsac.letter.dispatch import SCHEMES
from ipsac.letter.figures.make import make_figures
from ipsac.letter.figures.specs import FIGURES, TRAJECTORY
from ipsac.letter.params import SystemParams
from ipsac.letter.plans import require_sensing_region, sensing_location
from ipsac.letter.validate import validate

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
    "x_r": "m",
    "turn": "m",
    "frame_throughput": "bit/Hz",
    "lattice_rate": "bit/s/Hz",
    "time_step": "s",
    "dx": "m",
}

#: Image formats that ``solve --plot`` writes (by file suffix).
PLOT_FORMATS = FIGURE_FORMATS

#: Frames drawn by ``solve --plot`` when ``--frames`` is not given and there are more.
DEFAULT_PLOT_FRAMES = 3


# -------------------------------------------------------------------- commands
def _cmd_summary(args: argparse.Namespace) -> int:
    p = _scenario(args)
    require_sensing_region(p)
    print("ipsac scenario summary (Meng et al. 2022, Section II; defaults of Section IV)")
    print("parameters:")
    _print_pairs(_parameter_pairs(p))
    derived = _derived_pairs(p)  # computed before printing, as one step
    print("derived:")
    _print_pairs(derived)
    rows = _axis_rows(p)
    print()
    _print_table(
        ["x [m]", "feasible", "rho", "SNR* [dB]", "R_s [bit/s/Hz]", "f(x) [bit/s/Hz]", "note"],
        rows,
        title="along the axis (R_s: rate while sensing, Proposition 1; f: MRT rate)",
    )
    return 0


def _parameter_pairs(p: SystemParams) -> list[tuple[str, str]]:
    """Each parameter field with its symbol and unit."""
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
    return pairs


def _derived_pairs(p: SystemParams) -> list[tuple[str, str]]:
    """Frames, gamma0, the feasible interval, f(0) and the upper bound's x_r*."""
    lo, hi = p.sensing_interval
    r = p.sensing_radius
    loc = sensing_location(p)
    f0 = float(model.communication_rate(p, 0.0))
    return [
        ("frames L = T / T_f", f"{p.frames}"),
        ("gamma0 = beta0 / sigma^2", f"{p.gamma0:.6g} ({10 * math.log10(p.gamma0):.4g} dB)"),
        ("largest feasible Gamma", f"M P_max / H^2 = {p.max_gain_threshold:.6g}"),
        (
            "sensing-feasible interval",
            f"[D - r, D + r] = [{lo:.6g}, {hi:.6g}] m (r = {r:.6g} m)"
            if math.isfinite(r)
            else "every position (Gamma = 0)",
        ),
        ("MRT rate over the user f(0)", f"{f0:.6g} bit/s/Hz"),
        (
            "upper bound x_r*",
            f"{loc['x_r']:.6g} m (turn point x' = {loc['turn']:.6g} m, "
            f"rate C(x_r*)/T_f = {loc['frame_throughput'] / p.frame_length:.6g} bit/s/Hz)",
        ),
    ]


def _axis_rows(p: SystemParams) -> list[list[str]]:
    """The table along the axis: a grid plus the special points (user, D, D -+ r, x_r*)."""
    lo, hi = p.sensing_interval
    r = p.sensing_radius
    loc = sensing_location(p)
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
        rows.append(
            [
                f"{x:.2f}",
                "yes" if ok else "no",
                f"{rho[i]:.4f}",
                f"{10 * math.log10(snr[i]):.2f}" if ok and snr[i] > 0 else "-",
                f"{rs[i]:.4f}" if ok else "-",
                f"{f[i]:.4f}",
                notes.get(float(x), ""),
            ]
        )
    return rows


def _validation(sol: Any) -> Any:
    return validate(sol)


def _sensing_summary(sol: Any) -> str:
    xs = sol.sensing_positions
    if xs.size == 0:
        return "none"
    first = ", ".join(f"{x:.6g}" for x in xs[:4])
    more = ", ..." if xs.size > 4 else ""
    return f"{xs.size} intervals; x_l in [{xs.min():.6g}, {xs.max():.6g}] m; first: {first}{more} m"


def _plot_target(args: argparse.Namespace, p: SystemParams) -> tuple[int, int] | None:
    """Check ``--plot`` and ``--frames`` before solving; the frame window to draw."""
    frames = _parse_frames(args.frames)
    if args.plot is None:
        if frames is not None:
            raise ParameterError("--frames: only zooms a plot; give --plot FILE too")
        return None
    _check_plot(args.plot)
    if frames is not None and frames[1] > p.frames:
        raise ParameterError(
            f"--frames: got {args.frames!r}; the scenario has {p.frames} frame(s), "
            f"so need 1 <= FIRST <= LAST <= {p.frames}"
        )
    if frames is None and p.frames > DEFAULT_PLOT_FRAMES:
        frames = (1, DEFAULT_PLOT_FRAMES)
    return frames


def _cmd_solve(args: argparse.Namespace) -> int:
    p = _scenario(args)
    scheme = _scheme_list(args.scheme)
    if len(scheme) != 1:
        raise ParameterError(f"--scheme: solve takes one scheme, got {args.scheme!r}")
    options = dict(parse_assignment(o, "--option") for o in args.option or ())
    frames = _plot_target(args, p)
    if args.animate is not None:
        from ipsac.plotting.animate import check_animation_path

        check_animation_path(args.animate)  # before the solve
    _check_mat(args.mat)
    _check_option_names(scheme[0], options)
    _check_option_values("--option", options)
    with solve_progress(False if args.quiet or args.json else None, scheme[0]):
        sol = dispatch.solve(p, scheme[0], **options)
    report = _validation(sol)
    plot = None
    if args.plot is not None:
        from ipsac.letter.plotting import plot_solution  # matplotlib: only to draw

        plot = _save_plot(lambda: plot_solution(sol, None, frames=frames), args.plot)
    animation = None if args.animate is None else sol.animate(args.animate, what="--animate")
    mat = None if args.mat is None else save_mat(sol, args.mat)
    if args.json:
        return _print_json_solution(sol.to_dict(), report)
    pairs = _solve_pairs(sol, report)
    if plot is not None:
        window = (
            ""
            if frames is None
            else (
                f" (frames {frames[0]}-{frames[1]} of {p.frames}"
                + ("; --frames FIRST,LAST for others)" if args.frames is None else ")")
            )
        )
        pairs.append(("plot", f"{plot}{window}"))
    if animation is not None:
        pairs.append(("animation", str(animation)))
    if mat is not None:
        pairs.append(("mat", str(mat)))
    _print_pairs(pairs)
    for c in report.failed:
        print(f"    FAIL {c.name}: {c.detail}")
    return 0 if report.ok else 1


def _solve_pairs(sol: Any, report: Any) -> list[tuple[str, str]]:
    """The summary of a solved scenario: scheme, rate, sensing, time, info, validation."""
    info = {
        k: v
        for k, v in sol.info.items()
        if isinstance(v, (int, float, bool, str)) and k != "seconds"
    }
    pairs = [
        ("scheme", sol.scheme),
        (
            "average rate",
            f"{sol.average_rate:.8g} bit/s/Hz (throughput {sol.throughput:.6g} bit/Hz "
            f"over T = {sol.params.duration:g} s)",
        ),
        ("sensing", _sensing_summary(sol)),
        ("solve time", f"{sol.info.get('seconds', float('nan')):.3g} s"),
    ]
    if info:
        pairs.append(("info", ", ".join(_info_item(k, v) for k, v in info.items())))
    failed = report.failed
    verdict = (
        f"ok ({len(report.checks)} checks passed; recomputed rate "
        f"{report.recomputed_rate:.10g} bit/s/Hz)"
        if report.ok
        else f"FAILED ({len(failed)} of {len(report.checks)} checks)"
    )
    pairs.append(("validation", verdict))
    return pairs


def _info_item(key: str, value: Any) -> str:
    unit = _INFO_UNITS.get(key, "")
    text = f"{value:.6g}" if isinstance(value, float) else f"{value}"
    return f"{key}={text}" + (f" {unit}" if unit else "")


def _cmd_sweep(args: argparse.Namespace) -> int:
    p = _scenario(args)
    schemes = _scheme_list(args.scheme) if args.scheme else list(SCHEMES)
    vary: dict[Any, list[Any]] = {}
    for spec in args.vary or ():
        key, values = parse_vary(spec)
        if key in vary:
            raise ParameterError(
                f"--vary: {key if isinstance(key, str) else ','.join(key)} given twice"
            )
        vary[key] = values
    options = _sweep_options(args.option or (), schemes)
    out = check_output_file("--out", args.out)
    cache = _cache_path(args, out.with_suffix(".cache"))
    if cache is not None:
        _check_cache_option(cache)
    result = sweep(
        p,
        vary,
        schemes,
        options=options or None,
        workers=args.workers,
        dask=args.dask,
        cache_dir=cache,
        progress=_progress(args),
    )
    check_output_file("--out", out)  # again: minutes may have passed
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
        print(
            f"wrote {len(result)} rows ({len(result) // len(schemes)} point(s) x {len(schemes)} "
            f"scheme(s)) to {out}; {infeasible} infeasible, {failed} failed, {invalid} invalid"
        )
        if cache is not None:
            print(f"{result.cached} of {result.tasks} tasks from cache {str(cache)!r}")
    for s, v, row in zip(status, valid, result.rows):
        if s.startswith("failed") or (s == "ok" and v is False):
            print(
                f"{_PROG}: warning: scheme {row['scheme']!r}: "
                f"{s if s != 'ok' else 'solution failed validation'}",
                file=sys.stderr,
            )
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
        cell = f"{rate:.6f}" if row["status"] == "ok" else row["status"].split(":")[0]
        if row["status"] == "ok" and row["valid"] is False:
            cell += " (invalid)"
        points.setdefault(point, {})[row["scheme"]] = cell
    if len(points) > 60:
        return
    rows = [
        [f"{v:g}" if isinstance(v, float) else str(v) for v in point]
        + [cells.get(s, "") for s in schemes]
        for point, cells in points.items()
    ]
    _print_table(fields + list(schemes), rows, title="average rate [bit/s/Hz]")


def _cmd_figures(args: argparse.Namespace) -> int:
    p = _scenario(args)
    schemes = _scheme_list(args.scheme) if args.scheme else None
    out = _check_out_dir(
        "--out",
        args.out,
        [f.stem for f in FIGURES] + [str(TRAJECTORY["stem"])],
        (".csv", ".png", ".pdf"),
    )
    cache = _cache_path(args, out / ".cache")
    if cache is not None:  # created by the first sweep that needs it
        _check_cache_option(cache, create=False)
    paths = make_figures(
        args.out,
        only=args.only,
        quick=args.quick,
        workers=args.workers,
        dask=args.dask,
        progress=_progress(args),
        cache_dir=cache,
        params=p,
        schemes=schemes,
    )
    if not args.quiet:
        for path in paths:
            print(path)
    return 0
