"""``ipsac network solve | summary``: the network model on the command line.

A thin layer over :class:`~ipsac.network.Scenario`, :func:`ipsac.network.solve`
and :func:`ipsac.network.validate_network`, hooked into the ``ipsac`` parser by
:func:`add_network_parser`. Scenarios come from the defaults, a TOML file
(``--config``) and ``--set FIELD=VALUE`` overrides, in that order; VALUE is a TOML
literal, so points and lists work: ``--set users=[[250,400],[350,450]]``.
Exit codes are those of ``ipsac`` (0 ok, 1 validation failed, 2 bad input or an
infeasible scenario, with one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from ..errors import ParameterError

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
    from .scenario import Scenario

    sc = Scenario.from_toml(args.config) if args.config else Scenario()
    changes = dict(parse_set(item) for item in args.set or ())
    return sc.replace(**changes) if changes else sc


def _jsonable(obj: Any) -> Any:
    from .solution import jsonable

    return jsonable(obj)


def _cmd_solve(args: argparse.Namespace) -> int:
    from .dispatch import solve
    from .validate import validate_network

    sc = _scenario(args)
    options = dict(parse_set(o, "--option") for o in args.option or ())
    sol = solve(sc, args.scheme, **options)
    report = validate_network(sol)
    if args.plot:
        import matplotlib.pyplot as plt

        from .plotting import plot_network_solution

        try:
            fig = plot_network_solution(sol, args.plot)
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
    rates = sol.user_frame_rates
    lines = [
        ("scheme", sol.scheme),
        ("average rate", f"{sol.average_rate:.8g} bit/s/Hz over T = {sc.duration:g} s ({sc.num_slots} slots)"),
        ("user frame rates", f"min {rates.min():.6g}, max {rates.max():.6g} bit/s/Hz (min_rate {sc.min_rate:g})"),
        ("sensing slots", f"{sol.sensing_slots.size} ({sc.num_targets} targets x {sc.num_frames} frames)"),
        ("solve time", f"{sol.info.get('seconds', math.nan):.3g} s"),
    ]
    scalars = {k: v for k, v in sol.info.items() if isinstance(v, (int, float, str)) and k != "seconds"}
    if scalars:
        lines.append(("info", ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                                        for k, v in scalars.items())))
    failed = report.failed
    lines.append(("validation", f"ok ({len(report.checks)} checks; recomputed rate "
                                f"{report.recomputed_rate:.10g})" if report.ok
                  else f"FAILED ({len(failed)} of {len(report.checks)} checks)"))
    if args.plot:
        lines.append(("plot", str(args.plot)))
    width = max(len(k) for k, _ in lines)
    for key, value in lines:
        print(f"{key:<{width}}  {value}")
    for c in failed:
        print(f"    FAIL {c.name}: {c.detail}")
    return 0 if report.ok else 1


def _cmd_summary(args: argparse.Namespace) -> int:
    import numpy as np

    from . import model

    sc = _scenario(args)
    print("scenario")
    for name, value in sc.to_dict().items():
        print(f"  {name:<18} {value}")
    print(f"derived: K = {sc.num_users}, J = {sc.num_targets}, M = {sc.antennas}, N = {sc.num_slots} slots, "
          f"L = {sc.num_frames} frames of N_L = {sc.slots_per_frame}, gamma0 = {sc.gamma0:.6g}, "
          f"V_max dt = {sc.step:.6g} m")
    above = model.comm_rate(sc, sc.user_xy)  # (K, K): hovering above user i, rate of user k
    print("users: R^C hovering above (an upper limit on the average sum rate)")
    for k, (x, y) in enumerate(sc.users):
        print(f"  {k}: ({x:g}, {y:g})  R^C = {above[k, k]:.6g} bit/s/Hz")
    print("targets: horizontal sensing radius, and Lemma 1's large-array position with the best user")
    for j, (x, y) in enumerate(sc.targets):
        pos = np.array([model.large_array_position(sc, k, j) for k in range(sc.num_users)])
        rate = model.isac_rate(sc, pos)[np.arange(sc.num_users), np.arange(sc.num_users), j]
        k = int(np.nanargmax(np.where(np.isnan(rate), -np.inf, rate))) if np.any(~np.isnan(rate)) else -1
        where = (f"user {k} at ({pos[k, 0]:.6g}, {pos[k, 1]:.6g}): R^I = {rate[k]:.6g} bit/s/Hz" if k >= 0
                 else "none of them sensing-feasible")
        print(f"  {j}: ({x:g}, {y:g})  Gamma = {sc.thresholds[j]:.6g}, radius {sc.sensing_radius[j]:.6g} m; {where}")
    return 0


def add_network_parser(sub: Any) -> None:
    """Add ``network`` (with ``solve`` and ``summary``) to the ``ipsac`` subparsers ``sub``."""
    from .dispatch import SCHEMES

    schemes = ", ".join(SCHEMES)
    net = sub.add_parser("network", help="the network model (K users, J targets, planar array)",
                         description="The journal's network model: solve with one scheme, or summarize "
                                     "a scenario. Points and lists are TOML literals: "
                                     "--set users=[[250,400],[350,450]].")
    nsub = net.add_subparsers(dest="network_command", metavar="COMMAND")
    net.set_defaults(func=lambda args: _missing(net))

    def scenario_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--config", metavar="FILE.toml",
                       help="TOML file with scenario fields (top level or a [scenario] table)")
        p.add_argument("--set", action="append", metavar="FIELD=VALUE",
                       help="override a scenario field (repeatable); VALUE is a TOML literal")

    p = nsub.add_parser("solve", help="solve with one scheme and validate",
                        description=f"Solve (J-12) with one scheme ({schemes}) and check the solution "
                                    "with ipsac.network.validate_network. Exit 1 if validation fails.")
    p.add_argument("--scheme", required=True, metavar="NAME", help=f"one of {schemes}")
    scenario_args(p)
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="scheme option (repeatable), e.g. grid=61 for fly-hover-fly")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: the solution, its 'validation' and 'info'")
    p.add_argument("--plot", metavar="FILE.png", help="write the trajectory and rate figure (PNG, PDF, SVG)")
    p.set_defaults(func=_cmd_solve)

    p = nsub.add_parser("summary", help="one-screen summary of a network scenario",
                        description="Fields, derived sizes, the rate hovering above each user, the "
                                    "sensing radius of each target and Lemma 1's positions.")
    scenario_args(p)
    p.set_defaults(func=_cmd_summary)


def _missing(parser: argparse.ArgumentParser) -> int:
    raise ParameterError("network: missing command; choose solve or summary (see 'ipsac network --help')")
