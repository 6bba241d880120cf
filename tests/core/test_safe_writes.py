"""Writes that never destroy (issue 18, item 1), both models.

A device node, a FIFO, a socket or a directory where ipsac is asked to write a file
(``--out``, ``--plot``, a cache record, a figure) is refused with one line and exit 2,
and is still there, of the same kind, afterwards; a figure or cache directory must
be a directory. The CLI checks before any solve: the solvers are replaced here by
functions that fail the test if called. Before the fix ``os.replace`` turned the node
into a regular file (exit 0), or the solve ran first.
"""

from __future__ import annotations

import os
import socket
import stat
import sys
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

import ipsac
import ipsac.engine.run
import ipsac.letter.dispatch
import ipsac.letter.figures.make
import ipsac.network.dispatch
import ipsac.network.figures.make
from ipsac import ParameterError, SystemParams
from ipsac.cli.main import main
from ipsac.engine.cache import _write_cache

LETTER = ["--set", "duration=20"]
NETWORK = ["--set", "duration=20", "--set", "slot=1"]


def _make(path: Path, kind: str) -> Path:
    """Create a node of ``kind`` at ``path`` (skip where the system refuses)."""
    if kind == "chr":
        try:
            os.mknod(path, stat.S_IFCHR | 0o644, os.makedev(1, 3))  # what /dev/null is
        except (PermissionError, AttributeError):
            pytest.skip("mknod needs root")
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "sock":
        s = socket.socket(socket.AF_UNIX)
        try:
            s.bind(str(path))
        except OSError:
            pytest.skip("cannot bind a unix socket here")
        finally:
            s.close()  # the socket file stays
    elif kind == "dir":
        path.mkdir()
    elif kind == "file":
        path.write_text("keep me")
    return path


_TESTS = {
    "chr": stat.S_ISCHR,
    "fifo": stat.S_ISFIFO,
    "sock": stat.S_ISSOCK,
    "dir": stat.S_ISDIR,
    "file": stat.S_ISREG,
}


def _is(path: Path, kind: str) -> bool:
    return _TESTS[kind](os.lstat(path).st_mode)


@pytest.fixture
def no_solve(monkeypatch):
    """Every solve or sweep fails the test: the path must be refused before."""

    def fail(*args, **kwargs):
        raise AssertionError("a solve ran before the path was checked")

    for module, name in (
        ("ipsac.letter.dispatch", "solve"),
        ("ipsac.network.dispatch", "solve"),
        ("ipsac.engine.run", "sweep"),
        ("ipsac.letter.figures.make", "make_figures"),
        ("ipsac.network.figures.make", "make_network_figures"),
    ):
        monkeypatch.setattr(sys.modules[module], name, fail)


def _one_line(capsys, code, *needles):
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("ipsac: error: ") and err.count("\n") == 1, err
    for needle in needles:
        assert needle in err, err


FILE_COMMANDS = {
    "letter sweep --out": lambda p: [
        "sweep",
        "--scheme",
        "proposed",
        *LETTER,
        "--out",
        p,
        "--no-cache",
    ],
    "network sweep --out": lambda p: [
        "network",
        "sweep",
        "--scheme",
        "straight-flight",
        *NETWORK,
        "--out",
        p,
        "--no-cache",
    ],
    "letter solve --plot": lambda p: ["solve", *LETTER, "--plot", p],
    "network solve --plot": lambda p: [
        "network",
        "solve",
        "--scheme",
        "straight-flight",
        *NETWORK,
        "--plot",
        p,
    ],
}


@pytest.mark.parametrize("kind", ["chr", "fifo", "sock", "dir"])
@pytest.mark.parametrize("command", list(FILE_COMMANDS))
def test_a_file_option_naming_a_node_is_refused_before_solving(
    tmp_path, capsys, no_solve, command, kind
):
    node = _make(tmp_path / "x.png", kind)
    code = main(FILE_COMMANDS[command](str(node)))
    _one_line(
        capsys, code, command.split()[-1], "directory" if kind == "dir" else "not a regular file"
    )
    assert _is(node, kind)


DIR_COMMANDS = {
    "letter figures --out": lambda p: ["figures", "--out", p, "--quick", "--only", "2a"],
    "network figures --out": lambda p: ["network", "figures", "--out", p, "--quick"],
    "letter sweep --cache": lambda p: [
        "sweep",
        "--scheme",
        "proposed",
        *LETTER,
        "--out",
        str(Path(p).parent / "s.csv"),
        "--cache",
        p,
    ],
    "network sweep --cache": lambda p: [
        "network",
        "sweep",
        "--scheme",
        "straight-flight",
        *NETWORK,
        "--out",
        str(Path(p).parent / "s.csv"),
        "--cache",
        p,
    ],
}


@pytest.mark.parametrize("kind", ["chr", "fifo", "file"])
@pytest.mark.parametrize("command", list(DIR_COMMANDS))
def test_a_directory_option_naming_a_node_is_refused_before_solving(
    tmp_path, capsys, no_solve, command, kind
):
    node = _make(tmp_path / "d", kind)
    code = main(DIR_COMMANDS[command](str(node)))
    _one_line(capsys, code, command.split()[-1], "not a directory")
    assert _is(node, kind)
    if kind == "file":
        assert node.read_text() == "keep me"


@pytest.mark.parametrize(
    "argv, name",
    [
        (["figures", "--quick", "--only", "2a"], "fig2a_rate_vs_frequency.png"),
        (["figures", "--quick", "--only", "2a"], "claims.md"),
        (["network", "figures", "--quick", "--only", "4"], "fig4_rate_vs_threshold.csv"),
    ],
)
def test_a_node_inside_the_figures_directory_is_refused_before_solving(
    tmp_path, capsys, no_solve, argv, name
):
    stems = [f.stem for f in ipsac.network.figures.make.NETWORK_FIGURES] + [
        f.stem for f in ipsac.letter.figures.make.FIGURES
    ]
    assert name.rsplit(".", 1)[0] in stems + ["claims"], "the test names a file the figures write"
    out = tmp_path / "figs"
    out.mkdir()
    node = _make(out / name, "fifo")
    code = main([*argv, "--out", str(out)])
    _one_line(capsys, code, "--out", name, "FIFO")
    assert _is(node, "fifo")


# ------------------------------------------------------------ the writers themselves
@pytest.fixture(scope="module")
def table():
    return ipsac.sweep(SystemParams(duration=20), workers=1, progress=False)


@pytest.mark.parametrize("kind", ["chr", "fifo", "dir"])
def test_to_csv_refuses_a_node_and_leaves_no_temporary_file(tmp_path, table, kind):
    node = _make(tmp_path / "t.csv", kind)
    with pytest.raises(ParameterError, match="t.csv"):
        table.to_csv(node)
    assert _is(node, kind)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


def test_to_csv_through_a_symlink_keeps_the_link(tmp_path, table):
    target = _make(tmp_path / "target.csv", "file")
    link = tmp_path / "link.csv"
    link.symlink_to(target.name)
    table.to_csv(link)
    assert link.is_symlink() and os.readlink(link) == "target.csv"
    assert ipsac.SweepResult.from_csv(target) == table


def test_to_csv_through_a_symlink_to_a_device_is_refused(tmp_path, table):
    node = _make(tmp_path / "dev", "chr")
    link = tmp_path / "link.csv"
    link.symlink_to(node.name)
    with pytest.raises(ParameterError, match="character device"):
        table.to_csv(link)
    assert _is(node, "chr") and link.is_symlink()


def test_a_cache_record_in_place_of_a_fifo_is_not_written(tmp_path):
    node = _make(tmp_path / "abc.json", "fifo")
    record = {"average_rate": 1.0, "valid": True, "seconds": 0.0, "status": "ok"}
    assert _write_cache(node, '{"task": 1}', record) is False
    assert _is(node, "fifo")


def test_plot_solution_refuses_a_device(tmp_path):
    from ipsac.letter.plotting import plot_solution

    node = _make(tmp_path / "x.png", "chr")
    sol = ipsac.solve(SystemParams(duration=20), "proposed")
    with pytest.raises(ParameterError, match="character device"):
        plot_solution(sol, node)
    assert _is(node, "chr")


def test_plot_solution_writes_the_path_it_is_given(tmp_path):
    # Before: a name without a suffix got ".png" appended by matplotlib.
    from ipsac.letter.plotting import plot_solution

    sol = ipsac.solve(SystemParams(duration=20), "proposed")
    with pytest.raises(ParameterError, match="suffix"):
        plot_solution(sol, tmp_path / "noext")
    assert list(tmp_path.iterdir()) == []
    plot_solution(sol, tmp_path / "a.SVG")
    assert (tmp_path / "a.SVG").read_bytes().lstrip().startswith(b"<?xml")


@pytest.mark.parametrize("command", [["solve", *LETTER], ["network", "summary"]])
def test_a_config_that_is_a_device_is_refused(tmp_path, capsys, no_solve, command):
    # Before: the device read as an empty file, and the defaults ran without a word
    # (a FIFO made it wait forever).
    node = _make(tmp_path / "c.toml", "chr")
    code = main([*command, "--config", str(node)])
    _one_line(capsys, code, "--config", "character device")
