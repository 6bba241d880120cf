"""The README runs as written, and its claims table is the one the code computes.

Python blocks are saved as scripts in a temporary directory and run in a fresh
interpreter (so a sweep's "spawn" workers re-import them, as they would for a
user). Bash blocks: every ``ipsac ...`` command runs through ``ipsac.cli.main.main``
in one subprocess, with synopsis brackets (``[--quick]``) dropped and small
parameters added so that the whole file stays fast; ``pip``/``pytest`` lines are
not run. The claims table between the README's markers must equal
``docs/figures/claims.md`` and what :func:`ipsac.letter.figures.make.check_claims` gives on the
committed CSVs of ``docs/figures``.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from ipsac.letter.figures.make import check_claims, claims_markdown, read_results

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BEGIN, END = "<!-- claims:begin -->\n", "<!-- claims:end -->"

# Small parameters added to the commands of each subcommand (later options win).
_SMALL = {
    "figures": ["--quick", "--only", "3", "--no-cache", "--workers", "1"],
    # A short certificate is still a valid bound (only looser); the sweeps solve optimal.
    "sweep": [
        "--set",
        "duration=20",
        "--no-cache",
        "--workers",
        "1",
        "--option",
        "optimal.certify_time=0.3",
    ],
    "solve": ["--set", "duration=20"],
}
# The same for ``ipsac network <command>``.
_SMALL_NETWORK = {
    "solve": ["--set", "duration=20", "--set", "frame_length=20"],
    "figures": [
        "--quick",
        "--only",
        "8a",
        "--scheme",
        "penalty-sca",
        "--no-cache",
        "--workers",
        "1",
    ],
}


def _small(argv: list[str]) -> list[str]:
    if argv[:1] == ["network"] and len(argv) > 1:
        return argv + _SMALL_NETWORK.get(argv[1], [])
    extra = ["--option", "certify_time=0.3"] if argv[:1] == ["solve"] and "optimal" in argv else []
    return argv + _SMALL.get(argv[0], []) + extra if argv else argv


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", README, flags=re.S | re.M)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep
    )
    env["MPLBACKEND"] = "Agg"
    return env


def _ipsac_commands(block: str) -> list[list[str]]:
    """The ``ipsac ...`` commands of a bash block, as argument lists (without "ipsac")."""
    text = re.sub(r"\\\n\s*", " ", block)  # line continuations
    commands = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        for part in line.split("&&"):
            words = shlex.split(
                re.sub(r"\[--[^\]]*\]", " ", part)
            )  # drop synopsis brackets ([--opt ...])
            if words and words[0] == "ipsac":
                commands.append(words[1:])
    return commands


def test_readme_has_code_blocks():
    assert _blocks("python") and _blocks("bash")
    assert any(_ipsac_commands(b) for b in _blocks("bash"))


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_block_runs_as_a_script(index, tmp_path):
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(_blocks("python")[index], encoding="utf-8")
    out = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Error" not in out.stderr, out.stderr[-3000:]


def test_bash_block_commands_run(tmp_path):
    commands = [_small(argv) for block in _blocks("bash") for argv in _ipsac_commands(block)]
    code = (
        "import json, sys\n"
        "from ipsac.cli.main import main\n"
        "for argv in json.loads(sys.argv[1]):\n"
        "    rc = main(argv)\n"
        "    if rc != 0:\n"
        "        sys.exit(f'ipsac {\" \".join(argv)} exited with {rc}')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(commands)],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]


def test_readme_claims_table_is_the_computed_one():
    assert README.count(BEGIN) == 1 and README.count(END) == 1
    table = README.split(BEGIN, 1)[1].split(END, 1)[0]
    committed = (ROOT / "docs" / "figures" / "claims.md").read_text(encoding="utf-8")
    assert table == committed
    results = read_results(ROOT / "docs" / "figures")
    assert sorted(results) == ["2a", "2b", "2c", "3"]  # every sweep figure's CSV is there
    assert committed == claims_markdown(check_claims(results))
