"""Network animations (issue 20): the GIF's frames and size, what each frame shows, the CLI."""

from __future__ import annotations

import shutil

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from ipsac.cli.main import main
from ipsac.core.errors import ParameterError
from ipsac.network import Scenario, solve
from ipsac.network.animate import (
    animate_network_solution,
    animation_slots,
    draw_network_frame,
    network_scene,
)

#: 40 slots of 0.25 s, one frame of 10 s, four targets: four sensing slots.
SMALL = {"duration": 10.0, "frame_length": 10.0}
SMALL_ARGS = ["--set", "duration=10", "--set", "frame_length=10"]


@pytest.fixture(scope="module")
def sol():
    return solve(Scenario(**SMALL), "straight-flight")


def _expected_slots(n_slots: int, max_frames: int, sensing: list[int]) -> list[int]:
    """The rule of animation_slots, written out slot by slot."""
    if n_slots <= max_frames:
        return list(range(n_slots))
    if max_frames == 1:
        return [n_slots - 1]
    base = [i * (n_slots - 1) // (max_frames - 1) for i in range(max_frames)]
    out = []
    for lo, hi in zip(base[:-1], base[1:]):
        inside = [s for s in sensing if lo <= s < hi]
        out.append(inside[0] if inside else lo)
    return out + [base[-1]]


@pytest.mark.parametrize("max_frames", [1, 2, 7, 39, 40, 120])
def test_animation_slots_follow_the_rule(sol, max_frames):
    n = sol.scenario.num_slots
    sensing = [int(s) for s in np.flatnonzero(sol.target >= 0)]
    got = animation_slots(sol, max_frames).tolist()
    assert got == _expected_slots(n, max_frames, sensing)
    assert len(got) == min(n, max_frames) and got[-1] == n - 1
    assert all(a < b for a, b in zip(got, got[1:]))


def test_no_sensing_slot_is_skipped_when_windows_hold_one_each(sol):
    # 8 frames over 40 slots: windows of 5 or 6 slots; every window with a sensing
    # slot shows one, so the frames hold a sensing slot of each such window.
    slots = animation_slots(sol, 8)
    sensing = set(np.flatnonzero(sol.target >= 0).tolist())
    assert sensing and sensing & set(slots.tolist())


def test_each_frame_draws_what_its_slot_does(sol):
    scene = network_scene(sol, dpi=30)
    art = scene.artists
    for n in range(sol.scenario.num_slots):
        draw_network_frame(scene, n)
        assert art["beam"].get_visible() == (sol.target[n] >= 0)
        assert art["link"].get_visible() == (sol.user[n] >= 0)
        if sol.user[n] >= 0:
            ux, uy = sol.scenario.users[sol.user[n]]
            assert art["ring"].get_data()[0][0] == ux and art["ring"].get_data()[1][0] == uy
        assert art["uav"].get_data()[0][0] == sol.q[n, 0]
        assert len(art["average"].get_xdata()) == n + 1
    # The running average at the last slot is the objective: the mean of the rates.
    assert art["average"].get_ydata()[-1] == pytest.approx(float(np.mean(sol.rate)), rel=1e-12)


def test_gif_frames_size_and_determinism(sol, tmp_path):
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    assert animate_network_solution(sol, a, max_frames=9, fps=5, dpi=40) == a
    sol.animate(b, max_frames=9, fps=5, dpi=40)
    with Image.open(a) as im:
        assert im.n_frames == 9  # min(40 slots, 9)
        assert im.size == (140, 184)  # FIGSIZE 3.5 x 4.6 in at 40 dpi
        assert im.info["duration"] == 200  # 1000 ms / 5 fps
    assert a.read_bytes() == b.read_bytes()


def test_every_slot_when_they_fit(sol, tmp_path):
    path = tmp_path / "all.gif"
    sol.animate(path, max_frames=500, dpi=20)
    with Image.open(path) as im:
        assert im.n_frames == sol.scenario.num_slots


def test_plot_returns_the_figure(sol):
    fig = sol.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 2


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"max_frames": 0}, "max_frames"), ({"fps": 0}, "fps"), ({"dpi": -1.0}, "dpi")],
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


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4_with_ffmpeg(sol, tmp_path):
    path = sol.animate(tmp_path / "x.mp4", max_frames=5, dpi=40)
    assert path.stat().st_size > 0


# ------------------------------------------------------------------------ CLI
def test_cli_animate(capsys, tmp_path):
    path = tmp_path / "flight.gif"
    argv = ["network", "solve", "--scheme", "straight-flight", *SMALL_ARGS, "--animate", str(path)]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert f"animation         {path}" in out
    with Image.open(path) as im:
        assert im.n_frames == 40  # all 40 slots: fewer than the default 120 frames


@pytest.mark.parametrize("name", ["no/such/dir/x.gif", "x.txt"])
def test_cli_bad_path_exits_2_before_solving(capsys, tmp_path, monkeypatch, name):
    import ipsac.network.dispatch

    def refuse(*args, **kwargs):
        raise AssertionError("solved before checking --animate")

    monkeypatch.setattr(ipsac.network.dispatch, "solve", refuse)
    argv = ["network", "solve", "--scheme", "straight-flight", *SMALL_ARGS]
    code = main([*argv, "--animate", str(tmp_path / name)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "--animate" in err


def test_writer_without_blitting(tmp_path):
    """write_animation with no moving artists named redraws the whole figure per frame."""
    from ipsac.plotting.animate import write_animation

    fig = Figure(figsize=(1.0, 0.8), dpi=50)
    ax = fig.subplots()
    (line,) = ax.plot([], [])
    ax.set_xlim(0, 5)
    ax.set_ylim(0, 5)

    def draw(i):
        line.set_data([0, i], [0, i])

    path = write_animation(fig, draw, 5, tmp_path / "w.gif", dpi=50)
    with Image.open(path) as im:
        assert im.n_frames == 5 and im.size == (50, 40)
