"""``ipsac network solve | summary | evaluate | sweep | figures``: the network model on the command line.

A thin layer over :class:`~ipsac.network.Scenario`, :func:`ipsac.network.solve`
and :func:`ipsac.network.validate_network`, hooked into the ``ipsac`` parser by
:func:`add_network_parser`. Scenarios come from the defaults, a TOML file
(``--config``) and ``--set FIELD=VALUE`` overrides, in that order; VALUE is a TOML
literal, so points and lists work: ``--set users=[[250,400],[350,450]]``.
Exit codes are those of ``ipsac`` (0 ok: a validated solution; 2 bad input, an
infeasible scenario or a solution that fails validation (a ``SolverError``), with
one line on stderr). ``evaluate`` (:mod:`ipsac.cli.evaluate`) exits 1 for an invalid
trajectory; ``sweep`` and ``figures`` are in :mod:`ipsac.cli.network_sweep`.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ipsac.cli.benchmark import add_benchmark_parser
from ipsac.cli.evaluate import add_network_evaluate
from ipsac.cli.network_support import (
    add_scenario_args,
    network_jsonable,
    network_scenario,
    parse_set,
    print_lines,
    solution_lines,
)
from ipsac.cli.network_sweep import add_sweep_and_figures
from ipsac.cli.support import _check_mat, _check_plot, _print_json_solution, _save_plot
from ipsac.core.errors import ParameterError, SolverError
from ipsac.core.progress import solve_progress
from ipsac.core.trajectory_io import save_mat
from ipsac.network import dispatch as network_dispatch  # looked up per call (tests replace it)
from ipsac.network import model
from ipsac.network import validate as network_validate
from ipsac.network.dispatch import SCHEMES

__all__ = ["add_network_parser", "parse_set"]


def _cmd_solve(args: argparse.Namespace) -> int:
    sc = network_scenario(args)
    options = dict(parse_set(o, "--option") for o in args.option or ())
    _check_plot(args.plot)  # before the solve
    if args.animate is not None:
        from ipsac.plotting.animate import check_animation_path

        check_animation_path(args.animate)  # before the solve
    _check_mat(args.mat)
    with solve_progress(False if args.quiet or args.json else None, args.scheme):
        sol = network_dispatch.solve(sc, args.scheme, **options)
    report = network_validate.validate_network(sol)
    if not report.ok:  # exit 0 only with a valid solution; main prints one line, exit 2
        raise SolverError(
            f"{sol.scheme}: the solution fails validation ("
            + "; ".join(f"{c.name}: {c.detail}" for c in report.failed)
            + ")"
        )
    plot = None
    if args.plot is not None:
        from ipsac.network.plotting import plot_network_solution  # matplotlib: only to draw

        plot = _save_plot(lambda: plot_network_solution(sol, None), args.plot)
    animation = None if args.animate is None else sol.animate(args.animate, what="--animate")
    mat = None if args.mat is None else save_mat(sol, args.mat)
    if args.json:
        return _print_json_solution(sol.to_dict(), report, network_jsonable)
    lines = solution_lines(sol)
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
    if animation is not None:
        lines.append(("animation", str(animation)))
    if mat is not None:
        lines.append(("mat", str(mat)))
    print_lines(lines)
    for c in failed:
        print(f"    FAIL {c.name}: {c.detail}")
    return 0 if report.ok else 1


def _cmd_summary(args: argparse.Namespace) -> int:
    sc = network_scenario(args)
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
    """Add ``network`` (solve, summary, evaluate, sweep, figures) to the ``ipsac``
    subparsers ``sub``."""
    net = sub.add_parser(
        "network",
        help="the network model (K users, J targets, planar array)",
        description="The journal's network model: solve with one scheme, or summarize "
        "a scenario. Points and lists are TOML literals: "
        "--set users=[[250,400],[350,450]].",
    )
    nsub = net.add_subparsers(dest="network_command", metavar="COMMAND")
    net.set_defaults(func=lambda args: _missing(net))
    _add_solve(nsub)
    p = nsub.add_parser(
        "summary",
        help="one-screen summary of a network scenario",
        description="Fields, derived sizes, the rate hovering above each user, the "
        "sensing radius of each target and Lemma 1's positions.",
    )
    add_scenario_args(p)
    p.set_defaults(func=_cmd_summary)
    add_sweep_and_figures(nsub)
    add_network_evaluate(nsub)
    add_benchmark_parser(nsub, "network")


def _add_solve(nsub: Any) -> None:
    schemes = ", ".join(SCHEMES)
    p = nsub.add_parser(
        "solve",
        help="solve with one scheme and validate",
        description=f"Solve (J-12) with one scheme ({schemes}) and check the solution "
        "with ipsac.network.validate_network. Exit 2 if validation fails.",
    )
    p.add_argument("--scheme", required=True, metavar="NAME", help=f"one of {schemes}")
    add_scenario_args(p)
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
        "--quiet",
        action="store_true",
        help="no progress on stderr (shown by optimal and penalty-sca when stderr is a terminal)",
    )
    p.add_argument(
        "--plot", metavar="FILE.png", help="write the trajectory and rate figure (PNG, PDF, SVG)"
    )
    p.add_argument(
        "--animate",
        metavar="FILE.gif",
        help="write an animation of the flight (GIF; MP4 with ffmpeg)",
    )
    p.add_argument(
        "--mat",
        metavar="OUT.mat",
        help="also write the solution to a MATLAB file (q, user, target, W, rate)",
    )
    p.set_defaults(func=_cmd_solve)


def _missing(parser: argparse.ArgumentParser) -> int:
    raise ParameterError(
        "network: missing command; choose solve or summary (see 'ipsac network --help')"
    )
