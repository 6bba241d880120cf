"""The README runs as written, and every rate in its schemes tables has a source.

Python blocks run as scripts in a temporary directory, and the ``ipsac ...``
commands of its bash blocks through the CLI (machinery in ``doc_blocks.py``, shared
with ``test_docs.py``). The rates tables: the letter's rates are computed here from
the defaults, the network's cheap schemes and Algorithm 1 are read from the
committed ``bench/results/`` files, and the network's ``optimal`` is computed here
(slow). The letter's claims table lives on the Reproducing page
(``tests/test_docs.py`` checks it).
"""

from __future__ import annotations

import csv
import re

import pytest
from doc_blocks import ROOT, blocks, ipsac_commands, run_commands, run_script, small

import ipsac
from ipsac.network import Scenario
from ipsac.network import solve as network_solve

README = (ROOT / "README.md").read_text(encoding="utf-8")
RESULTS = ROOT / "bench" / "results"


def _table(title: str) -> dict[str, str]:
    """``scheme -> printed rate`` of the README table that follows the line ``title``."""
    after = README.split(title, 1)[1]
    table = re.search(r"^\|.*?(?=\n\n)", after, flags=re.S | re.M)
    assert table is not None
    rows = {}
    for line in table.group(0).splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[-1]
    return rows


LETTER = _table("Letter (Section IV's defaults")
NETWORK = _table("Network (the journal's defaults")


def _printed(value: float, text: str) -> bool:
    """``value`` rounded to the decimals of ``text`` reads ``text``."""
    decimals = len(text.split(".")[1])
    return f"{value:.{decimals}f}" == text


def _csv_rows(name: str) -> list[dict[str, str]]:
    with open(RESULTS / name, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def test_readme_has_code_blocks():
    assert blocks(README, "python") and blocks(README, "bash")
    assert any(ipsac_commands(b) for b in blocks(README, "bash"))
    assert len(README.splitlines()) <= 160  # a newcomer reads it in one sitting


@pytest.mark.parametrize("index", range(len(blocks(README, "python"))))
def test_python_block_runs_as_a_script(index, tmp_path):
    run_script(blocks(README, "python")[index], tmp_path, f"readme_block_{index}.py")


@pytest.mark.slow  # ipsac figures, a certified solve and a sweep: about a minute
def test_bash_block_commands_run(tmp_path):
    commands = [small(argv) for block in blocks(README, "bash") for argv in ipsac_commands(block)]
    run_commands(commands, tmp_path)


def test_letter_rates_are_the_computed_ones():
    assert set(LETTER) == set(ipsac.SCHEMES)  # every scheme, none invented
    p = ipsac.SystemParams()
    for scheme, text in LETTER.items():
        options = {"certify": False} if scheme == "optimal" else {}
        rate = ipsac.solve(p, scheme, **options).average_rate
        assert _printed(rate, text), (scheme, rate, text)


def test_letter_bound_is_the_committed_one():
    defaults = next(r for r in _csv_rows("certificate_work.csv") if r["figure"] == "defaults")
    bound = float(defaults["upper_bound_new"])
    assert f"certified bound on the defaults is {bound:.9f}" in " ".join(README.split())
    assert _printed(float(defaults["rate_new"]), LETTER["optimal"])
    # The budget counts work, so this machine computes the committed bound bit for bit.
    assert ipsac.solve(ipsac.SystemParams(), "optimal").certificate.upper_bound == bound


def test_network_rates_are_the_committed_ones():
    assert set(NETWORK) == set(ipsac.network.SCHEMES)
    cheap = {
        r["scheme"]: float(r["rate"])
        for r in _csv_rows("network_heuristics_after.csv")
        if r["case"] == "defaults" and r["options"] == "{}"
    }
    for scheme in ("straight-flight", "fly-hover-fly", "low-complexity"):
        assert _printed(cheap[scheme], NETWORK[scheme]), scheme
    sca = next(
        float(r["rate"])
        for r in _csv_rows("network_sca_scan.csv")
        if r["scenario"] == "defaults" and float(r["eta0_value"]) == 1e6 and r["shrink"] == "0.3"
    )
    assert _printed(sca, NETWORK["penalty-sca"])


@pytest.mark.slow
def test_network_optimal_rate_is_the_computed_one():
    rate = network_solve(Scenario(), "optimal", certify=False).average_rate
    assert _printed(rate, NETWORK["optimal"]), rate
