"""The figures of Section IV of Meng et al. (2022), regenerated from specs.

Each figure is a :class:`FigureSpec`: which field goes on the horizontal axis,
which values it takes, which field splits the curves into groups, and a coarse
variant for quick runs. :func:`make_figures` runs one :func:`ipsac.sweep` per
figure with all five schemes, writes the CSV behind the figure, draws it with
:mod:`ipsac.letter.plotting` and saves it as PNG and PDF.

The paper did not publish its values, so the axes are ours (docs/theory/letter.md, "Figures"):

==========  =========================================  ===========================
figure      horizontal axis                            groups
==========  =========================================  ===========================
2a          sensing frequency 1/T_f, T_f = 0.5..20 s    Γ̃ in {4e-5, 6e-5, 1e-4}
            (all divide T = 500 s)
2b          Γ̃ from 1e-5 to M P_max / H^2 (4e-4,        1/T_f with T_f in {1, 5, 20}
            the largest feasible value, included)
2c          target distance D = 50..600 m,              Γ̃ in {4e-5, 6e-5, 1e-4}
            x_I = x_F = D
3           V_max = 5..60 m/s                           Γ̃ in {6e-5, 1e-4}
trajectory  x(t) of every scheme over frames 1-4        (defaults)
==========  =========================================  ===========================

Every grid contains the paper's default point (T_f = 5 s, Γ̃ = 6e-5, D = 400 m,
V_max = 30 m/s), marked with a star, so the figures can be cross-checked against
each other. Quick figures carry a red "QUICK RUN" stamp.

The specs are in :mod:`ipsac.letter.figures.specs`, the claims and :func:`read_results` in
:mod:`ipsac.letter.figures.claims`; this module makes the figures and re-exports both.
"""

from __future__ import annotations

import csv
import json
import sys
import warnings
from collections.abc import Iterable, Mapping, Sequence
from contextlib import nullcontext
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ipsac.core.errors import ParameterError
from ipsac.core.files import atomic_text_file, atomic_write_text
from ipsac.engine.run import sweep, worker_pool
from ipsac.letter.dispatch import SCHEMES, solve

# Re-exported: tests, benchmarks and the CLI import these names from ipsac.letter.figures.make.
from ipsac.letter.figures.claims import VERDICTS, Claim, check_claims, claims_markdown, read_results

# The trend machinery, also used by the network model's claims (ipsac.network.figures.make).
from ipsac.letter.figures.specs import (
    FIGURE_KEYS,
    FIGURES,
    QUICK,
    QUICK_STAMP,
    TRAJECTORY,
    FigureSpec,
)
from ipsac.letter.params import SystemParams
from ipsac.plotting.output import progress_enabled, save_png_pdf

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FigureSpec",
    "FIGURES",
    "TRAJECTORY",
    "FIGURE_KEYS",
    "make_figures",
    "read_results",
    "Claim",
    "check_claims",
    "claims_markdown",
    "VERDICTS",
]


def _select(only: str | Iterable[str] | None) -> list[str]:
    if only is None:
        return list(FIGURE_KEYS)
    names = (
        [s.strip() for s in only.split(",")] if isinstance(only, str) else [str(s) for s in only]
    )
    names = [n for n in names if n]
    names = [n[3:] if n.startswith("fig") and n[3:] in FIGURE_KEYS else n for n in names]
    unknown = [n for n in names if n not in FIGURE_KEYS]
    if unknown or not names:
        raise ParameterError(
            f"only: unknown figure(s) {', '.join(map(repr, unknown)) or '(none given)'}; "
            f"choose from {', '.join(FIGURE_KEYS)}"
        )
    return [k for k in FIGURE_KEYS if k in names]


def _warn_invalid(result: Any, stem: str) -> None:
    bad = [r for r in result.rows if r["status"] == "ok" and r["valid"] is False]
    if bad:
        first = bad[0]
        warnings.warn(
            f"{stem}: {len(bad)} solution(s) failed validation, e.g. scheme "
            f"{first['scheme']!r}; their rates are plotted anyway",
            RuntimeWarning,
            stacklevel=3,
        )


def _sweep_figure(
    spec: FigureSpec,
    params: SystemParams,
    out: Path,
    *,
    quick: bool,
    schemes: Sequence[str],
    options: Mapping[str, Any] | None,
    run: Mapping[str, Any],
) -> tuple[list[Path], Any]:
    # matplotlib is loaded only when a figure is drawn (ipsac.letter.plotting imports it).
    import matplotlib.pyplot as plt

    from ipsac.letter.plotting import plot_sweep, stamp

    base = spec.scenario(params, quick)
    opts = {k: v for k, v in (options or {}).items() if k in schemes} or None
    result = sweep(base, spec.grid(base, quick), schemes, options=opts, **run)
    csv_path = out / f"{spec.stem}.csv"
    result.to_csv(csv_path)
    _warn_invalid(result, spec.stem)
    default = {spec.x: getattr(base, spec.x)}
    if spec.group is not None:
        default[spec.group] = getattr(base, spec.group)
    ax = plot_sweep(
        result,
        spec.x,
        group=spec.group,
        xscale=spec.xscale,
        transform=spec.transform,
        xlabel=spec.xlabel,
        group_format=spec.group_format,
        title=spec.title,
        highlight=None if quick else default,
        vlines=spec.marks(base) if spec.marks else (),
    )
    fig = cast("Figure", ax.figure)
    if quick:
        stamp(fig, QUICK_STAMP)
    try:
        return [csv_path, *save_png_pdf(fig, out, spec.stem)], result
    finally:
        plt.close(fig)


def _trajectory_figure(
    params: SystemParams,
    out: Path,
    *,
    quick: bool,
    schemes: Sequence[str],
    options: Mapping[str, Any] | None,
) -> list[Path]:
    # matplotlib is loaded only when a figure is drawn (ipsac.letter.plotting imports it).
    import matplotlib.pyplot as plt

    from ipsac.letter.plotting import plot_trajectory, stamp

    p = params.replace(**QUICK) if quick else params
    sols = [solve(p, s, **dict((options or {}).get(s, {}))) for s in schemes]
    first, last = TRAJECTORY["frames"]
    last = min(last, p.frames)
    csv_path = out / f"{TRAJECTORY['stem']}.csv"
    with atomic_text_file(csv_path) as fh:  # never over a device or a FIFO
        fh.write(f"# params: {json.dumps(p.to_dict())}\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(["scheme", "kind", "t", "x", "average_rate"])
        for sol in sols:
            for t, x in zip(sol.times, sol.positions):
                writer.writerow(
                    [
                        sol.scheme,
                        "breakpoint",
                        repr(float(t)),
                        repr(float(x)),
                        repr(sol.average_rate),
                    ]
                )
            for s in sol.sensing:
                writer.writerow(
                    [sol.scheme, "sensing", repr(s.start), repr(s.position), repr(sol.average_rate)]
                )
    ax = plot_trajectory(
        sols,
        frames=(first, last),
        title=f"Trajectories, frames {first}-{last} "
        f"($T_f$ = {p.frame_length:g} s, $D$ = {p.target_distance:g} m)",
    )
    fig = cast("Figure", ax.figure)
    if quick:
        stamp(fig, QUICK_STAMP)
    try:
        return [csv_path, *save_png_pdf(fig, out, TRAJECTORY["stem"])]
    finally:
        plt.close(fig)


#: Work budget (boundary cells) of the certificate per ``optimal`` point in quick figures.
QUICK_CERTIFY_WORK = 20_000


def make_figures(
    out_dir: str | PathLike[str],
    only: str | Iterable[str] | None = None,
    quick: bool = False,
    workers: int | None = None,
    dask: Any = None,
    progress: bool | None = None,
    cache_dir: str | PathLike[str] | None = None,
    *,
    params: SystemParams | None = None,
    schemes: Sequence[str] | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[Path]:
    """Regenerate the paper's Section IV figures: sweep, CSV, PNG and PDF.

    Parameters
    ----------
    out_dir : path-like
        Directory for the files (created if missing): ``<stem>.csv``, ``.png``,
        ``.pdf`` per figure (stems in :data:`FIGURES` and :data:`TRAJECTORY`). The
        sweep CSVs are :meth:`ipsac.engine.run.SweepResult.to_csv` tables (read them back
        with ``SweepResult.from_csv``); ``trajectory.csv`` has columns ``scheme, kind,
        t, x, average_rate`` with ``kind`` "breakpoint" (the piecewise-linear x(t)) or
        "sensing" (start instant and hover position of each sensing interval).
        ``claims.md`` (:func:`check_claims`) covers every figure of the directory:
        those not rerun count through their CSVs already there, if these were made
        for the same scenario and grid (:func:`read_results`).
    only : str or iterable of str, optional
        Figures to make, from :data:`FIGURE_KEYS` (``"2a"``, ``"2b"``, ``"2c"``,
        ``"3"``, ``"trajectory"``); a string may list several separated by commas.
        Default: all.
    quick : bool
        Coarse grids (2-3 points per curve, fewer groups, ``T = 40 s``) and
        ``optimal`` certified with a work budget of :data:`QUICK_CERTIFY_WORK` cells (a valid, looser
        bound) unless ``options`` says otherwise: seconds instead of minutes, for tests
        and smoke runs.
    workers, dask, progress, cache_dir
        Passed to :func:`ipsac.sweep` (``progress`` also announces each figure on
        stderr).
    params : SystemParams, optional
        Base scenario; default the paper's.
    schemes : sequence of str, optional
        Default: all five of :data:`ipsac.SCHEMES`.
    options : mapping, optional
        Per-scheme solver options, ``{scheme: {option: value}}``.

    Returns
    -------
    list of Path
        The files written, in order.

    Raises
    ------
    ParameterError
        Unknown figure, scheme or option.
    """
    keys = _select(only)
    if quick:
        opt = dict((options or {}).get("optimal", {}))
        opt.setdefault("certify_work", QUICK_CERTIFY_WORK)
        options = {**(options or {}), "optimal": opt}
    base = SystemParams() if params is None else params
    if not isinstance(base, SystemParams):
        raise ParameterError(f"params: expected SystemParams, got {type(base).__name__}")
    chosen = tuple(SCHEMES if schemes is None else schemes)
    bad = [s for s in chosen if s not in SCHEMES]
    if bad or not chosen:
        raise ParameterError(
            f"schemes: unknown scheme(s) {', '.join(map(repr, bad)) or '(none)'}; "
            f"must be from {', '.join(SCHEMES)}"
        )
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"out_dir: cannot create {str(out)!r}: {exc.strerror or exc}") from exc
    announce = progress_enabled(progress)
    run = {"workers": workers, "dask": dask, "cache_dir": cache_dir, "progress": progress}
    written: list[Path] = []
    results: dict[str, Any] = {}
    specs = {f.key: f for f in FIGURES}
    # One pool of worker processes for all figures (each start costs about a second).
    sweeps = sum(k in specs for k in keys)
    pool = worker_pool(workers) if dask is None and workers != 1 and sweeps > 1 else nullcontext()
    with pool:
        written += _make(keys, specs, base, out, quick, chosen, options, run, announce, results)
    # Claims over every figure in the directory: those not rerun come from their
    # CSVs there, if they were made for the same scenario and grid.
    for key, res in read_results(out, params=base, quick=quick).items():
        results.setdefault(key, res)
    claims = check_claims({k: results[k] for k in FIGURE_KEYS if k in results})
    if claims:
        path = out / "claims.md"
        text = claims_markdown(claims)
        if quick:
            text = (
                "Quick run (T = 40 s, coarse axes): a smoke test, not the paper's scenario; "
                "with few frames the start and end constraints weigh far more.\n\n" + text
            )
        _atomic_write(path, text)
        written.append(path)
    return written


def _make(keys, specs, base, out, quick, chosen, options, run, announce, results) -> list[Path]:
    written: list[Path] = []
    for key in keys:
        stem = specs[key].stem if key in specs else TRAJECTORY["stem"]
        if announce:
            print(
                f"ipsac figures: {stem}{' (quick)' if quick else ''}", file=sys.stderr, flush=True
            )
        if key in specs:
            paths, results[key] = _sweep_figure(
                specs[key], base, out, quick=quick, schemes=chosen, options=options, run=run
            )
            written += paths
        else:
            written += _trajectory_figure(base, out, quick=quick, schemes=chosen, options=options)
    return written


def _atomic_write(path: Path, text: str) -> None:
    atomic_write_text(path, text)
