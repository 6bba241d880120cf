"""Exact scheduling of one frame over random placements in the 1 km square, QoS binding.

Run:  python bench/network/bench_network_schedule.py [--count 1000] [--seed 0] [--csv F]
                                             [--methods auto milp] [--time-limit S]
                                             [--trajectory straight|hover]
      python bench/network/bench_network_schedule.py --summarize F.csv   (the figures of a CSV)

Placement ``i`` (``numpy.random.default_rng(seed + i)``): K and J uniform in 1..8,
users uniform in the square, a frame centre ``c`` uniform in [200, 800]^2 m, the J
targets uniform in the disc of 0.9 sensing radii around ``c`` (redrawn outside the
square), Gamma = 2e-5 (radius 280 m), one frame of N_L = 80 slots of 0.25 s. The
trajectory is a straight flight through ``c`` in a random direction, of random
length up to what V_max allows; with ``--trajectory hover`` it flies to ``c`` in 20
slots, hovers over ``c`` for 40 and flies on in 20 (the shape of fly-hover-fly, whose
hovering slots ``"auto"`` merges), its length again up to what V_max allows. The QoS is made to bind: with ``f_k`` the users'
frame rates of the schedule without QoS (the assignment problem) and ``hi`` half of
the smaller of the equal split and the weakest user's rate when served in every
slot, ``min_rate = f_min + u (hi - f_min)``, ``u`` uniform in [0.05, 1]; placements
with ``hi <= f_min`` are redrawn (the next seed of the row's stream).

Per placement and method: seconds of :func:`ipsac.network.schedule` (wall clock,
this process), whether the frame was proved optimal (``mip_gap <= MIP_GAP``), the
gap and the rate. Prints, per method, the median, 99th percentile and worst time
and the number proved. ``--time-limit`` is the scheduler's optional wall-clock
safety stop (off by default); a frame it stops is counted as not proved.
"""

from __future__ import annotations

import argparse
import csv
import math
import time

import numpy as np

from ipsac import InfeasibleError
from ipsac.network import Scenario, schedule
from ipsac.network.schedule import MIP_GAP, slot_rates

AREA = 1000.0
GAMMA = 2e-5


def _path(sc, shape: str):
    line = np.linspace(0.0, 1.0, sc.num_slots)[:, None]
    if shape == "hover":
        n = sc.num_slots
        line = np.concatenate(
            [
                np.linspace(0.0, 0.5, n // 4),
                np.full(n - 2 * (n // 4), 0.5),
                np.linspace(0.5, 1.0, n // 4),
            ]
        )[:, None]
    return sc.start_xy + (sc.end_xy - sc.start_xy) * line


def placement(seed: int, shape: str = "straight"):
    """(scenario with binding QoS, trajectory (80, 2), draws) for one seed's stream."""
    rng = np.random.default_rng(seed)
    base = Scenario(gain_threshold=GAMMA, duration=20.0, frame_length=20.0, slot=0.25)
    radius = 0.9 * float(base.sensing_radius.min())
    for draw in range(1, 50):
        k, j = (int(v) for v in rng.integers(1, 9, 2))
        users = rng.uniform(0.0, AREA, (k, 2))
        c = rng.uniform(200.0, 800.0, 2)
        targets = []
        while len(targets) < j:
            r, phi = radius * math.sqrt(rng.random()), 2 * math.pi * rng.random()
            v = c + r * np.array([math.cos(phi), math.sin(phi)])
            if np.all((v >= 0) & (v <= AREA)):
                targets.append(v)
        phi = 2 * math.pi * rng.random()
        moves = (base.num_slots - 1) / 2 if shape == "straight" else base.num_slots // 4 - 1
        half = rng.uniform(0.0, 0.99) * base.max_speed * base.slot * moves
        d = half * np.array([math.cos(phi), math.sin(phi)])
        sc = base.replace(
            users=users.tolist(),
            targets=np.array(targets).tolist(),
            start=tuple(c - d),
            end=tuple(c + d),
            min_rate=0.0,
        )
        q = _path(sc, shape)
        try:
            free = schedule(sc, q).user_frame_rates[0]
        except InfeasibleError:
            continue
        rc = slot_rates(sc, q)[0]
        hi = 0.5 * min(free.sum() / k, float(rc.mean(axis=0).min()))
        lo = float(free.min())
        if hi <= lo:
            continue
        return sc.replace(min_rate=lo + rng.uniform(0.05, 1.0) * (hi - lo)), q, draw
    raise RuntimeError(f"seed {seed}: no placement with a binding QoS in 49 draws")


def run(sc, q, method, time_limit):
    t0 = time.perf_counter()
    try:
        s = schedule(sc, q, method=method, time_limit=time_limit)
    except InfeasibleError:
        return {
            "seconds": time.perf_counter() - t0,
            "status": "infeasible",
            "mip_gap": math.nan,
            "average_rate": math.nan,
            "how": "",
        }
    sec = time.perf_counter() - t0
    return {
        "seconds": sec,
        "status": "proved"
        if s.mip_gap <= MIP_GAP and s.method[0] in ("milp", "assignment")
        else "gap",
        "mip_gap": s.mip_gap,
        "average_rate": s.average_rate,
        "how": s.method[0],
    }


def summary(rows, method):
    mine = [r for r in rows if r["method"] == method and r["status"] != "infeasible"]
    if not mine:
        return f"{method}: no feasible placement"
    sec = np.array([r["seconds"] for r in mine])
    proved = sum(r["status"] == "proved" for r in mine)
    return (
        f"{method}: {len(mine)} feasible frames, median {np.median(sec):.3f} s, p99 "
        f"{np.percentile(sec, 99):.3f} s, worst {sec.max():.3f} s; proved optimal {proved} of {len(mine)}; "
        f"largest gap {max(r['mip_gap'] for r in mine):.3g}"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, nargs="+", help="these seeds instead of --seed/--count")
    ap.add_argument("--methods", nargs="+", default=["auto", "milp"])
    ap.add_argument("--time-limit", type=float, default=None)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--trajectory", choices=("straight", "hover"), default="straight")
    ap.add_argument(
        "--summarize", metavar="CSV", help="print the figures of a CSV this script wrote"
    )
    args = ap.parse_args(argv)
    if args.summarize:
        with open(args.summarize, newline="") as fh:
            rows = [
                {**r, "seconds": float(r["seconds"]), "mip_gap": float(r["mip_gap"])}
                for r in csv.DictReader(fh)
            ]
        done = {r["seed"] for r in rows if r["method"] == args.methods[-1]}
        rows = [r for r in rows if r["seed"] in done]  # placements every method finished
        print(f"{len(done)} placements")
        for method in args.methods:
            print(summary(rows, method))
        return
    rows = []
    fields = [
        "index",
        "seed",
        "draw",
        "K",
        "J",
        "min_rate",
        "method",
        "seconds",
        "status",
        "mip_gap",
        "average_rate",
        "how",
    ]
    fh = open(args.csv, "w", newline="") if args.csv else None
    writer = csv.DictWriter(fh, fieldnames=fields) if fh else None
    if writer:
        writer.writeheader()
    try:
        seeds = args.seeds or [args.seed + i for i in range(args.count)]
        for i, seed in enumerate(seeds):
            sc, q, draw = placement(seed, args.trajectory)
            for method in args.methods:
                row = {
                    "index": i,
                    "seed": seed,
                    "draw": draw,
                    "K": sc.num_users,
                    "J": sc.num_targets,
                    "min_rate": sc.min_rate,
                    "method": method,
                    **run(sc, q, method, args.time_limit),
                }
                rows.append(row)
                if writer:
                    writer.writerow(row)
                    fh.flush()
    finally:
        if fh:
            fh.close()
    for method in args.methods:
        print(summary(rows, method))


if __name__ == "__main__":
    main()
