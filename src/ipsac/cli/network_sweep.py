"""``ipsac network sweep | figures``: network sweeps and the journal's figures.

Thin layers over :func:`ipsac.sweep` (network scenarios, random placements) and
:func:`ipsac.network.figures.make.make_network_figures`, hooked into ``ipsac network``
by :func:`add_sweep_and_figures`. Matplotlib is imported only when a plot is asked for.
"""

from __future__ import annotations

import argparse
from typing import Any

from ipsac.cli.network_support import (
    add_run_args,
    add_scenario_args,
    network_scenario,
    parse_area,
    parse_set,
)
from ipsac.cli.support import (
    _cache_path,
    _check_cache_option,
    _check_out_dir,
    _check_plot,
    _save_plot,
)
from ipsac.core.errors import ParameterError
from ipsac.core.files import check_output_file
from ipsac.engine.run import seed_summary, sweep
from ipsac.network.dispatch import SCHEMES

__all__ = ["parse_network_vary", "add_sweep_and_figures"]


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


def _sweep_axes(args: argparse.Namespace) -> dict[Any, list[Any]]:
    """The ``--vary`` axes, with ``--seeds N`` as a seed axis."""
    vary: dict[Any, list[Any]] = {}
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
    return vary


def _cmd_network_sweep(args: argparse.Namespace) -> int:
    sc = network_scenario(args)
    vary = _sweep_axes(args)
    area = parse_area(args.area)
    placement = None if area is None else {"area": area}
    schemes = _network_schemes(args.scheme) or ["straight-flight", "fly-hover-fly"]
    options = _network_options(args.option)
    out = check_output_file("--out", args.out)
    cache = _cache_path(args, out.with_suffix(".cache"))
    if cache is not None:
        _check_cache_option(cache)
    if (
        args.plot is not None
    ):  # checked before any work; a seed axis is drawn as its mean and 95% CI
        from ipsac.network.plotting import sweep_plot_axes  # matplotlib: only to draw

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
        from ipsac.network.plotting import plot_network_sweep  # matplotlib: only to draw

        plot = _save_plot(lambda: plot_network_sweep(result, *plot_axes), args.plot)
        if not args.quiet:
            print(f"plot {plot}")
    return _report_sweep(args, result, vary, out, cache)


def _report_sweep(args: argparse.Namespace, result: Any, vary: dict, out: Any, cache: Any) -> int:
    """The sweep's summary lines (unless ``--quiet``); exit 1 if a row failed or is invalid."""
    status = [r["status"] for r in result.rows]
    failed = sum(s.startswith("failed") for s in status)
    invalid = sum(r["status"] in ("ok", "gap") and r["valid"] is False for r in result.rows)
    if args.quiet:
        return 1 if failed or invalid else 0
    if "seed" in vary:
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
    # the figure modules draw, so they import matplotlib: only when figures are asked for
    from ipsac.network.figures.make import NETWORK_FIGURES, make_network_figures

    sc = network_scenario(args)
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


def _add_sweep(nsub: Any) -> None:
    p = nsub.add_parser(
        "sweep",
        help="solve a grid of network scenarios (and random placements)",
        description="Sweep network scenario fields with ipsac.sweep: --vary FIELD=V1,V2 or "
        "FIELD=[TOML array]; --seeds N adds a seed axis of random user and "
        "target placements (mean and 95% CI printed; the CSV keeps every seed).",
    )
    add_scenario_args(p)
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
    add_run_args(p)
    p.set_defaults(func=_cmd_network_sweep)


def _add_figures(nsub: Any) -> None:
    from ipsac.network.figures.make import NETWORK_FIGURE_KEYS  # matplotlib (see above)

    p = nsub.add_parser(
        "figures",
        help="regenerate the journal's Figs. 3-9 and check its claims",
        description="Figs. 3-9 of the journal (and a Monte Carlo figure) as PNG, PDF and "
        "CSV, and claims.md. Every scheme a figure names must be registered "
        "unless --scheme chooses a subset.",
    )
    add_scenario_args(p)
    p.add_argument("--out", default="figures", metavar="DIR", help="output directory")
    p.add_argument(
        "--only", metavar="LIST", help=f"comma-separated subset of {','.join(NETWORK_FIGURE_KEYS)}"
    )
    p.add_argument(
        "--quick", action="store_true", help="coarse axes and 1 s slots (seconds, not minutes)"
    )
    p.add_argument("--scheme", metavar="S1,S2", help="draw only these schemes")
    add_run_args(p)
    p.set_defaults(func=_cmd_network_figures)


def add_sweep_and_figures(nsub: Any) -> None:
    """Add ``sweep`` and ``figures`` to the ``ipsac network`` subparsers ``nsub``."""
    _add_sweep(nsub)
    _add_figures(nsub)
