"""Certified gap of ``optimal`` at the defaults and at every point of the figures.

Run:  python bench/letter/bench_certificate.py [--csv OUT.csv] [--only 2a,3] [--budget-cases]
      [--certify-work CELLS] [--certify-rounds N] [--certify-time SECONDS] [--gap-tol TOL]
      [--time-budget SECONDS]
      python bench/letter/bench_certificate.py --table OUT.csv [OUT10.csv ...] [--seconds OUT10.csv]
      (markdown tables of the gaps, or of a run's seconds, from the CSVs; no solving)
      python bench/letter/bench_certificate.py --compare OLD.csv NEW.csv --csv OUT.csv
      (two runs' gaps and seconds side by side, point by point; no solving)

For every scenario: the certified optimum (rate, rigorous upper bound, relative gap,
seconds of the whole solve and of the bound) and Proposed's distance to it,
``(optimal - proposed) / optimal``. ``--budget-cases`` also runs the reliability
scenarios, each in a fresh process, and prints its peak RSS
(``resource.getrusage``). Timings are wall-clock on whatever machine runs it; the gaps do not depend on it (the
bound's budgets count work).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import statistics
import subprocess
import sys
import time

import ipsac
from ipsac.letter.figures.make import FIGURES

BUDGET_CASES = {
    "12651-cell lattice": dict(
        gain_threshold=1e-7, max_speed=5, frame_length=0.5, sensing_time=0.25, duration=5
    ),
    "V_max = 1e6": dict(max_speed=1e6, duration=50),
    "no lattice trajectory": dict(
        gain_threshold=1e-7,
        sensing_time=3.6,
        end=150,
        frame_length=4,
        duration=40,
        max_speed=40,
        target_distance=300,
    ),
    "gain_threshold = 1e-14": dict(gain_threshold=1e-14),
}

_CHILD = """
import json, resource, sys, time
import ipsac
p = ipsac.SystemParams().replace(**json.loads(sys.argv[1]))
t0 = time.perf_counter()
sol = ipsac.solve(p, "optimal")
sec = time.perf_counter() - t0
print(json.dumps({"seconds": sec, "rate": sol.average_rate, "gap": sol.certificate.gap,
                  "valid": ipsac.validate(sol).ok, "lattice": sol.info["lattice"],
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def points(only=None):
    base = ipsac.SystemParams()
    yield "defaults", {}, base
    for spec in FIGURES:
        if only and spec.key not in only:
            continue
        p0 = spec.scenario(base)
        grid = spec.grid(p0)
        keys = list(grid)
        for combo in itertools.product(*(grid[k] for k in keys)):
            changes = {}
            for k, v in zip(keys, combo):
                if isinstance(k, tuple):
                    changes.update(dict(zip(k, v)))
                else:
                    changes[k] = v
            try:
                yield spec.key, changes, p0.replace(**changes)
            except ipsac.ParameterError:
                continue


def run_point(p, opts):
    """Solve ``p`` with ``optimal`` (options ``opts``) and Proposed; one row, or None."""
    t0 = time.perf_counter()
    try:
        opt = ipsac.solve(p, "optimal", **opts)
    except ipsac.InfeasibleError:
        return None
    sec = time.perf_counter() - t0
    prop = ipsac.solve(p, "proposed").average_rate
    c = opt.certificate
    return {
        "rate": opt.average_rate,
        "upper_bound": c.upper_bound,
        "gap": c.gap,
        "seconds": sec,
        "bound_seconds": c.seconds,
        "method": c.method,
        "proposed_gap": (opt.average_rate - prop) / opt.average_rate,
        "optimal_ge_proposed": bool(opt.average_rate >= prop - 1e-12),
    }


def _fmt(cell):
    field, v = cell
    return f"{v:.0f} s" if field == "seconds" else f"{v:.1e}".replace("e-0", "e-")


def table(paths, seconds=()):
    """Markdown: for each figure, the certified gap at every point (one CSV per column
    value pair ``a / b`` when several CSVs are given, e.g. two ``--certify-time`` runs);
    for a CSV also in ``seconds``, the seconds of its solves instead (``12 s``)."""
    runs = []
    for path in paths:
        field = "seconds" if path in seconds else "gap"
        with open(path, newline="") as fh:
            runs.append(
                {(r["figure"], r["changes"]): (field, float(r[field])) for r in csv.DictReader(fh)}
            )
    specs = {spec.key: spec for spec in FIGURES}
    keys = list(runs[0])
    out = []
    for fig in dict.fromkeys(k[0] for k in keys if k[0] != "defaults"):
        spec = specs[fig]
        pts = [(json.loads(c), c) for f, c in keys if f == fig]
        xs = sorted({d[spec.x] for d, _ in pts})
        groups = sorted({d.get(spec.group) for d, _ in pts}, key=lambda g: (g is None, g))
        out.append(f"\n**Fig. {fig}** (rows: {spec.group}, columns: {spec.x})\n")
        out.append("| " + " | ".join([spec.group or ""] + [f"{x:g}" for x in xs]) + " |")
        out.append("|---" * (len(xs) + 1) + "|")
        for g in groups:
            cells = []
            for x in xs:
                c = next((c for d, c in pts if d[spec.x] == x and d.get(spec.group) == g), None)
                cells.append(
                    "-"
                    if c is None
                    else " / ".join(_fmt(run[(fig, c)]) for run in runs if (fig, c) in run)
                )
            out.append("| " + " | ".join([f"{g:g}" if g is not None else ""] + cells) + " |")
    print("\n".join(out))


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv")
    ap.add_argument("--only")
    ap.add_argument("--budget-cases", action="store_true")
    ap.add_argument(
        "--table",
        nargs="+",
        metavar="CSV",
        help="print markdown tables of the gaps in these CSVs (from --csv) and exit",
    )
    ap.add_argument(
        "--seconds",
        nargs="+",
        metavar="CSV",
        default=(),
        help="with --table: print these CSVs' seconds per point instead of their gaps",
    )
    ap.add_argument(
        "--compare",
        nargs=2,
        metavar=("OLD", "NEW"),
        help="write OLD's and NEW's gaps and seconds side by side to --csv and exit",
    )
    ap.add_argument(
        "--certify-work",
        type=int,
        default=None,
        help="cells of the boundary chain per point (default: optimal's own)",
    )
    ap.add_argument(
        "--certify-rounds",
        type=int,
        default=None,
        help="rounds of the head/chain route per point (default: optimal's own)",
    )
    ap.add_argument(
        "--certify-time",
        type=float,
        default=None,
        help="safety stop [s] of the bound per point (default: optimal's own, off)",
    )
    ap.add_argument(
        "--gap-tol",
        type=float,
        default=None,
        help="relative gap at which the bound stops (default: optimal's own, 1e-6)",
    )
    ap.add_argument(
        "--time-budget",
        type=float,
        default=None,
        help="seconds the whole solve aims at, which caps --certify-time "
        "(default: optimal's own, 60)",
    )
    return ap


def main(argv=None):
    args = _parser().parse_args(argv)
    if args.table:
        table(args.table, args.seconds)
        return
    if args.compare:
        compare(*args.compare, args.csv)
        return
    rows = run_points(args)
    summarize(rows)
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    if args.budget_cases:
        budget_cases()


def run_points(args: argparse.Namespace) -> list[dict]:
    """Solve and certify every figure point (``--only`` selects figures); one row each."""
    only = set(args.only.split(",")) if args.only else None
    names = ("certify_work", "certify_rounds", "certify_time", "gap_tol", "time_budget")
    opts = {k: getattr(args, k) for k in names if getattr(args, k) is not None}
    rows = []
    print(f"{'figure':8s} {'changes':60s} {'rate':>12s} {'gap':>9s} {'s':>6s} {'prop gap':>9s}")
    for key, changes, p in points(only):
        r = run_point(p, opts)
        if r is None:
            print(f"{key:8s} {json.dumps(changes):60s} infeasible")
            continue
        rows.append({"figure": key, "changes": json.dumps(changes), **r})
        print(
            f"{key:8s} {json.dumps(changes):60s} {r['rate']:12.9f} {r['gap']:9.2e} "
            f"{r['seconds']:6.2f} {r['proposed_gap']:9.2e}",
            flush=True,
        )
    return rows


def summarize(rows: list[dict]) -> None:
    """Print the gaps and times over the figure points."""
    fig = [r for r in rows if r["figure"] != "defaults"]
    if fig:
        gaps = sorted(r["gap"] for r in fig)
        print(
            f"\n{len(fig)} figure points: gap median {statistics.median(gaps):.2e}, "
            f"90% {gaps[int(0.9 * (len(gaps) - 1))]:.2e}, max {gaps[-1]:.2e}; "
            f"<= 1e-5 at {sum(g <= 1e-5 for g in gaps)}, <= 1e-6 at {sum(g <= 1e-6 for g in gaps)}; "
            f"seconds total {sum(r['seconds'] for r in fig):.1f}, max {max(r['seconds'] for r in fig):.2f}; "
            f"Proposed below the optimum: median {statistics.median(r['proposed_gap'] for r in fig):.2e}, "
            f"max {max(r['proposed_gap'] for r in fig):.2e}; "
            f"optimal < proposed at {sum(not r['optimal_ge_proposed'] for r in fig)} points"
        )


def compare(old_path: str, new_path: str, out: str | None) -> None:
    """Two runs (e.g. the wall-clock budget before, the work budget after) side by side:
    per point the rates, gaps and seconds of both; prints the means over the figure points."""
    runs = []
    for path in (old_path, new_path):
        with open(path, newline="") as fh:
            runs.append({(r["figure"], r["changes"]): r for r in csv.DictReader(fh)})
    old, new = runs
    fields = ("rate", "upper_bound", "gap", "seconds", "bound_seconds", "method")
    rows = []
    for key in (k for k in old if k in new):
        row = {"figure": key[0], "changes": key[1]}
        for f in fields:
            row[f"{f}_old"], row[f"{f}_new"] = old[key][f], new[key][f]
        rows.append(row)
    fig = [r for r in rows if r["figure"] != "defaults"]
    for tag in ("old", "new"):
        gaps = [float(r[f"gap_{tag}"]) for r in fig]
        secs = [float(r[f"seconds_{tag}"]) for r in fig]
        d = next(r for r in rows if r["figure"] == "defaults")
        print(
            f"{tag}: defaults gap {float(d[f'gap_{tag}']):.3e} in {float(d[f'seconds_{tag}']):.2f} s; "
            f"{len(fig)} figure points: gap mean {statistics.mean(gaps):.3e}, "
            f"median {statistics.median(gaps):.3e}, max {max(gaps):.3e}; "
            f"seconds total {sum(secs):.1f}, max {max(secs):.2f}"
        )
    tighter = sum(float(r["gap_new"]) <= float(r["gap_old"]) for r in fig)
    print(f"new gap <= old gap at {tighter} of {len(fig)} figure points")
    if out:
        with open(out, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


def budget_cases() -> None:
    """Run each budget case in a fresh process and print its time, memory and gap."""
    print("\nbudget cases (each in a fresh process):")
    for name, changes in BUDGET_CASES.items():
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, json.dumps(changes)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        r = json.loads(out.strip().splitlines()[-1])
        print(
            f"  {name:24s} {r['seconds']:6.1f} s  peak RSS {r['peak_rss_mb']:7.0f} MB  "
            f"gap {r['gap']:.2e}  lattice {r['lattice']}  valid {r['valid']}"
        )


if __name__ == "__main__":
    main()
