"""Benchmark penalty-sca (Algorithm 1) and the low-complexity design of the network model.

Run:  python bench/network/bench_network_sca.py [--quick] [--json] [--points]
      python bench/network/bench_network_sca.py --speed [STEM]
      python bench/network/bench_network_sca.py --scan bench/results/network_sca_scan.csv
      python bench/network/bench_network_sca.py --table bench/results/network_sca_scan.csv

Prints, on the journal's defaults (K = J = 4, T = 80 s, dt = 0.25 s, N = 320):

1. every scheme's rate and seconds, and for penalty-sca / low-complexity the
   block-ascent sweeps, solver calls and seconds per call of each block;
2. growth with N (T = 40 ... 320 s, dt = 0.25 s) and with K = J (1 ... 4, the default
   positions' first ones), with the rate of every scheme (the journal's Fig. 8(b));
3. sensitivity of penalty-sca to eta0 (0.01-10 N / R_ref; the wider scan is --scan), z,
   the sweeps per eta and the initial trajectory;
4. the journal's figure points at T = 40 s (T_L = 40 s of Figs. 5 and 7 first) for
   penalty-sca and low-complexity: rate, seconds, failed convex subproblems (which never
   abort the scheme) and why Algorithm 1 stopped.

``--scan FILE`` is the scan that chose Algorithm 1's settings: eta0 (relative to
N / R_ref and absolute up to the public MATLAB reproduction's 1e6) x shrink, and the
initial trajectory, over the defaults, two figure points and a seeded random
placement; one CSV row per run (appended as it goes, so an interrupted scan keeps
its rows). ``--table FILE`` prints the scan as a Markdown table (settings x scenarios,
with the mean over the scenarios).

Timings are wall-clock seconds (and, for the defaults and the sensitivity, CPU
seconds of this process, which the machine's other load inflates less); one run each.
``--quick`` shortens the sweeps (T up to 160 s, fewer sensitivity points).

``--speed [STEM]`` (default ``bench/results/network_sca_speed``) runs penalty-sca by
its cvxpy route (``backend="cvxpy"``, the former default) and by the direct Clarabel
route (the default) one after the other on the defaults and the figure points of
section 4, and writes both side by side to ``STEM.csv`` (one row a run, the rate
in full precision, whether ``validate_network`` accepts it, wall and CPU seconds,
calls and seconds per block) and ``STEM.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from collections import defaultdict

from ipsac.core.errors import InfeasibleError
from ipsac.network import Scenario, model
from ipsac.network.dispatch import solve
from ipsac.network.schemes.penalty_sca import PenaltySCAOptions, initial_trajectory, run_penalty_sca
from ipsac.network.validate import validate_network

SCHEMES = ("straight-flight", "fly-hover-fly", "low-complexity", "penalty-sca")


def _run(sc: Scenario, scheme: str, **options) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sol = solve(sc, scheme, **options)
    except InfeasibleError as exc:
        return {
            "scheme": scheme,
            "rate": None,
            "seconds": time.perf_counter() - t0,
            "cpu": time.process_time() - c0,
            "error": str(exc),
        }
    row = {
        "scheme": scheme,
        "rate": sol.average_rate,
        "seconds": time.perf_counter() - t0,
        "cpu": time.process_time() - c0,
    }
    info = sol.info
    for key in (
        "iterations",
        "converged",
        "stopped",
        "failed_steps",
        "solver_calls",
        "seconds_per_call",
        "own_schedule_rate",
        "own_schedule_feasible",
        "bound_rate",
        "initial_rate",
        "frame_rate",
        "phase",
        "transit_slots",
    ):
        if key in info:
            row[key] = info[key]
    return row


def _fmt(v, digits=4):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _calls(row) -> str:
    calls, per = row.get("solver_calls"), row.get("seconds_per_call")
    if not calls:
        return ""
    return ", ".join(f"{k} {calls[k]} x {per[k] * 1e3:.0f} ms" for k in calls)


def _failed(row) -> str:
    f = row.get("failed_steps")
    return "" if f is None else ", ".join(f"{k} {v}" for k, v in f.items())


FIGURE_POINTS = {  # T = 40 s, dt = 0.25 s (N = 160)
    "fig5/7 T_L=40": dict(duration=40.0, frame_length=40.0),
    "fig7 T_L=40 Gamma=1e-4": dict(duration=40.0, frame_length=40.0, gain_threshold=1e-4),
    "fig5 T_L=20": dict(duration=40.0, frame_length=20.0),
    "fig5 T_L=10": dict(duration=40.0, frame_length=10.0),
    "fig5 T_L=5": dict(duration=40.0, frame_length=5.0),
    "fig3 Gamma=0": dict(duration=40.0, frame_length=20.0, gain_threshold=0.0),
    "fig3 Gamma=12e-5": dict(duration=40.0, frame_length=20.0, gain_threshold=12e-5),
    "fig9 a=4 Gamma=8e-9": dict(
        duration=40.0, frame_length=20.0, pathloss_exponent=4.0, gain_threshold=8e-9
    ),
}


def figure_points(out: dict, quick: bool) -> None:
    print("\n## The journal's figure points (T = 40 s, dt = 0.25 s, N = 160)\n")
    print("| point | scheme | rate | seconds (CPU) | sweeps | stopped | failed steps |")
    print("|---|---|---|---|---|---|---|")
    out["figure_points"] = []
    points = list(FIGURE_POINTS.items())[:2] if quick else FIGURE_POINTS.items()
    for label, changes in points:
        sc = Scenario().replace(**changes)
        for scheme in ("penalty-sca", "low-complexity"):
            row = _run(sc, scheme)
            row["point"] = label
            out["figure_points"].append(row)
            print(
                f"| {label} | {scheme} | {_fmt(row['rate'])} | {row['seconds']:.1f} ({row['cpu']:.1f}) "
                f"| {_fmt(row.get('iterations'))} | {row.get('stopped', '-')} | {_failed(row)} |",
                flush=True,
            )


SCAN_SCENARIOS = {  # name -> Scenario changes (defaults: K = J = 4); the costliest last
    "fig5 T_L=10, T=40": dict(duration=40.0, frame_length=10.0),
    "fig3 Gamma=12e-5, T=40": dict(duration=40.0, frame_length=20.0, gain_threshold=12e-5),
    "random K=3 J=3, T=40": dict(
        duration=40.0,
        frame_length=20.0,
        users=[(180.0, 330.0), (420.0, 520.0), (600.0, 300.0)],
        targets=[(300.0, 150.0), (380.0, 230.0), (470.0, 130.0)],
        start=(200.0, 120.0),
        end=(560.0, 180.0),
    ),
    "defaults": {},
}


def scan_settings() -> list[dict]:
    """eta0 (``"xN/R"``: times N / R_ref; a number: absolute) x shrink, then the inits.

    In the order run (most informative first, so that a scan cut short still has them).
    """
    grid = [
        ("x1", 0.3),
        (1e6, 0.3),
        (1e6, 0.5),
        ("x100", 0.3),
        (1e4, 0.3),
        ("x10", 0.3),
        ("x100", 0.5),
        (1e4, 0.5),
        ("x1", 0.5),
        ("x10", 0.5),
    ]
    out = [{"eta0": e, "shrink": z} for e, z in grid]
    out += [
        {"eta0": "x1", "shrink": 0.3, "init": "low-complexity"},
        {"eta0": 1e6, "shrink": 0.5, "init": "low-complexity"},
        {"eta0": 1e6, "shrink": 0.3, "init": "low-complexity"},
    ]
    return out


def _scan(path: str) -> None:
    fields = [
        "scenario",
        "eta0",
        "shrink",
        "init",
        "eta0_value",
        "rate",
        "sweeps",
        "stopped",
        "seconds",
        "cpu",
    ]
    done = set()
    if os.path.exists(path):
        with open(path, newline="") as fh:
            done = {(r["scenario"], r["eta0"], r["shrink"], r["init"]) for r in csv.DictReader(fh)}
    new = not os.path.exists(path)
    with open(path, "a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        if new:
            writer.writeheader()
        for name, changes in SCAN_SCENARIOS.items():
            sc = Scenario().replace(**changes)
            r_ref = None
            for s in scan_settings():
                init = s.get("init", "fly-hover-fly")
                key = (name, str(s["eta0"]), str(s["shrink"]), init)
                if key in done:
                    continue
                eta0 = s["eta0"]
                if isinstance(eta0, str):
                    if r_ref is None:  # the default's R_ref: FHF's start (the scheme's default)
                        r_ref = float(
                            model.comm_rate(sc, initial_trajectory(sc, "fly-hover-fly")).max()
                        )
                    eta0 = float(eta0[1:]) * sc.num_slots / r_ref
                row = _run(sc, "penalty-sca", eta0=eta0, shrink=s["shrink"], init=init)
                writer.writerow(
                    {
                        "scenario": name,
                        "eta0": s["eta0"],
                        "shrink": s["shrink"],
                        "init": init,
                        "eta0_value": eta0,
                        "rate": row["rate"],
                        "sweeps": row.get("iterations"),
                        "stopped": row.get("stopped"),
                        "seconds": round(row["seconds"], 2),
                        "cpu": round(row["cpu"], 2),
                    }
                )
                fh.flush()
                print(name, key, row["rate"], f"{row['seconds']:.1f} s", flush=True)


def _table(path: str) -> None:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    cells: dict = defaultdict(dict)
    for r in rows:
        cells[(r["init"], r["eta0"], r["shrink"])][r["scenario"]] = r
    print("| init | eta0 | shrink | " + " | ".join(names) + " | mean | sweeps (defaults) |")
    print("|---|---|---|" + "---|" * (len(names) + 2))
    for (init, eta0, shrink), by in cells.items():
        rates = [float(by[n]["rate"]) if n in by and by[n]["rate"] else None for n in names]
        mean = sum(rates) / len(rates) if all(r is not None for r in rates) else None
        label = eta0.replace("x", "") + " N/R_ref" if eta0.startswith("x") else f"{float(eta0):g}"
        sweeps = by.get("defaults", {}).get("sweeps", "-")
        print(
            f"| {init} | {label} | {shrink} | "
            + " | ".join(_fmt(r) for r in rates)
            + f" | {_fmt(mean)} | {sweeps} |"
        )


SPEED_FIELDS = [
    "point",
    "slots",
    "backend",
    "rate",
    "validated",
    "seconds",
    "cpu",
    "sweeps",
    "association_calls",
    "trajectory_calls",
    "association_seconds",
    "trajectory_seconds",
    "stopped",
    "failed_steps",
    "load",
]


def _speed_row(label: str, sc: Scenario, backend: str) -> dict:
    """One penalty-sca solve by ``backend``: rate (full precision), validation, times."""
    t0, c0 = time.perf_counter(), time.process_time()
    sol = run_penalty_sca(sc, PenaltySCAOptions(backend=backend))
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    info = sol.info
    return {
        "point": label,
        "slots": sc.num_slots,
        "backend": backend,
        "rate": repr(sol.average_rate),
        "validated": validate_network(sol).ok,
        "seconds": round(seconds, 3),
        "cpu": round(cpu, 3),
        "sweeps": info["iterations"],
        "association_calls": info["solver_calls"]["association"],
        "trajectory_calls": info["solver_calls"]["trajectory"],
        "association_seconds": round(info["solver_seconds"]["association"], 3),
        "trajectory_seconds": round(info["solver_seconds"]["trajectory"], 3),
        "stopped": info["stopped"],
        "failed_steps": sum(info["failed_steps"].values()),
        "load": round(os.getloadavg()[0], 1),  # the machine's 1-minute load average
    }


def _speed(stem: str, quick: bool) -> None:
    """penalty-sca by the cvxpy route (the former default) and the direct Clarabel route,
    side by side on the defaults and the figure points; ``stem``.csv and ``stem``.md."""
    points = {"defaults": {}, **FIGURE_POINTS}
    rows = []
    with open(stem + ".csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=SPEED_FIELDS)
        writer.writeheader()
        for label, changes in list(points.items())[: 2 if quick else None]:
            sc = Scenario().replace(**changes)
            for backend in ("cvxpy", "direct"):  # one after the other: the same load on both
                row = _speed_row(label, sc, backend)
                writer.writerow(row)
                fh.flush()
                rows.append(row)
                print(label, backend, row["rate"], f"{row['seconds']:.2f} s", flush=True)
    with open(stem + ".md", "w") as fh:
        fh.write(_speed_table(rows))
    print(_speed_table(rows))


SPEED_NOTE = """# penalty-sca: the cvxpy route (the former default) and the direct Clarabel route

`PYTHONPATH=src python bench/network/bench_network_sca.py --speed`: both routes one
after the other at each point (the same load on both), one run each, on this
project's 2-core machine with other work on it (`load`: its 1-minute load average,
2 = both cores busy); CPU seconds are this process's, which the load inflates less
than the wall clock. Both routes solve the same convex programs to Clarabel's
tolerances; where the sweeps coincide the rates agree to the solver's last digits,
and where the penalty method turns those digits into another end point the sweeps
differ ({differ}). `validated`: whether `validate_network` accepts each solution.

"""


def _speed_table(rows: list[dict]) -> str:
    """Markdown: per point, both routes' rate, relative change, seconds (CPU), speed-up."""
    lines = [
        "| point | N | rate, cvxpy | rate, direct | relative change | validated | "
        "seconds (CPU), cvxpy | seconds (CPU), direct | speed-up (CPU) | sweeps | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    by = {(r["point"], r["backend"]): r for r in rows}  # rows as run, or read from the CSV
    total = {"cvxpy": [0.0, 0.0], "direct": [0.0, 0.0]}
    for point in dict.fromkeys(r["point"] for r in rows):
        old, new = by[(point, "cvxpy")], by[(point, "direct")]
        for backend, row in (("cvxpy", old), ("direct", new)):
            total[backend][0] += float(row["seconds"])
            total[backend][1] += float(row["cpu"])
        r_old, r_new = float(old["rate"]), float(new["rate"])
        s_old, c_old, s_new, c_new = (float(r[f]) for r in (old, new) for f in ("seconds", "cpu"))
        lines.append(
            f"| {point} | {old['slots']} | {r_old:.10f} | {r_new:.10f} | "
            f"{(r_new - r_old) / r_old:+.2e} | {old['validated']}, {new['validated']} | "
            f"{s_old:.2f} ({c_old:.2f}) | {s_new:.2f} ({c_new:.2f}) | "
            f"{s_old / s_new:.1f} ({c_old / c_new:.1f}) | "
            f"{old['sweeps']}, {new['sweeps']} | {old['load']}, {new['load']} |"
        )
    (so, co), (sn, cn) = total["cvxpy"], total["direct"]
    lines.append(
        f"| all | | | | | | {so:.2f} ({co:.2f}) | {sn:.2f} ({cn:.2f}) | "
        f"{so / sn:.1f} ({co / cn:.1f}) | | |"
    )
    differ = [p for p in dict.fromkeys(r["point"] for r in rows)
              if by[(p, "cvxpy")]["sweeps"] != by[(p, "direct")]["sweeps"]]  # fmt: skip
    note = SPEED_NOTE.format(differ=", ".join(differ) or "none here")
    return note + "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--points", action="store_true", help="only the figure points (section 4)")
    ap.add_argument("--scan", metavar="CSV", help="the settings scan (appends to CSV, resumes)")
    ap.add_argument("--table", metavar="CSV", help="print a scan CSV as a table")
    ap.add_argument(
        "--speed",
        nargs="?",
        const="bench/results/network_sca_speed",
        metavar="STEM",
        help="the cvxpy and direct routes side by side: STEM.csv and STEM.md",
    )
    args = ap.parse_args(argv)
    if args.speed:
        return _speed(args.speed, args.quick)
    if args.scan:
        return _scan(args.scan)
    if args.table:
        return _table(args.table)
    out: dict = {}
    if not args.points:
        _defaults(out)
        _growth(out, args.quick)
        _sensitivity(out, args.quick)
    figure_points(out, args.quick)
    if args.json:
        print(json.dumps(out, indent=1, default=str))


def _defaults(out: dict) -> None:
    base = Scenario()
    print("## Defaults (K = J = 4, T = 80 s, dt = 0.25 s, N = 320)\n")
    print(
        "| scheme | rate [bit/s/Hz] | seconds (CPU) | sweeps | solver calls x time per call | failed steps |"
    )
    print("|---|---|---|---|---|---|")
    out["defaults"] = []
    for scheme in SCHEMES:
        row = _run(base, scheme)
        out["defaults"].append(row)
        sweeps = row.get("iterations") if scheme in ("penalty-sca", "low-complexity") else None
        print(
            f"| {scheme} | {_fmt(row['rate'])} | {row['seconds']:.1f} ({row['cpu']:.1f}) | {_fmt(sweeps)} "
            f"| {_calls(row)} | {_failed(row)} |",
            flush=True,
        )
    psca = out["defaults"][-1]
    print(
        f"\npenalty-sca: own rounded schedule {_fmt(psca.get('own_schedule_rate'))} "
        f"(feasible: {psca.get('own_schedule_feasible')}), exact scheduling {_fmt(psca['rate'])}, "
        f"Lemma 2 objective {_fmt(psca.get('bound_rate'))}, start {_fmt(psca.get('initial_rate'))}, "
        f"converged (xi): {psca.get('converged')}\n"
    )


def _growth(out: dict, quick: bool) -> None:
    base = Scenario()
    durations = (40.0, 80.0, 160.0) if quick else (40.0, 80.0, 160.0, 320.0)
    print("## Growth with N (dt = 0.25 s, T_L = 20 s): rate / seconds\n")
    print("| T [s] | N | " + " | ".join(SCHEMES) + " |")
    print("|---|---|" + "---|" * len(SCHEMES))
    out["duration"] = []
    for t in durations:
        sc = base.replace(duration=t)
        rows = [_run(sc, s) for s in SCHEMES]
        out["duration"].append({"duration": t, "rows": rows})
        cells = [f"{_fmt(r['rate'])} / {r['seconds']:.1f}" for r in rows]
        print(f"| {t:g} | {sc.num_slots} | " + " | ".join(cells) + " |", flush=True)

    print("\n## Growth with K = J (T = 80 s): rate / seconds (penalty-sca: sweeps)\n")
    print("| K = J | " + " | ".join(SCHEMES) + " |")
    print("|---|" + "---|" * len(SCHEMES))
    out["size"] = []
    for kj in (1, 2, 3, 4) if not quick else (1, 2, 4):
        sc = base.replace(users=base.users[:kj], targets=base.targets[:kj])
        rows = [_run(sc, s) for s in SCHEMES]
        out["size"].append({"k": kj, "rows": rows})
        cells = [f"{_fmt(r['rate'])} / {r['seconds']:.1f}" for r in rows]
        cells[-1] += f" ({_fmt(rows[-1].get('iterations'))})"
        print(f"| {kj} | " + " | ".join(cells) + " |", flush=True)


def _sensitivity(out: dict, quick: bool) -> None:
    base = Scenario()
    print("\n## Sensitivity of penalty-sca on the defaults\n")
    print("| setting | rate | own schedule | sweeps | seconds (CPU) |")
    print("|---|---|---|---|---|")
    n, r_ref = base.num_slots, None
    settings = [{"init": "fly-hover-fly"}, {"init": "straight-flight"}, {"init": "low-complexity"}]
    # eta0 relative to N / R_ref, the former default (R_ref ~ 13 bit/s/Hz on the defaults' start); --scan goes to 1e6
    for factor in (0.1, 10.0) if quick else (0.01, 0.1, 10.0):
        settings.append({"eta0_factor": factor})
    for z in (0.1, 0.6):
        settings.append({"shrink": z})
    for inner in (3,) if quick else (3, 20):
        settings.append({"max_inner": inner})
    out["sensitivity"] = []
    for s in settings:
        opts = dict(s)
        if "eta0_factor" in opts:
            if r_ref is None:
                r_ref = float(
                    model.comm_rate(base, initial_trajectory(base, "fly-hover-fly")).max()
                )
            opts = {"eta0": opts.pop("eta0_factor") * n / r_ref}
        row = _run(base, "penalty-sca", **opts)
        row["setting"] = s
        out["sensitivity"].append(row)
        label = ", ".join(f"{k}={v}" for k, v in s.items())
        print(
            f"| {label} | {_fmt(row['rate'])} | {_fmt(row.get('own_schedule_rate'))} "
            f"| {_fmt(row.get('iterations'))} | {row['seconds']:.1f} ({row['cpu']:.1f}) |",
            flush=True,
        )


if __name__ == "__main__":
    main()
