"""Is the optimal scheme's default lattice converged at every point of the figures?

Run:  python bench/letter/bench_convergence.py [--factor 2] [--only 2a,2b,2c,3] [--json]

For every point of the paper's figures (ipsac.letter.figures.make.FIGURES), solves "optimal" on
the default lattice and on one ``factor`` times finer in time (and space), and
prints the largest relative difference of the refined rates and of the raw lattice
rates, per figure.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

import ipsac
from ipsac.letter.figures.make import FIGURES
from ipsac.letter.schemes.optimal import lattice_for


def _points(spec, base):
    grid = spec.grid(spec.scenario(base))
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        changes = {}
        for key, value in zip(keys, combo):
            if isinstance(key, tuple):
                changes.update(dict(zip(key, value)))
            else:
                changes[key] = value
        yield spec.scenario(base).replace(**changes)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factor", type=float, default=2.0)
    ap.add_argument("--only", default="2a,2b,2c,3")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    wanted = args.only.split(",")
    base = ipsac.SystemParams()
    out = {}
    for spec in FIGURES:
        if spec.key not in wanted:
            continue
        worst = {"refined": 0.0, "lattice": 0.0, "points": 0, "seconds": 0.0}
        t0 = time.perf_counter()
        for p in _points(spec, base):
            coarse = ipsac.solve(p, "optimal", certify=False)
            fine = ipsac.solve(
                p, "optimal", time_step=lattice_for(p).dt / args.factor, certify=False
            )
            worst["refined"] = max(
                worst["refined"], abs(coarse.average_rate - fine.average_rate) / fine.average_rate
            )
            worst["lattice"] = max(
                worst["lattice"],
                abs(coarse.info["lattice_rate"] - fine.info["lattice_rate"])
                / fine.info["lattice_rate"],
            )
            worst["points"] += 1
        worst["seconds"] = time.perf_counter() - t0
        out[spec.key] = worst
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"optimal: default lattice vs {args.factor:g}x finer, largest relative difference")
    print(f"{'figure':<8}{'points':>7}{'refined':>12}{'lattice':>12}{'seconds':>9}")
    for k, w in out.items():
        print(
            f"{k:<8}{w['points']:>7d}{w['refined']:>12.2e}{w['lattice']:>12.2e}{w['seconds']:>9.1f}"
        )


if __name__ == "__main__":
    main()
