"""Fuzz the letter layer: random seeded scenarios through every scheme and the validator.

Run:  python bench/letter/fuzz.py [--n 10000] [--schemes proposed,optimal] [--seed 0]
                           [--workers N] [--json]

Scenario ``i`` is drawn from ``numpy.random.default_rng([seed, i])`` (so any line of
the report reproduces alone with ``--first i --n 1``): antennas, altitude, target
distance, power, beta0, noise (10% of the scenarios far and faint: H up to 10 km,
D up to 100 km, gamma0 from -30 to 40 dB), the threshold as a fraction of its largest feasible
value M P_max / H^2 (sometimes 0, sometimes above 1: no sensing region), 1-30 frames
of 0.2-20 s, tau0 from 0.1% of T_f up to all of it, speeds of 1-100 m/s, start and
end at D or anywhere within a few frames' flight; and, 2% of the time, one field
outside :data:`ipsac.letter.params.BOUNDS` (which must be a ParameterError).

Every (scenario, scheme) is solved and the solution checked by ``ipsac.validate``.
Each outcome is one of

* ``valid``       solved, and every check of the validator passed;
* ``INVALID``     solved, but the validator found a violated constraint or a wrong
  rate (a bug);
* ``ParameterError`` / ``InfeasibleError`` / ``SolverError``: the documented errors;
* ``other``       any other exception (a bug: MemoryError, OverflowError, ...).

Printed: counts per scheme and outcome, every INVALID and ``other`` (seed, scheme,
message; the first 20), the slowest solves, the peak memory of ``optimal``
(tracemalloc, per solve) and how many solves raised numpy/Python warnings.
Scenarios are spread over local processes (``--workers``, default all CPUs).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import tracemalloc
import warnings
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import numpy as np

import ipsac
from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.letter.dispatch import SCHEMES
from ipsac.letter.params import BOUNDS

OUTCOMES = ("valid", "INVALID", "ParameterError", "InfeasibleError", "SolverError", "other")


def scenario(seed: int, i: int) -> dict[str, Any]:
    """The parameter mapping of scenario ``i`` (possibly invalid on purpose)."""
    rng = np.random.default_rng([seed, i])
    m = int(rng.choice([1, 2, 3, 4, 8, 10, 16, 32, 64]))
    far = rng.random() < 0.1  # far and faint: low SNR, long flights
    h = float(10 ** rng.uniform(0.7, 4.0 if far else 2.7))  # 5 m - 10 km (5 - 500 m)
    d = float(10 ** rng.uniform(2, 5) if far else rng.uniform(0.0, 1000.0))
    power = float(10 ** rng.uniform(-3, 1))  # 1 mW - 10 W
    beta0 = float(rng.uniform(-60, -20))
    noise = float(rng.uniform(-120, -80) if not far else beta0 + rng.uniform(-40, 30))
    g_max = m * power / h**2
    u = rng.random()
    gain = (
        0.0
        if u < 0.05
        else float(g_max * (rng.uniform(1.0, 1.3) if u < 0.1 else rng.uniform(0.0, 1.0)))
    )
    frames = int(rng.integers(1, 31))
    tf = float(10 ** rng.uniform(-0.7, 1.3))  # 0.2 - 20 s
    v = rng.random()
    tau0 = (
        tf
        if v < 0.05
        else float(
            tf * (1 - 10 ** rng.uniform(-9, -2)) if v < 0.1 else tf * 10 ** rng.uniform(-3, 0)
        )
    )
    speed = float(10 ** rng.uniform(0, 3 if far else 2))
    reach = speed * tf * rng.uniform(0.0, 3.0)
    p: dict[str, Any] = {
        "antennas": m,
        "altitude": h,
        "target_distance": d,
        "max_power": power,
        "beta0_db": beta0,
        "noise_db": noise,
        "gain_threshold": gain,
        "duration": frames * tf,
        "frame_length": tf,
        "sensing_time": min(tau0, tf),
        "max_speed": speed,
        "start": None if rng.random() < 0.4 else float(d + rng.uniform(-1, 1) * reach),
        "end": None if rng.random() < 0.4 else float(d + rng.uniform(-1, 1) * reach),
        "array": "vertical" if rng.random() < 0.8 else "horizontal",
    }
    if rng.random() < 0.02:  # one field out of bounds: must be a ParameterError
        name = str(rng.choice(sorted(BOUNDS)))
        lo, hi = BOUNDS[name]
        p[name] = hi * 10 if rng.random() < 0.5 or lo == 0 else lo - abs(lo) - 1
        if name == "antennas":
            p[name] = int(p[name])
    return p


def _classify(exc: BaseException) -> str:
    for kind in (ParameterError, InfeasibleError, SolverError):
        if isinstance(exc, kind):
            return kind.__name__
    return "other"


def run_one(seed: int, i: int, schemes: tuple[str, ...]) -> list[dict[str, Any]]:
    """Solve and validate scenario ``i`` with every scheme; one record each."""
    out = []
    try:
        params = ipsac.SystemParams.from_dict(scenario(seed, i))
    except BaseException as exc:
        kind = _classify(exc)
        return [
            {
                "i": i,
                "scheme": s,
                "outcome": kind,
                "seconds": 0.0,
                "peak_mb": None,
                "warned": False,
                "message": f"{type(exc).__name__}: {exc}"[:300],
            }
            for s in schemes
        ]
    for scheme in schemes:
        rec: dict[str, Any] = {"i": i, "scheme": scheme, "peak_mb": None, "message": ""}
        trace = scheme == "optimal"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if trace:
                tracemalloc.start()
            t0 = time.perf_counter()
            try:
                sol = ipsac.solve(params, scheme)
                report = ipsac.validate(sol)
                rec["outcome"] = "valid" if report.ok else "INVALID"
                if not report.ok:
                    rec["message"] = "; ".join(f"{c.name}: {c.detail}" for c in report.failed)[:300]
            except BaseException as exc:
                if isinstance(exc, KeyboardInterrupt):
                    raise
                rec["outcome"] = _classify(exc)
                rec["message"] = f"{type(exc).__name__}: {exc}"[:300]
            rec["seconds"] = time.perf_counter() - t0
            if trace:
                rec["peak_mb"] = tracemalloc.get_traced_memory()[1] / 2**20
                tracemalloc.stop()
        rec["warned"] = bool(caught)
        out.append(rec)
    return out


def _chunk(args: tuple[int, list[int], tuple[str, ...]]) -> list[dict[str, Any]]:
    seed, idx, schemes = args
    return [r for i in idx for r in run_one(seed, i, schemes)]


def fuzz(
    n: int = 10_000,
    schemes: tuple[str, ...] = SCHEMES,
    seed: int = 0,
    first: int = 0,
    workers: int | None = None,
) -> dict[str, Any]:
    """Run scenarios ``first .. first + n - 1``; the summary as a dict (see :func:`report`)."""
    workers = workers or os.cpu_count() or 1
    indices = list(range(first, first + n))
    t0 = time.perf_counter()
    if workers == 1:
        records = _chunk((seed, indices, schemes))
    else:
        size = max(1, min(25, n // (8 * workers) or 1))
        chunks = [(seed, indices[k : k + size], schemes) for k in range(0, n, size)]
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            records = [r for part in pool.map(_chunk, chunks) for r in part]
    wall = time.perf_counter() - t0
    counts = {s: Counter(r["outcome"] for r in records if r["scheme"] == s) for s in schemes}
    bugs = [r for r in records if r["outcome"] in ("INVALID", "other")]
    peaks = [r["peak_mb"] for r in records if r["peak_mb"] is not None]
    return {
        "n": n,
        "seed": seed,
        "first": first,
        "schemes": list(schemes),
        "workers": workers,
        "wall_seconds": wall,
        "counts": {s: {o: counts[s].get(o, 0) for o in OUTCOMES} for s in schemes},
        "bugs": bugs,
        "slowest": sorted(records, key=lambda r: -r["seconds"])[:8],
        "optimal_peak_mb": {
            "max": max(peaks),
            "median": statistics.median(peaks),
            "worst": max(
                (r for r in records if r["peak_mb"] is not None), key=lambda r: r["peak_mb"]
            ),
        }
        if peaks
        else None,
        "warned": {s: sum(r["warned"] for r in records if r["scheme"] == s) for s in schemes},
        "examples": _examples(records),
    }


def _examples(records: list[dict[str, Any]], k: int = 2) -> dict[str, list[str]]:
    """The first ``k`` messages of every (scheme, error outcome)."""
    out: dict[str, list[str]] = {}
    for r in records:
        if r["outcome"] in ("valid", "INVALID", "other"):
            continue
        key = f"{r['scheme']} {r['outcome']}"
        if len(out.setdefault(key, [])) < k:
            out[key].append(f"scenario {r['i']}: {r['message'][:160]}")
    return out


def report(summary: dict[str, Any], out: Any = sys.stdout, verbose: bool = False) -> None:
    """Print a summary of :func:`fuzz` as plain text."""
    s = summary
    print(
        f"fuzz: {s['n']} scenarios (seed {s['seed']}, first {s['first']}) x {len(s['schemes'])} "
        f"scheme(s) on {s['workers']} process(es) in {s['wall_seconds']:.1f} s",
        file=out,
    )
    width = max(len(x) for x in s["schemes"])
    print(
        "  " + "scheme".ljust(width) + "".join(f"{o:>16}" for o in OUTCOMES) + f"{'warned':>9}",
        file=out,
    )
    for scheme, c in s["counts"].items():
        print(
            "  "
            + scheme.ljust(width)
            + "".join(f"{c[o]:>16}" for o in OUTCOMES)
            + f"{s['warned'][scheme]:>9}",
            file=out,
        )
    print(f"bugs (INVALID or other): {len(s['bugs'])}", file=out)
    for r in s["bugs"][:20]:
        print(f"  scenario {r['i']} {r['scheme']}: {r['outcome']}: {r['message']}", file=out)
    if verbose:
        print("examples of the documented errors:", file=out)
        for key, msgs in s["examples"].items():
            for m in msgs:
                print(f"  {key}: {m}", file=out)
    print("slowest solves:", file=out)
    for r in s["slowest"]:
        print(
            f"  {r['seconds']:8.3f} s  scenario {r['i']} {r['scheme']} ({r['outcome']})", file=out
        )
    pk = s["optimal_peak_mb"]
    if pk:
        print(
            f"optimal peak memory (tracemalloc): max {pk['max']:.1f} MiB (scenario {pk['worst']['i']}), "
            f"median {pk['median']:.2f} MiB",
            file=out,
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of scenarios (default 10000)")
    ap.add_argument("--schemes", default=",".join(SCHEMES), help="comma-separated (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--first", type=int, default=0, help="index of the first scenario")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all CPUs)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--examples", action="store_true", help="also print examples of each error")
    args = ap.parse_args(argv)
    schemes = tuple(x.strip() for x in args.schemes.split(",") if x.strip())
    bad = [x for x in schemes if x not in SCHEMES]
    if bad or args.n < 1:
        ap.error(f"unknown scheme(s) {', '.join(bad)}" if bad else "--n must be >= 1")
    summary = fuzz(args.n, schemes, args.seed, args.first, args.workers)
    if args.json:
        print(
            json.dumps(
                summary,
                default=lambda o: None if isinstance(o, float) and math.isnan(o) else str(o),
            )
        )
    else:
        report(summary, verbose=args.examples)
    return 1 if summary["bugs"] else 0


if __name__ == "__main__":
    sys.exit(main())
