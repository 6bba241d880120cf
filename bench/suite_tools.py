"""Regenerate a benchmark suite and its leaderboard: the shared part of
``bench/letter/make_suite.py`` and ``bench/network/make_suite.py``.

Solves every scenario of the model's ``suite_recipe()`` with every built-in scheme
(default options), validates each solution, and writes:

- ``src/ipsac/<model>/data/suite-<version>.json``: each scenario with its best validated
  rate, the scheme that reached it, the certified upper bound (``optimal``'s
  certificate) and every scheme's rate;
- ``bench/results/<model>_suite.csv`` and ``.md``: the leaderboard (rate, gap to the
  certificate and seconds of every scheme on every scenario).

The certificate is rigorous; the script checks that it is at least every validated rate.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _model(model: str):
    """(suite module, SCHEMES, solve, validate, params key, certificate bound of a solution)."""
    if model == "letter":
        import ipsac

        def bound(sol):
            return None if sol.certificate is None else float(sol.certificate.upper_bound)

        # (SP2)'s "upper-bound" drops the endpoint constraint (P1d): a relaxation, not a
        # solution of (P1), so it is neither scored nor a best known rate.
        return (
            importlib.import_module("ipsac.letter.suite"),
            tuple(s for s in ipsac.SCHEMES if s != "upper-bound"),
            ipsac.solve,
            ipsac.validate,
            "params",
            bound,
        )
    from ipsac import network

    def bound(sol):
        return None if sol.certificate is None else float(sol.certificate["upper_bound"])

    return (
        importlib.import_module("ipsac.network.suite"),
        network.SCHEMES,
        network.solve,
        network.validate_network,
        "scenario",
        bound,
    )


def solve_entry(model: str, name: str) -> dict:
    import ipsac
    from ipsac.core.errors import IpsacError

    suite, schemes, solve, validate, key, bound_of = _model(model)
    recipe = {n: (p, tags) for n, p, tags in suite.suite_recipe()}
    params, tags = recipe[name]
    rates, seconds, notes = {}, {}, {}
    bound = math.nan
    for scheme in schemes:
        t0 = time.perf_counter()
        try:
            sol = solve(params, scheme)
            report = validate(sol)
            rates[scheme] = float(report.recomputed_rate) if report.ok else math.nan
            if not report.ok:
                notes[scheme] = "invalid"
            if scheme == "optimal" and bound_of(sol) is not None:
                bound = bound_of(sol)
        except IpsacError as exc:
            rates[scheme] = math.nan
            notes[scheme] = f"{type(exc).__name__}: {str(exc)[:120]}"
        seconds[scheme] = time.perf_counter() - t0
        print(
            f"  {name} {scheme}: {rates[scheme]:.6f} in {seconds[scheme]:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    valid = {k: v for k, v in rates.items() if math.isfinite(v)}
    best_scheme = max(valid, key=valid.get) if valid else ""
    return {
        "name": name,
        "tags": list(tags),
        key: params.to_dict(),
        "best_rate": valid.get(best_scheme, math.nan),
        "best_scheme": best_scheme,
        "certified_bound": bound,
        "rates": rates,
        "seconds": seconds,
        "notes": notes,
        "ipsac": ipsac.__version__,
    }


def main(model: str, argv: list[str] | None = None) -> int:
    suite, schemes, *_ = _model(model)
    ap = argparse.ArgumentParser(
        description=f"Regenerate the {model} benchmark suite and its leaderboard."
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--only", default="", help="comma-separated scenario names (others kept from the file)"
    )
    args = ap.parse_args(argv)
    names = [n for n, _, _ in suite.suite_recipe()]
    todo = [n for n in args.only.split(",") if n] or names
    out = ROOT / "src" / "ipsac" / model / "data" / f"suite-{suite.SUITE_VERSION}.json"
    board = ROOT / "bench" / "results" / f"{model}_suite.json"
    old = {e["name"]: e for e in json.loads(board.read_text())} if board.exists() else {}
    with ProcessPoolExecutor(args.workers) as pool:
        done = dict(zip(todo, pool.map(partial(solve_entry, model), todo)))
    entries = [done.get(n) or old[n] for n in names if n in done or n in old]
    missing = [n for n in names if n not in done and n not in old]
    for e in entries:
        worst = max((v for v in e["rates"].values() if math.isfinite(v)), default=-math.inf)
        if not (e["certified_bound"] >= worst and math.isfinite(e["certified_bound"])):
            raise SystemExit(
                f"{e['name']}: certificate {e['certified_bound']} is not above every validated rate {worst}"
            )
    keep = (
        "name",
        "tags",
        "params",
        "scenario",
        "best_rate",
        "best_scheme",
        "certified_bound",
        "rates",
    )
    data = {
        "format": f"ipsac-{model}-suite/1",
        "version": suite.SUITE_VERSION,
        "entries": [{k: e[k] for k in keep if k in e} for e in entries],
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1) + "\n")
    board.write_text(json.dumps(entries, indent=1) + "\n")
    write_leaderboard(model, schemes, entries)
    print(
        f"wrote {out.relative_to(ROOT)} ({len(entries)} scenarios)"
        + (f"; not yet solved: {', '.join(missing)}" if missing else ""),
        file=sys.stderr,
    )
    return 0


def write_leaderboard(model: str, schemes, entries: list[dict]) -> None:
    res = ROOT / "bench" / "results"
    rows = []
    for e in entries:
        b = e["certified_bound"]
        for s in schemes:
            r = e["rates"].get(s, math.nan)
            rows.append(
                {
                    "scenario": e["name"],
                    "scheme": s,
                    "rate": r,
                    "gap": (b - r) / r if math.isfinite(r) and r > 0 else math.nan,
                    "seconds": e.get("seconds", {}).get(s, math.nan),
                    "note": e.get("notes", {}).get(s, ""),
                }
            )
    with open(res / f"{model}_suite.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"### The {model} suite",
        "",
        f"Generated by `python bench/{model}/make_suite.py`: every built-in scheme (default",
        f"options) on each of the {len(entries)} scenarios of the suite; gap = (certificate - rate) / rate; seconds are wall-clock on the machine that ran it.",
        "",
        "| scheme | valid | mean gap | worst gap | mean seconds |",
        "|---|---:|---:|---:|---:|",
    ]
    for s in schemes:
        mine = [r for r in rows if r["scheme"] == s]
        gaps = [r["gap"] for r in mine if math.isfinite(r["gap"])]
        secs = [r["seconds"] for r in mine if math.isfinite(r["seconds"])]
        if gaps:
            lines.append(
                f"| {s} | {len(gaps)}/{len(mine)} | {100 * sum(gaps) / len(gaps):.4f}% | "
                f"{100 * max(gaps):.4f}% | {sum(secs) / max(len(secs), 1):.2f} |"
            )
        else:
            lines.append(f"| {s} | 0/{len(mine)} | - | - | - |")
    (res / f"{model}_suite.md").write_text("\n".join(lines) + "\n")
