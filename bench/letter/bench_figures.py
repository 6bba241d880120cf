"""Wall time of the full `ipsac figures` (every figure, every scheme, no cache).

Run:  python bench/letter/bench_figures.py [--only 2a,2b,...] [--json]

Times make_figures serially (workers=1) and on all cores (workers=None), each in a
fresh temporary directory without a task cache, and prints both and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from ipsac.letter.figures.make import make_figures


def _run(workers, only):
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = make_figures(tmp, only=only, workers=workers, progress=False, cache_dir=None)
        return time.perf_counter() - t0, len(paths)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated subset of 2a,2b,2c,3,trajectory")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    serial, n_files = _run(1, args.only)
    parallel, _ = _run(None, args.only)
    out = {
        "cores": os.cpu_count(),
        "files": n_files,
        "serial_seconds": serial,
        "parallel_seconds": parallel,
        "speedup": serial / parallel,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"ipsac figures ({n_files} files, every scheme, no cache)")
    print(f"  serial (workers=1):        {serial:7.1f} s")
    print(f"  all {os.cpu_count()} cores (workers=None): {parallel:7.1f} s")
    print(f"  speed-up:                  {serial / parallel:7.2f}x")


if __name__ == "__main__":
    main()
