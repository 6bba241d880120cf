"""Plotting: Axes returned, ax honoured, unknown keywords rejected; the core stays matplotlib-free."""

from __future__ import annotations

import subprocess
import sys

import matplotlib

matplotlib.use("Agg")  # before pyplot is imported anywhere in this process

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ipsac import SystemParams
from ipsac.letter.dispatch import SCHEMES, solve
from ipsac.letter.plotting import (
    SCHEME_STYLES,
    format_number,
    plot_solution,
    plot_sweep,
    plot_trajectory,
    scheme_label,
)

PARAMS = SystemParams(duration=50.0)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def solutions():
    return [solve(PARAMS, s) for s in ("upper-bound", "proposed", "precoder-only", "time-division")]


class FakeSweep:
    """The part of SweepResult that plot_sweep uses: ``column(name)``."""

    def __init__(self, rows):
        self.rows = rows

    def column(self, name):
        if not self.rows or name not in self.rows[0]:
            raise KeyError(name)
        return np.array([r[name] for r in self.rows])


@pytest.fixture
def fake_sweep():
    rows = []
    for scheme, offset in (("upper-bound", 1.0), ("proposed", 0.9), ("time-division", 0.0)):
        for gamma in (6e-5, 1e-4):
            for tf in (1.0, 5.0, 20.0):
                rows.append(
                    {
                        "frame_length": tf,
                        "gain_threshold": gamma,
                        "scheme": scheme,
                        "average_rate": 6 + offset + np.log(tf) - 1e4 * gamma,
                        "status": "ok",
                    }
                )
    rows.append(
        {
            "frame_length": 2.0,
            "gain_threshold": 6e-5,
            "scheme": "proposed",
            "average_rate": float("nan"),
            "status": "infeasible: no",
        }
    )
    return FakeSweep(rows)


def test_scheme_labels_match_the_paper():
    assert [scheme_label(s) for s in SCHEMES] == [
        "Upper bound",
        "Proposed",
        "Optimal (DP)",
        "Optimal precoder only",
        "Time division",
    ]
    assert set(SCHEMES) <= set(SCHEME_STYLES)
    colors = [SCHEME_STYLES[s]["color"] for s in SCHEMES]
    assert len(set(colors)) == len(colors)


def test_format_number():
    assert format_number(6e-5) == r"6\times 10^{-5}"
    assert format_number(2.5e-4) == r"2.5\times 10^{-4}"
    assert format_number(0.2) == "0.2"


def test_trajectory_returns_axes_with_labels(solutions):
    ax = plot_trajectory(solutions, frames=(1, 4))
    assert isinstance(ax, Axes)
    assert "[s]" in ax.get_xlabel() and "[m]" in ax.get_ylabel()
    assert ax.get_xlim() == pytest.approx((0.0, 4 * PARAMS.frame_length))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    for name in ("Upper bound", "Proposed", "Optimal precoder only", "Time division"):
        assert any(lab.startswith(name) for lab in labels), (name, labels)
    # user and target lines
    hlines = [
        ln.get_ydata()[0]
        for ln in ax.get_lines()
        if ln.get_linestyle() == "--" and np.ptp(ln.get_ydata()) == 0
    ]
    assert 0.0 in hlines and PARAMS.target_distance in hlines


def test_trajectory_single_solution_and_given_ax(solutions):
    fig, ax = plt.subplots()
    out = plot_trajectory(solutions[1], ax=ax)
    assert out is ax
    assert ax.get_xlim() == pytest.approx((0.0, PARAMS.duration))


def test_trajectory_rejects_bad_input(solutions):
    with pytest.raises(TypeError):
        plot_trajectory(solutions, color="red")
    with pytest.raises(TypeError):
        plot_trajectory([])
    with pytest.raises(ValueError):
        plot_trajectory(solutions, frames=(3, 1))


def test_plot_solution_two_panels_and_file(solutions, tmp_path):
    path = tmp_path / "sol.png"
    fig = plot_solution(solutions[1], path)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 2
    assert path.stat().st_size > 1000
    ax_r = fig.axes[1]
    assert "bit/s/Hz" in ax_r.get_ylabel()
    # The rate panel resolves the sensing dips: its minimum is the sensing rate.
    y = np.concatenate([ln.get_ydata() for ln in ax_r.get_lines()[:1]])
    assert y.min() == pytest.approx(min(s.rate for s in solutions[1].sensing))
    with pytest.raises(TypeError):
        plot_solution(solutions[1], dpi=100)


def test_plot_sweep_lines_per_scheme_and_group(fake_sweep):
    ax = plot_sweep(
        fake_sweep,
        "frame_length",
        group="gain_threshold",
        transform=lambda tf: 1 / tf,
        xscale="log",
        xlabel="Sensing frequency [Hz]",
    )
    assert isinstance(ax, Axes)
    assert ax.get_xscale() == "log"
    assert ax.get_xlabel() == "Sensing frequency [Hz]"
    assert "bit/s/Hz" in ax.get_ylabel()
    data_lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
    assert len(data_lines) == 3 * 2
    # the NaN/infeasible row is dropped; x is transformed and sorted
    for ln in data_lines:
        assert np.all(np.isfinite(ln.get_ydata()))
        assert list(ln.get_xdata()) == sorted([1 / 20, 1 / 5, 1.0])
    # same color for a scheme in both groups, different linestyles
    colors = {}
    for ln in data_lines:
        colors.setdefault(ln.get_color(), set()).add(str(ln.get_linestyle()))
    assert len(colors) == 3 and all(len(v) == 2 for v in colors.values())
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "Proposed" in labels and any("10^{-4}" in s for s in labels)


def test_plot_sweep_given_ax_subset_and_errors(fake_sweep):
    fig, ax = plt.subplots()
    out = plot_sweep(
        fake_sweep,
        "frame_length",
        group="gain_threshold",
        schemes=["proposed"],
        ax=ax,
        legend=False,
    )
    assert out is ax and ax.get_legend() is None
    assert len(ax.get_lines()) == 2  # one per gain_threshold value
    with pytest.raises(ValueError, match="group"):  # gain_threshold varies too
        plot_sweep(fake_sweep, "frame_length")
    with pytest.raises(TypeError):
        plot_sweep(fake_sweep, "frame_length", colour="red")
    with pytest.raises(ValueError, match="optimal"):
        plot_sweep(fake_sweep, "frame_length", schemes=["optimal"])
    with pytest.raises(ValueError, match="no column"):
        plot_sweep(fake_sweep, "max_speed")


def test_plot_sweep_on_a_real_sweep():
    sweep = pytest.importorskip("ipsac.sweep").sweep
    res = sweep(
        SystemParams(duration=20.0),
        {"max_speed": [10.0, 30.0]},
        ["proposed", "precoder-only"],
        workers=1,
        progress=False,
    )
    ax = plot_sweep(res, "max_speed")
    assert len([ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2]) == 2
    assert "[m/s]" in ax.get_xlabel()


def test_core_does_not_import_matplotlib():
    code = (
        "import sys, ipsac, ipsac.letter.plans, ipsac.letter.model, ipsac.letter.solution, ipsac.letter.params\n"
        "for m in ('ipsac.sweep', 'ipsac.validate', 'ipsac.letter.figures.make', 'ipsac.cli.main'):\n"
        "    try:\n"
        "        __import__(m)\n"
        "    except ImportError:\n"
        "        pass\n"
        "bad = sorted(m for m in sys.modules if m == 'matplotlib' or m.startswith('matplotlib.'))\n"
        "print(len(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0", out.stderr


# ------------------------------------------------------- readable figures (issue 4)
def _legend_labels(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_plot_sweep_draws_coinciding_curves_once_and_says_so(fake_sweep):
    # time-division's rate does not depend on Γ̃ in this sweep
    for r in fake_sweep.rows:
        if r["scheme"] == "time-division":
            r["average_rate"] = 5.0 + np.log(r["frame_length"])
    ax = plot_sweep(fake_sweep, "frame_length", group="gain_threshold")
    color = SCHEME_STYLES["time-division"]["color"]
    td = [ln for ln in ax.get_lines() if ln.get_color() == color and len(ln.get_xdata()) > 1]
    assert len(td) == 1
    assert _curves_of(ax, "proposed") == 2
    label = [lab for lab in _legend_labels(ax) if lab.startswith("Time division")]
    assert label and "same for all" in label[0]


def _curves_of(ax, scheme):
    color = SCHEME_STYLES[scheme]["color"]
    return len([ln for ln in ax.get_lines() if ln.get_color() == color and len(ln.get_xdata()) > 1])


def test_plot_sweep_marks_the_default_point_and_reference_lines(fake_sweep):
    ax = plot_sweep(
        fake_sweep,
        "frame_length",
        group="gain_threshold",
        transform=lambda tf: 1 / tf,
        highlight={"frame_length": 5.0, "gain_threshold": 6e-5},
        vlines=[(2.0, "a reference")],
    )
    (stars,) = [ln for ln in ax.get_lines() if ln.get_marker() == "*"]
    expected = sorted(
        r["average_rate"]
        for r in fake_sweep.rows
        if r["frame_length"] == 5.0 and r["gain_threshold"] == 6e-5
    )
    assert sorted(stars.get_ydata()) == pytest.approx(expected)
    assert np.allclose(stars.get_xdata(), 1 / 5.0)
    (ref,) = [ln for ln in ax.get_lines() if ln.get_label() == "a reference"]
    assert np.allclose(ref.get_xdata(), 1 / 2.0)  # the reference is transformed like x
    labels = _legend_labels(ax)
    assert "default point" in labels and "a reference" in labels


@pytest.fixture(scope="module")
def all_solutions():
    return [solve(PARAMS, s) for s in SCHEMES]


def test_trajectory_shows_every_scheme(all_solutions):
    ax = plot_trajectory(all_solutions, frames=(1, 4))
    lines = {}
    for sol in all_solutions:
        color = SCHEME_STYLES[sol.scheme]["color"]
        path = [
            ln for ln in ax.get_lines() if ln.get_color() == color and ln.get_linestyle() != "None"
        ]
        marks = [
            ln
            for ln in ax.get_lines()
            if ln.get_linestyle() == "None" and ln.get_markeredgecolor() == color
        ]
        assert path and marks, sol.scheme
        lines[sol.scheme] = (path[0], marks[0])
    # Where two paths coincide (time division flies precoder-only's path; the optimum
    # may sit on Proposed's), the one drawn on top is thinner and its markers smaller.
    for below, above in (("precoder-only", "time-division"), ("proposed", "optimal")):
        lb, mb = lines[below]
        la, ma = lines[above]
        assert la.get_zorder() > lb.get_zorder() and la.get_linewidth() < lb.get_linewidth()
        assert la.get_linestyle() != lb.get_linestyle()
        assert ma.get_markersize() < mb.get_markersize() and ma.get_zorder() > mb.get_zorder()
    labels = _legend_labels(ax)
    td = [lab for lab in labels if lab.startswith("Time division")][0]
    assert "path of Optimal precoder only" in td  # said where the paths coincide
    ub = [lab for lab in labels if lab.startswith("Upper bound")][0]
    assert "free" in ub
    assert any("free" in t.get_text() for t in ax.texts)  # the free start is annotated
    # Nothing clipped: markers may overflow the frame, the target line has room above.
    for _, marks in lines.values():
        assert not marks.get_clip_on()
    lo, hi = ax.get_ylim()
    assert hi >= PARAMS.target_distance + 0.05 * (hi - lo) and lo <= -0.05 * (hi - lo)


def _numeric_average(sol, t0, t1, n=400_000):
    t = np.linspace(t0, t1, n + 1)
    mid = 0.5 * (t[1:] + t[:-1])
    return float(np.mean(sol.rate(mid)))


def test_plot_solution_defaults_to_a_readable_window():
    p = SystemParams()  # 100 frames
    sol = solve(p, "proposed")
    fig = plot_solution(sol)
    ax_x, ax_r = fig.axes
    assert ax_r.get_xlim() == pytest.approx((0.0, 3 * p.frame_length))
    (label,) = _legend_labels(ax_r)
    assert label.startswith("average over frames 1-3: ")
    value = float(label.rsplit(":", 1)[1])
    (avg_line,) = [ln for ln in ax_r.get_lines() if ln.get_linestyle() == "--"]
    # the windowed average, against midpoint quadrature of R(t) over the window
    assert avg_line.get_ydata()[0] == pytest.approx(
        _numeric_average(sol, 0.0, 3 * p.frame_length), rel=1e-5
    )
    assert value == pytest.approx(avg_line.get_ydata()[0], abs=1e-4)
    assert "frames 1-3 of 100" in ax_x.get_title()
    # the first and last sensing markers are drawn unclipped; the target label fits
    marks = [ln for ln in ax_x.get_lines() if ln.get_linestyle() == "None"]
    assert marks and not any(m.get_clip_on() for m in marks)
    assert ax_x.get_ylim()[1] > p.target_distance * 1.05
    whole = plot_solution(sol, frames="all").axes[1]
    assert _legend_labels(whole)[0].startswith("average over whole flight")
    assert whole.get_lines()[1].get_ydata()[0] == pytest.approx(sol.average_rate)
    with pytest.raises(ValueError):
        plot_solution(sol, frames="some")


def test_quick_figures_are_stamped(tmp_path, monkeypatch):
    from ipsac.letter.figures import make as figures

    seen = {}

    def record(fig, out, stem):
        seen[stem] = (
            fig.get_suptitle(),
            [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()],
        )
        return []

    monkeypatch.setattr(figures, "save_png_pdf", record)
    schemes = ["upper-bound", "proposed", "time-division"]
    figures.make_figures(
        tmp_path, only="2b,trajectory", quick=True, workers=1, progress=False, schemes=schemes
    )
    assert set(seen) == {"fig2b_rate_vs_threshold", "trajectory"}
    for stem, (suptitle, _) in seen.items():
        assert "QUICK" in suptitle, stem
    # Fig. 2(b) explains its right end: the largest feasible threshold
    assert any("M P_{\\max}/H^2" in lab for lab in seen["fig2b_rate_vs_threshold"][1])


def test_plot_sweep_says_when_curves_nearly_coincide(fake_sweep):
    for r in fake_sweep.rows:
        if r["scheme"] == "time-division":  # 0.2% apart across Γ̃
            r["average_rate"] = (5.0 + np.log(r["frame_length"])) * (
                1.002 if r["gain_threshold"] == 1e-4 else 1
            )
    ax = plot_sweep(fake_sweep, "frame_length", group="gain_threshold")
    assert _curves_of(ax, "time-division") == 2
    (label,) = [lab for lab in _legend_labels(ax) if lab.startswith("Time division")]
    assert "within 0.2%" in label
    (label,) = [lab for lab in _legend_labels(ax) if lab.startswith("Proposed")]
    assert label == "Proposed"  # 4e-1 apart: nothing to say
