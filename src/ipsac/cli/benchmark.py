"""``ipsac benchmark`` and ``ipsac network benchmark``: a user's solver on the suite."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from ipsac.core.files import FIGURE_FORMATS, check_output_file, save_figure
from ipsac.core.suite import load_solver
from ipsac.letter import suite as letter_suite
from ipsac.network import suite as network_suite

__all__ = ["add_benchmark_parser"]


def add_benchmark_parser(sub: Any, model: str) -> None:
    """Add the ``benchmark`` subcommand for ``model`` ("letter" or "network") to ``sub``."""
    takes = (
        "a SystemParams and returns an ipsac.Solution"
        if model == "letter"
        else ("a Scenario and returns slot positions q (N x 2) [m] or a NetworkSolution")
    )
    p = sub.add_parser(
        "benchmark",
        help="score your solver on the shipped benchmark suite",
        description=(
            f"Run SOLVER (package.module:function; it takes {takes}) on every scenario of the "
            f"{model} suite with a time limit, validate each result independently and score it: "
            "rate, gap to the certified upper bound, ratio to the best known rate. Exit 0 if "
            "every result is valid, 1 otherwise, 2 on bad input."
        ),
    )
    p.add_argument("--solver", required=True, metavar="MODULE:FUNCTION")
    p.add_argument(
        "--time-limit",
        type=float,
        default=60.0,
        metavar="S",
        help="seconds per scenario (default 60); the solver is stopped after it",
    )
    p.add_argument("--only", metavar="NAMES", help="comma-separated scenario names")
    p.add_argument("--out", metavar="FILE.csv", help="write the scores as CSV")
    p.add_argument("--plot", metavar="FILE", help="draw the scores (.png, .pdf or .svg)")
    p.add_argument("--quiet", action="store_true", help="no progress on standard error")
    p.set_defaults(func=lambda args: _cmd_benchmark(args, model))


def _cmd_benchmark(args: argparse.Namespace, model: str) -> int:
    out = check_output_file("--out", args.out, (".csv",)) if args.out else None
    plot = check_output_file("--plot", args.plot, FIGURE_FORMATS) if args.plot else None
    names = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    score: Any = letter_suite.score if model == "letter" else network_suite.score
    if os.getcwd() not in sys.path:  # a solver module next to the user, as `python -m` would see it
        sys.path.insert(0, os.getcwd())
    solver = load_solver(args.solver)

    def progress(i: int, n: int, name: str) -> None:
        if not args.quiet:
            print(f"[{i + 1}/{n}] {name}", file=sys.stderr, flush=True)

    scores = score(
        solver, names=names, time_limit=args.time_limit, solver_name=args.solver, progress=progress
    )
    print(scores.table(), end="")
    if out is not None:
        scores.to_csv(out)
    if plot is not None:
        from ipsac.plotting.suite import plot_scores

        save_figure(plot_scores(scores), plot)
    return 0 if scores.valid == len(scores.scores) else 1
