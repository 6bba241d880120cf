"""Fuzz the network layer: seeded random scenarios through the schemes and the validator.

Run:  python bench/network/network_fuzz.py [--n 10000] [--schemes straight-flight,fly-hover-fly]
                                   [--seed 0] [--first 0] [--workers N] [--memory-gb 4]
                                   [--timeout 600] [--fresh] [--csv F] [--json]

Scenario ``i`` is drawn from ``numpy.random.default_rng([seed, i])``, so any line of
the report reproduces alone with ``--first i --n 1``: K and J in 1..8, users, targets,
start and end in a 1 km square (60% of the time the targets in a cluster that a frame's
flight can tour, and then often the start beside it; the end within the flight's reach
of the start),
altitude 20-200 m, arrays 1x1 to 8x8, power, beta0 and noise, thresholds as a fraction
of their largest feasible value ``M P_max / H^a`` (sometimes 0, per target or one for
all, path-loss exponent 2 or, now and then, 3-4), 1-6 frames of ``max(J, 4)``-80 slots of
0.1-1 s, speeds of 5-50 m/s, and a QoS that is zero, loose or binding (a fraction of
what an equal time share over the users would give at the start).

Every (scenario, scheme) is solved and the solution checked by
:func:`ipsac.network.validate_network`. Each outcome is one of

* ``valid``       solved, and every check of the validator passed;
* ``INVALID``     solved, but the validator found a violated constraint or a wrong
  rate (a bug);
* ``ParameterError`` / ``InfeasibleError`` / ``SolverError``: the documented errors;
* ``other``       any other exception (a bug: MemoryError, OverflowError, ...);
* ``hang``        the solve ran past ``--timeout`` seconds (a safety stop, a bug).

Checked across schemes, per scenario: ``optimal``'s certified bound is at least every
scheme's validated (recomputed) rate (``bound < rate`` is a bug), and the schemes'
verdicts on feasibility. ``straight-flight`` flies one fixed path and the heuristics
search only part of the plans, so a scheme may be infeasible where ``optimal`` is not:
such a split is counted by kind, and only ``optimal`` infeasible where another scheme
solved is a bug.

Each worker process runs under an address-space cap (``--memory-gb``, ``RLIMIT_AS``),
so a MemoryError there is a budget that failed, not the machine running out. Peak
memory is the worker's maximum resident set; with ``--fresh`` every scenario gets its
own process, so the peak is per scenario.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import signal
import statistics
import sys
import time
import warnings
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

import numpy as np

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
from ipsac.network import Scenario, solve, validate_network

CHEAP = ("straight-flight", "fly-hover-fly", "low-complexity")
ALL = CHEAP + ("penalty-sca", "optimal")
OUTCOMES = ("valid", "INVALID", "ParameterError", "InfeasibleError", "SolverError", "other", "hang")
#: Relative slack of "bound >= validated rate" (the validator's own tolerance is 1e-9).
BOUND_RTOL = 1e-9
SIDE = 1000.0  # the square's side [m]


class _Hang(Exception):
    pass


def scenario(seed: int, i: int) -> dict[str, Any]:
    """The scenario mapping of scenario ``i`` (it may be rejected: e.g. a target too high to sense)."""
    rng = np.random.default_rng([seed, i])
    k = int(rng.integers(1, 9))
    j = int(rng.integers(1, 9))
    mx, my = int(rng.integers(1, 9)), int(rng.integers(1, 9))
    h = float(rng.uniform(20.0, 200.0))
    power = float(10 ** rng.uniform(-2, 0))  # 10 mW - 1 W
    beta0 = float(rng.uniform(-40, -30))
    noise = float(rng.uniform(-110, -90))
    a = 2.0 if rng.random() < 0.9 else float(rng.uniform(3.0, 4.0))
    g_max = mx * my * power / h**a
    u = rng.random()
    if u < 0.1:
        gain: Any = 0.0
    elif u < 0.3:
        gain = [float(g_max * rng.uniform(0.0, 1.0)) for _ in range(j)]
    else:
        gain = float(g_max * rng.uniform(0.0, 1.0) ** 2)
    slot = float(rng.choice([0.1, 0.2, 0.25, 0.5, 1.0]))
    nl = int(rng.integers(max(j, 4), 81))
    frames = int(rng.integers(1, 7))
    speed = float(rng.uniform(5.0, 50.0))
    # Targets spread over the square, or (60%) in a cluster a frame's flight can tour.
    clustered = rng.random() < 0.6
    centre = rng.uniform(0.0, SIDE, 2)
    if clustered:
        radius = min(SIDE / 2, rng.uniform(0.05, 0.5) * speed * nl * slot)
        ang, rad = rng.uniform(0, 2 * np.pi, j), radius * np.sqrt(rng.random(j))
        targets = np.clip(
            centre + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1), 0.0, SIDE
        )
    else:
        targets = rng.uniform(0.0, SIDE, (j, 2))
    start = rng.uniform(0.0, SIDE, 2)
    if clustered and rng.random() < 0.5:
        start = np.clip(centre + rng.uniform(-100.0, 100.0, 2), 0.0, SIDE)
    reach = speed * slot * (frames * nl - 1)
    if rng.random() < 0.3:
        end = start.copy()
    else:
        ang = rng.uniform(0, 2 * np.pi)
        end = start + rng.uniform(0.0, 0.95) * min(reach, SIDE) * np.array(
            [np.cos(ang), np.sin(ang)]
        )
        end = np.clip(end, 0.0, SIDE)  # a projection onto the square: no farther from the start
    users = rng.uniform(0.0, SIDE, (k, 2))
    # A QoS scale: an equal time share of each user's rate from straight above the start.
    snr = (
        mx
        * my
        * power
        * 10 ** ((beta0 - noise) / 10)
        / (h**2 + np.sum((users - start) ** 2, axis=1))
    )
    share = float(np.min(np.log2(1 + snr))) / k
    v = rng.random()
    qos = (
        0.0
        if v < 0.3
        else float(share * (rng.uniform(0.0, 0.5) if v < 0.6 else rng.uniform(0.5, 1.5)))
    )
    return {
        "users": users.round(3).tolist(),
        "targets": targets.round(3).tolist(),
        "antennas_x": mx,
        "antennas_y": my,
        "altitude": h,
        "max_power": power,
        "beta0_db": beta0,
        "noise_db": noise,
        "gain_threshold": gain,
        "pathloss_exponent": a,
        "min_rate": qos,
        "duration": frames * nl * slot,
        "frame_length": nl * slot,
        "slot": slot,
        "max_speed": speed,
        "start": start.round(3).tolist(),
        "end": end.round(3).tolist(),
    }


def _classify(exc: BaseException) -> str:
    if isinstance(exc, _Hang):
        return "hang"
    for kind in (ParameterError, InfeasibleError, SolverError):
        if isinstance(exc, kind):
            return kind.__name__
    return "other"


def _alarm(signum, frame):  # pragma: no cover - runs in workers
    raise _Hang("safety stop: the solve ran past --timeout")


def run_one(
    seed: int, i: int, schemes: tuple[str, ...], timeout: float = 600.0
) -> list[dict[str, Any]]:
    """Solve and validate scenario ``i`` with every scheme; one record each, plus the cross checks."""
    base = {
        "i": i,
        "K": None,
        "J": None,
        "N": None,
        "rate": math.nan,
        "bound": math.nan,
        "seconds": 0.0,
        "message": "",
        "warned": False,
    }
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = Scenario.from_dict(scenario(seed, i))
    except BaseException as exc:
        kind = _classify(exc)
        return [
            {**base, "scheme": s, "outcome": kind, "message": f"{type(exc).__name__}: {exc}"[:300]}
            for s in schemes
        ]
    base.update(K=sc.num_users, J=sc.num_targets, N=sc.num_slots)
    out = []
    use_alarm = hasattr(signal, "SIGALRM") and timeout > 0
    for scheme in schemes:
        rec = {**base, "scheme": scheme}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            old = signal.signal(signal.SIGALRM, _alarm) if use_alarm else None
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, timeout)
            t0 = time.perf_counter()
            try:
                sol = solve(sc, scheme)
                report = validate_network(sol)
                rec["outcome"] = "valid" if report.ok else "INVALID"
                rec["rate"] = float(report.recomputed_rate)
                if sol.certificate is not None:
                    rec["bound"] = float(sol.certificate["upper_bound"])
                if not report.ok:
                    rec["message"] = "; ".join(f"{c.name}: {c.detail}" for c in report.failed)[:300]
            except BaseException as exc:
                if isinstance(exc, KeyboardInterrupt):
                    raise
                rec["outcome"] = _classify(exc)
                rec["message"] = f"{type(exc).__name__}: {exc}"[:300]
            finally:
                if use_alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                    signal.signal(signal.SIGALRM, old)
            rec["seconds"] = time.perf_counter() - t0
        rec["warned"] = bool(caught)
        out.append(rec)
    return out


def cross_checks(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per scenario: bound >= every validated rate; feasibility verdicts compared."""
    by: dict[int, dict[str, dict[str, Any]]] = {}
    for r in records:
        by.setdefault(r["i"], {})[r["scheme"]] = r
    below, splits, opt_infeasible = [], Counter(), []
    for i, recs in sorted(by.items()):
        opt = recs.get("optimal")
        if opt and opt["outcome"] == "valid":
            for s, r in recs.items():
                if r["outcome"] == "valid" and opt["bound"] < r["rate"] * (1 - BOUND_RTOL):
                    below.append({"i": i, "scheme": s, "rate": r["rate"], "bound": opt["bound"]})
        solved = {s for s, r in recs.items() if r["outcome"] == "valid"}
        infeasible = {s for s, r in recs.items() if r["outcome"] == "InfeasibleError"}
        if solved and infeasible:
            splits[" ".join(sorted(infeasible)) + " infeasible where another solved"] += 1
            if "optimal" in infeasible:
                opt_infeasible.append(i)
    return {
        "bound_below_rate": below,
        "feasibility_splits": dict(splits),
        "optimal_infeasible": opt_infeasible,
    }


def _init_worker(memory_gb: float) -> None:  # pragma: no cover - runs in workers
    if memory_gb > 0:
        import resource

        cap = int(memory_gb * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


def _peak_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _chunk(args: tuple[int, list[int], tuple[str, ...], float]) -> list[dict[str, Any]]:
    seed, idx, schemes, timeout = args
    out = [r for i in idx for r in run_one(seed, i, schemes, timeout)]
    peak = _peak_mb()
    for r in out:
        r["peak_mb"] = peak
    return out


def fuzz(
    n: int = 10_000,
    schemes: tuple[str, ...] = CHEAP,
    seed: int = 0,
    first: int = 0,
    workers: int | None = None,
    memory_gb: float = 4.0,
    timeout: float = 600.0,
    fresh: bool = False,
) -> dict[str, Any]:
    """Run scenarios ``first .. first + n - 1``; the summary as a dict (see :func:`report`)."""
    workers = workers or os.cpu_count() or 1
    indices = list(range(first, first + n))
    size = 1 if fresh else max(1, min(25, n // (8 * workers) or 1))
    chunks = [(seed, indices[k : k + size], schemes, timeout) for k in range(0, n, size)]
    t0 = time.perf_counter()
    if workers == 1 and memory_gb <= 0 and not fresh:  # in this process (no cap to set on it)
        records = [r for c in chunks for r in _chunk(c)]
    else:
        ctx = get_context("spawn")
        with ProcessPoolExecutor(
            workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(memory_gb,),
            max_tasks_per_child=1 if fresh else None,
        ) as pool:
            records = [r for part in pool.map(_chunk, chunks) for r in part]
    wall = time.perf_counter() - t0
    counts = {s: Counter(r["outcome"] for r in records if r["scheme"] == s) for s in schemes}
    bugs = [r for r in records if r["outcome"] in ("INVALID", "other", "hang")]
    cross = cross_checks(records)
    gaps = [
        (r["bound"] - r["rate"]) / r["rate"]
        for r in records
        if r["scheme"] == "optimal" and r["outcome"] == "valid" and r["rate"] > 0
    ]
    return {
        "n": n,
        "seed": seed,
        "first": first,
        "schemes": list(schemes),
        "workers": workers,
        "memory_gb": memory_gb,
        "wall_seconds": wall,
        "counts": {s: {o: counts[s].get(o, 0) for o in OUTCOMES} for s in schemes},
        "bugs": bugs
        + [
            {
                "i": b["i"],
                "scheme": b["scheme"],
                "outcome": "bound below rate",
                "message": f"bound {b['bound']:.9g} < rate {b['rate']:.9g}",
            }
            for b in cross["bound_below_rate"]
        ]
        + [
            {
                "i": i,
                "scheme": "optimal",
                "outcome": "infeasible where another solved",
                "message": "",
            }
            for i in cross["optimal_infeasible"]
        ],
        "feasibility_splits": cross["feasibility_splits"],
        "slowest": sorted(records, key=lambda r: -r["seconds"])[:8],
        "seconds": {
            s: _quantiles([r["seconds"] for r in records if r["scheme"] == s]) for s in schemes
        },
        "peak_mb": max((r["peak_mb"] for r in records), default=math.nan),
        "optimal_gap": _quantiles(gaps) if gaps else None,
        "warned": {s: sum(r["warned"] for r in records if r["scheme"] == s) for s in schemes},
        "records": records,
    }


def _quantiles(xs: list[float]) -> dict[str, float]:
    if not xs:
        return {"n": 0}
    xs = sorted(xs)
    return {
        "n": len(xs),
        "median": statistics.median(xs),
        "p99": xs[min(len(xs) - 1, int(0.99 * len(xs)))],
        "max": xs[-1],
    }


def report(s: dict[str, Any], out: Any = sys.stdout) -> None:
    """Print a summary of :func:`fuzz` as plain text."""
    print(
        f"network fuzz: {s['n']} scenarios (seed {s['seed']}, first {s['first']}) x {len(s['schemes'])} "
        f"scheme(s) on {s['workers']} process(es), {s['memory_gb']:g} GB cap, in {s['wall_seconds']:.1f} s",
        file=out,
    )
    width = max(len(x) for x in s["schemes"])
    print(
        "  "
        + "scheme".ljust(width)
        + "".join(f"{o:>16}" for o in OUTCOMES)
        + f"{'warned':>9}"
        + f"{'median s':>10}{'max s':>9}",
        file=out,
    )
    for scheme, c in s["counts"].items():
        t = s["seconds"][scheme]
        print(
            "  "
            + scheme.ljust(width)
            + "".join(f"{c[o]:>16}" for o in OUTCOMES)
            + f"{s['warned'][scheme]:>9}{t.get('median', math.nan):>10.2f}{t.get('max', math.nan):>9.2f}",
            file=out,
        )
    print(
        f"bugs (INVALID, other, hang, bound below a rate, optimal alone infeasible): {len(s['bugs'])}",
        file=out,
    )
    for r in s["bugs"][:20]:
        print(f"  scenario {r['i']} {r['scheme']}: {r['outcome']}: {r['message']}", file=out)
    if s["feasibility_splits"]:
        print("feasibility splits (scenarios):", file=out)
        for key, c in s["feasibility_splits"].items():
            print(f"  {c:6d}  {key}", file=out)
    print("slowest solves:", file=out)
    for r in s["slowest"]:
        print(
            f"  {r['seconds']:8.2f} s  scenario {r['i']} {r['scheme']} (K={r['K']}, J={r['J']}, N={r['N']}; "
            f"{r['outcome']})",
            file=out,
        )
    print(f"peak resident memory of a worker: {s['peak_mb']:.0f} MiB", file=out)
    if s["optimal_gap"]:
        g = s["optimal_gap"]
        print(
            f"optimal's certified gap over {g['n']} solved scenarios: median {100 * g['median']:.2f}%, "
            f"p99 {100 * g['p99']:.2f}%, worst {100 * g['max']:.2f}%",
            file=out,
        )


FIELDS = (
    "i",
    "scheme",
    "outcome",
    "K",
    "J",
    "N",
    "rate",
    "bound",
    "seconds",
    "peak_mb",
    "warned",
    "message",
)


def write_csv(s: dict[str, Any], path: str) -> None:
    """One row per (scenario, scheme), header lines ``# key: value`` with the run's inputs."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        for key in ("n", "seed", "first", "schemes", "workers", "memory_gb", "wall_seconds"):
            fh.write(f"# {key}: {json.dumps(s[key])}\n")
        w = csv.DictWriter(fh, FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(s["records"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of scenarios (default 10000)")
    ap.add_argument(
        "--schemes", default=",".join(CHEAP), help=f"comma-separated (default {','.join(CHEAP)})"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--first", type=int, default=0, help="index of the first scenario")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all CPUs)")
    ap.add_argument(
        "--memory-gb", type=float, default=4.0, help="address-space cap per process (0: none)"
    )
    ap.add_argument(
        "--timeout", type=float, default=600.0, help="safety stop per solve [s] (0: none)"
    )
    ap.add_argument("--fresh", action="store_true", help="a new process for every scenario")
    ap.add_argument("--csv", default=None, help="write one row per (scenario, scheme)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = ap.parse_args(argv)
    schemes = tuple(x.strip() for x in args.schemes.split(",") if x.strip())
    bad = [x for x in schemes if x not in ALL]
    if bad or args.n < 1:
        ap.error(f"unknown scheme(s) {', '.join(bad)}" if bad else "--n must be >= 1")
    s = fuzz(
        args.n,
        schemes,
        args.seed,
        args.first,
        args.workers,
        args.memory_gb,
        args.timeout,
        args.fresh,
    )
    if args.csv:
        write_csv(s, args.csv)
    if args.json:
        print(
            json.dumps(
                {k: v for k, v in s.items() if k != "records"},
                default=lambda o: None if isinstance(o, float) and math.isnan(o) else str(o),
            )
        )
    else:
        report(s)
    return 1 if s["bugs"] else 0


if __name__ == "__main__":
    sys.exit(main())
