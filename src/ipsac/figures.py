"""The figures of Section IV of Meng et al. (2022), regenerated from specs.

Each figure is a :class:`FigureSpec`: which field goes on the horizontal axis,
which values it takes, which field splits the curves into groups, and a coarse
variant for quick runs. :func:`make_figures` runs one :func:`ipsac.sweep` per
figure with all five schemes, writes the CSV behind the figure, draws it with
:mod:`ipsac.plotting` and saves it as PNG and PDF.

The paper did not publish its values, so the axes are ours (docs/model.md, "Figures"):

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
"""

from __future__ import annotations

import csv
import json
from contextlib import nullcontext
import sys
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Union

import numpy as np

from .errors import ParameterError
from .params import SystemParams
from .dispatch import SCHEMES, solve

__all__ = ["FigureSpec", "FIGURES", "TRAJECTORY", "FIGURE_KEYS", "make_figures", "read_results", "Claim",
           "check_claims", "claims_markdown", "VERDICTS"]

#: Values of a vary axis: a sequence, or a function of the base parameters giving one.
Values = Union[Sequence[Any], Callable[[SystemParams], Sequence[Any]]]


def _sensing_frequency(frame_length: np.ndarray) -> np.ndarray:
    """Sensing frequency ``1 / T_f`` [Hz]."""
    return 1.0 / np.asarray(frame_length, dtype=float)


def _per_1e4(gamma: np.ndarray) -> np.ndarray:
    """Γ̃ in units of 1e-4 (tick labels without an offset)."""
    return np.asarray(gamma, dtype=float) * 1e4


def _frequency_label(frame_length: Any) -> str:
    return f"$1/T_f$ = {1.0 / float(frame_length):g} Hz"


def _gamma_label(gamma: Any) -> str:
    from .plotting import format_number

    return rf"$\tilde{{\Gamma}} = {format_number(gamma)}$"


def _gamma_axis(fractions: Sequence[float]) -> Callable[[SystemParams], list[float]]:
    """Γ̃ values as fractions of the largest feasible one, ``M P_max / H^2``."""
    def values(base: SystemParams) -> list[float]:
        top = base.max_gain_threshold
        # Round all but the top value so that 0.025 * 4e-4 reads as 1e-05.
        return [top if f == 1 else float(f"{f * top:.12g}") for f in fractions]
    return values


def _gamma_limit(base: SystemParams) -> list[tuple[float, str]]:
    """Fig. 2(b)'s right end: no position can sense beyond Γ̃ = M P_max / H^2."""
    return [(base.max_gain_threshold,
             r"largest $\tilde{\Gamma}$: $M P_{\max}/H^2$")]


def _zip_distance(distances: Sequence[float]) -> list[tuple[float, float, float]]:
    return [(float(d), float(d), float(d)) for d in distances]


@dataclass(frozen=True)
class FigureSpec:
    """One figure: a sweep over ``vary`` drawn as rate versus ``x``.

    Attributes
    ----------
    key : str
        Short name used by ``only`` (``"2a"``).
    stem : str
        File name without suffix (``"fig2a_rate_vs_frequency"``).
    title : str
        Title drawn above the plot.
    x : str
        Field on the horizontal axis (a key, or part of a zipped key, of ``vary``).
    vary, quick_vary : mapping
        Sweep grids (see :func:`ipsac.sweep`) of the full and the quick figure; a
        value may be a function of the base parameters returning the values.
    group : str or None
        Field whose values give one curve per scheme each.
    base, quick_base : mapping
        Parameter changes applied to the base scenario (quick: on top of ``base``).
    xscale : str
    transform : callable or None
        Applied to the ``x`` values before plotting.
    xlabel : str or None
    group_format : callable or None
        Legend text of a group value.
    marks : callable or None
        Function of the base scenario giving vertical reference lines,
        ``[(x_value, text), ...]`` (e.g. the largest feasible Γ̃ in Fig. 2(b)).
    """

    key: str
    stem: str
    title: str
    x: str
    vary: Mapping[Any, Values]
    quick_vary: Mapping[Any, Values]
    group: str | None = None
    base: Mapping[str, Any] = field(default_factory=dict)
    quick_base: Mapping[str, Any] = field(default_factory=dict)
    xscale: str = "linear"
    transform: Callable[[np.ndarray], np.ndarray] | None = None
    xlabel: str | None = None
    group_format: Callable[[Any], str] | None = None
    marks: Callable[[SystemParams], list[tuple[float, str]]] | None = None

    def scenario(self, params: SystemParams, quick: bool = False) -> SystemParams:
        """The base scenario of this figure."""
        p = params.replace(**dict(self.base))
        return p.replace(**dict(self.quick_base)) if quick else p

    def grid(self, params: SystemParams, quick: bool = False) -> dict[Any, list[Any]]:
        """The sweep grid, with value functions evaluated on ``params``."""
        vary = self.quick_vary if quick else self.vary
        return {k: list(v(params) if callable(v) else v) for k, v in vary.items()}


# Quick figures: T = 40 s is a multiple of every quick T_f.
_QUICK = {"duration": 40.0}
_QUICK_STAMP = "QUICK RUN (T = 40 s, coarse axes): not the paper's figure"

FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec(
        key="2a", stem="fig2a_rate_vs_frequency", title="(a) Rate vs sensing frequency",
        x="frame_length", group="gain_threshold",
        vary={"frame_length": [0.5, 1.0, 2.0, 2.5, 4.0, 5.0, 10.0, 20.0],
              "gain_threshold": [4e-5, 6e-5, 1e-4]},
        quick_vary={"frame_length": [1.0, 5.0, 20.0], "gain_threshold": [6e-5, 1e-4]},
        quick_base=_QUICK, xscale="log", transform=_sensing_frequency,
        xlabel="Sensing frequency $1/T_f$ [Hz]", group_format=_gamma_label),
    FigureSpec(
        key="2b", stem="fig2b_rate_vs_threshold", title="(b) Rate vs beam pattern gain threshold",
        x="gain_threshold", group="frame_length",
        vary={"gain_threshold": _gamma_axis([0.025, 0.05, 0.1, 0.15, 0.2, 0.25, 0.375, 0.5,
                                             0.625, 0.75, 0.875, 0.975, 1.0]),
              "frame_length": [1.0, 5.0, 20.0]},
        quick_vary={"gain_threshold": _gamma_axis([0.025, 0.5, 1.0]), "frame_length": [5.0, 20.0]},
        quick_base=_QUICK, transform=_per_1e4,
        xlabel=r"Beam pattern gain threshold $\tilde{\Gamma}$ [$\times 10^{-4}$]",
        group_format=_frequency_label, marks=_gamma_limit),
    FigureSpec(
        key="2c", stem="fig2c_rate_vs_distance", title="(c) Rate vs target distance",
        x="target_distance", group="gain_threshold",
        vary={("target_distance", "start", "end"): _zip_distance(range(50, 601, 50)),
              "gain_threshold": [4e-5, 6e-5, 1e-4]},
        quick_vary={("target_distance", "start", "end"): _zip_distance([50, 300, 600]),
                    "gain_threshold": [6e-5]},
        quick_base=_QUICK,
        xlabel=r"Target distance $D$ [m] ($x_I = x_F = D$)", group_format=_gamma_label),
    FigureSpec(
        key="3", stem="fig3_rate_vs_speed", title="Rate vs maximum speed",
        x="max_speed", group="gain_threshold",
        vary={"max_speed": [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0],
              "gain_threshold": [6e-5, 1e-4]},
        quick_vary={"max_speed": [5.0, 30.0, 60.0], "gain_threshold": [6e-5]},
        quick_base=_QUICK,
        xlabel=r"Maximum speed $V_{\max}$ [m/s]", group_format=_gamma_label),
)

#: The trajectory figure: stem and the frames shown.
TRAJECTORY = {"key": "trajectory", "stem": "trajectory", "frames": (1, 4)}

#: Keys accepted by ``make_figures(only=...)``.
FIGURE_KEYS: tuple[str, ...] = tuple(f.key for f in FIGURES) + (TRAJECTORY["key"],)


def _select(only: str | Iterable[str] | None) -> list[str]:
    if only is None:
        return list(FIGURE_KEYS)
    names = [s.strip() for s in only.split(",")] if isinstance(only, str) else [str(s) for s in only]
    names = [n for n in names if n]
    names = [n[3:] if n.startswith("fig") and n[3:] in FIGURE_KEYS else n for n in names]
    unknown = [n for n in names if n not in FIGURE_KEYS]
    if unknown or not names:
        raise ParameterError(f"only: unknown figure(s) {', '.join(map(repr, unknown)) or '(none given)'}; "
                             f"choose from {', '.join(FIGURE_KEYS)}")
    return [k for k in FIGURE_KEYS if k in names]


def _progress_enabled(progress: bool | None) -> bool:
    if progress is not None:
        return bool(progress)
    from .progress import stderr_is_terminal
    return stderr_is_terminal()


def _save(fig: Any, out: Path, stem: str) -> list[Path]:
    from .plotting import style

    paths = []
    with style():
        for suffix in (".png", ".pdf"):
            path = out / f"{stem}{suffix}"
            # No creation date in the PDF, so that regenerated files only differ
            # where the figure does.
            fig.savefig(path, metadata={"CreationDate": None} if suffix == ".pdf" else None)
            paths.append(path)
    return paths


def _warn_invalid(result: Any, stem: str) -> None:
    bad = [r for r in result.rows if r["status"] == "ok" and r["valid"] is False]
    if bad:
        first = bad[0]
        warnings.warn(f"{stem}: {len(bad)} solution(s) failed validation, e.g. scheme "
                      f"{first['scheme']!r}; their rates are plotted anyway", RuntimeWarning,
                      stacklevel=3)


def _sweep_figure(spec: FigureSpec, params: SystemParams, out: Path, *, quick: bool,
                  schemes: Sequence[str], options: Mapping[str, Any] | None,
                  run: Mapping[str, Any]) -> tuple[list[Path], Any]:
    import matplotlib.pyplot as plt

    from .plotting import plot_sweep, stamp
    from .sweep import sweep

    base = spec.scenario(params, quick)
    opts = {k: v for k, v in (options or {}).items() if k in schemes} or None
    result = sweep(base, spec.grid(base, quick), schemes, options=opts, **run)
    csv_path = out / f"{spec.stem}.csv"
    result.to_csv(csv_path)
    _warn_invalid(result, spec.stem)
    default = {spec.x: getattr(base, spec.x)}
    if spec.group is not None:
        default[spec.group] = getattr(base, spec.group)
    ax = plot_sweep(result, spec.x, group=spec.group, xscale=spec.xscale,
                    transform=spec.transform, xlabel=spec.xlabel,
                    group_format=spec.group_format, title=spec.title,
                    highlight=None if quick else default,
                    vlines=spec.marks(base) if spec.marks else ())
    if quick:
        stamp(ax.figure, _QUICK_STAMP)
    try:
        return [csv_path, *_save(ax.figure, out, spec.stem)], result
    finally:
        plt.close(ax.figure)


def _trajectory_figure(params: SystemParams, out: Path, *, quick: bool, schemes: Sequence[str],
                       options: Mapping[str, Any] | None) -> list[Path]:
    import matplotlib.pyplot as plt

    from .plotting import plot_trajectory, stamp

    p = params.replace(**_QUICK) if quick else params
    sols = [solve(p, s, **dict((options or {}).get(s, {}))) for s in schemes]
    first, last = TRAJECTORY["frames"]
    last = min(last, p.frames)
    csv_path = out / f"{TRAJECTORY['stem']}.csv"
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        fh.write(f"# params: {json.dumps(p.to_dict())}\n")
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(["scheme", "kind", "t", "x", "average_rate"])
        for sol in sols:
            for t, x in zip(sol.times, sol.positions):
                writer.writerow([sol.scheme, "breakpoint", repr(float(t)), repr(float(x)),
                                 repr(sol.average_rate)])
            for s in sol.sensing:
                writer.writerow([sol.scheme, "sensing", repr(s.start), repr(s.position),
                                 repr(sol.average_rate)])
    ax = plot_trajectory(sols, frames=(first, last),
                         title=f"Trajectories, frames {first}-{last} "
                               f"($T_f$ = {p.frame_length:g} s, $D$ = {p.target_distance:g} m)")
    if quick:
        stamp(ax.figure, _QUICK_STAMP)
    try:
        return [csv_path, *_save(ax.figure, out, TRAJECTORY["stem"])]
    finally:
        plt.close(ax.figure)


def make_figures(out_dir: str | PathLike[str], only: str | Iterable[str] | None = None,
                 quick: bool = False, workers: int | None = None, dask: Any = None,
                 progress: bool | None = None, cache_dir: str | PathLike[str] | None = None, *,
                 params: SystemParams | None = None, schemes: Sequence[str] | None = None,
                 options: Mapping[str, Mapping[str, Any]] | None = None) -> list[Path]:
    """Regenerate the paper's Section IV figures: sweep, CSV, PNG and PDF.

    Parameters
    ----------
    out_dir : path-like
        Directory for the files (created if missing): ``<stem>.csv``, ``.png``,
        ``.pdf`` per figure (stems in :data:`FIGURES` and :data:`TRAJECTORY`). The
        sweep CSVs are :meth:`ipsac.sweep.SweepResult.to_csv` tables (read them back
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
        Coarse grids (2-3 points per curve, fewer groups, ``T = 40 s``): seconds
        instead of minutes, for tests and smoke runs.
    workers, dask, progress, cache_dir
        Passed to :func:`ipsac.sweep` (``progress`` also announces each figure on
        stderr).
    params : SystemParams, optional
        Base scenario; default the paper's.
    schemes : sequence of str, optional
        Default: all five of :data:`ipsac.schemes.SCHEMES`.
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
    base = SystemParams() if params is None else params
    if not isinstance(base, SystemParams):
        raise ParameterError(f"params: expected SystemParams, got {type(base).__name__}")
    chosen = tuple(SCHEMES if schemes is None else schemes)
    bad = [s for s in chosen if s not in SCHEMES]
    if bad or not chosen:
        raise ParameterError(f"schemes: unknown scheme(s) {', '.join(map(repr, bad)) or '(none)'}; "
                             f"must be from {', '.join(SCHEMES)}")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"out_dir: cannot create {str(out)!r}: {exc.strerror or exc}") from exc
    announce = _progress_enabled(progress)
    run = {"workers": workers, "dask": dask, "cache_dir": cache_dir, "progress": progress}
    written: list[Path] = []
    results: dict[str, Any] = {}
    specs = {f.key: f for f in FIGURES}
    from .sweep import worker_pool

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
            text = ("Quick run (T = 40 s, coarse axes): a smoke test, not the paper's scenario; "
                    "with few frames the start and end constraints weigh far more.\n\n" + text)
        _atomic_write(path, text)
        written.append(path)
    return written


def _normalized_grid(grid: Mapping[Any, Sequence[Any]]) -> Any:
    """A sweep grid as its CSV header records it (zipped keys joined by commas)."""
    named = {",".join(k) if isinstance(k, tuple) else k: list(v) for k, v in grid.items()}
    return json.loads(json.dumps(named))


def read_results(directory: str | PathLike[str], params: SystemParams | None = None,
                 quick: bool = False) -> dict[str, Any]:
    """The sweep results of the figures whose CSVs are in ``directory``.

    Only CSVs made for the figure's scenario and grid (of the full or, with
    ``quick``, the quick figures, on ``params``) count; others (missing, unreadable,
    another scenario) are left out. ``check_claims(read_results("docs/figures"))``
    recomputes the committed claims table.

    Parameters
    ----------
    directory : path-like
    params : SystemParams, optional
        Base scenario; default the paper's.
    quick : bool

    Returns
    -------
    dict
        Figure key (``"2a"``, ...) to :class:`ipsac.sweep.SweepResult`.
    """
    from .sweep import SweepResult

    base = SystemParams() if params is None else params
    found: dict[str, Any] = {}
    for spec in FIGURES:
        path = Path(directory) / f"{spec.stem}.csv"
        if not path.is_file():
            continue
        try:
            res = SweepResult.from_csv(path)
        except ParameterError:
            continue
        scenario = spec.scenario(base, quick)
        if (res.inputs.get("params") == json.loads(json.dumps(scenario.to_dict()))
                and res.inputs.get("vary") == _normalized_grid(spec.grid(scenario, quick))):
            found[spec.key] = res
    return found


def _make(keys, specs, base, out, quick, chosen, options, run, announce, results) -> list[Path]:
    written: list[Path] = []
    for key in keys:
        stem = specs[key].stem if key in specs else TRAJECTORY["stem"]
        if announce:
            print(f"ipsac figures: {stem}{' (quick)' if quick else ''}", file=sys.stderr, flush=True)
        if key in specs:
            paths, results[key] = _sweep_figure(specs[key], base, out, quick=quick, schemes=chosen,
                                                options=options, run=run)
            written += paths
        else:
            written += _trajectory_figure(base, out, quick=quick, schemes=chosen, options=options)
    return written


# ---------------------------------------------------------------------- claims
#: The verdicts of a claim: it holds at every point, at none, or at some.
VERDICTS = ("yes", "no", "mixed")

# Rate differences below this [bit/s/Hz] count as flat: they neither support nor
# contradict a trend (the solvers agree to far better than this).
_FLAT = 1e-6


@dataclass(frozen=True)
class Claim:
    """One claim of the paper's Section IV checked on the regenerated numbers.

    Attributes
    ----------
    claim : str
        The claim, in the paper's words (shortened).
    figure : str
        The figure(s) whose numbers decide it (``"2a"``, or ``"2a, 2b, 2c, 3"``).
    verdict : {"yes", "no", "mixed"}
        ``"yes"``: the claim holds at every point (every step of every curve) it
        speaks about; ``"no"``: at none; ``"mixed"``: at some and not at others
        (for a trend: the curve is not monotone).
    evidence : str
        The numbers that decide it, including where a trend breaks.
    """

    claim: str
    figure: str
    verdict: str
    evidence: str

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ParameterError(f"verdict: got {self.verdict!r}; must be one of {', '.join(VERDICTS)}")

    @property
    def holds(self) -> bool:
        """True when the verdict is ``"yes"``."""
        return self.verdict == "yes"


def _curve(result: Any, scheme: str, x: str, **fixed: Any) -> tuple[np.ndarray, np.ndarray]:
    rows = [r for r in result.rows if r["scheme"] == scheme and r["status"] == "ok"
            and all(r[k] == v for k, v in fixed.items())]
    rows.sort(key=lambda r: r[x])
    return (np.array([r[x] for r in rows], dtype=float),
            np.array([r["average_rate"] for r in rows], dtype=float))


def _paired(result: Any, a: str, b: str, x: str, **fixed: Any) -> tuple[np.ndarray, np.ndarray]:
    """``rate_a - rate_b`` at the values of ``x`` where both schemes have a rate."""
    xa, ra = _curve(result, a, x, **fixed)
    xb, rb = _curve(result, b, x, **fixed)
    common, ia, ib = np.intersect1d(xa, xb, return_indices=True)
    return common, ra[ia] - rb[ib]


def _values(result: Any, name: str) -> list[Any]:
    return sorted({r[name] for r in result.rows})


def _combine(verdicts: Sequence[str]) -> str:
    """One verdict from several: all the same, or mixed."""
    return verdicts[0] if len(set(verdicts)) == 1 else "mixed"


def _trend(y: np.ndarray) -> tuple[str, list[int]]:
    """Whether ``y`` increases along its points: verdict and the steps that go down.

    ``"yes"``: no step down (and some step up); ``"no"``: no step up; ``"mixed"``:
    steps both ways. Steps smaller than ``_FLAT`` count as neither.
    """
    step = np.diff(np.asarray(y, dtype=float))
    up, down = step > _FLAT, step < -_FLAT
    verdict = "no" if not np.any(up) else ("yes" if not np.any(down) else "mixed")
    return verdict, [int(i) for i in np.nonzero(down)[0]]


def _num(v: float) -> str:
    return f"{v:g}"


def _trend_claim(claim: str, figure: str, curves: Sequence[tuple[str, np.ndarray, np.ndarray]],
                 unit: str, what: str, increasing_x: bool) -> Claim | None:
    """A claim that ``what`` grows along ``x`` (or as ``x`` falls), on every curve.

    ``curves``: (label, x, y) with x ascending. Every step of every curve counts.
    """
    verdicts, parts = [], []
    for label, x, y in curves:
        if x.size < 2:
            continue
        xs, ys = (x, y) if increasing_x else (x[::-1], y[::-1])
        verdict, breaks = _trend(ys)
        verdicts.append(verdict)
        text = (f"{label}: {ys[0]:.3f} at {_num(xs[0])} {unit} to {ys[-1]:.3f} at "
                f"{_num(xs[-1])} {unit}")
        if verdict == "mixed":
            top = int(np.argmax(ys))
            i = breaks[0]
            text += (f", but {len(breaks)} of {ys.size - 1} steps go the other way (first: "
                     f"{ys[i]:.3f} at {_num(xs[i])} to {ys[i + 1]:.3f} at {_num(xs[i + 1])} {unit}); "
                     f"largest {ys[top]:.3f} at {_num(xs[top])} {unit}")
        elif verdict == "no":
            text += ", never growing"
        parts.append(text)
    if not verdicts:
        return None
    steps = sum(c[1].size - 1 for c in curves if c[1].size >= 2)
    return Claim(claim, figure, _combine(verdicts),
                 f"{what} [bit/s/Hz] over {steps} steps of {len(verdicts)} curve(s): " + "; ".join(parts))


def _gamma(g: float) -> str:
    return f"Γ̃ = {g:g}"


def check_claims(results: Mapping[str, Any]) -> list[Claim]:
    """Check the paper's Section IV claims on sweep results, on every point of each curve.

    A trend ("grows as ...") holds only if every step of every curve goes its way;
    where some steps go the other way the verdict is ``"mixed"`` and the evidence
    names them.

    Parameters
    ----------
    results : mapping
        Figure key (``"2a"``, ``"2b"``, ``"2c"``, ``"3"``) to its
        :class:`ipsac.sweep.SweepResult` (or anything with ``rows``); claims whose
        figure is missing are skipped.

    Returns
    -------
    list of Claim
        In the order of the paper's Section IV.
    """
    claims: list[Claim] = []
    sweeps = {k: r for k, r in results.items() if k in ("2a", "2b", "2c", "3")}
    if sweeps:
        gaps, opt_gaps = [], []
        for res in sweeps.values():
            by_point: dict[Any, dict[str, float]] = {}
            for r in res.rows:
                if r["status"] == "ok":
                    point = tuple(r[f] for f in SystemParams.field_names())
                    by_point.setdefault(point, {})[r["scheme"]] = r["average_rate"]
            for rates in by_point.values():
                if "proposed" in rates and "upper-bound" in rates:
                    gaps.append((rates["upper-bound"] - rates["proposed"]) / rates["upper-bound"])
                if "proposed" in rates and "optimal" in rates:
                    opt_gaps.append((rates["optimal"] - rates["proposed"]) / rates["optimal"])
        if gaps:
            g = np.array(gaps)
            far = int(np.sum(g >= 0.05))
            extra = (f"; Proposed is below the certified optimum by at most "
                     f"{100 * max(opt_gaps):.3f}% (median {100 * float(np.median(opt_gaps)):.4f}%), "
                     "so what separates it from the bound is the cost of x(0) = x_I, x(T) = x_F"
                     if opt_gaps else "")
            claims.append(Claim(
                "Proposed is close to the upper bound (within 5%)", ", ".join(sorted(sweeps)),
                "yes" if far == 0 else ("no" if far == g.size else "mixed"),
                f"over {g.size} points, (UB - Proposed)/UB is at most {100 * np.max(g):.2f}% "
                f"(median {100 * float(np.median(g)):.2f}%)"
                + (f", 5% or more at {far} point(s)" if far else "") + extra))
    fig = results.get("2a")
    if fig is not None:
        gammas = _values(fig, "gain_threshold")
        curves = []
        for gm in gammas:
            tf, gain = _paired(fig, "proposed", "precoder-only", "frame_length", gain_threshold=gm)
            curves.append((_gamma(gm), (1 / tf)[::-1], gain[::-1]))  # frequency ascending
        claim = _trend_claim("Gain over \"Optimal precoder only\" grows as the sensing frequency falls",
                             "2a", curves, "Hz", "Proposed - Optimal precoder only", increasing_x=False)
        if claim is not None:
            claims.append(claim)
        verdicts, parts, points = [], [], 0
        for gm in gammas:
            tf, adv = _paired(fig, "proposed", "time-division", "frame_length", gain_threshold=gm)
            if tf.size == 0:
                continue
            tf_td, td = _curve(fig, "time-division", "frame_length", gain_threshold=gm)
            rel = adv / td[np.searchsorted(tf_td, tf)]
            points += tf.size
            wins = adv > _FLAT
            verdicts.append("yes" if np.all(wins) else ("no" if not np.any(wins) else "mixed"))
            low = int(np.argmin(adv))
            # tf ascending: index 0 is the highest sensing frequency
            text = (f"{_gamma(gm)}: +{adv[0]:.3f} ({100 * rel[0]:.0f}%) at {_num(1 / tf[0])} Hz, "
                    f"smallest {adv[low]:+.3f} ({100 * rel[low]:.0f}%) at {_num(1 / tf[low])} Hz")
            if not np.all(wins):
                text += f", not ahead at {int(np.sum(~wins))} point(s)"
            parts.append(text)
        if verdicts:
            claims.append(Claim("Proposed beats \"Time division\" at high sensing frequency", "2a",
                                _combine(verdicts),
                                f"Proposed - Time division [bit/s/Hz] at all {points} points: "
                                + "; ".join(parts)))
        if len(gammas) >= 2:
            curves = []
            for g_lo, g_hi in zip(gammas, gammas[1:]):
                tf_lo, lo = _curve(fig, "proposed", "frame_length", gain_threshold=g_lo)
                tf_hi, hi_ = _curve(fig, "proposed", "frame_length", gain_threshold=g_hi)
                common, i_lo, i_hi = np.intersect1d(tf_lo, tf_hi, return_indices=True)
                freq = 1 / common[::-1]
                curves.append((f"Γ̃ {g_lo:g} to {g_hi:g}", freq, (lo[i_lo] - hi_[i_hi])[::-1]))
            claim = _trend_claim("Higher Γ̃ hurts more at high sensing frequency", "2a", curves,
                                 "Hz", "Loss of Proposed as Γ̃ steps up", increasing_x=True)
            if claim is not None:
                claims.append(claim)
    fig = results.get("2b")
    if fig is not None:
        claim = _degrades_faster(fig)
        if claim is not None:
            claims.append(claim)
    fig = results.get("2c")
    if fig is not None and len(_values(fig, "gain_threshold")) >= 2:
        curves = [_curve(fig, "proposed", "target_distance", gain_threshold=g)
                  for g in _values(fig, "gain_threshold")]
        d = curves[0][0]
        if all(np.array_equal(c[0], d) for c in curves) and d.size:
            rates = np.array([c[1] for c in curves])
            spread = (rates.max(axis=0) - rates.min(axis=0)) / rates.mean(axis=0)
            near = d <= 100
            far = int(np.argmax(spread))
            if np.any(near):
                close = (spread[near] < 0.01) & (spread[near] < 0.2 * spread[far])
                claims.append(Claim(
                    "For D below about 100 m the rates under different Γ̃ almost coincide", "2c",
                    "yes" if np.all(close) else ("no" if not np.any(close) else "mixed"),
                    "spread (max - min)/mean of Proposed across Γ̃: "
                    + ", ".join(f"{100 * s:.2f}% at D = {_num(x)} m" for x, s in zip(d[near], spread[near]))
                    + f" (coinciding: below 1% and below a fifth of the largest spread, "
                    f"{100 * spread[far]:.1f}% at D = {_num(d[far])} m)"))
    fig = results.get("3")
    if fig is not None:
        curves = [(_gamma(gm), *_paired(fig, "proposed", "precoder-only", "max_speed", gain_threshold=gm))
                  for gm in _values(fig, "gain_threshold")]
        claim = _trend_claim("Gain over \"Optimal precoder only\" grows with V_max", "3", curves, "m/s",
                             "Proposed - Optimal precoder only", increasing_x=True)
        if claim is not None:
            claims.append(claim)
    return claims


def _base_value(result: Any, name: str = "gain_threshold") -> Any:
    """The base scenario's value of ``name`` recorded in a sweep result (None if absent)."""
    params = getattr(result, "inputs", {}).get("params", {}) if hasattr(result, "inputs") else {}
    return params.get(name)


def _degrades_faster(fig: Any) -> Claim | None:
    """Fig. 2(b): at every Γ̃ of the axis, the loss since the smallest Γ̃ is larger at a
    higher sensing frequency (every pair of neighbouring frequencies, every Γ̃)."""
    tfs = _values(fig, "frame_length")  # ascending T_f: descending frequency
    losses, grid = [], None
    for tf in tfs:
        g, p = _curve(fig, "proposed", "gain_threshold", frame_length=tf)
        if g.size < 2:
            continue
        if grid is None:
            grid = g
        if not np.array_equal(g, grid):
            return None
        losses.append((tf, p[0] - p))
    if len(losses) < 2 or grid is None:
        return None
    loss = np.array([lo for _, lo in losses])  # (frequencies, gammas), highest frequency first
    freq = [f"{_num(1 / tf)} Hz" for tf, _ in losses]
    # Every neighbouring pair of frequencies at every Γ̃ beyond the first: does the
    # higher frequency lose more?
    more = loss[:-1, 1:] - loss[1:, 1:]
    ordered, against = more > _FLAT, more < -_FLAT
    verdict = "yes" if not np.any(against) else ("no" if not np.any(ordered) else "mixed")
    pairs = [f"{freq[k]} loses more than {freq[k + 1]} at {int(np.sum(ordered[k]))} of "
             f"{ordered.shape[1]} Γ̃ values" for k in range(len(freq) - 1)]
    shown = [k for k in range(1, grid.size) if k == grid.size - 1 or grid[k] == _base_value(fig)]
    text = ("; ".join(pairs) + f". Loss of Proposed since Γ̃ = {grid[0]:g} at "
            f"{', '.join(freq)}: " + "; ".join(
                f"{loss[0, k]:.3f}, " + ", ".join(f"{v:.3f}" for v in loss[1:, k]) + f" at Γ̃ = {grid[k]:g}"
                for k in shown))
    text += (" (the paper's sentence is garbled: \"...under higher sensing frequency degrades "
             "faster as compared to that with a higher one\"; read as: than with a lower one)")
    return Claim("As Γ̃ grows, the rate at higher sensing frequency degrades faster", "2b",
                 verdict, text)


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The claims as a Markdown table (verdicts other than "yes" in bold)."""
    lines = ["| claim | figure | holds | evidence |", "|---|---|---|---|"]
    lines += [f"| {c.claim} | {c.figure} | {c.verdict if c.verdict == 'yes' else f'**{c.verdict}**'} "
              f"| {c.evidence} |" for c in claims]
    return "\n".join(lines) + "\n"


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
