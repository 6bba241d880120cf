"""Every figure file the docs name is one that the quick runs of both models write.

The names come from the docs, not from the code: paths under ``docs/figures/`` that
``README.md`` and the pages under ``docs/`` link to (``../figures/...`` from a page one
folder down), the names with a file suffix in the
markdown files under ``docs/figures/``, and the stems of their figure tables (a
first cell such as ``| `fig3_trajectories` |`` stands for its PNG, PDF and CSV;
``(+ `_summary.csv`)`` after it adds ``<stem>_summary.csv``). Then
``ipsac figures --quick`` writes into a directory laid out like ``docs/figures``
(the network's figures in ``network/``, from ``ipsac network figures --quick``),
and each of those names must be there, in the committed copy's format (a PNG a PNG,
a PDF a PDF).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ipsac.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
_SUFFIX = r"\.(?:png|pdf|csv|md)"


def documented_files() -> set[str]:
    """Paths relative to ``docs/figures`` of every figure file the docs name."""
    names: set[str] = set()
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        text = doc.read_text(encoding="utf-8")
        names |= set(re.findall(rf"docs/figures/([\w/-]+{_SUFFIX})", text))
        names |= set(re.findall(rf"\]\(\.\./figures/([\w/-]+{_SUFFIX})\)", text))
    for doc in sorted(FIGURES.rglob("*.md")):
        rel = doc.parent.relative_to(FIGURES)
        text = doc.read_text(encoding="utf-8")
        local = set(re.findall(rf"`([A-Za-z0-9][\w-]*{_SUFFIX})`", text))  # not a "_suffix.csv"
        for stem, extra in re.findall(
            r"^\| `([\w-]+)`(?: \(\+ `([\w-]+\.\w+)`\))? \|", text, flags=re.M
        ):
            local |= {f"{stem}.png", f"{stem}.pdf", f"{stem}.csv"} | (
                {stem + extra} if extra else set()
            )
        names |= {str(rel / n) if str(rel) != "." else n for n in local}
    return {n for n in names if not n.endswith("README.md")}


def test_the_docs_name_the_figures():
    names = documented_files()
    # the parse finds the figures of both models (a broken regex would pass the slow test vacuously)
    assert {
        "fig2a_rate_vs_frequency.png",
        "claims.md",
        "network/mc_rate_vs_threshold_summary.csv",
        "network/fig7_trajectory_schedule.pdf",
        "network/claims.md",
    } <= names
    assert len([n for n in names if n.startswith("network/")]) >= 31
    missing = sorted(n for n in names if not (FIGURES / n).is_file())
    assert not missing, f"the docs name files that are not committed: {missing}"


@pytest.mark.slow
def test_quick_runs_write_every_documented_file(tmp_path):
    out = tmp_path / "figures"
    assert (
        main(["figures", "--quick", "--out", str(out), "--no-cache", "--workers", "1", "--quiet"])
        == 0
    )
    assert (
        main(
            [
                "network",
                "figures",
                "--quick",
                "--out",
                str(out / "network"),
                "--no-cache",
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    names = documented_files()
    missing = sorted(n for n in names if not (out / n).is_file())
    assert not missing, f"the quick runs do not write: {missing}"
    for name in (n for n in names if n.endswith((".png", ".pdf"))):
        head = (out / name).read_bytes()[:4]
        assert head == (FIGURES / name).read_bytes()[:4], name  # same format as the committed file
