"""The docs site runs as written: code blocks, examples, generated tables, claims, nav.

Every ```python block of every page of the site (``mkdocs.yml``'s nav) runs as a script in a temporary
directory, and every ``ipsac ...`` command of its ```bash blocks through the CLI
(machinery in ``doc_blocks.py``, shared with ``test_readme.py``); so does every
script in ``examples/``. Blocks and examples that take more than a few seconds are
marked ``slow``. The Benchmarks page's tables come from ``bench/results/`` through
the mkdocs hook, and the letter's claims table on the Reproducing page is
``docs/figures/claims.md``, which must equal what
:func:`ipsac.letter.figures.make.check_claims` gives on the committed CSVs.
"""

from __future__ import annotations

import csv
import importlib.util
import re
from pathlib import Path

import pytest
from doc_blocks import (
    ROOT,
    blocks,
    config_files,
    ipsac_commands,
    run_commands,
    run_script,
    small,
)

from ipsac.letter.figures.make import check_claims, claims_markdown, read_results

DOCS = ROOT / "docs"
NAV = re.findall(r":\s+([\w/.-]+\.md)$", (ROOT / "mkdocs.yml").read_text(), flags=re.M)
# The pages of the site (a page missing from a branch, written by another helper, is
# skipped here; test_nav_lists_every_page_once holds ours).
PAGES = [page for page in NAV if (DOCS / page).is_file()]
EXAMPLES = sorted(p.name for p in (ROOT / "examples").glob("*.py"))

# Blocks (page, index) and examples that take more than a few seconds on 2 cores.
SLOW_BLOCKS = {
    ("tutorials/letter.md", 1),  # optimal with its certificate
    ("tutorials/letter.md", 3),  # a sweep on two worker processes
    ("tutorials/monte-carlo.md", 0),  # 16 network solves
    ("tutorials/cluster.md", 0),  # a Dask LocalCluster
}
SLOW_BASH = {
    "getting-started.md",  # the letter's figures and sweeps
    "tutorials/monte-carlo.md",
    "tutorials/network.md",
    "theory/network.md",
    "reproducing/letter.md",  # ipsac figures, twice
    "reproducing/network.md",  # ipsac network figures
}
SLOW_EXAMPLES = {"monte_carlo.py", "letter_edit_and_run.py", "network_edit_and_run.py"}


def _text(page: str) -> str:
    return (DOCS / page).read_text(encoding="utf-8")


def _params(cases, slow):
    """Every block runs in a process of its own (2-5 s each, some minutes for those in
    ``slow``): all of them run with ``-m slow``, which CI runs, so that the default run
    stays under five minutes on 2 cores."""
    return [pytest.param(*c, marks=[pytest.mark.slow]) for c in cases]


PYTHON_BLOCKS = [(page, i) for page in PAGES for i in range(len(blocks(_text(page), "python")))]
BASH_PAGES = [page for page in PAGES if any(ipsac_commands(b) for b in blocks(_text(page), "bash"))]


def test_the_docs_have_code_to_run():
    # a broken block regex or page glob would make the tests below pass vacuously
    assert len(PYTHON_BLOCKS) >= 8 and "tutorials/letter.md" in BASH_PAGES
    assert {"letter_edit_and_run.py", "network_edit_and_run.py", "monte_carlo.py"} <= set(EXAMPLES)


@pytest.mark.parametrize(("page", "index"), _params(PYTHON_BLOCKS, SLOW_BLOCKS))
def test_python_block_runs(page, index, tmp_path):
    code = blocks(_text(page), "python")[index]
    run_script(code, tmp_path, f"{Path(page).stem}_{index}.py")


@pytest.mark.parametrize("page", _params([(p,) for p in BASH_PAGES], {(p,) for p in SLOW_BASH}))
def test_bash_block_commands_run(page, tmp_path):
    text = _text(page)
    commands = [small(argv) for b in blocks(text, "bash") for argv in ipsac_commands(b)]
    run_commands(commands, tmp_path, files=config_files(text))


@pytest.mark.parametrize("name", _params([(n,) for n in EXAMPLES], {(n,) for n in SLOW_EXAMPLES}))
def test_example_runs(name, tmp_path):
    code = (ROOT / "examples" / name).read_text(encoding="utf-8")
    run_script(code, tmp_path, name)


def test_config_blocks_are_written_for_the_commands(tmp_path):
    page = "```toml\n# s.toml\ngain_threshold = 4e-5\n```\n```toml\nnot = 'a file'\n```\n"
    files = config_files(page)
    assert files == {"s.toml": "# s.toml\ngain_threshold = 4e-5\n"}
    run_commands([["network", "summary", "--config", "s.toml"]], tmp_path, files=files)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(AssertionError):  # without the file the command fails
        run_commands([["network", "summary", "--config", "s.toml"]], empty, files={})


def _hook():
    spec = importlib.util.spec_from_file_location("bench_hook", DOCS / "hooks" / "benchmarks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmark_tables_come_from_the_results():
    hook = _hook()
    page = _text("benchmarks.md")
    names = re.findall(r"^<!-- bench:([\w-]+) -->$", page, flags=re.M)
    assert set(names) == set(hook.TABLES)  # every table is on the page, and only those
    rendered = hook.render(page)
    assert "<!-- bench" not in rendered
    # the defaults' certified bound with 2 s, read here straight from the CSV
    with open(ROOT / "bench" / "results" / "certificate_2s.csv", encoding="utf-8") as fh:
        defaults = next(r for r in csv.DictReader(fh) if r["figure"] == "defaults")
    assert f"bound {float(defaults['upper_bound']):.9f}" in rendered
    with pytest.raises(KeyError):
        hook.render("<!-- bench:no-such-table -->")


def test_committed_claims_are_the_computed_ones():
    committed = (DOCS / "figures" / "claims.md").read_text(encoding="utf-8")
    results = read_results(DOCS / "figures")
    assert sorted(results) == ["2a", "2b", "2c", "3"]  # every sweep figure's CSV is there
    assert committed == claims_markdown(check_claims(results))
    # the Reproducing page shows that file, not a copy of it
    assert '--8<-- "figures/claims.md"' in _text("reproducing/letter.md")


def test_nav_lists_every_page_once():
    nav = NAV
    assert len(nav) == len(set(nav)) and len(nav) >= 25
    # pages written by other helpers may be missing in a single branch; ours must exist
    theirs = {
        "tutorials/bring-your-own.md",
        "theory/letter-schemes.md",
        "theory/letter-certificate.md",
        "theory/network.md",
        "theory/network-schemes.md",
        "theory/network-certificate.md",
        "engine.md",
    }
    missing = sorted(p for p in nav if p not in theirs and not (DOCS / p).is_file())
    assert not missing
