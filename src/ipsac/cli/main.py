"""Command line interface: ``ipsac summary | solve | sweep | figures | evaluate | network``.

A thin layer over the public API (:class:`~ipsac.SystemParams`,
:func:`ipsac.solve`, :func:`ipsac.validate`, :func:`ipsac.engine.run.sweep`,
:func:`ipsac.letter.figures.make.make_figures`). Scenarios come from the paper's defaults, a
TOML file (``--config``) and ``--set FIELD=VALUE`` overrides, applied in that order.

Exit codes
----------
0  success.
1  the computation ran but a solution failed validation or a solver failed, or an
   evaluated trajectory is invalid (``evaluate``); or an unexpected internal error (one line on stderr; ``--debug`` shows the traceback).
2  bad input: unknown field, scheme or option, bad value, infeasible scenario,
   unreadable config, bad syntax, an output path that is not a regular file (or not a
   directory where one is meant); or a Dask cluster that failed the sweep (scheduler
   lost, no worker left). One line ``ipsac: error: ...`` on stderr.
130  interrupted (Ctrl-C).
143  terminated (SIGTERM); worker processes are stopped first.

Matplotlib is imported only by the commands that draw (``solve --plot``, ``figures``).

The commands are in :mod:`ipsac.cli.letter`, :mod:`ipsac.cli.evaluate` and
:mod:`ipsac.cli.network`, the parsing, checks and output helpers in
:mod:`ipsac.cli.support` (re-exported here: ``parse_value``, ``parse_assignment``,
``parse_vary``); this module builds the parser and runs :func:`main`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any, NoReturn

from ipsac._version import __version__
from ipsac.cli.benchmark import add_benchmark_parser
from ipsac.cli.evaluate import add_letter_evaluate
from ipsac.cli.letter import (
    DEFAULT_PLOT_FRAMES,
    PLOT_FORMATS,
    _cmd_figures,
    _cmd_solve,
    _cmd_summary,
    _cmd_sweep,
)
from ipsac.cli.network import add_network_parser
from ipsac.cli.support import (
    _PROG,
    add_scenario_options,
    parse_assignment,
    parse_value,
    parse_vary,
)
from ipsac.core.errors import IpsacError
from ipsac.letter.dispatch import SCHEMES

__all__ = ["main", "parse_value", "parse_assignment", "parse_vary", "build_parser"]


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


# ---------------------------------------------------------------------- parser
_EPILOG = """\
exit codes: 0 ok; 1 a solution failed validation, a solver failed, an evaluated
trajectory is invalid or an internal error; 2 bad input or a Dask cluster fault
(one line on stderr); 130 interrupted; 143 terminated (SIGTERM).

examples:
  ipsac summary --set gain_threshold=1e-4
  ipsac solve --scheme proposed --json
  ipsac solve --scheme optimal --option time_step=0.05 --plot proposed.png
  ipsac sweep --vary frame_length=1,2.5,5 --vary gain_threshold=4e-5,6e-5 \\
              --scheme proposed,upper-bound --set duration=50 --out sweep.csv
  ipsac sweep --vary target_distance,start,end=100:100:100,200:200:200 --out d.csv
  ipsac figures --out figures --only 2a,trajectory
  ipsac evaluate --trajectory my_trajectory.csv --certify
"""


def _add_run(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("execution")
    g.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes (default: all CPUs; 1 = serial; at most 4 x the "
        "CPUs, at least 32)",
    )
    g.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on a Dask scheduler, e.g. tcp://host:8786 (needs pip install "
        "'ipsac[dask]'; ipsac must be installed where the scheduler and workers run); "
        "exit 2 if the scheduler is lost or no worker is connected for "
        "IPSAC_DASK_WORKER_TIMEOUT seconds (default 120)",
    )
    g.add_argument(
        "--cache",
        metavar="DIR",
        help="keep finished tasks in DIR so that a rerun resumes (default: "
        "FILE.cache beside a sweep's --out, DIR/.cache inside the figures' --out)",
    )
    g.add_argument("--no-cache", action="store_true", help="keep no task cache")
    g.add_argument("--quiet", action="store_true", help="no progress bar and no summary")


def build_parser() -> argparse.ArgumentParser:
    """The ``ipsac`` argument parser (subcommands summary, solve, sweep, figures,
    evaluate, network)."""
    parser = _Parser(
        prog=_PROG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="UAV trajectory and beamforming for integrated periodic sensing "
        "and communication (Meng et al., IEEE WCL 2022).",
        epilog=_EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"{_PROG} {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of unexpected errors"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser(
        "summary",
        help="one-screen summary of a scenario",
        description="Parameters, sensing-feasible interval, the upper bound's sensing "
        "location x_r* and a table along the x-axis of feasibility, "
        "correlation rho, optimal sensing SNR and rate R_s, and MRT rate f(x).",
    )
    add_scenario_options(p)
    p.set_defaults(func=_cmd_summary)
    _add_solve(sub)
    _add_sweep(sub)
    _add_figures(sub)
    add_benchmark_parser(sub, "letter")
    add_network_parser(sub)  # `ipsac network solve|summary|evaluate|sweep|figures`
    add_letter_evaluate(sub)
    return parser


def _add_solve(sub: Any) -> None:
    schemes = ", ".join(SCHEMES)
    p = sub.add_parser(
        "solve",
        help="solve a scenario with one scheme and validate it",
        description=f"Solve (P1) with one scheme ({schemes}) and check the "
        "solution with ipsac.validate. Exit 1 if validation fails.",
    )
    p.add_argument(
        "--scheme", default="proposed", metavar="NAME", help=f"one of {schemes} (default: proposed)"
    )
    add_scenario_options(p)
    p.add_argument(
        "--option",
        action="append",
        metavar="KEY=VALUE",
        help="scheme option (repeatable), e.g. time_step=0.05 for optimal",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object: the solution (Solution.to_dict) plus 'validation'; "
        "NaN and infinities are written as null",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress on stderr (shown by optimal on a terminal)",
    )
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        help="write the x(t) and R(t) figure; the suffix picks the format: "
        + ", ".join(PLOT_FORMATS),
    )
    p.add_argument(
        "--frames",
        metavar="FIRST,LAST",
        help="zoom the plot into these frames (1-based; default: the first "
        f"{DEFAULT_PLOT_FRAMES} when there are more)",
    )
    p.add_argument(
        "--animate",
        metavar="FILE.gif",
        help="write an animation of the flight (GIF; MP4 with ffmpeg)",
    )
    p.add_argument(
        "--mat",
        metavar="OUT.mat",
        help="also write the solution to a MATLAB file (t, x, W, rate, sensing)",
    )
    p.set_defaults(func=_cmd_solve)


def _add_sweep(sub: Any) -> None:
    schemes = ", ".join(SCHEMES)
    p = sub.add_parser(
        "sweep",
        help="solve a parameter grid with several schemes, write a CSV",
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
        "infeasible points are rows with status 'infeasible: ...'.",
    )
    p.add_argument("--vary", action="append", metavar="SPEC", help="a sweep axis (repeatable)")
    p.add_argument(
        "--scheme", metavar="S1,S2", help=f"comma-separated schemes (default: all: {schemes})"
    )
    add_scenario_options(p)
    p.add_argument(
        "--option",
        action="append",
        metavar="SCHEME.KEY=VALUE",
        help="scheme option (repeatable), e.g. optimal.time_step=0.05",
    )
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV file to write")
    _add_run(p)
    p.set_defaults(func=_cmd_sweep)


def _add_figures(sub: Any) -> None:
    p = sub.add_parser(
        "figures",
        help="regenerate the paper's Section IV figures",
        description="Sweep, CSV, PNG and PDF for Figs. 2a, 2b, 2c, 3 and the "
        "trajectory figure (ipsac.letter.figures.make.make_figures).",
    )
    p.add_argument(
        "--out", default="figures", metavar="DIR", help="output directory (default: figures)"
    )
    p.add_argument("--only", metavar="LIST", help="comma-separated subset of 2a,2b,2c,3,trajectory")
    p.add_argument(
        "--quick", action="store_true", help="coarse grids and T = 40 s (seconds, not minutes)"
    )
    p.add_argument(
        "--scheme", metavar="S1,S2", help=f"schemes to draw (default: all: {', '.join(SCHEMES)})"
    )
    add_scenario_options(p)
    _add_run(p)
    p.set_defaults(func=_cmd_figures)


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
        _error(str(exc))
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
    except Exception as exc:
        if args.debug:
            raise
        _error(
            f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)"
        )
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
