"""Time and peak memory of the three cheap network schemes, and their rates.

Run:  python bench/network/bench_network_heuristics.py [--cases defaults,fig8b-240,...]
          [--schemes straight-flight,fly-hover-fly,low-complexity] [--out results.csv]
          [--rates rates.json] [--timeout 300] [--max-memory-mb 4096] [--option NAME=VALUE]
      python bench/network/bench_network_heuristics.py --table before.csv after.csv

Each (case, scheme) runs in a subprocess of its own, so that its peak RSS
(``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` of that child alone) is the
scheme's; the wall seconds are the solve's. A case that fails prints its error
class and message (an ``InfeasibleError``/``ParameterError`` line, or "timeout").
``--rates`` writes ``{case: {scheme: average_rate}}`` as JSON, so that two code
versions (``PYTHONPATH`` pointing at each) can be compared to 1e-12.

Cases: ``defaults`` (T = 80 s), the figure points ``fig3-g0`` (T = 40 s, Gamma = 0),
``fig4-g12-tl5`` (T = 40 s, Gamma = 1.2e-4, T_L = 5 s), ``fig7`` (T = T_L = 40 s,
Gamma = 1e-4), ``fig8b-240`` (T = 240 s), ``fig9-pl4`` (T = 40 s, path-loss exponent 4,
Gamma = 8e-9), ``mc-seed0`` (the Monte Carlo figure's placement of seed 0, Gamma = 6e-5),
and the large scenarios ``large-0.25`` / ``large-0.05`` (T = 320 s, K = J = 8, slot
0.25 s / 0.05 s: N = 1280 / 6400), also without QoS (``large-0.05-noqos``: min_rate = 0,
where exact scheduling is the assignment problem alone, so the time is the scheme's own).
``--option grid=100000`` etc. passes a scheme option to every scheme run.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys

_LARGE_USERS = [
    [250, 400],
    [350, 450],
    [450, 450],
    [550, 400],
    [200, 300],
    [600, 300],
    [300, 0],
    [500, 0],
]

CASES = (
    "defaults",
    "fig3-g0",
    "fig4-g12-tl5",
    "fig7",
    "fig8b-240",
    "fig9-pl4",
    "mc-seed0",
    "large-0.25",
    "large-0.05",
    "large-0.05-noqos",
)
SCHEMES = ("straight-flight", "fly-hover-fly", "low-complexity")


def scenario(case: str):
    """The scenario of a case name (module docstring)."""
    import numpy as np

    from ipsac.network import Scenario

    base = Scenario()
    if case == "defaults":
        return base
    if case == "fig3-g0":
        return base.replace(duration=40.0, gain_threshold=0.0)
    if case == "fig4-g12-tl5":
        return base.replace(duration=40.0, gain_threshold=1.2e-4, frame_length=5.0)
    if case == "fig7":
        return base.replace(duration=40.0, frame_length=40.0, gain_threshold=1e-4)
    if case == "fig8b-240":
        return base.replace(duration=240.0)
    if case == "fig9-pl4":
        return base.replace(duration=40.0, pathloss_exponent=4.0, gain_threshold=8e-9)
    if case == "mc-seed0":
        from ipsac.network.figures.panels import MC_AREA
        from ipsac.network.sweep import random_placement

        return random_placement(base.replace(duration=40.0), 0, area=MC_AREA)
    if case.startswith("large-"):
        slot, _, qos = case[6:].partition("-")
        ang = np.arange(8) * 2 * np.pi / 8
        targets = np.c_[400 + 25 * np.cos(ang), 170 + 25 * np.sin(ang)].round(3).tolist()
        sc = base.replace(users=_LARGE_USERS, targets=targets, duration=320.0, slot=float(slot))
        return sc.replace(min_rate=0.0) if qos == "noqos" else sc
    raise SystemExit(f"unknown case {case!r}; one of {', '.join(CASES)}")


def _child(case: str, scheme: str, options: dict | None = None) -> None:
    """Solve one (case, scheme) and print one JSON line: rate, seconds, info excerpts."""
    import time

    from ipsac.core.errors import IpsacError
    from ipsac.network import solve

    sc = scenario(case)
    t0 = time.perf_counter()
    try:
        sol = solve(sc, scheme, **(options or {}))
    except IpsacError as exc:
        print(
            json.dumps(
                {"error": f"{type(exc).__name__}: {exc}"[:300], "seconds": time.perf_counter() - t0}
            )
        )
        return
    keep = (
        "grid",
        "grid_requested",
        "frame_slot",
        "frame_coarsening",
        "iterations",
        "pruned",
        "scheduling_seconds",
        "frames_scheduled",
    )
    info = {k: sol.info[k] for k in keep if k in sol.info}
    print(
        json.dumps(
            {
                "rate": sol.average_rate,
                "seconds": time.perf_counter() - t0,
                "slots": sc.num_slots,
                "info": info,
            }
        )
    )


def run(
    case: str, scheme: str, timeout: float, max_memory_mb: float, options: dict | None = None
) -> dict:
    """One case in a subprocess (address space capped at ``max_memory_mb``): its JSON
    line plus the child's peak RSS [MB]."""
    import resource

    cap = int(max_memory_mb * 2**20)
    code = (
        f"import sys, resource; resource.setrlimit(resource.RLIMIT_AS, ({cap}, {cap})); "
        f"sys.path.insert(0, {sys.path[0]!r}); import bench_network_heuristics as b; "
        f"b._child({case!r}, {scheme!r}, {options!r})"
    )
    try:
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:g} s", "peak_rss_mb": float("nan")}
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    row = (
        json.loads(lines[-1])
        if lines
        else {"error": (out.stderr.strip().splitlines() or ["?"])[-1][:300]}
    )
    row["peak_rss_mb"] = rss
    return row


def table(before: str, after: str) -> str:
    """Markdown table of two CSVs written by ``--out`` (same cases): rate, seconds and peak RSS
    before and after, and whether the rates agree to 1e-12."""

    def rows(path):
        with open(path, newline="") as fh:
            return {
                (r["case"], r["scheme"], r.setdefault("options", "{}") or "{}"): r
                for r in csv.DictReader(fh)
            }

    old, new = rows(before), rows(after)
    out = [
        "| case | scheme | options | before: rate, s, MB | after: rate, s, MB | same rate |",
        "|---|---|---|---|---|---|",
    ]
    for key, b in old.items():
        a = new.get(key)
        if a is None:
            continue

        def cell(r):
            what = f"{float(r['rate']):.12g}" if r["rate"] else r["error"].split(":")[0] or "?"
            return f"{what}, {r['seconds']}, {r['peak_rss_mb']}"

        same = ""
        if b["rate"] and a["rate"]:
            same = (
                "yes"
                if abs(float(a["rate"]) - float(b["rate"]))
                <= 1e-12 * max(1.0, abs(float(b["rate"])))
                else f"no ({float(a['rate']) - float(b['rate']):+.3g})"
            )
        opts = "" if b["options"] in ("{}", "") else b["options"]
        out.append(f"| {key[0]} | {key[1]} | {opts} | {cell(b)} | {cell(a)} | {same} |")
    return "\n".join(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument(
        "--out", help="CSV of case, scheme, slots, rate, seconds, peak_rss_mb, error, info"
    )
    ap.add_argument("--rates", help="JSON {case: {scheme: rate}}")
    ap.add_argument(
        "--timeout", type=float, default=300.0, help="safety stop per solve [s] (reported)"
    )
    ap.add_argument(
        "--max-memory-mb",
        type=float,
        default=4096.0,
        help="address-space cap of each solve [MB]: a larger allocation fails there (reported)",
    )
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="scheme option (a Python literal), for every scheme run",
    )
    ap.add_argument(
        "--table",
        nargs=2,
        metavar=("BEFORE_CSV", "AFTER_CSV"),
        help="print the markdown comparison of two --out files and exit",
    )
    args = ap.parse_args(argv)
    if args.table:
        print(table(*args.table))
        return
    import ast

    opts = {kv.split("=", 1)[0]: ast.literal_eval(kv.split("=", 1)[1]) for kv in args.option}
    rows, rates = [], {}
    for case in args.cases.split(","):
        for scheme in args.schemes.split(","):
            # RUSAGE_CHILDREN is the maximum over the children so far: run each in a
            # fresh intermediate process so that the number is this child's own.
            code = (
                f"import sys, json; sys.path.insert(0, {sys.path[0]!r}); import bench_network_heuristics as b; "
                f"print(json.dumps(b.run({case!r}, {scheme!r}, {args.timeout!r}, {args.max_memory_mb!r}, {opts!r})))"
            )
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            row.update(case=case, scheme=scheme, options=opts)
            rows.append(row)
            rates.setdefault(case, {})[scheme] = row.get("rate")
            print(
                f"{case:14s} {scheme:16s} rate {row.get('rate', float('nan')):.15g}  "
                f"{row.get('seconds', float('nan')):7.2f} s  {row['peak_rss_mb']:8.1f} MB  "
                f"{row.get('error', '')} {json.dumps(row.get('info', {}))}",
                flush=True,
            )
    if args.out:
        with open(args.out, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                [
                    "case",
                    "scheme",
                    "options",
                    "slots",
                    "rate",
                    "seconds",
                    "peak_rss_mb",
                    "error",
                    "info",
                ]
            )
            for r in rows:
                w.writerow(
                    [
                        r["case"],
                        r["scheme"],
                        json.dumps(r["options"]),
                        r.get("slots", ""),
                        r.get("rate", ""),
                        f"{r.get('seconds', float('nan')):.3f}",
                        f"{r['peak_rss_mb']:.1f}",
                        r.get("error", ""),
                        json.dumps(r.get("info", {})),
                    ]
                )
    if args.rates:
        with open(args.rates, "w") as fh:
            json.dump(rates, fh, indent=1)


if __name__ == "__main__":
    main()
