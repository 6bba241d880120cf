"""Benchmark the closed-form sensing precoder against the SDR solve it replaces.

Run:  python bench/letter/bench_precoder.py [--positions N] [--sdr-positions K] [--json]

Prints (1) closed-form positions per second for ``ipsac.sensing_snr`` and
``ipsac.optimal_precoder`` over N positions (default 10^6; best of 3 runs,
``time.perf_counter``), (2) the median seconds per (SDR2.1) solve with Clarabel
over K positions (default 30; each position a separate ``sdr_precoder`` call, so
each time includes building and compiling the cvxpy problem) and the amortised
seconds per position when the K positions go to one call (problem built once,
re-solved), and (3) the ratio SDR seconds per position / closed-form seconds per
position. All on the Section IV defaults, positions spread over the
sensing-feasible interval.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import ipsac
from ipsac.letter.sdr import sdr_precoder


def _best_of(fn, runs=3):
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--positions", type=int, default=10**6, help="closed-form positions (default 1e6)"
    )
    ap.add_argument("--sdr-positions", type=int, default=30, help="SDR solves (default 30)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)

    out = measure(args.positions, args.sdr_positions)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    report(out)
    return 0


def measure(positions: int, sdr_positions: int) -> dict:
    """Closed-form and SDR precoder speeds on the defaults, and their SNR agreement."""
    p = ipsac.SystemParams()
    lo, hi = p.sensing_interval
    # Stay clear of the interval's ends, where the SDR is degenerate (see ipsac.letter.sdr).
    x = np.linspace(lo, hi, positions + 2)[1:-1]

    ipsac.sensing_snr(p, x[:1000])  # warm-up
    ipsac.optimal_precoder(p, x[:1000])
    t_snr = _best_of(lambda: ipsac.sensing_snr(p, x))
    t_pre = _best_of(lambda: ipsac.optimal_precoder(p, x))

    xs = np.linspace(lo, hi, sdr_positions + 2)[1:-1]
    sdr_precoder(p, xs[0])  # warm-up: import cvxpy, first compilation
    single = []
    for xi in xs:
        t0 = time.perf_counter()
        sdr_precoder(p, xi)
        single.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    batch = sdr_precoder(p, xs)
    t_batch = (time.perf_counter() - t0) / xs.size
    sdr_median = statistics.median(single)
    # Accuracy of the closed form against the SDR on the same positions.
    max_rel_gap = float(np.max(np.abs(batch.snr / ipsac.sensing_snr(p, xs) - 1.0)))

    n = x.size
    snr_per_pos = t_snr / n
    pre_per_pos = t_pre / n
    out = {
        "antennas": p.antennas,
        "closed_form_positions": n,
        "sensing_snr_positions_per_second": n / t_snr,
        "optimal_precoder_positions_per_second": n / t_pre,
        "sensing_snr_seconds_per_position": snr_per_pos,
        "optimal_precoder_seconds_per_position": pre_per_pos,
        "sdr_solver": batch.solver,
        "sdr_positions": int(xs.size),
        "sdr_median_seconds_per_solve": sdr_median,
        "sdr_batched_seconds_per_position": t_batch,
        "ratio_sdr_to_sensing_snr": sdr_median / snr_per_pos,
        "ratio_sdr_to_optimal_precoder": sdr_median / pre_per_pos,
        "ratio_sdr_batched_to_optimal_precoder": t_batch / pre_per_pos,
        "max_relative_snr_gap_closed_form_vs_sdr": max_rel_gap,
    }
    return out


def report(out: dict) -> None:
    """Print the table of :func:`measure`."""
    lo, hi = ipsac.SystemParams().sensing_interval  # the defaults measure() runs on
    solver, k = out["sdr_solver"], out["sdr_positions"]
    snr_per_pos = out["sensing_snr_seconds_per_position"]
    pre_per_pos = out["optimal_precoder_seconds_per_position"]
    sdr_median = out["sdr_median_seconds_per_solve"]
    t_batch = out["sdr_batched_seconds_per_position"]
    max_rel_gap = out["max_relative_snr_gap_closed_form_vs_sdr"]
    print(
        f"Sensing precoder, Section IV defaults (M = {out['antennas']}), positions in "
        f"[{lo:.1f}, {hi:.1f}] m"
    )
    print()
    print(f"{'method':<42} {'positions/s':>14} {'s/position':>12}")
    print("-" * 70)
    print(
        f"{'closed form: sensing_snr':<42} {out['sensing_snr_positions_per_second']:>14.4g} {snr_per_pos:>12.3g}"
    )
    print(
        f"{'closed form: optimal_precoder':<42} {out['optimal_precoder_positions_per_second']:>14.4g} {pre_per_pos:>12.3g}"
    )
    print(
        f"{f'SDR ({solver}), median of {k} single solves':<42} "
        f"{1 / sdr_median:>14.4g} {sdr_median:>12.3g}"
    )
    print(
        f"{f'SDR ({solver}), {k} positions in one call':<42} {1 / t_batch:>14.4g} {t_batch:>12.3g}"
    )
    print("-" * 70)
    print(f"ratio SDR solve / sensing_snr          : {out['ratio_sdr_to_sensing_snr']:.3g}")
    print(f"ratio SDR solve / optimal_precoder     : {out['ratio_sdr_to_optimal_precoder']:.3g}")
    print(
        f"ratio SDR batched / optimal_precoder   : {out['ratio_sdr_batched_to_optimal_precoder']:.3g}"
    )
    print(f"max |SNR_closed / SNR_SDR - 1| on the SDR positions: {max_rel_gap:.2g}")


if __name__ == "__main__":
    raise SystemExit(main())
