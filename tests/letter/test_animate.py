"""Letter animations (issue 20): the GIF's frames and size, what each frame shows, the CLI."""

from __future__ import annotations

import shutil

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import ipsac
from ipsac.cli.main import main
from ipsac.core.errors import ParameterError
from ipsac.letter.animate import (
    animate_solution,
    animation_times,
    draw_letter_frame,
    letter_scene,
    rate_trace,
)

#: Ten frames of 5 s, a sensing interval of 0.1 s in each.
SMALL = ipsac.SystemParams(duration=50)
SMALL_ARGS = ["--set", "duration=50"]


@pytest.fixture(scope="module")
def sol():
    return ipsac.solve(SMALL, "proposed")


@pytest.fixture(scope="module")
def td():
    return ipsac.solve(SMALL, "time-division")


def _expected_times(T: float, max_frames: int, mids: list[float]) -> list[float]:
    """The rule of animation_times, written out window by window."""
    if max_frames == 1:
        return [T]
    base = [T * i / (max_frames - 1) for i in range(max_frames)]
    out = []
    for lo, hi in zip(base[:-1], base[1:]):
        inside = [m for m in mids if lo <= m < hi]
        out.append(inside[0] if inside else lo)
    return out + [T]


def _sensing_at(sol, t: float):
    return next((s for s in sol.sensing if s.start <= t < s.end), None)


@pytest.mark.parametrize("max_frames", [1, 2, 7, 12, 120])
def test_animation_times_follow_the_rule(sol, max_frames):
    mids = [0.5 * (s.start + s.end) for s in sol.sensing]
    got = animation_times(sol, max_frames)
    want = _expected_times(SMALL.duration, max_frames, mids)
    assert got.size == max_frames
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.all(np.diff(got) > 0)


def test_windows_with_sensing_show_it(sol):
    # 12 frames over 50 s: windows of 4.5 s, frames of 5 s, so most windows hold a
    # sensing interval (0.1 s); each such window's frame is inside one.
    times = animation_times(sol, 12)
    base = np.linspace(0.0, SMALL.duration, 12)
    for t, lo, hi in zip(times[:-1], base[:-1], base[1:]):
        holds = any(lo <= 0.5 * (s.start + s.end) < hi for s in sol.sensing)
        assert holds == (_sensing_at(sol, float(t)) is not None)


def test_each_frame_draws_what_its_instant_does(sol, td):
    for s in (sol, td):
        scene = letter_scene(s, dpi=30)
        art = scene.artists
        for t in animation_times(s, 25):
            draw_letter_frame(scene, float(t))
            interval = _sensing_at(s, float(t))
            assert art["beam"].get_visible() == (interval is not None)
            # time division sends no data while sensing: no link to the user then
            assert art["link"].get_visible() == (interval is None or s.scheme != "time-division")
            x = np.interp(t, s.times, s.positions)
            assert art["uav"].get_data()[0][0] == pytest.approx(x, abs=1e-9)
            assert art["uav"].get_data()[1][0] == SMALL.altitude


def test_running_average_ends_at_the_objective(sol, td):
    for s in (sol, td):
        t, r, average = rate_trace(s)
        assert t[0] == 0.0 and t[-1] == SMALL.duration
        # the trapezoid on the trace against the solution's exact throughput / T
        assert average[-1] == pytest.approx(s.throughput / SMALL.duration, rel=1e-5)


def test_gif_frames_size_and_determinism(sol, tmp_path):
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    assert animate_solution(sol, a, max_frames=7, fps=4, dpi=40) == a
    sol.animate(b, max_frames=7, fps=4, dpi=40)
    with Image.open(a) as im:
        assert im.n_frames == 7  # max_frames instants over [0, T]
        assert im.size == (140, 144)  # FIGSIZE 3.5 x 3.6 in at 40 dpi
        assert im.info["duration"] == 250  # 1000 ms / 4 fps
    assert a.read_bytes() == b.read_bytes()


def test_plot_returns_the_figure(sol, tmp_path):
    fig = sol.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    path = tmp_path / "s.png"
    sol.plot(path, frames="all")
    assert path.stat().st_size > 0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"max_frames": 1.5}, "max_frames"), ({"fps": True}, "fps"), ({"dpi": 0}, "dpi")],
)
def test_bad_options(sol, tmp_path, kwargs, field):
    with pytest.raises(ParameterError, match=field):
        sol.animate(tmp_path / "x.gif", **kwargs)


def test_bad_suffix(sol, tmp_path):
    with pytest.raises(ParameterError, match=r"\.gif, \.mp4"):
        sol.animate(tmp_path / "x.txt")
    assert not (tmp_path / "x.txt").exists()


def test_mp4_without_ffmpeg(sol, tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda *a, **k: None)
    with pytest.raises(ParameterError, match="ffmpeg"):
        sol.animate(tmp_path / "x.mp4")
    assert not (tmp_path / "x.mp4").exists()


# ------------------------------------------------------------------------ CLI
@pytest.mark.slow
def test_cli_animate(capsys, tmp_path):
    path = tmp_path / "flight.gif"
    code = main(["solve", *SMALL_ARGS, "--animate", str(path)])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert "animation" in out and str(path) in out
    with Image.open(path) as im:
        assert im.n_frames == 120  # the default max_frames
        assert im.size == (350, 360)  # 3.5 x 3.6 in at the default 100 dpi


@pytest.mark.parametrize("name", ["no/such/dir/x.gif", "x.txt", "x.mp4"])
def test_cli_bad_path_exits_2_before_solving(capsys, tmp_path, monkeypatch, name):
    import ipsac.letter.dispatch

    def refuse(*args, **kwargs):
        raise AssertionError("solved before checking --animate")

    monkeypatch.setattr(ipsac.letter.dispatch, "solve", refuse)
    monkeypatch.setattr(shutil, "which", lambda *a, **k: None)  # no ffmpeg for x.mp4
    code = main(["solve", *SMALL_ARGS, "--animate", str(tmp_path / name)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "--animate" in err
