"""MkDocs hook: the Benchmarks page's tables, generated from ``bench/results/``.

A line ``<!-- bench:NAME -->`` in a page is replaced by the table ``TABLES[NAME]``
computes from the committed result files; ``<!-- bench-file:FILE -->`` by the file
itself (a ``.md`` file as Markdown, any other as a code block). No number on the
Benchmarks page is typed by hand. Standard library only, so that the hook runs
wherever mkdocs does; ``tests/test_docs.py`` checks the tables against the CSVs.
"""

from __future__ import annotations

import csv
import json
import re
import statistics
from collections import Counter
from collections.abc import Callable
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[2] / "bench" / "results"
MARKER = re.compile(r"^<!-- bench:([\w-]+) -->$", flags=re.M)
FILE_MARKER = re.compile(r"^<!-- bench-file:([\w.-]+) -->$", flags=re.M)

# The letter's certificate runs: file -> how it was run.
CERTIFICATE_RUNS = {
    "certificate_2s.csv": "`certify_time=2` (the default)",
    "certificate_10s.csv": "`certify_time=10`",
    "certificate_to_1e-5.csv": "`gap_tol=1e-5, certify_time=150, time_budget=200`",
}
# Each figure's two axes in the certificate CSVs' `changes`: (rows, columns).
FIGURE_AXES = {
    "2a": ("gain_threshold", "frame_length"),
    "2b": ("frame_length", "gain_threshold"),
    "2c": ("gain_threshold", "target_distance"),
    "3": ("gain_threshold", "max_speed"),
}


def read_rows(name: str) -> list[dict[str, str]]:
    """Rows of ``bench/results/<name>``, skipping ``#`` comment lines."""
    with open(RESULTS / name, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of string cells."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _g(value: float) -> str:
    return f"{value:.1e}" if value else "0"


def certificate_runs() -> str:
    """The letter's certificate: the defaults and the 117 figure points, per run."""
    rows = []
    for name, how in CERTIFICATE_RUNS.items():
        data = read_rows(name)
        defaults = next(r for r in data if r["figure"] == "defaults")
        points = [r for r in data if r["figure"] != "defaults"]
        gaps = [float(r["gap"]) for r in points]
        rows.append(
            [
                how,
                f"{_g(float(defaults['gap']))} (bound {float(defaults['upper_bound']):.9f}, "
                f"{float(defaults['seconds']):.1f} s)",
                f"{_g(statistics.median(gaps))} / {_g(max(gaps))}",
                f"{sum(g <= 1e-5 for g in gaps)} of {len(gaps)}",
                f"{sum(g <= 1e-6 for g in gaps)} of {len(gaps)}",
                f"{sum(float(r['seconds']) for r in points):.0f} s",
                "yes" if all(r["optimal_ge_proposed"] == "True" for r in data) else "**no**",
            ]
        )
    header = [
        "run",
        "defaults: gap (bound, seconds)",
        "figure points: median / max gap",
        "gap <= 1e-5",
        "gap <= 1e-6",
        "seconds, all points",
        "optimal >= proposed everywhere",
    ]
    return markdown_table(header, rows)


def _axis(value: float) -> str:
    return f"{value:g}"


def certificate_points() -> str:
    """Per figure point: the certified gap with 2 s and the seconds to reach 1e-5."""
    gaps = {(r["figure"], r["changes"]): r for r in read_rows("certificate_2s.csv")}
    slow = {(r["figure"], r["changes"]): r for r in read_rows("certificate_to_1e-5.csv")}
    out = []
    for figure, (row_key, col_key) in FIGURE_AXES.items():
        cells: dict[tuple[float, float], str] = {}
        for key, r in gaps.items():
            if key[0] != figure:
                continue
            changes = json.loads(r["changes"])
            seconds = float(slow[key]["seconds"]) if key in slow else float("nan")
            cells[(changes[row_key], changes[col_key])] = f"{_g(float(r['gap']))} / {seconds:.0f} s"
        row_values = sorted({k[0] for k in cells})
        col_values = sorted({k[1] for k in cells})
        table = markdown_table(
            [row_key, *map(_axis, col_values)],
            [[_axis(a), *(cells.get((a, b), "-") for b in col_values)] for a in row_values],
        )
        out.append(f"**Fig. {figure}** (rows: {row_key}, columns: {col_key})\n\n{table}")
    return "\n\n".join(out)


def network_heuristics() -> str:
    """The cheap network schemes on the defaults and the figure cases (after issue 18)."""
    rows = []
    for r in read_rows("network_heuristics_after.csv"):
        rate = f"{float(r['rate']):.4f}" if r["rate"] else r["error"].split(":", 1)[0]
        options = "" if r["options"] == "{}" else f"`{r['options']}`"
        rows.append([r["case"], r["scheme"], options, rate, r["seconds"], r["peak_rss_mb"]])
    return markdown_table(
        ["case", "scheme", "options", "rate [bit/s/Hz]", "wall s", "peak RSS [MB]"], rows
    )


def network_optimal_fuzz() -> str:
    """`optimal` on seeded random scenarios: outcomes, gaps, memory and time."""
    rows = []
    for name in ("network_optimal_fuzz.csv", "network_optimal_fuzz_stress.csv"):
        data = read_rows(name)
        outcomes = Counter(r["outcome"] for r in data)
        valid = [r for r in data if r["outcome"] == "valid"]
        gaps = [float(r["gap"]) for r in valid]
        seconds = [float(r["seconds"]) for r in valid]
        rows.append(
            [
                f"`{name}`",
                ", ".join(f"{n} {k}" for k, n in sorted(outcomes.items())),
                f"{100 * statistics.median(gaps):.2f}% / {100 * max(gaps):.2f}%" if gaps else "-",
                "yes" if all(r["not_below_starts"] == "True" for r in valid) else "**no**",
                f"{max(float(r['peak_mb']) for r in data if r['peak_mb']):.0f}",
                f"{max(seconds):.0f}" if seconds else "-",
            ]
        )
    header = [
        "file",
        "outcomes",
        "certified gap: median / max",
        "never below a start",
        "peak MB",
        "slowest s",
    ]
    return markdown_table(header, rows)


def network_schedule() -> str:
    """The per-frame scheduler on random placements: how often the MILP proves its optimum."""
    rows = []
    for name in (
        "network_schedule_hover_30.csv",
        "network_schedule_straight_100.csv",
        "network_schedule_straight_hard24_cut.csv",
    ):
        data = read_rows(name)
        for method in sorted({r["method"] for r in data}):
            part = [r for r in data if r["method"] == method]
            status = Counter(r["status"] for r in part)
            seconds = [float(r["seconds"]) for r in part]
            gaps = [float(r["mip_gap"]) for r in part if r["mip_gap"]]
            rows.append(
                [
                    f"`{name}`",
                    method,
                    ", ".join(f"{n} {k}" for k, n in sorted(status.items())),
                    f"{statistics.median(seconds):.2f} / {max(seconds):.1f}",
                    _g(max(gaps)) if gaps else "-",
                ]
            )
    header = ["file", "method", "frames", "seconds: median / max", "largest MIP gap"]
    return markdown_table(header, rows)


TABLES: dict[str, Callable[[], str]] = {
    "certificate-runs": certificate_runs,
    "certificate-points": certificate_points,
    "network-heuristics": network_heuristics,
    "network-optimal-fuzz": network_optimal_fuzz,
    "network-schedule": network_schedule,
}


def include_file(name: str) -> str:
    """A committed result file: Markdown as it is, anything else in a code block."""
    text = (RESULTS / name).read_text(encoding="utf-8").rstrip("\n")
    return text if name.endswith(".md") else f"```text\n{text}\n```"


def render(markdown: str) -> str:
    """``markdown`` with every bench marker replaced; an unknown name raises KeyError."""
    markdown = MARKER.sub(lambda m: TABLES[m.group(1)](), markdown)
    return FILE_MARKER.sub(lambda m: include_file(m.group(1)), markdown)


def on_page_markdown(markdown: str, page, config, files) -> str:
    """MkDocs event: fill the bench markers of a page."""
    return render(markdown)
