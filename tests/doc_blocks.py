"""Run the code blocks of a Markdown file: shared by ``test_readme.py`` and ``test_docs.py``.

Python blocks are saved as scripts in a temporary directory and run in a fresh
interpreter (so a sweep's "spawn" workers re-import them, as they would for a user).
Bash blocks: every ``ipsac ...`` command runs through ``ipsac.cli.main.main`` in one
subprocess, with synopsis brackets (``[--quick]``) dropped and small parameters added
(:data:`SMALL`) so that the files stay fast; other commands (``pip``, ``pytest``,
``mkdocs``) are not run. A ```toml block whose first line is a comment naming a
file (``# s.toml``) is written to that file first, so that a page can show the
config its ``--config s.toml`` reads.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Small parameters added to the commands of each subcommand (later options win).
SMALL = {
    "figures": ["--quick", "--only", "3", "--no-cache", "--workers", "1"],
    "sweep": ["--set", "duration=20", "--no-cache", "--workers", "1"],
    "solve": ["--set", "duration=20"],
}
# The same for ``ipsac network <command>``.
SMALL_NETWORK = {
    "solve": ["--set", "duration=20", "--set", "frame_length=20"],
    "sweep": ["--no-cache", "--workers", "1"],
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


def small(argv: list[str]) -> list[str]:
    """``argv`` (without "ipsac") with the small parameters of its subcommand appended."""
    if argv[:1] == ["network"] and len(argv) > 1:
        return argv + SMALL_NETWORK.get(argv[1], [])
    if not argv:
        return argv
    extra = []
    if "optimal" in " ".join(argv):  # a short certificate is still a valid bound (only looser)
        option = "certify_time=0.3" if argv[0] == "solve" else "optimal.certify_time=0.3"
        extra = ["--option", option] if argv[0] in ("solve", "sweep") else []
    return argv + SMALL.get(argv[0], []) + extra


def blocks(text: str, lang: str) -> list[str]:
    """The bodies of the fenced blocks of language ``lang`` in ``text``, in order."""
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.S | re.M)


def config_files(text: str) -> dict[str, str]:
    """``name -> content`` of the ```toml blocks of ``text`` that start with ``# NAME.toml``."""
    out = {}
    for block in blocks(text, "toml"):
        first = block.split("\n", 1)[0]
        match = re.fullmatch(r"#\s*([\w.-]+\.toml)\s*", first)
        if match:
            out[match.group(1)] = block
    return out


def env() -> dict[str, str]:
    """The environment of a run: this checkout's ``src`` first, matplotlib headless."""
    out = dict(os.environ)
    out["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), out.get("PYTHONPATH", "")]).rstrip(
        os.pathsep
    )
    out["MPLBACKEND"] = "Agg"
    return out


def ipsac_commands(block: str) -> list[list[str]]:
    """The ``ipsac ...`` commands of a bash block, as argument lists (without "ipsac")."""
    text = re.sub(r"\\\n\s*", " ", block)  # line continuations
    commands = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        for part in line.split("&&"):
            # drop synopsis brackets ([--opt ...])
            words = shlex.split(re.sub(r"\[--[^\]]*\]", " ", part))
            if words and words[0] == "ipsac":
                commands.append(words[1:])
    return commands


def run_script(code: str, directory: Path, name: str, timeout: float = 300) -> None:
    """Run ``code`` as ``directory/name`` in a fresh interpreter; fail with its stderr."""
    script = directory / name
    script.write_text(code, encoding="utf-8")
    out = subprocess.run(
        [sys.executable, str(script)],
        cwd=directory,
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Error" not in out.stderr, out.stderr[-3000:]


def run_commands(
    commands: list[list[str]],
    directory: Path,
    timeout: float = 600,
    files: dict[str, str] | None = None,
) -> None:
    """Run ``ipsac`` commands (argument lists) in one subprocess in ``directory``.

    ``files`` (``name -> content``, from :func:`config_files`) are written there first.
    """
    for name, content in (files or {}).items():
        (directory / name).write_text(content, encoding="utf-8")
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
        cwd=directory,
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stderr[-3000:]
