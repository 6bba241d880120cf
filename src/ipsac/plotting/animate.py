"""The shared animation writer: a figure redrawn frame by frame, written as GIF or MP4.

The models draw (:mod:`ipsac.letter.animate`, :mod:`ipsac.network.animate`); this
module picks the frames and writes them. GIF goes through matplotlib's
``PillowWriter`` (Pillow ships with matplotlib), MP4 through ``FFMpegWriter`` only
when the ``ffmpeg`` program is on the ``PATH``. The file is rendered in a temporary
directory and moved into place with :func:`ipsac.core.files.atomic_write_bytes`, so
a failed run leaves no partial file. Imports matplotlib (only the plotting modules do).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.animation import FFMpegWriter, PillowWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray
from PIL import Image

from ipsac.core.errors import ParameterError
from ipsac.core.files import atomic_write_bytes, check_output_file

__all__ = [
    "ANIMATION_FORMATS",
    "beam_polygon",
    "DEFAULT_MAX_FRAMES",
    "DEFAULT_FPS",
    "DEFAULT_DPI",
    "check_animation_path",
    "check_animation_options",
    "even_indices",
    "snap_to_events",
    "write_animation",
    "BlitPillowWriter",
]

#: Animation formats, chosen by the file suffix.
ANIMATION_FORMATS = (".gif", ".mp4")

#: Frames of an animation at most, sampled evenly over the flight.
DEFAULT_MAX_FRAMES = 120

#: Frames per second.
DEFAULT_FPS = 10

#: Resolution [dots per inch]; the pixel size is the figure size [in] times this.
DEFAULT_DPI = 100


def _ffmpeg() -> str | None:
    return shutil.which(str(mpl.rcParams["animation.ffmpeg_path"]))


def check_animation_path(path: str | PathLike[str], what: str = "--animate") -> Path:
    """Check, before any work, that ``path`` can take an animation.

    Raises
    ------
    ParameterError
        A suffix other than ``.gif`` or ``.mp4``, ``.mp4`` without ``ffmpeg`` on the
        ``PATH``, or a path :func:`ipsac.core.files.check_output_file` refuses.
    """
    p = check_output_file(what, path, ANIMATION_FORMATS)
    if p.suffix.lower() == ".mp4" and _ffmpeg() is None:
        raise ParameterError(
            f"{what}: {str(p)!r} asks for MP4, which needs the ffmpeg program, and "
            "ffmpeg is not on the PATH; install ffmpeg or write a .gif"
        )
    return p


def check_animation_options(max_frames: Any, fps: Any, dpi: Any) -> tuple[int, int, float]:
    """``max_frames`` and ``fps`` integers >= 1, ``dpi`` a positive finite number.

    Raises
    ------
    ParameterError
        Naming the option and the value.
    """
    for name, value in (("max_frames", max_frames), ("fps", fps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ParameterError(f"{name}: got {value!r}; give an integer >= 1")
    ok = isinstance(dpi, (int, float, np.number)) and not isinstance(dpi, bool)
    if not ok or not np.isfinite(dpi) or dpi <= 0:
        raise ParameterError(f"dpi: got {dpi!r}; give a positive number")
    return int(max_frames), int(fps), float(dpi)


def even_indices(count: int, max_frames: int) -> NDArray[np.int_]:
    """At most ``max_frames`` indices into ``count`` items, evenly spaced, the last included.

    All ``count`` indices when they fit; else ``floor(i (count - 1) / (max_frames - 1))``
    for ``i = 0 .. max_frames - 1`` (distinct: the step is at least 1). One frame is
    the last item (the whole flight drawn).
    """
    if count <= max_frames:
        return np.arange(count)
    if max_frames == 1:
        return np.array([count - 1])
    return (np.arange(max_frames) * (count - 1)) // (max_frames - 1)


def snap_to_events(base: ArrayLike, events: ArrayLike) -> NDArray[Any]:
    """Move each sample onto the first event of its window, so that no event kind is missed.

    Sample ``i < n - 1`` owns the window ``[base[i], base[i + 1])``; if an event lies
    in it, the sample becomes the first such event. The last sample stays (the end of
    the flight). The result is increasing when ``base`` is.

    Parameters
    ----------
    base : array_like, shape (n,)
        Increasing samples (slot indices or instants).
    events : array_like, shape (m,)
        Sorted event positions in the same unit (sensing slots or sensing instants).
    """
    base = np.asarray(base)
    events = np.asarray(events)
    if base.size < 2 or events.size == 0:
        return base.copy()
    lo, hi = base[:-1], base[1:]
    k = np.searchsorted(events, lo, side="left")
    first = events[np.minimum(k, events.size - 1)]
    hit = (k < events.size) & (first < hi)
    return np.concatenate([np.where(hit, first, lo), base[-1:]])


class BlitPillowWriter(PillowWriter):
    """Matplotlib's GIF writer, drawing only the moving artists over a cached background.

    ``PillowWriter`` redraws the whole figure for every frame (axes, ticks, legends);
    here the figure is drawn once without ``moving``, and each frame restores that
    background and draws ``moving`` over it, in z-order, then quantizes it to a
    palette (what GIF stores).
    """

    _frames: list[Any]  # PillowWriter's frames, set by its setup

    def __init__(self, moving: Sequence[Artist], fps: int) -> None:
        super().__init__(fps=fps)
        self._moving = sorted(moving, key=lambda a: a.get_zorder())
        self._background: Any = None

    def setup(self, fig: Figure, outfile: Any, dpi: float | None = None) -> None:
        super().setup(fig, outfile, dpi)
        fig.set_dpi(self.dpi)  # the canvas draws at the figure's resolution
        canvas = FigureCanvasAgg(fig)
        for artist in self._moving:
            artist.set_animated(True)  # left out of the background
        canvas.draw()
        self._background = canvas.copy_from_bbox(fig.bbox)

    def grab_frame(self, **savefig_kwargs: Any) -> None:
        canvas = self.fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.restore_region(self._background)
        for artist in self._moving:
            self.fig.draw_artist(artist)
        size = canvas.get_width_height()
        frame = Image.frombuffer("RGBA", size, canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        # A median-cut palette per frame without dithering: flat plot colours and the
        # faint grid stay flat, and it is several times faster than the conversion the
        # GIF encoder would apply to an RGB frame.
        rgb = frame.convert("RGB")
        self._frames.append(
            rgb.quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        )


def _writer(suffix: str, moving: Sequence[Artist], fps: int) -> PillowWriter | FFMpegWriter:
    """The matplotlib writer of a suffix (checked): blitted GIF, full-redraw GIF or MP4."""
    if suffix == ".mp4":
        return FFMpegWriter(fps=fps)
    return BlitPillowWriter(moving, fps) if moving else PillowWriter(fps=fps)


def write_animation(
    fig: Figure,
    draw: Callable[[int], object],
    count: int,
    path: str | PathLike[str],
    *,
    moving: Sequence[Artist] = (),
    fps: int = DEFAULT_FPS,
    dpi: float = DEFAULT_DPI,
    what: str = "path",
) -> Path:
    """Write ``count`` frames of ``fig`` to ``path`` (GIF or MP4 by the suffix).

    Parameters
    ----------
    fig : Figure
        Redrawn in place; its size [in] times ``dpi`` is the frame size [pixels].
    draw : callable
        ``draw(i)`` updates ``fig`` to frame ``i`` (``0 <= i < count``).
    moving : sequence of Artist
        The artists ``draw`` changes. If given, a GIF is drawn by
        :class:`BlitPillowWriter` (only these redrawn per frame); else, and for MP4,
        the whole figure is redrawn per frame.
    count : int
        Number of frames, at least 1.
    path : path-like
    fps : int
        Frames per second.
    dpi : float
    what : str
        Named in errors.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ParameterError
        A path :func:`check_animation_path` refuses, no frame to write, or a write
        that fails (the message names ``what``).
    """
    target = check_animation_path(path, what)
    if count < 1:
        raise ParameterError(f"{what}: no frame to write (the solution has no slot)")
    suffix = target.suffix.lower()
    writer = _writer(suffix, moving, fps)
    try:
        with tempfile.TemporaryDirectory(prefix="ipsac-animate-") as tmp:
            out = Path(tmp) / f"animation{suffix}"
            with writer.saving(fig, str(out), dpi):
                for i in range(count):
                    draw(i)
                    writer.grab_frame()
            data = out.read_bytes()
        return atomic_write_bytes(target, data, what)
    except OSError as exc:
        raise ParameterError(f"{what}: cannot write {str(path)!r}: {exc.strerror or exc}") from exc


def beam_polygon(apex: ArrayLike, tip: ArrayLike, half_width: float) -> NDArray[np.float64]:
    """Vertices of a sensing beam: a triangle from ``apex`` to a base across ``tip``.

    Parameters
    ----------
    apex, tip : array_like, shape (2,)
        The UAV and the sensed target, in data units.
    half_width : float
        Half the base, as a fraction of the apex-tip distance.

    Returns
    -------
    ndarray, shape (3, 2)
        Apex, then the two base corners (the apex itself three times if
        ``apex == tip``).
    """
    a = np.asarray(apex, dtype=float)
    b = np.asarray(tip, dtype=float)
    d = b - a
    normal = np.array([-d[1], d[0]]) * half_width
    return np.stack([a, b + normal, b - normal])
