"""Scoring a solver on a benchmark suite: the model-independent part.

A suite is a list of scenarios, each with the best rate any solver is known to reach
(validated) and a certified upper bound on every solver's rate. :func:`run_suite`
calls a user's solver on each scenario in a child process with a time limit, hands
what it returns to the model's judge (which validates it independently), and scores
it: the rate, the gap to the certified bound, the ratio to the best known. The
letter's and the network's suites (:mod:`ipsac.letter.suite`,
:mod:`ipsac.network.suite`) supply the scenarios and the judges.

The time limit is a safety stop on the user's code, not a budget of ipsac's: it
never changes a number ipsac computes, and a row says when it fired.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import math
import multiprocessing
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields
from importlib import resources
from os import PathLike
from pathlib import Path
from typing import Any

from ipsac.core.errors import IpsacError, ParameterError
from ipsac.core.files import atomic_write_text

__all__ = [
    "SuiteEntry",
    "Score",
    "SuiteScores",
    "Judgement",
    "load_solver",
    "run_suite",
    "call_with_limit",
    "names_of",
    "read_suite_file",
    "judgement_of",
    "judgement_of_evaluation",
    "entries_from_data",
    "SCORE_COLUMNS",
]

#: Columns of a scores CSV, in order.
SCORE_COLUMNS = (
    "scenario",
    "rate",
    "certified_bound",
    "gap",
    "best_known",
    "ratio",
    "seconds",
    "valid",
    "why",
)


@dataclass(frozen=True)
class SuiteEntry:
    """One scenario of a suite.

    Attributes
    ----------
    name : str
        Unique name within the suite.
    params : object
        The scenario (:class:`ipsac.SystemParams` or :class:`ipsac.network.Scenario`).
    best_rate : float
        The best validated average rate known [bit/s/Hz] and the scheme that reached it.
    best_scheme : str
    certified_bound : float
        A rigorous upper bound on the average rate of every feasible solution [bit/s/Hz].
    tags : tuple of str
        What the scenario stands for (``"defaults"``, ``"figure"``, ``"random"``, ...).
    rates : dict
        Each built-in scheme's validated rate (``nan`` where it found none).
    """

    name: str
    params: Any
    best_rate: float
    best_scheme: str
    certified_bound: float
    tags: tuple[str, ...] = ()
    rates: dict[str, float] | None = None


@dataclass(frozen=True)
class Judgement:
    """A model's verdict on what a solver returned: the rate if valid, else why not."""

    rate: float
    valid: bool
    why: str = ""


@dataclass(frozen=True)
class Score:
    """One scored row: the solver's result on one scenario.

    ``gap = (certified_bound - rate) / rate`` (as the certificates' gaps) and ``ratio = rate / best_known``;
    both are ``nan`` unless the result is valid. ``why`` says what went wrong (an
    exception, the time limit, a failed validation check).
    """

    scenario: str
    rate: float
    certified_bound: float
    gap: float
    best_known: float
    ratio: float
    seconds: float
    valid: bool
    why: str

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SuiteScores:
    """A solver's scores on a suite (one :class:`Score` per scenario)."""

    solver: str
    suite: str
    scores: tuple[Score, ...]

    @property
    def valid(self) -> int:
        """How many scenarios got a valid result."""
        return sum(s.valid for s in self.scores)

    @property
    def mean_gap(self) -> float:
        """Mean gap to the certified bound over the valid results (``nan`` if none)."""
        gaps = [s.gap for s in self.scores if s.valid]
        return float(sum(gaps) / len(gaps)) if gaps else math.nan

    @property
    def mean_ratio(self) -> float:
        """Mean ratio to the best known rate, counting an invalid result as 0."""
        if not self.scores:
            return math.nan
        return float(sum(s.ratio if s.valid else 0.0 for s in self.scores) / len(self.scores))

    def to_csv(self, path: str | PathLike[str] | None = None) -> str:
        """The scores as CSV text (written atomically to ``path`` if given)."""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=SCORE_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for s in self.scores:
            writer.writerow({k: _cell(v) for k, v in s.to_dict().items()})
        text = buf.getvalue()
        if path is not None:
            atomic_write_text(Path(path), text, "out")
        return text

    def table(self) -> str:
        """The scores as a Markdown table, with a summary line."""
        lines = [
            f"Solver `{self.solver}` on suite `{self.suite}`: {self.valid}/{len(self.scores)} "
            f"valid, mean gap to the certificate {_pct(self.mean_gap)}, mean ratio to the "
            f"best known {_num(self.mean_ratio)}.",
            "",
            "| scenario | rate | certified bound | gap | best known | ratio | seconds | valid |",
            "|---|---:|---:|---:|---:|---:|---:|---|",
        ]
        for s in self.scores:
            ok = "yes" if s.valid else f"no: {s.why}"
            lines.append(
                f"| {s.scenario} | {_num(s.rate)} | {_num(s.certified_bound)} | {_pct(s.gap)} | "
                f"{_num(s.best_known)} | {_num(s.ratio)} | {s.seconds:.2f} | {ok} |"
            )
        return "\n".join(lines) + "\n"


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return repr(v)
    return v


def _num(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.4f}"


def _pct(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:.2f}%"


def load_solver(spec: str) -> Callable[..., Any]:
    """The callable named ``"package.module:function"`` (the CLI's ``--solver``).

    Raises
    ------
    ParameterError
        The spec is malformed, the module cannot be imported or has no such callable.
    """
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ParameterError(f"solver: got {spec!r}; expected 'package.module:function'")
    try:
        mod = importlib.import_module(module)
    except Exception as exc:  # the user's module: any failure is a bad --solver
        raise ParameterError(
            f"solver: cannot import {module!r}: {type(exc).__name__}: {exc}"
        ) from None
    fn: Any = mod
    for part in name.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise ParameterError(f"solver: module {module!r} has no {name!r}")
    if not callable(fn):
        raise ParameterError(f"solver: {spec!r} is not callable")
    return fn


def _child(conn: Any, solver: Callable[..., Any], params: Any) -> None:
    start = time.perf_counter()
    try:
        value = solver(params)
        conn.send(("ok", value, time.perf_counter() - start))
    except BaseException as exc:  # the user's code: report whatever it raised
        last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        where = f" ({last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno})" if last else ""
        conn.send(("error", f"{type(exc).__name__}: {exc}{where}", time.perf_counter() - start))
    finally:
        conn.close()


def _context() -> Any:
    methods = multiprocessing.get_all_start_methods()
    # fork lets a solver defined in a notebook or a test run in the child.
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def call_with_limit(
    solver: Callable[..., Any], params: Any, time_limit: float
) -> tuple[str, Any, float]:
    """Run ``solver(params)`` in a child process for at most ``time_limit`` seconds.

    Returns ``(status, value, seconds)``: ``("ok", result, s)``, ``("error", message, s)``
    or ``("timeout", None, time_limit)``.
    """
    ctx = _context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, solver, params), daemon=True)
    proc.start()
    send.close()
    try:
        if recv.poll(time_limit):
            try:
                status, value, seconds = recv.recv()
            except EOFError:
                status, value, seconds = "error", "the solver's process died", math.nan
        else:
            status, value, seconds = "timeout", None, float(time_limit)
    finally:
        recv.close()
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)
            if proc.is_alive():
                proc.kill()
        proc.join()
    if (
        status == "error"
        and proc.exitcode not in (0, None)
        and value == "the solver's process died"
    ):
        value = f"the solver's process died (exit code {proc.exitcode})"
    return status, value, seconds


def run_suite(
    entries: Sequence[SuiteEntry],
    solver: Callable[..., Any],
    judge: Callable[[SuiteEntry, Any], Judgement],
    *,
    solver_name: str,
    suite_name: str,
    time_limit: float = 60.0,
    progress: Callable[[int, int, str], None] | None = None,
) -> SuiteScores:
    """Score ``solver`` on every entry: call it with a time limit, judge, compare.

    Parameters
    ----------
    entries : sequence of SuiteEntry
    solver : callable
        ``solver(params)``; run in a child process (forked where the platform can).
    judge : callable
        ``judge(entry, returned) -> Judgement``: the model's independent validation of
        what the solver returned; it raises nothing for bad output (it says why).
    time_limit : float
        Seconds per scenario [s], > 0; a solver still running then is stopped and
        its row says so.
    progress : callable, optional
        ``progress(i, n, name)`` before each scenario.
    """
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit) and time_limit > 0):
        raise ParameterError(f"time_limit: got {time_limit!r}; need a positive number of seconds")
    scores = []
    for i, entry in enumerate(entries):
        if progress is not None:
            progress(i, len(entries), entry.name)
        status, value, seconds = call_with_limit(solver, entry.params, float(time_limit))
        if status == "ok":
            verdict = judge(entry, value)
        elif status == "timeout":
            verdict = Judgement(math.nan, False, f"time limit of {time_limit:g} s reached")
        else:
            verdict = Judgement(math.nan, False, str(value))
        scores.append(_score(entry, verdict, seconds))
    return SuiteScores(solver_name, suite_name, tuple(scores))


def judgement_of(validate: Callable[[Any], Any], solution: Any) -> Judgement:
    """Run a model's independent validator on ``solution``; a valid report gives its
    recomputed rate, a failed one names the failed checks, an error says what it was."""
    try:
        report = validate(solution)
    except (IpsacError, ValueError, TypeError) as exc:
        return Judgement(math.nan, False, f"{type(exc).__name__}: {exc}")
    if not report.ok:
        failed = "; ".join(f"{c.name}: {c.detail}" for c in report.failed)
        return Judgement(math.nan, False, f"invalid ({failed})")
    return Judgement(float(report.recomputed_rate), True)


def judgement_of_evaluation(ev: Any) -> Judgement:
    """An :class:`~ipsac.core.evaluation.Evaluation` as a verdict: its validated rate,
    or every broken constraint with where and by how much."""
    if ev.ok:
        return Judgement(float(ev.report.recomputed_rate), True)
    if ev.violations:
        why = "; ".join(f"{v.constraint} at {v.where}: {v.detail}" for v in ev.violations)
    elif ev.report is not None:
        why = "; ".join(f"{c.name}: {c.detail}" for c in ev.report.failed)
    else:
        why = "no solution"
    return Judgement(math.nan, False, f"invalid ({why})")


def _score(entry: SuiteEntry, verdict: Judgement, seconds: float) -> Score:
    ok = verdict.valid and math.isfinite(verdict.rate)
    rate = float(verdict.rate) if ok else math.nan
    bound, best = float(entry.certified_bound), float(entry.best_rate)
    gap = (bound - rate) / rate if ok and rate > 0 else math.nan
    ratio = rate / best if ok else math.nan
    return Score(entry.name, rate, bound, gap, best, ratio, float(seconds), ok, verdict.why)


def names_of(entries: Iterable[SuiteEntry]) -> list[str]:
    """The entries' names, in order."""
    return [e.name for e in entries]


def read_suite_file(package: str, version: str) -> dict[str, Any]:
    """The shipped suite file ``<package>/data/suite-<version>.json``, parsed."""
    name = f"suite-{version}.json"
    try:
        text = resources.files(package).joinpath("data").joinpath(name).read_text()
    except FileNotFoundError:
        raise ParameterError(
            f"suite version {version!r}: no file {name} in {package}.data"
        ) from None
    data: dict[str, Any] = json.loads(text)
    return data


def entries_from_data(
    data: dict[str, Any],
    key: str,
    make_params: Callable[..., Any],
    names: Sequence[str] | None = None,
) -> list[SuiteEntry]:
    """The entries of a parsed suite file; ``data["entries"][i][key]`` holds the
    scenario's fields for ``make_params``. ``names`` keeps only those (in the suite's
    order); an unknown name is a :class:`ParameterError`."""
    entries = [
        SuiteEntry(
            name=e["name"],
            params=make_params(**e[key]),
            best_rate=float(e["best_rate"]),
            best_scheme=e["best_scheme"],
            certified_bound=float(e["certified_bound"]),
            tags=tuple(e["tags"]),
            rates={k: float(v) for k, v in e["rates"].items()},
        )
        for e in data["entries"]
    ]
    if names is None:
        return entries
    known = {e.name for e in entries}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ParameterError(
            f"suite scenarios: unknown {', '.join(map(repr, unknown))}; choose from "
            f"{', '.join(sorted(known))}"
        )
    return [e for e in entries if e.name in set(names)]
