"""``ipsac network solve | summary``: the network model on the command line.

A thin layer over :class:`~ipsac.network.Scenario`, :func:`ipsac.network.solve`
and :func:`ipsac.network.validate_network`, hooked into the ``ipsac`` parser by
:func:`add_network_parser`. Scenarios come from the defaults, a TOML file
(``--config``) and ``--set FIELD=VALUE`` overrides, in that order; VALUE is a TOML
literal, so points and lists work: ``--set users=[[250,400],[350,450]]``.
Exit codes are those of ``ipsac`` (0 ok: a validated solution; 2 bad input, an
infeasible scenario or a solution that fails validation (a ``SolverError``), with
one line on stderr).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from ipsac.cli.benchmark import add_benchmark_parser
from ipsac.core.errors import ParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["add_network_parser", "parse_set"]


def parse_set(text: str, what: str = "--set") -> tuple[str, Any]:
    """``"FIELD=VALUE"`` -> ``(FIELD, value)``; VALUE a TOML literal (numbers, lists, strings).

    >>> parse_set("users=[[250,400],[350,450]]")
    ('users', [[250, 400], [350, 450]])
    >>> parse_set("gain_threshold=4e-5")
    ('gain_threshold', 4e-05)
    """
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise ParameterError(f"{what}: expected NAME=VALUE, got {text!r}")
    try:
        return name, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    low = value.lower()
    if low in ("true", "false"):
        return name, low == "true"
    try:
        return name, float(value)
    except ValueError:
        return name, value


def _scenario(args: argparse.Namespace):
    import warnings

    from ipsac.cli.support import _check_config
    from ipsac.core.errors import PlausibilityWarning
    from ipsac.network.scenario import Scenario

    _check_config(args.config)
    with warnings.catch_warnings():  # said once below, for the final scenario only
        warnings.simplefilter("ignore", PlausibilityWarning)
        sc = Scenario.from_toml(args.config) if args.config is not None else Scenario()
        changes = dict(parse_set(item) for item in args.set or ())
        sc = sc.replace(**changes) if changes else sc
    for text in sc.implausible():
        print(f"ipsac: warning: {text}", file=sys.stderr)
    return sc


def _jsonable(obj: Any) -> Any:
    from ipsac.network.solution import jsonable

    return jsonable(obj)


def _cmd_solve(args: argparse.Namespace) -> int:
    from ipsac.cli.support import _check_plot
    from ipsac.network.dispatch import solve
    from ipsac.network.validate import validate_network

    sc = _scenario(args)
    options = dict(parse_set(o, "--option") for o in args.option or ())
    _check_plot(args.plot)  # before the solve
    sol = solve(sc, args.scheme, **options)
    report = validate_network(sol)
    if not report.ok:  # exit 0 only with a valid solution; main prints one line, exit 2
        from ipsac.core.errors import SolverError

        raise SolverError(
            f"{sol.scheme}: the solution fails validation ("
            + "; ".join(f"{c.name}: {c.detail}" for c in report.failed)
            + ")"
        )
    plot = None
    if args.plot is not None:
        from ipsac.cli.support import _save_plot
        from ipsac.network.plotting import plot_network_solution

        plot = _save_plot(lambda: plot_network_solution(sol, None), args.plot)
    if args.json:
        from ipsac.cli.support import _print_json_solution

        return _print_json_solution(sol.to_dict(), report, _jsonable)
    rates = sol.user_frame_rates
    lines = [
        ("scheme", sol.scheme),
        (
            "average rate",
            f"{sol.average_rate:.8g} bit/s/Hz over T = {sc.duration:g} s ({sc.num_slots} slots)",
        ),
        (
            "user frame rates",
            f"min {rates.min():.6g}, max {rates.max():.6g} bit/s/Hz (min_rate {sc.min_rate:g})",
        ),
        (
            "sensing slots",
            f"{sol.sensing_slots.size} ({sc.num_targets} targets x {sc.num_frames} frames)",
        ),
        ("solve time", f"{sol.info.get('seconds', math.nan):.3g} s"),
    ]
    if sol.schedule_gap > 0:
        lines.append(
            (
                "schedule gap",
                f"{sol.schedule_gap:.3g} (the scheduling MILP stopped at its budget "
                "before proving optimality)",
            )
        )
    scalars = {
        k: v for k, v in sol.info.items() if isinstance(v, (int, float, str)) and k != "seconds"
    }
    if scalars:
        lines.append(
            (
                "info",
                ", ".join(
                    f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in scalars.items()
                ),
            )
        )
    failed = report.failed
    lines.append(
        (
            "validation",
            f"ok ({len(report.checks)} checks; recomputed rate {report.recomputed_rate:.10g})"
            if report.ok
            else f"FAILED ({len(failed)} of {len(report.checks)} checks)",
        )
    )
    if plot is not None:
        lines.append(("plot", str(plot)))
    width = max(len(k) for k, _ in lines)
    for key, value in lines:
        print(f"{key:<{width}}  {value}")
    for c in failed:
        print(f"    FAIL {c.name}: {c.detail}")
    return 0 if report.ok else 1


def _cmd_summary(args: argparse.Namespace) -> int:
    import numpy as np

    from ipsac.network import model

    sc = _scenario(args)
    print("scenario")
    for name, value in sc.to_dict().items():
        print(f"  {name:<18} {value}")
    print(
        f"derived: K = {sc.num_users}, J = {sc.num_targets}, M = {sc.antennas}, N = {sc.num_slots} slots, "
        f"L = {sc.num_frames} frames of N_L = {sc.slots_per_frame}, gamma0 = {sc.gamma0:.6g}, "
        f"V_max dt = {sc.step:.6g} m"
    )
    above = model.comm_rate(sc, sc.user_xy)  # (K, K): hovering above user i, rate of user k
    print("users: R^C hovering above (an upper limit on the average sum rate)")
    for k, (x, y) in enumerate(sc.users):  # users and targets counted from 1, as in messages
        print(f"  {k + 1}: ({x:g}, {y:g})  R^C = {above[k, k]:.6g} bit/s/Hz")
    print(
        "targets: horizontal sensing radius, and Lemma 1's large-array position with the best user"
    )
    for j, (x, y) in enumerate(sc.targets):
        pos = np.array([model.large_array_position(sc, k, j) for k in range(sc.num_users)])
        rate = model.isac_rate(sc, pos)[np.arange(sc.num_users), np.arange(sc.num_users), j]
        k = (
            int(np.nanargmax(np.where(np.isnan(rate), -np.inf, rate)))
            if np.any(~np.isnan(rate))
            else -1
        )
        where = (
            f"user {k + 1} at ({pos[k, 0]:.6g}, {pos[k, 1]:.6g}): R^I = {rate[k]:.6g} bit/s/Hz"
            if k >= 0
            else "none of them sensing-feasible"
        )
        print(
            f"  {j + 1}: ({x:g}, {y:g})  Gamma = {sc.thresholds[j]:.6g}, radius {sc.sensing_radius[j]:.6g} m; {where}"
        )
    return 0


def add_network_parser(sub: Any) -> None:
    """Add ``network`` (with ``solve`` and ``summary``) to the ``ipsac`` subparsers ``sub``."""
    from ipsac.network.dispatch import SCHEMES

    schemes = ", ".join(SCHEMES)
    net = sub.add_parser(
        "network",
        help="the network model (K users, J targets, planar array)",
        description="The journal's network model: solve with one scheme, or summarize "
        "a scenario. Points and lists are TOML literals: "
        "--set users=[[250,400],[350,450]].",
    )
    nsub = net.add_subparsers(dest="network_command", metavar="COMMAND")
    net.set_defaults(func=lambda args: _missing(net))

    def scenario_args(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--config",
            metavar="FILE.toml",
            help="TOML file with scenario fields (top level or a [scenario] table)",
        )
        p.add_argument(
            "--set",
            action="append",
            metavar="FIELD=VALUE",
            help="override a scenario field (repeatable); VALUE is a TOML literal",
        )

    p = nsub.add_parser(
        "solve",
        help="solve with one scheme and validate",
        description=f"Solve (J-12) with one scheme ({schemes}) and check the solution "
        "with ipsac.network.validate_network. Exit 2 if validation fails.",
    )
    p.add_argument("--scheme", required=True, metavar="NAME", help=f"one of {schemes}")
    scenario_args(p)
    p.add_argument(
        "--option",
        action="append",
        metavar="KEY=VALUE",
        help="scheme option (repeatable), e.g. grid=61 for fly-hover-fly",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: the solution, its 'validation' and 'info'",
    )
    p.add_argument(
        "--plot", metavar="FILE.png", help="write the trajectory and rate figure (PNG, PDF, SVG)"
    )
    p.set_defaults(func=_cmd_solve)

    p = nsub.add_parser(
        "summary",
        help="one-screen summary of a network scenario",
        description="Fields, derived sizes, the rate hovering above each user, the "
        "sensing radius of each target and Lemma 1's positions.",
    )
    scenario_args(p)
    p.set_defaults(func=_cmd_summary)
    _add_sweep_and_figures(nsub, scenario_args)


def _missing(parser: argparse.ArgumentParser) -> int:
    raise ParameterError(
        "network: missing command; choose solve or summary (see 'ipsac network --help')"
    )


# ------------------------------------------------------- sweep and figures
# Appended for the network sweeps and the journal's figures (ipsac.sweep, ipsac.network.figures.make).
def parse_network_vary(text: str) -> tuple[str, list[Any]]:
    """A network ``--vary`` spec -> ``(field, values)``.

    ``FIELD=[V1, V2, ...]`` with a TOML array (points as ``[x, y]``), or
    ``FIELD=V1,V2,...`` for plain numbers; ``seed=A..B`` is the seeds A to B inclusive.

    >>> parse_network_vary("gain_threshold=2e-5,6e-5")
    ('gain_threshold', [2e-05, 6e-05])
    >>> parse_network_vary("start=[[270,200],[300,200]]")
    ('start', [[270, 200], [300, 200]])
    >>> parse_network_vary("seed=0..3")
    ('seed', [0, 1, 2, 3])
    """
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise ParameterError(f"--vary: expected FIELD=[V1,V2,...] or FIELD=V1,V2, got {text!r}")
    lo, dots, hi = value.partition("..")
    if dots:
        try:
            a, b = int(lo), int(hi)
        except ValueError:
            raise ParameterError(f"--vary {name}: A..B needs two integers, got {value!r}") from None
        if b < a:
            raise ParameterError(f"--vary {name}: empty range {value!r}")
        return name, list(range(a, b + 1))
    if value.startswith("["):
        _, parsed = parse_set(f"{name}={value}", "--vary")
        if not isinstance(parsed, list):
            raise ParameterError(f"--vary {name}: {value!r} is not a TOML array")
        return name, parsed
    return name, [parse_set(f"{name}={v}", "--vary")[1] for v in value.split(",") if v.strip()]


def _network_schemes(text: str | None) -> list[str] | None:
    from ipsac.network.dispatch import SCHEMES

    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in SCHEMES]
    if bad or not names:
        raise ParameterError(
            f"--scheme: {', '.join(map(repr, bad)) or 'none given'}; must be from "
            f"{', '.join(SCHEMES)}"
        )
    return names


def _network_options(items: Any) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for item in items or ():
        name, value = parse_set(item, "--option")
        scheme, dot, key = name.partition(".")
        if not dot or not key:
            raise ParameterError(f"--option: expected SCHEME.KEY=VALUE, got {item!r}")
        out.setdefault(scheme, {})[key] = value
    return out


def _cmd_network_sweep(args: argparse.Namespace) -> int:
    from ipsac.cli.support import _cache_path, _check_cache_option
    from ipsac.core.files import check_output_file
    from ipsac.engine.run import sweep

    sc = _scenario(args)
    vary: dict[str, list[Any]] = {}
    for spec in args.vary or ():
        key, values = parse_network_vary(spec)
        if key in vary:
            raise ParameterError(f"--vary: {key} given twice")
        vary[key] = values
    if args.seeds is not None:
        if "seed" in vary:
            raise ParameterError("--seeds and --vary seed=...: give one")
        if args.seeds < 1:
            raise ParameterError(f"--seeds: got {args.seeds}; must be >= 1")
        vary["seed"] = list(range(args.seeds))
    placement = None
    if args.area:
        try:
            area = [float(v) for v in args.area.split(",")]
        except ValueError:
            raise ParameterError(f"--area: expected X0,Y0,X1,Y1 [m], got {args.area!r}") from None
        placement = {"area": area}
    schemes = _network_schemes(args.scheme) or ["straight-flight", "fly-hover-fly"]
    options = _network_options(args.option)
    out = check_output_file("--out", args.out)
    cache = _cache_path(args, out.with_suffix(".cache"))
    if cache is not None:
        _check_cache_option(cache)
    if (
        args.plot is not None
    ):  # checked before any work; a seed axis is drawn as its mean and 95% CI
        from ipsac.cli.support import _check_plot
        from ipsac.network.plotting import sweep_plot_axes

        _check_plot(args.plot)
        plot_axes = sweep_plot_axes(vary, args.plot)
    result = sweep(
        sc,
        vary,
        schemes,
        options=options or None,
        workers=args.workers,
        dask=args.dask,
        cache_dir=cache,
        progress=False if args.quiet else None,
        placement=placement,
    )
    check_output_file("--out", out)  # again: minutes may have passed
    try:
        result.to_csv(out)
    except OSError as exc:
        raise ParameterError(f"--out: cannot write {str(out)!r}: {exc.strerror or exc}") from exc
    if args.plot is not None:
        from ipsac.cli.support import _save_plot
        from ipsac.network.plotting import plot_network_sweep

        plot = _save_plot(lambda: plot_network_sweep(result, *plot_axes), args.plot)
        if not args.quiet:
            print(f"plot {plot}")
    status = [r["status"] for r in result.rows]
    failed = sum(s.startswith("failed") for s in status)
    invalid = sum(r["status"] in ("ok", "gap") and r["valid"] is False for r in result.rows)
    if not args.quiet:
        if "seed" in vary:
            from ipsac.engine.run import seed_summary

            for r in seed_summary(result):
                point = ", ".join(f"{k}={r[k]}" for k in vary if k != "seed")
                print(
                    f"{point or 'base'}  {r['scheme']}: mean {r['mean']:.6g} bit/s/Hz, 95% CI "
                    f"[{r['ci_low']:.6g}, {r['ci_high']:.6g}], n = {r['n']} ({r['n_missing']} infeasible)"
                )
        infeasible = sum(s.startswith("infeasible") for s in status)
        gaps = sum(s == "gap" for s in status)
        print(
            f"wrote {len(result)} rows to {out}; {infeasible} infeasible, {failed} failed, "
            f"{invalid} invalid"
            + (f", {gaps} with a schedule gap (not proved optimal)" if gaps else "")
        )
        if cache is not None:
            print(f"{result.cached} of {result.tasks} tasks from cache {str(cache)!r}")
    return 1 if failed or invalid else 0


def _cmd_network_figures(args: argparse.Namespace) -> int:
    from ipsac.cli.support import _cache_path, _check_cache_option, _check_out_dir
    from ipsac.network.figures.make import NETWORK_FIGURES, make_network_figures

    sc = _scenario(args)
    schemes = _network_schemes(args.scheme)
    out = _check_out_dir(
        "--out",
        args.out,
        [f.stem for f in NETWORK_FIGURES],
        (".csv", ".png", ".pdf", "_summary.csv"),
    )
    cache = _cache_path(args, out / ".cache")
    if cache is not None:
        _check_cache_option(cache, create=False)
    paths = make_network_figures(
        out,
        only=args.only,
        quick=args.quick,
        workers=args.workers,
        dask=args.dask,
        progress=False if args.quiet else None,
        cache_dir=cache,
        scenario=sc,
        schemes=schemes,
        options=_network_options(args.option) or None,
    )
    if not args.quiet:
        for path in paths:
            print(path)
    return 0


def _add_sweep_and_figures(nsub: Any, scenario_args: Any) -> None:
    from ipsac.network.figures.make import NETWORK_FIGURE_KEYS

    def run_args(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--workers", type=int, metavar="N", help="local worker processes (default: all CPUs)"
        )
        p.add_argument(
            "--dask",
            metavar="ADDRESS",
            help="run on a Dask scheduler, e.g. tcp://host:8786 "
            "(exit 2 if it is lost or no worker is connected for IPSAC_DASK_WORKER_TIMEOUT s, "
            "default 120)",
        )
        p.add_argument("--cache", metavar="DIR", help="task cache so that a rerun resumes")
        p.add_argument("--no-cache", action="store_true", help="keep no task cache")
        p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
        p.add_argument(
            "--option", action="append", metavar="SCHEME.KEY=VALUE", help="scheme option"
        )

    p = nsub.add_parser(
        "sweep",
        help="solve a grid of network scenarios (and random placements)",
        description="Sweep network scenario fields with ipsac.sweep: --vary FIELD=V1,V2 or "
        "FIELD=[TOML array]; --seeds N adds a seed axis of random user and "
        "target placements (mean and 95% CI printed; the CSV keeps every seed).",
    )
    scenario_args(p)
    p.add_argument(
        "--vary", action="append", metavar="FIELD=VALUES", help="a sweep axis (repeatable)"
    )
    p.add_argument("--seeds", type=int, metavar="N", help="random placements for seeds 0..N-1")
    p.add_argument(
        "--area", metavar="X0,Y0,X1,Y1", help="placement area [m] (default 0,0,1000,1000)"
    )
    p.add_argument(
        "--scheme", metavar="S1,S2", help="schemes (default straight-flight,fly-hover-fly)"
    )
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="draw the rate vs the first --vary axis (PNG, PDF, SVG); "
        "with --seeds, the mean and its 95%% CI",
    )
    run_args(p)
    p.set_defaults(func=_cmd_network_sweep)

    p = nsub.add_parser(
        "figures",
        help="regenerate the journal's Figs. 3-9 and check its claims",
        description="Figs. 3-9 of the journal (and a Monte Carlo figure) as PNG, PDF and "
        "CSV, and claims.md. Every scheme a figure names must be registered "
        "unless --scheme chooses a subset.",
    )
    scenario_args(p)
    p.add_argument("--out", default="figures", metavar="DIR", help="output directory")
    p.add_argument(
        "--only", metavar="LIST", help=f"comma-separated subset of {','.join(NETWORK_FIGURE_KEYS)}"
    )
    p.add_argument(
        "--quick", action="store_true", help="coarse axes and 1 s slots (seconds, not minutes)"
    )
    p.add_argument("--scheme", metavar="S1,S2", help="draw only these schemes")
    run_args(p)
    p.set_defaults(func=_cmd_network_figures)
    add_benchmark_parser(nsub, "network")
