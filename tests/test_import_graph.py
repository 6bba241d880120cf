"""The modules of ``ipsac`` import one way: the import graph has no cycle.

Every ``import`` and ``from ... import`` of every module is read with :mod:`ast`,
function-level (lazy) imports included, since a lazy import hides a cycle rather than
removing it. ``from package import name`` is an edge to the submodule ``package.name``
where that is a module, else to the package (its ``__init__``). A package's
``__init__`` importing its own submodules (re-exports) is the usual shape of a package
and is not a cycle unless a submodule imports a name back from the package.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _modules() -> dict[str, Path]:
    mods = {}
    for path in sorted((SRC / "ipsac").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _is_package(mods: dict[str, Path], name: str) -> bool:
    return mods[name].name == "__init__.py"


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod if _is_package(mods, mod) else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    origin = ".".join(base + ([node.module] if node.module else []))
                else:
                    origin = node.module or ""
                for alias in node.names:
                    sub = f"{origin}.{alias.name}"
                    targets.append(sub if sub in mods else origin)
            for t in targets:
                # "import a.b.c" runs a.b.c; keep the longest prefix that is an ipsac module
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_is_read():
    """The parser sees the imports it must see (else the cycle test could not fail)."""
    graph = _graph()
    assert "ipsac.network.scenario" in graph["ipsac.network.dispatch"]
    assert "ipsac.network.schemes.penalty_sca_loop" in graph["ipsac.network.schemes.low_complexity"]
    assert "ipsac.sweep" in graph["ipsac"]  # a re-export of the package


def test_cycle_finder_finds_a_planted_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


#: Cycles known and left to the modules' owners (none today).
KNOWN: list[list[str]] = []


#: Matplotlib's gate (issue 20): the solutions' ``plot`` and ``animate`` methods import
#: the drawing modules inside the method, so that importing a model never imports
#: matplotlib. These edges point up to the drawing modules and are left out; they must
#: stay function-level imports.
GATES = {
    "ipsac.letter.solution": {"ipsac.letter.plotting", "ipsac.letter.animate"},
    "ipsac.network.solution": {"ipsac.network.plotting", "ipsac.network.animate"},
}


def test_no_import_cycle_but_the_known_ones():
    graph = _graph()
    mods = _modules()
    for mod, gated in GATES.items():
        top = ast.parse(mods[mod].read_text()).body
        assert not {n.module for n in top if isinstance(n, ast.ImportFrom)} & gated
        graph[mod] -= gated
    cycles = _cycles(graph)
    new = [c for c in cycles if c not in KNOWN]
    assert not new, f"import cycles among ipsac modules: {new}"
