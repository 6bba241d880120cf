"""Helpers of the ``ipsac network`` commands: TOML ``--set`` values, the scenario, options.

Shared by :mod:`ipsac.cli.network` (solve, summary), :mod:`ipsac.cli.network_sweep`
(sweep, figures) and :mod:`ipsac.cli.evaluate` (evaluate). Scenarios come from the
defaults, a TOML file (``--config``) and ``--set FIELD=VALUE`` overrides, in that order.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from typing import Any

from ipsac.cli.support import _check_config
from ipsac.core.errors import ParameterError, PlausibilityWarning
from ipsac.network.scenario import Scenario
from ipsac.network.solution import jsonable

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "parse_set",
    "parse_area",
    "network_scenario",
    "network_jsonable",
    "add_scenario_args",
    "add_run_args",
    "print_lines",
    "solution_lines",
]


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


def parse_area(text: str | None) -> list[float] | None:
    """``--area X0,Y0,X1,Y1`` [m] -> four floats; None if not given."""
    if not text:
        return None
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError(f"--area: expected X0,Y0,X1,Y1 [m], got {text!r}") from None


def network_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario of ``--config`` and ``--set``; its plausibility warnings are printed
    once, for the final scenario, on stderr."""
    _check_config(args.config)
    with warnings.catch_warnings():  # said once below, for the final scenario only
        warnings.simplefilter("ignore", PlausibilityWarning)
        sc = Scenario.from_toml(args.config) if args.config is not None else Scenario()
        changes = dict(parse_set(item) for item in args.set or ())
        sc = sc.replace(**changes) if changes else sc
    for text in sc.implausible():
        print(f"ipsac: warning: {text}", file=sys.stderr)
    return sc


def network_jsonable(obj: Any) -> Any:
    """Strict JSON of a network result (:func:`ipsac.network.solution.jsonable`)."""
    return jsonable(obj)


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """``--config`` and ``--set`` of a network command."""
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


def add_run_args(p: argparse.ArgumentParser) -> None:
    """Execution options of the network sweeps and figures."""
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
    p.add_argument("--option", action="append", metavar="SCHEME.KEY=VALUE", help="scheme option")


def print_lines(lines: list[tuple[str, str]]) -> None:
    """``key  value`` lines, the keys padded to one width."""
    width = max(len(k) for k, _ in lines)
    for key, value in lines:
        print(f"{key:<{width}}  {value}")


def solution_lines(sol: Any) -> list[tuple[str, str]]:
    """The scheme, rates, sensing slots, time, schedule gap and info of a solution."""
    sc = sol.scenario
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
    return lines
