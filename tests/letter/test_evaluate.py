"""ipsac.evaluate: a user's letter trajectory with optimal precoders, its violations named.

Reference rates come from the signal model alone: the vertical array's steering
vector written out below, the MRT rate in closed form integrated by quadrature, and
the best rate while sensing by a brute-force search over precoders (not
Proposition 1).
"""

from __future__ import annotations

import math
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

import ipsac
from ipsac.core.errors import ParameterError

P = ipsac.SystemParams(duration=20.0)  # D = 400 m = x_I = x_F, 4 frames of 5 s


def _steer(p: ipsac.SystemParams, x: float, point: float) -> np.ndarray:
    """a_m = exp(-j pi m H / d), m = 0..M-1: the paper's vertical array (eq. 2)."""
    s = p.altitude / math.hypot(x - point, p.altitude)
    return np.exp(-1j * np.pi * np.arange(p.antennas) * s)


def _f(p: ipsac.SystemParams, x: float) -> float:
    """MRT rate log2(1 + gamma0 M P_max / (x^2 + H^2))."""
    return math.log2(1 + p.gamma0 * p.antennas * p.max_power / (x**2 + p.altitude**2))


def _best_sensing_rate(p: ipsac.SystemParams, x: float) -> float:
    """max log2(1 + |h_c^H w|^2 / sigma^2) s.t. |a_v^H w|^2 >= d_v^2 Gamma, ||w||^2 = P_max,
    by grid search over w = sqrt(P) (cos t e1 + sin t e^{j f} e2) in span(a_u, a_v)."""
    a_u, a_v = _steer(p, x, 0.0), _steer(p, x, p.target_distance)
    e1 = a_u / np.linalg.norm(a_u)
    r = a_v - (e1.conj() @ a_v) * e1
    e2 = r / np.linalg.norm(r)
    need = ((x - p.target_distance) ** 2 + p.altitude**2) * p.gain_threshold
    t0, f0, span = math.pi / 4, math.pi, (math.pi / 2, 2 * math.pi)
    for _ in range(10):  # a grid, then finer grids around its best point
        t = t0 + np.linspace(-span[0] / 2, span[0] / 2, 801)[:, None]
        f = f0 + np.linspace(-span[1] / 2, span[1] / 2, 801)[None, :]
        c1, c2 = np.cos(t), np.sin(t) * np.exp(1j * f)
        w_u = c1 * (a_u.conj() @ e1) + c2 * (a_u.conj() @ e2)
        w_v = c1 * (a_v.conj() @ e1) + c2 * (a_v.conj() @ e2)
        value = np.where(p.max_power * np.abs(w_v) ** 2 >= need, np.abs(w_u) ** 2, -1.0)
        i, j = np.unravel_index(int(np.argmax(value)), value.shape)
        best, t0, f0 = float(value[i, j]), float(t[i, 0]), float(f[0, j])
        span = (span[0] / 6, span[1] / 6)
    snr = p.beta0 / (x**2 + p.altitude**2) * p.max_power * best / p.noise_power
    return math.log2(1 + snr)


def test_hover_over_the_target_matches_a_brute_force_recomputation():
    p = P
    starts = np.arange(p.frames) * p.frame_length + 1.0
    ev = ipsac.evaluate(p, [0.0, p.duration], [400.0, 400.0], starts)
    assert ev.ok and ev.violations == ()
    f, rs = _f(p, 400.0), _best_sensing_rate(p, 400.0)
    assert rs < f - 1e-2  # the gain constraint binds: the sensing intervals matter
    tau = p.frames * p.sensing_time
    expected = ((p.duration - tau) * f + tau * rs) / p.duration
    assert ev.rate == pytest.approx(expected, rel=1e-6)
    assert ev.solution.scheme == "user"
    assert ev.report.recomputed_rate == pytest.approx(ev.rate, rel=1e-9)


def test_a_flight_matches_quadrature_of_the_closed_form_rate():
    p = ipsac.SystemParams(duration=10.0)  # two frames of 5 s; V_max = 30 m/s
    t = [0.0, 0.1, 2.5, 4.9, 5.1, 7.55, 10.0]
    x = [400.0, 400.0, 328.0, 400.0, 400.0, 326.5, 400.0]
    starts = [0.0, 5.0]
    ev = ipsac.evaluate(p, t, x, starts)
    assert ev.ok
    flight = 0.0
    for a, b in [(0.1, 2.5), (2.5, 4.9), (4.9, 5.0), (5.1, 7.55), (7.55, 10.0)]:
        flight += quad(lambda s: _f(p, float(np.interp(s, t, x))), a, b, epsabs=0, epsrel=1e-13)[0]
    expected = (flight + 2 * p.sensing_time * _best_sensing_rate(p, 400.0)) / p.duration
    assert ev.rate == pytest.approx(expected, rel=1e-6)


def test_a_schemes_own_trajectory_scores_its_own_rate():
    sol = ipsac.solve(P, "proposed")
    ev = ipsac.evaluate(P, sol.times, sol.positions, sol.sensing_starts)
    assert ev.ok and ev.rate == pytest.approx(sol.average_rate, rel=1e-12)


def _frames(p: ipsac.SystemParams, offset: float = 1.0) -> np.ndarray:
    return np.arange(p.frames) * p.frame_length + offset


def test_too_fast_names_the_segment_and_the_excess():
    t = [0.0, 1.0, P.duration - 1.0, P.duration]
    x = [400.0, 0.0, 0.0, 400.0]
    ev = ipsac.evaluate(P, t, x, _frames(P, 2.0))
    speed = [v for v in ev.violations if v.constraint == "speed"]
    assert [v.where for v in speed] == ["segment 1 (t = 0..1 s)", "segment 3 (t = 19..20 s)"]
    assert speed[0].amount == pytest.approx(400.0 - P.max_speed)
    assert not ev.ok and not ev.report.ok


def test_wrong_endpoints_are_named():
    ev = ipsac.evaluate(P, [0.0, P.duration], [350.0, 350.0], _frames(P))
    got = {v.constraint: v for v in ev.violations}
    assert set(got) == {"start", "end"}
    assert got["start"].amount == pytest.approx(50.0) and got["start"].where == "t = 0 s"
    assert got["end"].where == "t = 20 s"


def test_sensing_outside_its_frame_is_named():
    starts = _frames(P)
    starts[2] = 3 * P.frame_length - 0.05  # frame 3's interval ends 0.05 s into frame 4
    ev = ipsac.evaluate(P, [0.0, P.duration], [400.0, 400.0], starts)
    (v,) = ev.violations
    assert (v.constraint, v.where) == ("sensing window", "frame 3")
    assert v.amount == pytest.approx(P.sensing_time - 0.05)


def test_moving_while_sensing_is_named():
    # A slow pass at 10 m/s through frame 2's sensing interval: 1 m in tau0 = 0.1 s.
    t = [0.0, 6.0, 8.0, 10.0, P.duration]
    x = [400.0, 400.0, 380.0, 400.0, 400.0]
    starts = _frames(P)
    starts[1] = 6.5
    ev = ipsac.evaluate(P, t, x, starts)
    (v,) = ev.violations
    assert (v.constraint, v.where) == ("hover", "frame 2")
    assert v.amount == pytest.approx(10.0 * P.sensing_time)


def test_sensing_where_no_precoder_meets_the_gain_is_named():
    p = P.replace(start=0.0, end=0.0)  # hovering over the user
    lo, _ = p.sensing_interval
    ev = ipsac.evaluate(p, [0.0, p.duration], [0.0, 0.0], _frames(p))
    gain = [v for v in ev.violations if v.constraint == "sensing gain"]
    assert [v.where for v in gain] == [f"frame {i}" for i in range(1, p.frames + 1)]
    assert gain[0].amount == pytest.approx(lo)
    assert ev.solution is not None and not ev.report.ok
    assert [v.constraint for v in ev.violations] == ["sensing gain"] * p.frames


@pytest.mark.parametrize(
    "times, positions, starts, match",
    [
        ([0.0, 10.0], [400.0, 400.0], None, "must start at 0 and end at T = 20"),
        ([0.0, 15.0, 10.0, 20.0], [400.0] * 4, None, "breakpoint 3 .* does not come after"),
        ([0.0, 20.0], [400.0, 400.0, 400.0], None, "2 and 3 values"),
        ([0.0, 20.0], [400.0, np.nan], None, "positions: entry 2"),
        ([[0.0, 20.0]], [[400.0, 400.0]], None, r"times: got shape \(1, 2\)"),
        ([0.0, 20.0], [400.0, 400.0], [1.0, 6.0], "one per frame, L = T / T_f = 4"),
        ([0.0, 20.0], [400.0, 400.0], "abc", "sensing_starts: not an array of numbers"),
    ],
)
def test_malformed_trajectories_are_parameter_errors(times, positions, starts, match):
    with pytest.raises(ParameterError, match=match):
        ipsac.evaluate(P, times, positions, _frames(P) if starts is None else starts)


def test_certify_gives_the_letters_bound_and_the_gap():
    p = ipsac.SystemParams(duration=5.0)  # one frame: the bound is quick
    ev = ipsac.evaluate(p, [0.0, p.duration], [400.0, 400.0], [1.0], certify=True)
    assert ev.ok and ev.upper_bound >= ev.rate
    assert ev.gap == pytest.approx((ev.upper_bound - ev.rate) / ev.rate)
    best = ipsac.solve(p, "proposed").average_rate
    assert best <= ev.upper_bound * (1 + 1e-12)
    assert ev.to_dict()["upper_bound"] == ev.upper_bound


# ------------------------------------------- the tutorial page and the example run
ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "tutorials" / "bring-your-own.md"


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    return env


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", PAGE.read_text(encoding="utf-8"), re.S | re.M)


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_the_tutorials_python_blocks_run(tmp_path, index):
    script = tmp_path / "block.py"
    script.write_text(_blocks("python")[index])
    run = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=_env(), capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr


def test_the_tutorials_commands_run_and_exit_0(tmp_path):
    (block,) = _blocks("bash")
    commands = [shlex.split(line)[1:] for line in block.splitlines() if line.startswith("ipsac ")]
    assert len(commands) == 4
    code = (
        "import sys\nfrom ipsac.cli.main import main\n"
        f"codes = [main(argv) for argv in {commands!r}]\n"
        "print(codes, file=sys.stderr)\nsys.exit(max(codes))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "q.mat").is_file() and (tmp_path / "letter.mat").is_file()


def test_the_example_runs(tmp_path):
    script = ROOT / "examples" / "bring_your_own.py"
    run = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=_env(), capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("valid: rate")
