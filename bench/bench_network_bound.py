"""Benchmark of the network bound and of the ``optimal`` scheme.

``python bench/bench_network_bound.py resolution``
    On the defaults: the bound against the cell side of its final lattice (time,
    peak memory of the DP arrays, bound, gap to the best rate found), with the
    multipliers chosen once on the coarse lattice (``--triangles``: the triangle
    refinement of ``ipsac.network.bound``).

``python bench/bench_network_bound.py schemes``
    On the defaults: every scheme's rate, time and distance to the bound.

``python bench/bench_network_bound.py figures``
    The same at the points of the journal's figures that fix their parameters
    (Fig. 3: Gamma in {0, 2e-5, 6e-5, 12e-5} at T = 40 s, T_L = 20 s; Fig. 5/7:
    T_L in {40, 10, 5} s at T = 40 s; Fig. 9: path-loss exponent 4, Gamma = 8e-9;
    Fig. 4/6/8 at the defaults' T = 80 s: Gamma in {2e-5, 1e-4}, T_L = 10 s, T = 160 s).

Timings: wall-clock and CPU seconds of this process (on a shared machine the
wall-clock is inflated by the other load).
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc

from ipsac.network import Scenario
from ipsac.network import bound as B
from ipsac.network.dispatch import SCHEMES, solve

FIGURE_POINTS = {
    "fig3 Gamma=0": dict(duration=40.0, frame_length=20.0, gain_threshold=0.0),
    "fig3 Gamma=2e-5": dict(duration=40.0, frame_length=20.0, gain_threshold=2e-5),
    "fig3 Gamma=6e-5": dict(duration=40.0, frame_length=20.0, gain_threshold=6e-5),
    "fig3 Gamma=12e-5": dict(duration=40.0, frame_length=20.0, gain_threshold=12e-5),
    "fig5/7 T_L=40": dict(duration=40.0, frame_length=40.0),
    "fig5 T_L=10": dict(duration=40.0, frame_length=10.0),
    "fig5 T_L=5": dict(duration=40.0, frame_length=5.0),
    "fig9 a=4": dict(duration=40.0, frame_length=20.0, pathloss_exponent=4.0, gain_threshold=8e-9),
    "fig4 Gamma=2e-5": dict(gain_threshold=2e-5),
    "fig4 Gamma=1e-4": dict(gain_threshold=1e-4),
    "fig6 T_L=10": dict(frame_length=10.0),
    "fig8 T=160": dict(duration=160.0),
}


def resolution(args) -> None:
    sc = Scenario()
    t0 = time.perf_counter()
    nb = B.upper_bound(sc, sc.step, iterations=args.iterations)
    t_dual = time.perf_counter() - t0
    best = args.best
    print(f"dual on h = {sc.step:g} m: {t_dual:.1f} s, bound {nb.value:.6f}")
    kinds = [(p.kind, p.weight, p.multipliers) for p in nb.parts]
    print(f"| h [m] | cells | {'triangle ' if args.triangles else ''}DP [s] (CPU) | peak memory [MB] | bound | "
          "gap to best |")
    print("|---|---|---|---|---|---|")
    for div in args.divisions:
        h = sc.step / div
        lat = B.cell_lattice(sc, h)
        tracemalloc.start()
        t, c = time.perf_counter(), time.process_time()
        rw = B.cell_rewards(sc, lat)
        total = 0.0
        for kind, weight, lam in kinds:
            a = sc.start_xy if kind in ("first", "only") else None
            b = sc.end_xy if kind in ("last", "only") else None
            fn = B.triangle_bound if args.triangles else B.lagrangian_bound
            total += weight * fn(sc, lat, lam, start=a, end=b, rewards=rw)
        sec, cpu = time.perf_counter() - t, time.process_time() - c
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        value = total / sc.num_frames
        gap = f"{(value - best) / best:.2%}" if best else "-"
        print(f"| {h:.4g} | {lat.shape[0]} x {lat.shape[1]} | {sec:.1f} ({cpu:.1f}) | {peak:.0f} | {value:.6f} | {gap} |",
              flush=True)


def _row(label, sc, schemes):
    rates = {}
    times = {}
    bound = None
    for name in schemes:
        t, c = time.perf_counter(), time.process_time()
        try:
            sol = solve(sc, name)
        except Exception as exc:  # noqa: BLE001 - a benchmark may be infeasible at a figure point
            rates[name], times[name] = None, (time.perf_counter() - t, time.process_time() - c)
            print(f"  {label}: {name} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        times[name] = (time.perf_counter() - t, time.process_time() - c)
        rates[name] = sol.average_rate
        if sol.certificate:
            bound = sol.certificate["upper_bound"]
    cells = []
    for name in schemes:
        r = rates[name]
        if r is None:
            cells.append("infeasible / failed")
        elif bound is None:
            cells.append(f"{r:.4f} ({times[name][0]:.0f} s, CPU {times[name][1]:.0f} s)")
        else:
            cells.append(f"{r:.4f}, {(bound - r) / r:.2%} ({times[name][0]:.0f} s, CPU {times[name][1]:.0f} s)")
    print(f"| {label} | {bound if bound is None else f'{bound:.4f}'} | " + " | ".join(cells) + " |", flush=True)


def schemes_table(args, points) -> None:
    names = [s for s in ("optimal", "penalty-sca", "low-complexity", "fly-hover-fly", "straight-flight")
             if s in SCHEMES and s not in args.skip]
    print("| point | bound | " + " | ".join(f"{n}: rate, gap to bound (time)" for n in names) + " |")
    print("|---|---|" + "---|" * len(names))
    for label, changes in points.items():
        _row(label, Scenario().replace(**changes), names)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["resolution", "schemes", "figures"])
    ap.add_argument("--divisions", type=int, nargs="+", default=[1, 2, 3, 4],
                    help="final lattices with h = V_max dt / d")
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--triangles", action="store_true", help="resolution: evaluate on triangles")
    ap.add_argument("--best", type=float, default=None, help="best known rate, for the gap column")
    ap.add_argument("--skip", nargs="*", default=[], help="schemes to leave out")
    ap.add_argument("--only", nargs="*", default=None, help="figure points to run (labels)")
    args = ap.parse_args(argv)
    if args.what == "resolution":
        resolution(args)
    elif args.what == "schemes":
        schemes_table(args, {"defaults": {}})
    else:
        pts = FIGURE_POINTS if args.only is None else {k: FIGURE_POINTS[k] for k in args.only}
        schemes_table(args, pts)


if __name__ == "__main__":
    main()
