"""Benchmark penalty-sca (Algorithm 1) and the low-complexity design of the network model.

Run:  python bench/bench_network_sca.py [--quick] [--json]

Prints, on the journal's defaults (K = J = 4, T = 80 s, dt = 0.25 s, N = 320):

1. every scheme's rate and seconds, and for penalty-sca / low-complexity the
   block-ascent sweeps, solver calls and seconds per call of each block;
2. growth with N (T = 40 ... 320 s, dt = 0.25 s) and with K = J (1 ... 4, the default
   positions' first ones), with the rate of every scheme (the journal's Fig. 8(b));
3. sensitivity of penalty-sca to eta0, z, the sweeps per eta and the initial trajectory.

Timings are wall-clock seconds (and, for the defaults and the sensitivity, CPU
seconds of this process, which the machine's other load inflates less); one run each.
``--quick`` shortens the sweeps (T up to 160 s, fewer sensitivity points).
"""

from __future__ import annotations

import argparse
import json
import time

from ipsac.errors import InfeasibleError
from ipsac.network import Scenario
from ipsac.network.dispatch import solve

SCHEMES = ("straight-flight", "fly-hover-fly", "low-complexity", "penalty-sca")


def _run(sc: Scenario, scheme: str, **options) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sol = solve(sc, scheme, **options)
    except InfeasibleError as exc:
        return {"scheme": scheme, "rate": None, "seconds": time.perf_counter() - t0,
                "cpu": time.process_time() - c0, "error": str(exc)}
    row = {"scheme": scheme, "rate": sol.average_rate, "seconds": time.perf_counter() - t0,
           "cpu": time.process_time() - c0}
    info = sol.info
    for key in ("iterations", "converged", "solver_calls", "seconds_per_call", "own_schedule_rate",
                "own_schedule_feasible", "bound_rate", "initial_rate", "frame_rate", "phase",
                "transit_slots"):
        if key in info:
            row[key] = info[key]
    return row


def _fmt(v, digits=4):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _calls(row) -> str:
    calls, per = row.get("solver_calls"), row.get("seconds_per_call")
    if not calls:
        return ""
    return ", ".join(f"{k} {calls[k]} x {per[k] * 1e3:.0f} ms" for k in calls)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    base = Scenario()
    out: dict = {}

    print("## Defaults (K = J = 4, T = 80 s, dt = 0.25 s, N = 320)\n")
    print("| scheme | rate [bit/s/Hz] | seconds (CPU) | sweeps | solver calls x time per call |")
    print("|---|---|---|---|---|")
    out["defaults"] = []
    for scheme in SCHEMES:
        row = _run(base, scheme)
        out["defaults"].append(row)
        sweeps = row.get('iterations') if scheme in ('penalty-sca', 'low-complexity') else None
        print(f"| {scheme} | {_fmt(row['rate'])} | {row['seconds']:.1f} ({row['cpu']:.1f}) | {_fmt(sweeps)} "
              f"| {_calls(row)} |", flush=True)
    psca = out["defaults"][-1]
    print(f"\npenalty-sca: own rounded schedule {_fmt(psca.get('own_schedule_rate'))} "
          f"(feasible: {psca.get('own_schedule_feasible')}), exact scheduling {_fmt(psca['rate'])}, "
          f"Lemma 2 objective {_fmt(psca.get('bound_rate'))}, start {_fmt(psca.get('initial_rate'))}, "
          f"converged (xi): {psca.get('converged')}\n")

    durations = (40.0, 80.0, 160.0) if args.quick else (40.0, 80.0, 160.0, 320.0)
    print("## Growth with N (dt = 0.25 s, T_L = 20 s): rate / seconds\n")
    print("| T [s] | N | " + " | ".join(SCHEMES) + " |")
    print("|---|---|" + "---|" * len(SCHEMES))
    out["duration"] = []
    for t in durations:
        sc = base.replace(duration=t)
        rows = [_run(sc, s) for s in SCHEMES]
        out["duration"].append({"duration": t, "rows": rows})
        cells = [f"{_fmt(r['rate'])} / {r['seconds']:.1f}" for r in rows]
        print(f"| {t:g} | {sc.num_slots} | " + " | ".join(cells) + " |", flush=True)

    print("\n## Growth with K = J (T = 80 s): rate / seconds (penalty-sca: sweeps)\n")
    print("| K = J | " + " | ".join(SCHEMES) + " |")
    print("|---|" + "---|" * len(SCHEMES))
    out["size"] = []
    for kj in ((1, 2, 3, 4) if not args.quick else (1, 2, 4)):
        sc = base.replace(users=base.users[:kj], targets=base.targets[:kj])
        rows = [_run(sc, s) for s in SCHEMES]
        out["size"].append({"k": kj, "rows": rows})
        cells = [f"{_fmt(r['rate'])} / {r['seconds']:.1f}" for r in rows]
        cells[-1] += f" ({_fmt(rows[-1].get('iterations'))})"
        print(f"| {kj} | " + " | ".join(cells) + " |", flush=True)

    print("\n## Sensitivity of penalty-sca on the defaults\n")
    print("| setting | rate | own schedule | sweeps | seconds (CPU) |")
    print("|---|---|---|---|---|")
    n, r_ref = base.num_slots, None
    settings = [{"init": "fly-hover-fly"}, {"init": "straight-flight"}, {"init": "low-complexity"}]
    # eta0 relative to the default N / R_ref (R_ref ~ 13 bit/s/Hz on the defaults' start)
    for factor in ((0.1, 10.0) if args.quick else (0.01, 0.1, 10.0)):
        settings.append({"eta0_factor": factor})
    for z in ((0.1, 0.6) if args.quick else (0.1, 0.6)):
        settings.append({"shrink": z})
    for inner in ((3,) if args.quick else (3, 20)):
        settings.append({"max_inner": inner})
    out["sensitivity"] = []
    from ipsac.network import model

    for s in settings:
        opts = dict(s)
        if "eta0_factor" in opts:
            if r_ref is None:
                from ipsac.network.schemes.penalty_sca import initial_trajectory
                r_ref = float(model.comm_rate(base, initial_trajectory(base, "fly-hover-fly")).max())
            opts = {"eta0": opts.pop("eta0_factor") * n / r_ref}
        row = _run(base, "penalty-sca", **opts)
        row["setting"] = s
        out["sensitivity"].append(row)
        label = ", ".join(f"{k}={v}" for k, v in s.items())
        print(f"| {label} | {_fmt(row['rate'])} | {_fmt(row.get('own_schedule_rate'))} "
              f"| {_fmt(row.get('iterations'))} | {row['seconds']:.1f} ({row['cpu']:.1f}) |", flush=True)
    if args.json:
        print(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
