"""``ipsac evaluate`` and ``ipsac network evaluate``: score a trajectory from a file.

Thin layers over :func:`ipsac.evaluate` and :func:`ipsac.network.evaluate`; the
trajectory is read by :func:`ipsac.core.trajectory_io.read_trajectory` (CSV, ``.npy``,
``.npz``, ``.mat``). Exit 0 for a valid trajectory, 1 for an invalid one (its
violations listed), 2 for bad input (one line on stderr, from :mod:`ipsac.cli.main`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from ipsac.cli.letter import _plot_target, _sensing_summary
from ipsac.cli.network_support import (
    add_scenario_args,
    network_jsonable,
    network_scenario,
    parse_area,
    print_lines,
    solution_lines,
)
from ipsac.cli.support import (
    _PROG,
    _check_mat,
    _check_plot,
    _print_pairs,
    _save_plot,
    _scenario,
    add_scenario_options,
)
from ipsac.core.errors import ParameterError
from ipsac.core.evaluation import Evaluation
from ipsac.core.trajectory_io import TRAJECTORY_FORMATS, read_trajectory, save_mat
from ipsac.letter.evaluate import evaluate as letter_evaluate
from ipsac.network.evaluate import evaluate as network_evaluate

__all__ = ["add_letter_evaluate", "add_network_evaluate"]

_FORMATS = ", ".join(TRAJECTORY_FORMATS)


# --------------------------------------------------------------------- reading
def _network_trajectory(path: str) -> np.ndarray:
    data = read_trajectory(path)
    if "q" not in data:
        raise ParameterError(
            f"--trajectory {path!r}: holds {', '.join(data)} (a letter trajectory); the "
            "network needs slot positions q (CSV columns x,y)"
        )
    return data["q"]


def _letter_trajectory(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """``(t, x, sensing)`` from ``--trajectory`` (and ``--sensing``)."""
    data = read_trajectory(args.trajectory)
    if "t" not in data:
        held = "a network trajectory q" if "q" in data else "only sensing instants"
        raise ParameterError(
            f"--trajectory {args.trajectory!r}: holds {held}; the letter needs breakpoints "
            "t, x (CSV columns t,x; a .npy holds one array, so use CSV, .npz or .mat)"
        )
    if args.sensing is not None:
        if "sensing" in data:
            raise ParameterError(
                f"--sensing: {args.trajectory!r} has its own sensing instants; give one of them"
            )
        extra = read_trajectory(args.sensing)
        if "sensing" not in extra:
            raise ParameterError(
                f"--sensing {args.sensing!r}: no sensing instants (a CSV column 'sensing', "
                "or a variable sensing in .npz/.mat)"
            )
        data["sensing"] = extra["sensing"]
    if "sensing" not in data:
        raise ParameterError(
            f"--trajectory {args.trajectory!r}: no sensing instants; add a 'sensing' column "
            "(one start per frame) or give --sensing FILE"
        )
    return data["t"], data["x"], data["sensing"]


# ---------------------------------------------------------------------- output
def _outputs(args: argparse.Namespace, ev: Evaluation, draw: Any) -> list[tuple[str, str]]:
    """Write ``--plot`` (``draw()`` the figure), ``--mat`` and ``--animate``; their lines
    for the summary."""
    lines = []
    for option, value in (("--plot", args.plot), ("--mat", args.mat), ("--animate", args.animate)):
        if value is not None and ev.solution is None:
            print(
                f"{_PROG}: warning: {option}: nothing written, the trajectory has no "
                "solution (it cannot be scheduled)",
                file=sys.stderr,
            )
    if ev.solution is not None and args.plot is not None:
        lines.append(("plot", str(_save_plot(draw, args.plot))))
    if ev.solution is not None and args.mat is not None:
        lines.append(("mat", str(save_mat(ev.solution, args.mat))))
    if ev.solution is not None and args.animate is not None:
        lines.append(("animation", str(ev.solution.animate(args.animate, what="--animate"))))
    return lines


def _check_animate(path: str | None) -> None:
    """``--animate``, before any work: a .gif (or .mp4 with ffmpeg) ipsac may write."""
    if path is not None:
        from ipsac.plotting.animate import check_animation_path  # matplotlib

        check_animation_path(path)


def _verdict(ev: Evaluation) -> list[tuple[str, str]]:
    lines = []
    if ev.upper_bound is not None:
        gap = ev.gap
        lines.append(
            (
                "certificate",
                f"upper bound {ev.upper_bound:.8g} bit/s/Hz; gap "
                + (
                    f"{gap:.3g} (relative)"
                    if gap is not None and np.isfinite(gap)
                    else "- (invalid trajectory)"
                ),
            )
        )
    report = ev.report
    if report is not None:
        lines.append(
            (
                "validation",
                f"ok ({len(report.checks)} checks; recomputed rate {report.recomputed_rate:.10g})"
                if report.ok
                else f"FAILED ({len(report.failed)} of {len(report.checks)} checks)",
            )
        )
    lines.append(("verdict", "valid" if ev.ok else f"INVALID ({len(ev.violations)} violation(s))"))
    return lines


def _finish(
    args: argparse.Namespace,
    ev: Evaluation,
    lines: list[tuple[str, str]],
    show: Callable[[list[tuple[str, str]]], None],
) -> int:
    """Print the summary with ``show`` (or ``--json``) and the violations; exit 0 if
    valid, else 1."""
    if args.json:
        print(json.dumps(network_jsonable(ev.to_dict()), allow_nan=False))
    else:
        lines.extend(_verdict(ev))
        show(lines)
        for v in ev.violations:
            print(f"    VIOLATION {v}")
    return 0 if ev.ok else 1


# -------------------------------------------------------------------- commands
def _cmd_evaluate(args: argparse.Namespace) -> int:
    p = _scenario(args)
    frames = _plot_target(args, p)
    _check_mat(args.mat)
    _check_animate(args.animate)
    t, x, sensing = _letter_trajectory(args)
    ev = letter_evaluate(p, t, x, sensing, certify=args.certify)
    sol = ev.solution

    def draw() -> Any:
        from ipsac.letter.plotting import plot_solution  # matplotlib: only to draw

        return plot_solution(sol, None, frames=frames)

    written = _outputs(args, ev, draw)
    lines = [
        ("trajectory", f"{args.trajectory} ({np.size(t)} breakpoints)"),
        (
            "average rate",
            f"{sol.average_rate:.8g} bit/s/Hz (throughput {sol.throughput:.6g} bit/Hz "
            f"over T = {p.duration:g} s)",
        ),
        ("sensing", _sensing_summary(sol)),
    ]
    return _finish(args, ev, lines + written, _print_pairs)


def _cmd_network_evaluate(args: argparse.Namespace) -> int:
    sc = network_scenario(args)
    area = parse_area(args.area)
    _check_plot(args.plot)
    _check_mat(args.mat)
    _check_animate(args.animate)
    q = _network_trajectory(args.trajectory)
    ev = network_evaluate(sc, q, certify=args.certify, area=area)

    def draw() -> Any:
        from ipsac.network.plotting import plot_network_solution  # matplotlib: only to draw

        return plot_network_solution(ev.solution, None)

    written = _outputs(args, ev, draw)
    lines = [("trajectory", f"{args.trajectory} ({sc.num_slots} slots)")]
    if ev.solution is None:
        lines.append(("average rate", "none: the trajectory cannot be scheduled"))
    else:
        keep = ("average rate", "user frame rates", "sensing slots", "schedule gap")
        lines += [line for line in solution_lines(ev.solution) if line[0] in keep]
    return _finish(args, ev, lines + written, print_lines)


# --------------------------------------------------------------------- parsers
def _common(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--trajectory",
        required=True,
        metavar="FILE",
        help=f"the trajectory: {what} ({_FORMATS})",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: ok, rate, upper_bound, gap, violations, validation, "
        "solution; NaN and infinities are written as null",
    )
    p.add_argument(
        "--certify",
        action="store_true",
        help="also compute the certified upper bound and the gap to it (the network's "
        "bound grows with the number of slots: minutes on long scenarios)",
    )
    p.add_argument(
        "--mat", metavar="OUT.mat", help="write the solution to a MATLAB file (scipy.io)"
    )
    p.add_argument(
        "--animate",
        metavar="FILE.gif",
        help="write an animation of the flight (GIF; MP4 with ffmpeg)",
    )


def add_letter_evaluate(sub: Any) -> None:
    """Add ``evaluate`` (the letter) to the ``ipsac`` subparsers ``sub``."""
    p = sub.add_parser(
        "evaluate",
        help="score a trajectory from a file: validate it, name what it breaks",
        description="Evaluate a trajectory given as breakpoints t, x and one sensing "
        "start per frame (ipsac.evaluate): optimal precoders, validation, the "
        "constraints it breaks. Exit 0 valid, 1 invalid, 2 bad input.",
    )
    add_scenario_options(p)
    _common(p, "CSV columns t,x[,sensing], or t, x, sensing in .npz/.mat")
    p.add_argument(
        "--sensing",
        metavar="FILE",
        help="the sensing starts [s], one per frame, if the trajectory file has none "
        "(CSV column 'sensing')",
    )
    p.add_argument("--plot", metavar="FILE.png", help="write the x(t) and R(t) figure")
    p.add_argument("--frames", metavar="FIRST,LAST", help="zoom the plot into these frames")
    p.set_defaults(func=_cmd_evaluate)


def add_network_evaluate(nsub: Any) -> None:
    """Add ``evaluate`` to the ``ipsac network`` subparsers ``nsub``."""
    p = nsub.add_parser(
        "evaluate",
        help="score a trajectory from a file: schedule it exactly, name what it breaks",
        description="Evaluate slot positions q[n] (ipsac.network.evaluate): exact "
        "scheduling, validation, the constraints it breaks. Exit 0 valid, 1 invalid, "
        "2 bad input.",
    )
    add_scenario_args(p)
    _common(p, "CSV columns x,y, a (N, 2) .npy, or q in .npz/.mat")
    p.add_argument(
        "--plot", metavar="FILE.png", help="write the trajectory and rate figure (PNG, PDF, SVG)"
    )
    p.add_argument(
        "--area", metavar="X0,Y0,X1,Y1", help="also require every slot inside this box [m]"
    )
    p.set_defaults(func=_cmd_network_evaluate)
