"""Benchmark the network model's benchmarks (SF, FHF) and its exact scheduling.

Run:  python bench/network/bench_network.py [--repeat N] [--json]

Prints (1) seconds of SF and FHF on the journal's defaults (median of N warm runs),
(2) the exact scheduling's time per frame (assignment problem vs MILP) on the SF
trajectory, (3) growth with the flight time T = 40 ... 320 s (N = 160 ... 1280
slots) and (4) with K and J (extra users and targets drawn around the defaults,
seeded). Wall-clock and CPU seconds of this process are both shown; SF is infeasible for long T: its first frame ends before a target is
in reach. Timings on a shared machine are inflated by its other load.
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import time

import numpy as np

from ipsac import InfeasibleError
from ipsac.network import Scenario, schedule, solve
from ipsac.network.schemes.benchmarks import straight_flight_trajectory

CPU: dict[int, float] = {}  # id of the last timed call -> median CPU seconds


def _time(fn, repeat):
    """Median wall-clock seconds of ``repeat`` warm runs (CPU seconds in ``CPU[-1]``)."""
    fn()  # warm-up
    runs, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU[-1] = statistics.median(cpu)
    return statistics.median(runs)


def _time_or_none(fn, repeat):
    try:
        return _time(fn, repeat)
    except InfeasibleError:
        return None


def _fmt(sec):
    return "infeasible" if sec is None else f"{sec:.3f}"


def _scaled(k: int, j: int, seed: int = 1) -> Scenario:
    """Defaults with K users and J targets: the default ones first, then seeded extras."""
    rng = np.random.default_rng(seed)
    base = Scenario()
    users = list(base.users)[:k] + [
        tuple(p) for p in rng.uniform([250, 380], [550, 470], (max(k - 4, 0), 2))
    ]
    targets = list(base.targets)[:j] + [
        tuple(p) for p in rng.uniform([340, 120], [460, 170], (max(j - 4, 0), 2))
    ]
    return base.replace(users=users, targets=targets)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out: dict = {"defaults": {}, "per_frame": {}, "duration": [], "size": []}
    sc = Scenario()
    for scheme in ("straight-flight", "fly-hover-fly"):
        sol = solve(sc, scheme)
        out["defaults"][scheme] = {
            "seconds": _time(functools.partial(solve, sc, scheme), args.repeat),
            "cpu_seconds": CPU[-1],
            "average_rate": sol.average_rate,
            "scheduling": sol.info["scheduling_methods"],
        }
    q = straight_flight_trajectory(sc)
    for label, s in (("QoS (R_th = 0.25)", sc), ("no QoS", sc.replace(min_rate=0.0))):
        for method in ("auto", "milp"):
            sched = schedule(s, q, method=method)
            sec = _time(functools.partial(schedule, s, q, method=method), args.repeat)
            out["per_frame"][f"{label}, {method}"] = {
                "seconds_per_frame": sec / s.num_frames,
                "cpu_seconds_per_frame": CPU[-1] / s.num_frames,
                "methods": list(sched.method),
                "average_rate": sched.average_rate,
            }
    for duration in (40.0, 80.0, 160.0, 320.0):
        s = sc.replace(duration=duration)
        row = {"T": duration, "N": s.num_slots}
        for scheme in ("straight-flight", "fly-hover-fly"):
            row[scheme] = _time_or_none(functools.partial(solve, s, scheme), 1)
        out["duration"].append(row)
    for k, j in ((2, 2), (4, 4), (6, 4), (4, 6), (8, 8)):
        s = _scaled(k, j)
        row = {"K": k, "J": j}
        for scheme in ("straight-flight", "fly-hover-fly"):
            row[scheme] = _time_or_none(functools.partial(solve, s, scheme), 1)
        out["size"].append(row)
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print("defaults (K = J = 4, N = 320, exact scheduling)")
    for scheme, r in out["defaults"].items():
        print(
            f"  {scheme:<16} {r['seconds']:.3f} s (CPU {r['cpu_seconds']:.3f} s)   rate {r['average_rate']:.6f} bit/s/Hz   "
            f"frames: {', '.join(r['scheduling'])}"
        )
    print("exact scheduling of the SF trajectory, seconds per frame (N_L = 80 slots)")
    for label, r in out["per_frame"].items():
        print(
            f"  {label:<24} {r['seconds_per_frame'] * 1e3:8.2f} ms (CPU {r['cpu_seconds_per_frame'] * 1e3:.2f} ms)"
            f"   ({', '.join(r['methods'])})"
        )
    print("growth with T (T_L = 20 s, dt = 0.25 s): seconds")
    print("  T [s]   N     SF       FHF")
    for r in out["duration"]:
        print(
            f"  {r['T']:<6g} {r['N']:<5d} {_fmt(r['straight-flight'])}   {_fmt(r['fly-hover-fly'])}"
        )
    print("growth with K, J (T = 80 s): seconds")
    print("  K  J   SF       FHF")
    for r in out["size"]:
        print(f"  {r['K']}  {r['J']}   {_fmt(r['straight-flight'])}   {_fmt(r['fly-hover-fly'])}")


if __name__ == "__main__":
    main()
