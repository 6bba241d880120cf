"""Writing figures: one stem as PNG and PDF in the IEEE-column style, and whether to show progress."""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

from ipsac.core.files import save_figure
from ipsac.core.progress import stderr_is_terminal
from ipsac.plotting.rcparams import RC_PARAMS

__all__ = ["save_png_pdf", "progress_enabled"]


def progress_enabled(progress: bool | None) -> bool:
    """``progress`` if given, else whether standard error is a terminal."""
    if progress is not None:
        return bool(progress)
    return stderr_is_terminal()


def save_png_pdf(fig: Any, out: Path, stem: str) -> list[Path]:
    """Save ``fig`` as ``out/stem.png`` and ``out/stem.pdf`` (atomically); the paths written.

    The PDF carries no creation date, so that regenerated files differ only where the
    figure does.
    """
    import matplotlib  # only to draw: importing this module does not load it

    paths = []
    with matplotlib.rc_context(cast(Any, RC_PARAMS)):  # the stubs want literal keys
        for suffix in (".png", ".pdf"):
            path = out / f"{stem}{suffix}"
            save_figure(fig, path, metadata={"CreationDate": None} if suffix == ".pdf" else None)
            paths.append(path)
    return paths
