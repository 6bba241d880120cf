"""Benchmark the schemes of ipsac.solve on the paper's defaults, and the DP's convergence.

Run:  python bench/letter/bench_schemes.py [--repeat N] [--json]

Prints (1) seconds per scheme (median of N warm runs) on the Section IV defaults,
(2) the lattice DP's time and rate as the lattice is refined, with and without the
continuous refinement, against the upper bound, and (3) the share of the solve
spent in the Python loops over frames and steps (Viterbi, max-plus chain, backtrack).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import statistics
import time

import ipsac
from ipsac.letter.schemes.optimal import dp_solve


def _time(fn, repeat):
    fn()  # warm-up (imports, caches)
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = measure(args.repeat)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    report(out, args.repeat)


def measure(repeat: int) -> dict:
    """Seconds and rates per scheme, the lattice refinement and the loops' profile."""
    p = ipsac.SystemParams()
    out: dict = {"schemes": {}, "lattice": [], "loops": {}}
    for scheme in ipsac.SCHEMES:
        sec = _time(lambda scheme=scheme: ipsac.solve(p, scheme), repeat)
        out["schemes"][scheme] = {"seconds": sec, "rate": ipsac.solve(p, scheme).average_rate}
    sec = _time(lambda: ipsac.solve(p, "optimal", certify=False), repeat)
    out["schemes"]["optimal (certify=False)"] = {
        "seconds": sec,
        "rate": ipsac.solve(p, "optimal", certify=False).average_rate,
    }
    ub = out["schemes"]["upper-bound"]["rate"]
    for step in (0.2, 0.1, 0.05, 0.025, 0.0125):
        t0 = time.perf_counter()
        dp = dp_solve(p, step)
        t_dp = time.perf_counter() - t0
        t0 = time.perf_counter()
        sol = ipsac.solve(p, "optimal", time_step=step, certify=False)
        t_opt = time.perf_counter() - t0
        out["lattice"].append(
            {
                "time_step": dp.lattice.dt,
                "dx": dp.lattice.dx,
                "cells": dp.lattice.size,
                "dp_seconds": t_dp,
                "dp_rate": dp.throughput / p.duration,
                "refined_seconds": t_opt,
                "refined_rate": sol.average_rate,
                "gap_to_upper_bound": (ub - sol.average_rate) / ub,
            }
        )
    out["loops"] = _profile_loops(p)
    return out


def _profile_loops(p: ipsac.SystemParams) -> dict:
    """Cumulative seconds inside the optimal scheme's loops, and their share of the solve."""
    prof = cProfile.Profile()
    prof.enable()
    ipsac.solve(p, "optimal")
    prof.disable()
    stats = pstats.Stats(prof)
    # cumulative time of optimal() and of each loop
    total = sum(v[3] for k, v in stats.stats.items() if k[2] == "optimal")
    loops = {}
    for name in ("viterbi", "dp_solve", "_trace", "_run_frame"):
        cum = sum(v[3] for k, v in stats.stats.items() if k[2] == name)
        loops[name] = {"seconds": cum, "share": cum / total if total else float("nan")}
    return loops


def report(out: dict, repeat: int) -> None:
    """Print the tables of :func:`measure`."""
    ub = out["schemes"]["upper-bound"]["rate"]
    print(f"Seconds per scheme on the paper's defaults (median of {repeat} warm runs)")
    print(f"{'scheme':<15}{'seconds':>10}{'rate [bit/s/Hz]':>18}")
    for k, v in out["schemes"].items():
        print(f"{k:<15}{v['seconds']:>10.4f}{v['rate']:>18.9f}")
    print(f"\nLattice refinement of the optimal scheme (upper bound {ub:.9f})")
    print(
        f"{'dt [s]':>8}{'dx [m]':>8}{'cells':>7}{'DP [s]':>9}{'DP rate':>14}{'total [s]':>11}"
        f"{'refined rate':>15}{'gap to UB':>11}"
    )
    for r in out["lattice"]:
        print(
            f"{r['time_step']:>8.4f}{r['dx']:>8.3f}{r['cells']:>7d}{r['dp_seconds']:>9.3f}"
            f"{r['dp_rate']:>14.9f}{r['refined_seconds']:>11.3f}{r['refined_rate']:>15.9f}"
            f"{r['gap_to_upper_bound']:>11.2e}"
        )
    print("\nTime inside the optimal scheme's loops (cumulative, default lattice)")
    for k, v in out["loops"].items():
        print(f"{k:<12}{v['seconds']:>8.3f} s  ({100 * v['share']:.0f}% of the solve)")


if __name__ == "__main__":
    main()
