"""Benchmark of the network bound and of the ``optimal`` scheme.

``python bench/network/bench_network_bound.py resolution``
    On the defaults: the frame-by-frame bound against the cell side of its final
    lattice (time, peak memory of the DP arrays, bound, gap to the best rate found),
    with the multipliers chosen once on the coarse lattice; ``--method`` cells, triangles
    (``--triangles``) or faces (default; ``h`` is then the lines' spacing and a slot
    ``V_max dt / h`` hops, ``--directions`` families of lines, ``--rotations`` copies).

``python bench/network/bench_network_bound.py gap``
    On the defaults: the default bound (frames chained; time, peak memory) and what
    the frame-by-frame bound's gap is made of, one ingredient changed at a time: one
    rotation, no QoS, true rates at the face centres (a diagnostic, not a bound), 6
    line directions, 4 rotations, lines half as far apart (``--skip 6 4 lines``
    leaves the slow ones out).

``python bench/network/bench_network_bound.py refine``
    On the defaults: step 11, the chain on faces ``V_max dt / r`` apart pruned by the
    default bound's chain, for ``--factors`` r and ``--gap-tols`` (theta = the best
    rate times ``1 + gap_tol``): the refined value, the bound, its gap to the best
    rate, the fine faces built, the coarse states kept, wall and CPU seconds and the
    peak memory of the refinement (``--workers`` threads).

``python bench/network/bench_network_bound.py schemes``
    On the defaults: every scheme's rate, time and distance to the bound
    (``--refine r --gap-tol g``: ``optimal`` refines its certificate so).

``python bench/network/bench_network_bound.py figures``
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

import numpy as np

from ipsac.network import Scenario, model
from ipsac.network.certificate import certify as B
from ipsac.network.certificate.cells import CellRewards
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


def _final(sc, method, h, directions, angle=0.0):
    """The final lattice of ``method`` with cell / line spacing ``h``, its rewards and its DP."""
    if method == "faces":
        lat = B.face_lattice(sc, h, directions, angle=angle)
        return lat, B.face_rewards(sc, lat), B.face_bound, f"{lat.size} faces, {lat.hops} hop(s)"
    lat = B.cell_lattice(sc, h)
    fn = B.triangle_bound if method == "triangles" else B.lagrangian_bound
    return lat, B.cell_rewards(sc, lat), fn, f"{lat.shape[0]} x {lat.shape[1]} cells"


def _evaluate(sc, kinds, method, h, directions, rewards=None, rotations=1):
    """Each frame's smallest bound over its multipliers and (faces) the rotated families, as certify."""
    angles = [
        k * np.pi / (directions * rotations) for k in range(rotations if method == "faces" else 1)
    ]
    parts = [np.inf] * len(kinds)
    for angle in angles:
        lat, rw, fn, label = _final(sc, method, h, directions, angle)
        if rewards is not None:
            rw = rewards(sc, lat, rw)
        for i, (kind, _weight, lams) in enumerate(kinds):
            a = sc.start_xy if kind in ("first", "only") else None
            b = sc.end_xy if kind in ("last", "only") else None
            parts[i] = min(
                [parts[i]] + [fn(sc, lat, lam, start=a, end=b, rewards=rw) for lam in lams]
            )
    value = sum(w * v for (_, w, _), v in zip(kinds, parts)) / sc.num_frames
    return value, parts, label + (f", {rotations} rotations" if len(angles) > 1 else "")


def _kinds(sc, nb, method):
    # the multipliers certify uses: the coarse dual's, and on faces also zero
    return [
        (p.kind, p.weight, [p.multipliers] + ([0 * p.multipliers] if method == "faces" else []))
        for p in nb.parts
    ]


def resolution(args) -> None:
    sc = Scenario()
    t0, c0 = time.perf_counter(), time.process_time()
    nb = B.certify(sc, sc.step, iterations=args.iterations, method="cells")
    t_dual, c_dual = time.perf_counter() - t0, time.process_time() - c0
    best = args.best
    print(f"dual on h = {sc.step:g} m: {t_dual:.1f} s (CPU {c_dual:.1f} s), bound {nb.value:.6f}")
    kinds = _kinds(sc, nb, args.method)
    what = {
        "cells": "cell",
        "triangles": "triangle",
        "faces": f"face ({args.directions} directions)",
    }[args.method]
    print(f"| h [m] | lattice | {what} DP [s] (CPU) | peak memory [MB] | bound | gap to best |")
    print("|---|---|---|---|---|---|")
    for div in args.divisions:
        h = sc.step / div
        tracemalloc.start()
        t, c = time.perf_counter(), time.process_time()
        value, _, label = _evaluate(
            sc, kinds, args.method, h, args.directions, rotations=args.rotations
        )
        sec, cpu = time.perf_counter() - t, time.process_time() - c
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        gap = f"{(value - best) / best:.2%}" if best else "-"
        print(
            f"| {h:.4g} | {label} | {sec:.1f} ({cpu:.1f}) | {peak:.0f} | {value:.6f} | {gap} |",
            flush=True,
        )


def _centre_rewards(sc, lat, rw):
    """Diagnostic only (NOT a bound): the true rates at each face's centre instead of its optimistic ones."""
    ri = model.isac_rate(sc, lat.centers)  # (F, K, J)
    isac = np.where(np.isnan(ri), -np.inf, ri).transpose(1, 2, 0)
    return CellRewards(
        comm=model.comm_rate(sc, lat.centers).T,
        isac=isac,
        comm_out=rw.comm_out,
        isac_out=rw.isac_out,
    )


def gap(args) -> None:
    """What the default bound's gap consists of: one ingredient changed at a time."""
    sc = Scenario()
    t, c = time.perf_counter(), time.process_time()
    tracemalloc.start()
    nb = B.certify(sc)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    sec, cpu = time.perf_counter() - t, time.process_time() - c
    best = args.best

    def row(label, value, parts=None):
        g = f"{(value - best) / best:.2%}" if best else "-"
        extra = "" if parts is None else " / ".join(f"{v:.4f}" for v in parts)
        print(f"| {label} | {value:.6f} | {g} | {extra} |", flush=True)

    print(f"default certify: {sec:.1f} s (CPU {cpu:.1f} s), peak traced memory {peak:.0f} MB")
    print("| variant | bound | gap to best | first / middle / last |")
    print("|---|---|---|---|")
    row("default: frames chained (faces, 4 directions, lines V dt apart, 2 rotations)", nb.value)
    kinds = _kinds(sc, nb, "faces")
    # the ingredients below are measured frame by frame (step 1), as before the chaining
    v, parts, _ = _evaluate(sc, kinds, "faces", None, 4, rotations=2)
    row("frame by frame, 2 rotations", v, parts)
    v, parts, _ = _evaluate(sc, kinds, "faces", None, 4)
    row("frame by frame, 1 rotation", v, parts)
    nq = sc.replace(min_rate=0.0)
    v, parts, _ = _evaluate(
        nq, [(k, w, [0 * lams[0]]) for k, w, lams in kinds], "faces", None, 4, rotations=2
    )
    row("no QoS (R_th = 0, lambda = 0)", v, parts)
    v, parts, _ = _evaluate(sc, kinds, "faces", None, 4, rewards=_centre_rewards, rotations=2)
    row("true rates at face centres (diagnostic, not a bound)", v, parts)
    for label, h, m, r in (
        ("6 directions, 1 rotation", None, 6, 1),
        ("4 rotations", None, 4, 4),
        ("lines V dt / 2 apart (2 hops), 1 rotation", sc.step / 2, 4, 1),
    ):
        if label.split()[0] in args.skip:
            continue
        v, parts, _ = _evaluate(sc, kinds, "faces", h, m, rotations=r)
        row(label, v, parts)


def refine(args) -> None:
    sc = Scenario()
    best = args.best
    if best is None:
        best = solve(sc, "optimal", certify=False).average_rate
    t, c = time.perf_counter(), time.process_time()
    nb = B.certify(sc)
    print(
        f"default bound {nb.value:.4f} (gap {(nb.value - best) / best:.2%}; {time.perf_counter() - t:.0f} s, "
        f"CPU {time.process_time() - c:.0f} s); best rate {best:.4f}",
        flush=True,
    )
    print(
        "| faces apart | theta | refined | bound | gap | fine faces | coarse states kept | wall | CPU | peak memory |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for factor in args.factors:
        for tol in args.gap_tols:
            theta = best * (1.0 + tol)
            tracemalloc.start()
            t, c = time.perf_counter(), time.process_time()
            got = B.refine_bound(sc, nb, theta, factor, workers=args.workers)
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            r = got.refined
            print(
                f"| V_max dt / {factor} | {theta:.4f} | {r['value'] if r['value'] > theta else float('nan'):.4f} "
                f"| {got.value:.4f} | {(got.value - best) / best:.2%} | {r['faces']} | {r['kept']:.2%} "
                f"| {wall:.0f} s | {cpu:.0f} s | {peak / 2**20:.0f} MB |",
                flush=True,
            )


def _row(label, sc, schemes, optimal_kw=None):
    rates = {}
    times = {}
    bound = None
    for name in schemes:
        t, c = time.perf_counter(), time.process_time()
        try:
            sol = solve(sc, name, **((optimal_kw or {}) if name == "optimal" else {}))
        except Exception as exc:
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
            cells.append(
                f"{r:.4f}, {(bound - r) / r:.2%} ({times[name][0]:.0f} s, CPU {times[name][1]:.0f} s)"
            )
    print(
        f"| {label} | {bound if bound is None else f'{bound:.4f}'} | " + " | ".join(cells) + " |",
        flush=True,
    )


def schemes_table(args, points) -> None:
    names = [
        s
        for s in ("optimal", "penalty-sca", "low-complexity", "fly-hover-fly", "straight-flight")
        if s in SCHEMES and s not in args.skip
    ]
    print(
        "| point | bound | " + " | ".join(f"{n}: rate, gap to bound (time)" for n in names) + " |"
    )
    print("|---|---|" + "---|" * len(names))
    kw = dict(refine=args.refine, gap_tol=args.gap_tol) if args.refine > 1 else {}
    for label, changes in points.items():
        _row(label, Scenario().replace(**changes), names, kw)


def _parser() -> argparse.ArgumentParser:
    """The command line of :func:`main`."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["resolution", "gap", "refine", "schemes", "figures"])
    ap.add_argument(
        "--divisions",
        type=int,
        nargs="+",
        default=[1, 2, 3, 4],
        help="final lattices with h = V_max dt / d",
    )
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument(
        "--triangles",
        action="store_true",
        help="resolution: evaluate on triangles (--method triangles)",
    )
    ap.add_argument(
        "--method",
        choices=B.METHODS,
        default=None,
        help="resolution: final evaluation (default faces; h = line spacing, V dt / h hops)",
    )
    ap.add_argument(
        "--directions", type=int, default=4, help="resolution: line families of the faces"
    )
    ap.add_argument(
        "--rotations", type=int, default=2, help="resolution: rotated copies of the faces' families"
    )
    ap.add_argument("--best", type=float, default=None, help="best known rate, for the gap column")
    ap.add_argument("--skip", nargs="*", default=[], help="schemes to leave out")
    ap.add_argument("--only", nargs="*", default=None, help="figure points to run (labels)")
    ap.add_argument(
        "--factors", type=int, nargs="+", default=[2, 3, 4], help="refine: faces V_max dt / r apart"
    )
    ap.add_argument(
        "--gap-tols",
        type=float,
        nargs="+",
        default=[0.0, 0.0099],
        help="refine: theta = best rate (1 + gap_tol)",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=1,
        help="refine: threads of the refined DP (on 2 cores, 2 were slower)",
    )
    ap.add_argument(
        "--refine", type=int, default=1, help="schemes/figures: optimal's refine factor"
    )
    ap.add_argument("--gap-tol", type=float, default=0.0, help="schemes/figures: optimal's gap_tol")
    return ap


def main(argv=None) -> None:
    args = _parser().parse_args(argv)
    args.method = args.method or ("triangles" if args.triangles else "faces")
    if args.what == "resolution":
        resolution(args)
    elif args.what == "gap":
        gap(args)
    elif args.what == "refine":
        refine(args)
    elif args.what == "schemes":
        schemes_table(args, {"defaults": {}})
    else:
        pts = FIGURE_POINTS if args.only is None else {k: FIGURE_POINTS[k] for k in args.only}
        schemes_table(args, pts)


if __name__ == "__main__":
    main()
