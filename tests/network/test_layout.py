"""The architecture rules of issue 19 on the network's core modules, read with :mod:`ast`.

For every module of :data:`CORE` (the network's model, scheduling, validation,
plotting, cheap schemes and figures): at most 500 lines and a module docstring of at
most 40 lines; no function over :data:`LONGEST` lines of code (its docstring not
counted); no import of ipsac inside a function (only the optional heavy dependencies
may be imported lazily); no ``_private`` name imported from another package; no
``# noqa``. Each rule is checked against a planted module too, so none passes vacuously.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
NETWORK = SRC / "ipsac" / "network"

#: The modules these rules hold for (the certificate, optimal and penalty-sca have their own).
CORE = sorted(
    [
        *(
            p
            for p in NETWORK.glob("*.py")
            if p.name != "sweep.py"  # the engine's adapter
        ),
        *(
            NETWORK / "schemes" / f"{name}.py"
            for name in (
                "__init__",
                "benchmarks",
                "frame_cache",
                "low_complexity",
                "options",
                "registry",
                "shuttle",
            )
        ),
        *(NETWORK / "figures").glob("*.py"),
    ]
)

#: Third-party packages that may be imported inside a function (optional or heavy).
HEAVY = ("matplotlib", "cvxpy", "dask", "distributed", "scipy.io")

#: Most lines of code in one function, its signature included and its docstring not.
LONGEST = 70


def _heavy(module: str) -> bool:
    return any(module == h or module.startswith(h + ".") for h in HEAVY)


def _package(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1])


def _problems(path: Path, text: str | None = None) -> list[str]:
    """Every breach of the rules in the module at ``path`` (or in ``text``, read as it)."""
    text = path.read_text() if text is None else text
    tree = ast.parse(text)
    out = []
    if len(text.splitlines()) > 500:
        out.append(f"{len(text.splitlines())} lines")
    doc = ast.get_docstring(tree, clean=False) or ""
    if len(doc.splitlines()) > 40:
        out.append(f"module docstring of {len(doc.splitlines())} lines")
    if "# noqa" in text:
        out.append("a # noqa")
    top = {id(node) for node in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            lines = node.end_lineno - node.lineno + 1
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                lines -= first.end_lineno - first.lineno + 1
            if lines > LONGEST:
                out.append(f"function {node.name} of {lines} lines")
        if isinstance(node, ast.ImportFrom) and node.module:
            module = node.module
            if id(node) not in top and not _heavy(module):
                out.append(f"lazy import of {module}")
            private = [a.name for a in node.names if a.name.startswith("_")]
            if (
                private
                and module.startswith("ipsac.")
                and module.rpartition(".")[0] != _package(path)
            ):
                out.append(f"{', '.join(private)} from {module}")
        if isinstance(node, ast.Import) and id(node) not in top:
            out += [f"lazy import of {a.name}" for a in node.names if not _heavy(a.name)]
    return out


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(NETWORK)))
def test_core_module_follows_the_rules(path):
    assert _problems(path) == []


def test_the_core_list_is_read():
    names = {str(p.relative_to(NETWORK)) for p in CORE}
    assert {"schedule.py", "figures/make.py", "schemes/low_complexity.py"} <= names
    assert "sweep.py" not in names and "schemes/optimal.py" not in names


def test_each_rule_can_fail():
    path = NETWORK / "figures" / "planted.py"
    body = "\n".join(f"    x{i} = {i}" for i in range(LONGEST + 1))
    planted = (
        '"""Planted."""\n'
        "from ipsac.network.figures.panels import _solve\n"
        "from ipsac.network.scenario import _points\n"
        "x = 1  # noqa: F401\n"
        f"def long():\n{body}\n"
        "def lazy():\n"
        "    from ipsac.network import model\n"
        "    import json\n"
        "    from pathlib import Path\n"
        "    import matplotlib.pyplot as plt\n"
        "    from cvxpy import Variable\n"
    )
    got = _problems(path, planted)
    assert "_points from ipsac.network.scenario" in got
    assert not any("_solve" in g for g in got)  # the same package: allowed
    assert "a # noqa" in got
    assert f"function long of {LONGEST + 2} lines" in got
    assert "lazy import of ipsac.network" in got and "lazy import of json" in got
    assert "lazy import of pathlib" in got
    assert not any("matplotlib" in g or "cvxpy" in g for g in got)
    long_doc = '"""' + "\n" * 41 + '"""\n' + "x = 1\n" * 500
    assert _problems(path, long_doc) == ["542 lines", "module docstring of 41 lines"]
