"""Writes that never destroy: checks of user-named paths and atomic replacement.

Every file ipsac writes (a sweep CSV, a figure, a cache record, ``claims.md``) goes
through :func:`atomic_write_bytes`: a temporary file in the same directory, then
:func:`os.replace`. A replace swaps the directory entry whatever it names, so a device
node, a FIFO or a socket at the target would silently become a regular file; here
the target must be absent or a regular file (a symbolic link is followed, so the link
stays and the file it names is replaced). The ``check_*`` functions run the same
tests at the edge, before any solve, so that a bad path costs no work; the writers
test again when they write.
"""

from __future__ import annotations

import contextlib
import io
import os
import secrets
import stat
from collections.abc import Iterable, Iterator
from os import PathLike
from pathlib import Path
from typing import Any

from ipsac.core.errors import ParameterError

__all__ = [
    "check_output_file",
    "check_input_file",
    "check_output_dir",
    "check_dir_entries",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_text_file",
    "save_figure",
    "FIGURE_FORMATS",
]

#: Figure formats written by :func:`save_figure`, chosen by the file suffix.
FIGURE_FORMATS = (".png", ".pdf", ".svg")

_KINDS = (
    (stat.S_ISCHR, "character device"),
    (stat.S_ISBLK, "block device"),
    (stat.S_ISFIFO, "FIFO (named pipe)"),
    (stat.S_ISSOCK, "socket"),
    (stat.S_ISDIR, "directory"),
    (stat.S_ISREG, "regular file"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "special file"


def _status(what: str, path: Path) -> os.stat_result | None:
    """``os.stat`` (symbolic links followed), or None if nothing is there."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:  # a loop of links, a path through a file, ...
        raise ParameterError(
            f"{what}: cannot inspect {str(path)!r}: {exc.strerror or exc}"
        ) from None


def _as_path(what: str, path: str | PathLike[str], noun: str) -> Path:
    if not str(os.fspath(path)).strip():
        raise ParameterError(f"{what}: the path is empty; give a {noun} name")
    return Path(path)


def _refuse_special(what: str, path: Path, *, directory: bool = False) -> bool:
    """Raise if ``path`` exists and is not what is meant; True if it exists."""
    st = _status(what, path)
    if st is None:
        return False
    wanted = stat.S_ISDIR(st.st_mode) if directory else stat.S_ISREG(st.st_mode)
    if wanted:
        return True
    kind = _kind(st.st_mode)
    if directory:
        raise ParameterError(
            f"{what}: {str(path)!r} exists and is a {kind}, not a directory; give a directory name"
        )
    if kind == "directory":
        raise ParameterError(f"{what}: {str(path)!r} is a directory; give a file name")
    raise ParameterError(
        f"{what}: {str(path)!r} exists and is a {kind}, not a regular file; "
        "ipsac writes over regular files only; give another path"
    )


def _probe(what: str, directory: Path) -> None:
    """Prove ``directory`` takes a new file by creating one (permission bits say
    nothing to root or on a read-only mount)."""
    probe = directory / f".ipsac-probe.{os.getpid()}.{secrets.token_hex(4)}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ParameterError(
            f"{what}: cannot write in {str(directory)!r}: {exc.strerror or exc}"
        ) from None


def check_output_file(
    what: str, path: str | PathLike[str], suffixes: Iterable[str] | None = None
) -> Path:
    """Check, before any work, that ``path`` can be written as a file.

    Parameters
    ----------
    what : str
        The option or argument named in errors, e.g. ``"--out"``.
    path : str or path-like
        The file to write.
    suffixes : iterable of str, optional
        Allowed suffixes (lower case, with the dot), e.g. :data:`FIGURE_FORMATS`.

    Returns
    -------
    Path

    Raises
    ------
    ParameterError
        Empty path, a suffix not allowed, a target that exists and is not a regular
        file (directory, device, FIFO, socket), or a parent directory that is missing
        or takes no new file.
    """
    p = _as_path(what, path, "file")
    if suffixes is not None:
        allowed = tuple(suffixes)
        if p.suffix.lower() not in allowed:
            raise ParameterError(
                f"{what}: {str(p)!r} does not end in one of {', '.join(allowed)} "
                "(the suffix chooses the format)"
            )
    _refuse_special(what, p)
    parent = Path(os.path.realpath(p)).parent
    if not parent.is_dir():
        raise ParameterError(f"{what}: directory {str(p.parent)!r} does not exist")
    _probe(what, parent)
    return p


def check_input_file(what: str, path: str | PathLike[str]) -> Path:
    """A file to read is, if it exists, a regular file: reading a FIFO or a device
    (``/dev/zero``) would wait or read forever. A missing file is left to the reader.

    Raises
    ------
    ParameterError
        Empty path, or a directory, device, FIFO or socket.
    """
    p = _as_path(what, path, "file")
    st = _status(what, p)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ParameterError(
            f"{what}: {str(p)!r} is a {_kind(st.st_mode)}, not a regular file; give a TOML file"
        )
    return p


def check_output_dir(what: str, path: str | PathLike[str], create: bool = True) -> Path:
    """Check (and with ``create`` make) a directory to write in, before any work.

    Raises
    ------
    ParameterError
        Empty path, something that is not a directory in its place, a directory
        that cannot be created or takes no new file.
    """
    p = _as_path(what, path, "directory")
    exists = _refuse_special(what, p, directory=True)
    if not exists and not create:
        return p
    if not exists:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ParameterError(
                f"{what}: cannot create {str(p)!r}: {exc.strerror or exc}"
            ) from None
    _probe(what, p)
    return p


def check_dir_entries(what: str, directory: Path, names: Iterable[str]) -> None:
    """Each of ``names`` in ``directory`` is absent or a regular file (before any work)."""
    for name in names:
        _refuse_special(what, directory / name)


def _target(path: Path, what: str) -> Path:
    """The path to replace: a symbolic link's target (the link stays), refused unless
    it is absent or a regular file."""
    real = Path(os.path.realpath(path)) if os.path.islink(path) else path
    _refuse_special(what, real)
    return real


def atomic_write_bytes(path: str | PathLike[str], data: bytes, what: str = "path") -> Path:
    """Write ``data`` to ``path`` atomically, never over anything but a regular file.

    Parameters
    ----------
    path : str or path-like
        The file; a symbolic link is followed (the file it names is replaced).
    data : bytes
    what : str
        Named in the error.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ParameterError
        ``path`` exists and is not a regular file (it is left as it is).
    OSError
        The directory takes no file; no temporary file is left behind.
    """
    path = Path(path)
    real = _target(path, what)
    tmp = real.with_name(f".{real.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as fh:
            fh.write(data)
        os.replace(tmp, real)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | PathLike[str], text: str, what: str = "path") -> Path:
    """:func:`atomic_write_bytes` of ``text`` as UTF-8 (newlines as given)."""
    return atomic_write_bytes(path, text.encode("utf-8"), what)


@contextlib.contextmanager
def atomic_text_file(path: str | PathLike[str], what: str = "path") -> Iterator[io.StringIO]:
    """``with atomic_text_file(path) as fh:`` collects text in memory and writes it with
    :func:`atomic_write_text` when the block ends without an error (nothing otherwise)."""
    _target(Path(path), what)  # refuse before the work
    buf = io.StringIO(newline="")
    yield buf
    atomic_write_text(path, buf.getvalue(), what)


def save_figure(
    fig: Any,
    path: str | PathLike[str],
    what: str = "path",
    formats: Iterable[str] | None = FIGURE_FORMATS,
    **kwargs: Any,
) -> Path:
    """``fig.savefig`` into memory, then :func:`atomic_write_bytes` to ``path``.

    The format is the suffix of ``path``, so the file written is ``path`` itself
    (matplotlib would append ``.png`` to a name without a suffix). ``formats``: the
    suffixes allowed (default :data:`FIGURE_FORMATS`; None: every format the
    figure's canvas writes). ``kwargs`` go to ``savefig``; call it inside the
    plotting style so that its resolution applies.

    Raises
    ------
    ParameterError
        A suffix not allowed (or none), or a target that is not a regular file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    allowed = (
        tuple(formats)
        if formats is not None
        else tuple(f".{k}" for k in fig.canvas.get_supported_filetypes())
    )
    if suffix not in allowed:
        raise ParameterError(
            f"{what}: {str(path)!r} does not end in one of {', '.join(allowed)} "
            "(the suffix chooses the format)"
        )
    _target(path, what)  # refuse before drawing
    buf = io.BytesIO()
    fig.savefig(buf, format=suffix[1:], **kwargs)
    return atomic_write_bytes(path, buf.getvalue(), what)
