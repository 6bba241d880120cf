"""Wall and CPU time of the journal's whole figure set (`ipsac network figures`, no cache).

Run:  python bench/network/bench_network_figures.py [--out DIR] [--only 3,4,...] [--quick] [--workers N] [--json]

Makes every figure of :mod:`ipsac.network.figures.make` one at a time (every scheme it
names, no task cache) and prints the wall-clock and CPU seconds of each and of the
whole set. CPU seconds count this process and its finished worker processes; on a
shared machine the wall time is inflated by the other users' load, the CPU time
much less. ``--out DIR`` keeps the files (e.g. ``docs/figures/network``); by default
they go to a temporary directory.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

from ipsac.network.figures.make import NETWORK_FIGURE_KEYS, make_network_figures


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run(out: Path, keys, quick: bool, workers) -> dict:
    rows = []
    wall0, cpu0 = time.perf_counter(), _cpu()
    for key in keys:
        t, c = time.perf_counter(), _cpu()
        # every figure but the last rewrites claims.md with what is there so far
        make_network_figures(
            out, only=key, quick=quick, workers=workers, progress=False, cache_dir=None
        )
        rows.append(
            {"figure": key, "wall_seconds": time.perf_counter() - t, "cpu_seconds": _cpu() - c}
        )
        print(
            f"  {key:>3}: {rows[-1]['wall_seconds']:7.1f} s wall, {rows[-1]['cpu_seconds']:7.1f} s CPU",
            flush=True,
        )
    return {
        "cores": os.cpu_count(),
        "quick": quick,
        "workers": workers,
        "figures": rows,
        "wall_seconds": time.perf_counter() - wall0,
        "cpu_seconds": _cpu() - cpu0,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="keep the files in this directory")
    ap.add_argument(
        "--only", default=None, help=f"comma-separated subset of {','.join(NETWORK_FIGURE_KEYS)}"
    )
    ap.add_argument(
        "--quick", action="store_true", help="the quick figures (coarse axes, 1 s slots)"
    )
    ap.add_argument("--workers", type=int, default=None, help="local processes (default: all CPUs)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    keys = args.only.split(",") if args.only else list(NETWORK_FIGURE_KEYS)
    print(
        f"ipsac network figures ({'quick' if args.quick else 'full'}; figures {','.join(keys)}; "
        f"workers={args.workers or os.cpu_count()}; no cache)",
        flush=True,
    )
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        out = run(Path(args.out), keys, args.quick, args.workers)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            out = run(Path(tmp), keys, args.quick, args.workers)
    if args.json:
        print(json.dumps(out, indent=2))
    print(
        f"total: {out['wall_seconds']:.1f} s wall, {out['cpu_seconds']:.1f} s CPU on "
        f"{out['cores']} cores (shared machine: the wall time includes others' load)"
    )


if __name__ == "__main__":
    main()
