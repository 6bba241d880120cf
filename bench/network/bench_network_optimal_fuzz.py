"""Fuzz the network's ``optimal``: seeded random scenarios, each in a process capped at 4 GB.

Run:  python bench/network/bench_network_optimal_fuzz.py [--n 20] [--seed 0] [--first 0]
                                                 [--cap-gb 4] [--timeout 600] [--csv PATH]

Scenario ``i`` is drawn from ``numpy.random.default_rng([seed, i])`` (so a row
reproduces alone with ``--first i --n 1``): K users and J targets (1-4 each, J up to
6 one time in five), users and the start in a 1 km square, the end within reach of
the start, the targets within a third of a frame's flight of a point of the straight
flight, altitude 20-200 m, arrays 1x1-8x8, the threshold as a fraction (0.05-0.8)
of the largest one at which a target can be sensed from above it, 1-4 frames of
1-10 s, slots of 0.1-0.5 s (at most 50 a frame, 200 in all), speeds 10-40 m/s (``--issue-case`` adds issue 18's K = 3, J = 7, N = 10 scenario,
``--stress`` two of its sizes that ran out of memory), and QoS 0 (non-binding) or 0.05-0.5 bit/s/Hz (binding, sometimes infeasible). Every scenario runs ``solve(sc, "optimal")`` in a child process under
``resource.setrlimit(RLIMIT_AS, cap)``; the child validates the solution and reports
the certificate's gap, its ``loose_because``, whether the rate is at least every
start's, its peak resident memory and the solve's seconds. ``--timeout`` is a safety
stop per child (reported as ``timeout``), not a result.

Printed: outcomes (valid / INVALID / ParameterError / InfeasibleError / MemoryError /
other / timeout), the gap's median and worst over the certified ones, the peak
memory, the slowest solve. ``--csv`` writes one row per scenario.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys

import numpy as np

FIELDS = [
    "index",
    "K",
    "J",
    "N",
    "L",
    "outcome",
    "rate",
    "upper_bound",
    "gap",
    "loose_because",
    "not_below_starts",
    "peak_mb",
    "seconds",
    "message",
]


def draw(seed: int, i: int) -> dict:
    """Scenario ``i``'s fields (a dict for :class:`ipsac.network.Scenario`)."""
    rng = np.random.default_rng([seed, i])
    K = int(rng.integers(1, 5))
    J = int(rng.integers(1, 7)) if rng.random() < 0.2 else int(rng.integers(1, 5))
    H = float(rng.uniform(20.0, 200.0))
    mx, my = (int(v) for v in rng.integers(1, 9, size=2))
    p_max = float(rng.choice([0.1, 0.5, 1.0]))
    frame = float(rng.choice([1.0, 2.0, 2.5, 5.0, 10.0]))
    L = int(rng.integers(1, 5))
    slot = float(rng.choice([0.1, 0.2, 0.25, 0.5]))
    if abs(frame / slot - round(frame / slot)) > 1e-9:  # 2.5 s frames: no 0.2 s slots
        slot = 0.25
    if frame / slot > 50 or L * frame / slot > 200:  # keep N in what one machine solves in minutes
        slot = max(slot, frame / 50.0, L * frame / 200.0)
        slot = float(
            next(
                s
                for s in (0.1, 0.2, 0.25, 0.5, 1.0, 2.0)
                if s >= slot - 1e-12 and abs(frame / s - round(frame / s)) < 1e-9
            )
        )
    speed = float(rng.uniform(10.0, 40.0))
    reach = speed * (L * frame - slot)  # (N - 1) V_max dt
    start = rng.uniform(0.0, 1000.0, 2)
    end = np.clip(start + rng.uniform(-0.6, 0.6, 2) * reach / np.sqrt(2.0), 0.0, 1000.0)
    # targets near one point of the straight flight, within a third of a frame's flight of it
    centre = start + rng.uniform(0.0, 1.0) * (end - start)
    targets = centre + rng.uniform(-1.0, 1.0, (J, 2)) * min(speed * frame / 3.0, 300.0) / np.sqrt(
        2.0
    )
    users = rng.uniform(0.0, 1000.0, (K, 2))
    # Gamma at which a target is sensed only from right above it: M P_max / H^2 (path loss 2)
    gamma = float(rng.uniform(0.05, 0.8)) * mx * my * p_max / H**2
    binding = rng.random() < 0.5

    def r3(a):
        return np.round(a, 3).tolist()

    return dict(
        users=r3(users),
        targets=r3(targets),
        start=r3(start),
        end=r3(end),
        altitude=round(H, 2),
        antennas_x=mx,
        antennas_y=my,
        max_power=p_max,
        gain_threshold=gamma,
        duration=L * frame,
        frame_length=frame,
        slot=slot,
        max_speed=speed,
        min_rate=float(rng.uniform(0.05, 0.5)) if binding else 0.0,
    )


CHILD = r"""
import json, resource, sys, time
cap = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
fields = json.loads(sys.stdin.read())
out = {}
try:
    from ipsac.core.errors import InfeasibleError, ParameterError, SolverError
    from ipsac.network import Scenario
    from ipsac.network.dispatch import solve
    from ipsac.network.validate import validate_network
    fields["users"] = tuple(map(tuple, fields["users"])); fields["targets"] = tuple(map(tuple, fields["targets"]))
    fields["start"] = tuple(fields["start"]); fields["end"] = tuple(fields["end"])
    sc = Scenario(**fields)
    out.update(N=sc.num_slots, L=sc.num_frames)
    t = time.perf_counter()
    sol = solve(sc, "optimal")
    out["seconds"] = time.perf_counter() - t
    rep = validate_network(sol)
    out["outcome"] = "valid" if rep.ok else "INVALID"
    out["rate"] = sol.average_rate
    cert = sol.certificate or {}
    out["upper_bound"] = cert.get("upper_bound")
    out["gap"] = cert.get("gap")
    out["loose_because"] = cert.get("loose_because", sol.info.get("bound_skipped", ""))
    starts = [r for r in sol.info["start_rates"].values() if r is not None]
    out["not_below_starts"] = all(sol.average_rate >= r - 1e-12 for r in starts)
    if not rep.ok:
        out["message"] = ", ".join(c.name for c in rep.failed)
except MemoryError as e:
    out.update(outcome="MemoryError", message=str(e)[:200])
except (ParameterError, InfeasibleError, SolverError) as e:
    out.update(outcome=type(e).__name__, message=str(e)[:200])
except Exception as e:
    out.update(outcome="other", message=f"{type(e).__name__}: {e}"[:200])
out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps(out))
"""


#: Issue 18's scenario that took 3.2 GB building faces over the whole scene (K = 3, J = 7, N = 10).
ISSUE_CASE = dict(
    users=[[381.715, 236.58], [609.143, 636.051], [362.57, 705.563]],
    targets=[
        [620.381, -5.278],
        [669.127, 52.712],
        [608.191, -3.542],
        [704.433, 39.492],
        [504.574, -98.395],
        [723.748, 145.092],
        [638.763, 106.46],
    ],
    altitude=31.54,
    max_power=1.0,
    gain_threshold=3.3734e-05,
    min_rate=0.4885,
    duration=2.5,
    frame_length=2.5,
    slot=0.25,
    max_speed=15.0,
    start=[584.821, 8.244],
    end=[593.443, 35.706],
)


def stress_case(k: int) -> dict:
    """Issue 18's sizes that ran out of memory: K = 5, J = 7, N = 54 (k = 0); K = J = 8, T = 320 s (k = 1)."""
    rng = np.random.default_rng([18, k])
    K, J, T, frame = ((5, 7, 13.5, 13.5), (8, 8, 320.0, 20.0))[k]
    pts = rng.uniform(0.0, 1000.0, (K + J, 2)).round(3).tolist()
    return dict(
        users=pts[:K],
        targets=pts[K:],
        start=[500.0, 500.0],
        end=[520.0, 480.0],
        duration=T,
        frame_length=frame,
        slot=0.25,
        gain_threshold=1e-6,
        min_rate=0.1,
    )


def run_one(fields: dict, cap: int, timeout: float) -> dict:
    """One scenario in a child process capped at ``cap`` bytes of address space."""
    try:
        got = subprocess.run(
            [sys.executable, "-c", CHILD, str(cap)],
            input=json.dumps(fields),
            text=True,
            capture_output=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return {"outcome": "timeout", "message": f"safety stop: no answer in {timeout:g} s"}
    lines = [ln for ln in got.stdout.splitlines() if ln.startswith("{")]
    if not lines:  # killed (std::bad_alloc, a signal): no report
        tail = (got.stderr.strip().splitlines() or [""])[-1]
        return {
            "outcome": "MemoryError" if "alloc" in got.stderr else "other",
            "message": f"exit {got.returncode}: {tail}"[:200],
        }
    return json.loads(lines[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--cap-gb", type=float, default=4.0)
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--issue-case", action="store_true", help="also run ISSUE_CASE (row index -1)")
    ap.add_argument(
        "--stress", action="store_true", help="also run stress_case(0), (1) (row indices -2, -3)"
    )
    args = ap.parse_args(argv)
    cap = int(args.cap_gb * 2**30)
    rows = []
    writer = None
    fh = open(args.csv, "w", newline="") if args.csv else None
    if fh is not None:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
    todo = (
        ([-1] if args.issue_case else [])
        + ([-2, -3] if args.stress else [])
        + list(range(args.first, args.first + args.n))
    )
    for i in todo:
        fields = ISSUE_CASE if i == -1 else stress_case(-2 - i) if i < 0 else draw(args.seed, i)
        got = run_one(fields, cap, args.timeout)
        row = {"index": i, "K": len(fields["users"]), "J": len(fields["targets"]), **got}
        row = {k: row.get(k, "") for k in FIELDS}
        rows.append(row)
        print(json.dumps(row), flush=True)
        if writer is not None:
            writer.writerow(row)
            fh.flush()
    if fh is not None:
        fh.close()
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    gaps = [float(r["gap"]) for r in rows if r["gap"] not in ("", None)]
    print("outcomes:", outcomes)
    if gaps:
        print(
            f"gap: median {100 * statistics.median(gaps):.3f}%, worst {100 * max(gaps):.3f}% "
            f"over {len(gaps)} certified"
        )
    peaks = [float(r["peak_mb"]) for r in rows if r["peak_mb"] not in ("", None)]
    secs = [(float(r["seconds"]), r["index"]) for r in rows if r["seconds"] not in ("", None)]
    if peaks:
        print(f"peak memory: {max(peaks):.0f} MB")
    if secs:
        print(f"slowest solve: {max(secs)[0]:.1f} s (scenario {max(secs)[1]})")
    print(
        "MemoryErrors:",
        outcomes.get("MemoryError", 0),
        "; below a start:",
        sum(1 for r in rows if r["not_below_starts"] is False),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
