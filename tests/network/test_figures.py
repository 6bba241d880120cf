"""The journal's figures: claims on synthetic curves (yes / no / mixed), a quick figure
through the CLI, a missing scheme as a clear error."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ipsac import ParameterError
from ipsac.cli.main import main
from ipsac.network import Scenario
from ipsac.network.figures.make import (
    NETWORK_FIGURE_KEYS,
    bound_gap,
    check_network_claims,
    make_network_figures,
    read_slots,
)


def _result(rows):
    return SimpleNamespace(rows=[{"status": "ok", **r} for r in rows])


def _fig4(rates_by_scheme, gammas=(0.0, 2e-5, 6e-5)):
    return _result(
        [
            {"scheme": s, "gain_threshold": g, "frame_length": 20.0, "average_rate": r}
            for s, rates in rates_by_scheme.items()
            for g, r in zip(gammas, rates)
        ]
    )


def _verdict(claims, start):
    (c,) = [c for c in claims if c.claim.startswith(start)]
    return c.verdict


@pytest.mark.parametrize(
    "rates, verdict",
    [
        ([10.0, 9.0, 8.0], "yes"),  # monotone: falls as Gamma grows at every step
        ([8.0, 9.0, 10.0], "no"),  # reversed
        ([10.0, 8.0, 9.0], "mixed"),  # not monotone
    ],
)
def test_rate_falls_with_gamma(rates, verdict):
    claims = check_network_claims({"4": _fig4({"penalty-sca": rates})})
    assert _verdict(claims, "Rate falls as Γ grows") == verdict


@pytest.mark.parametrize(
    "sf, verdict",
    [
        ([7.0, 7.0, 7.0], "yes"),  # gain 3, 2, 1: grows as Gamma falls
        ([9.0, 7.0, 5.0], "no"),  # gain 1, 2, 3
        ([7.0, 7.5, 6.0], "mixed"),  # gain 3, 1.5, 2
    ],
)
def test_gain_over_sf_grows_as_sensing_loosens(sf, verdict):
    res = _fig4({"penalty-sca": [10.0, 9.0, 8.0], "straight-flight": sf})
    claims = check_network_claims({"4": res})
    assert _verdict(claims, "Gain over SF grows as sensing gets looser (Γ") == verdict


def _fig6(prim, fhf, periods=(40.0, 20.0, 10.0)):
    rows = []
    for s, rates in (("penalty-sca", prim), ("fly-hover-fly", fhf)):
        rows += [
            {"scheme": s, "gain_threshold": 6e-5, "frame_length": t, "average_rate": r}
            for t, r in zip(periods, rates)
        ]
    return _result(rows)


@pytest.mark.parametrize(
    "prim, verdict",
    [
        ([12.0, 11.0, 10.0], "yes"),  # gain 4, 3, 2: largest at the lowest frequency (T_L = 40 s)
        ([9.0, 11.0, 12.0], "no"),  # gain 1, 3, 4
        ([11.0, 12.0, 9.5], "mixed"),  # gain 3, 4, 1.5
    ],
)
def test_gain_over_fhf_largest_at_low_frequency(prim, verdict):
    claims = check_network_claims({"6": _fig6(prim, [8.0, 8.0, 8.0])})
    assert _verdict(claims, "Gain over FHF is largest") == verdict


def test_nearest_user_claim_counts_every_isac_slot():
    sc = Scenario()
    near = [int(np.argmin(np.hypot(*(sc.user_xy - v).T))) for v in sc.target_xy]
    far = [(k + 2) % sc.num_users for k in near]

    def rows(users):
        return [
            {"scheme": "penalty-sca", "user": k, "target": j, "panel": {}}
            for j, k in enumerate(users)
        ] + [{"scheme": "penalty-sca", "user": 0, "target": -1, "panel": {}}]

    for users, verdict in ((near, "yes"), (far, "no"), (near[:2] + far[2:], "mixed")):
        claims = check_network_claims({"3": {"scenario": sc, "rows": rows(users)}})
        assert _verdict(claims, "The UAV serves the user nearest") == verdict


def test_missing_scheme_is_a_clear_error(monkeypatch, tmp_path):
    import ipsac.network.dispatch as dispatch

    monkeypatch.setattr(
        dispatch, "SCHEMES", {k: v for k, v in dispatch.SCHEMES.items() if k != "penalty-sca"}
    )
    with pytest.raises(ParameterError, match="needs scheme.*penalty-sca.*not registered"):
        make_network_figures(tmp_path, only="4", quick=True)
    with pytest.raises(ParameterError, match="unknown figure"):
        make_network_figures(tmp_path, only="2a")


def test_cli_quick_figure_writes_png_pdf_csv(tmp_path, capsys):
    out = tmp_path / "fig"
    code = main(
        [
            "network",
            "figures",
            "--out",
            str(out),
            "--quick",
            "--only",
            "4",
            "--scheme",
            "straight-flight,fly-hover-fly",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    assert code == 0
    for suffix in (".png", ".pdf", ".csv"):
        path = out / f"fig4_rate_vs_threshold{suffix}"
        assert path.is_file() and path.stat().st_size > 1000
    assert (out / "fig4_rate_vs_threshold.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "fig4_rate_vs_threshold.pdf").read_bytes()[:4] == b"%PDF"
    claims = (out / "claims.md").read_text()
    assert "Quick run" in claims and "Rate falls as Γ grows" in claims


def test_cli_bad_figure_exits_2(tmp_path, capsys):
    assert main(["network", "figures", "--out", str(tmp_path), "--only", "nope"]) == 2
    assert "unknown figure" in capsys.readouterr().err


def test_trajectory_figure_and_bound_gap(tmp_path):
    make_network_figures(
        tmp_path, only="9a", quick=True, schemes=["straight-flight"], progress=False
    )
    got = read_slots(tmp_path / "fig9a_trajectories_pathloss4.csv")
    assert got["scenario"].pathloss_exponent == 4.0
    assert len(got["rows"]) == got["scenario"].num_slots
    # Lemma 2's bound in the ISAC slots never exceeds the true rate (J-21)
    from ipsac.network import solve

    sol = solve(Scenario(duration=20.0, frame_length=20.0, slot=1.0), "straight-flight")
    true, lower = bound_gap(sol)
    assert true == sol.average_rate and lower <= true + 1e-12
    assert set(NETWORK_FIGURE_KEYS) >= {"3", "4", "5", "6", "7", "8a", "8b", "9a", "9b", "mc"}


# ------------------------------------------------ seed axis, bounds, titles, CLI --plot
def _seed_result():
    """A SweepResult with a seed axis: 2 Gamma x 4 seeds x 2 schemes, one infeasible row."""
    from ipsac.engine.run import SweepResult

    rates = {
        "fly-hover-fly": [[10.0, 11.0, 12.0, 13.0], [9.0, 9.5, 10.0, float("nan")]],
        "straight-flight": [[8.0, 8.0, 8.5, 7.5], [8.0, 8.1, 7.9, 8.0]],
    }
    rows = []
    for scheme, by_gamma in rates.items():
        for g, vals in zip((2e-5, 6e-5), by_gamma):
            for seed, v in enumerate(vals):
                rows.append(
                    {
                        "gain_threshold": g,
                        "seed": seed,
                        "scheme": scheme,
                        "average_rate": v,
                        "upper_bound": float("nan"),
                        "valid": v == v,
                        "seconds": 0.0,
                        "status": "ok" if v == v else "infeasible: test",
                    }
                )
    cols = (
        "gain_threshold",
        "seed",
        "scheme",
        "average_rate",
        "upper_bound",
        "valid",
        "seconds",
        "status",
    )
    return SweepResult(rows=tuple(rows), columns=cols, inputs={}, version="test"), rates


def test_plot_sweep_draws_the_seed_mean_and_its_confidence_interval():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    from ipsac.letter.plotting import plot_sweep

    result, rates = _seed_result()
    ax = plot_sweep(result, "gain_threshold")  # raised "several rows share a value" before
    fhf = np.array(rates["fly-hover-fly"][0])
    half = stats.t.ppf(0.975, fhf.size - 1) * fhf.std(ddof=1) / np.sqrt(fhf.size)
    lines = {tuple(np.round(np.asarray(ln.get_ydata(), dtype=float), 12)) for ln in ax.lines}
    assert (11.5, 9.5) in lines  # FHF: mean of 4 seeds, and of the 3 feasible ones
    assert (8.0, 8.0) in lines
    bands = [
        c.get_paths()[0].vertices[:, 1]
        for c in ax.collections
        if type(c).__name__ in ("PolyCollection", "FillBetweenPolyCollection")
    ]
    assert any(
        np.isclose(v.max(), 11.5 + half)
        and np.isclose(v.min(), 9.5 - stats.t.ppf(0.975, 2) * 0.5 / np.sqrt(3))
        for v in bands
    )
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("1 infeasible rows left out" in t for t in labels)
    assert any("over 4 placements" in t for t in labels)
    plt.close("all")


def test_plot_order_is_public():
    import ipsac.letter.plotting as plotting
    import ipsac.plotting.sweep as sweep_plots

    assert plotting.PLOT_ORDER is sweep_plots.PLOT_ORDER and "low-complexity" in plotting.PLOT_ORDER


def test_mc_figure_is_drawn_on_the_1km_square(tmp_path):
    from ipsac.engine.run import SweepResult
    from ipsac.network.figures.make import MC_AREA

    paths = make_network_figures(
        tmp_path, only="mc", quick=True, schemes=["straight-flight"], workers=1, progress=False
    )
    names = {p.name for p in paths}
    assert {
        "mc_rate_vs_threshold.png",
        "mc_rate_vs_threshold.pdf",
        "mc_rate_vs_threshold.csv",
        "mc_rate_vs_threshold_summary.csv",
        "claims.md",
    } <= names
    assert MC_AREA == (0.0, 0.0, 1000.0, 1000.0)
    res = SweepResult.from_csv(tmp_path / "mc_rate_vs_threshold.csv")
    users = np.array([u for r in res.rows for u in r["users"]])
    assert users.min() >= 0.0 and users.max() <= 1000.0 and np.ptp(users) > 500.0
    # redrawn from its CSV alone: the same summary, the figure back
    from ipsac.network.figures.make import redraw_network_figures

    summary = (tmp_path / "mc_rate_vs_threshold_summary.csv").read_text()
    (tmp_path / "mc_rate_vs_threshold.png").unlink()
    (tmp_path / "mc_rate_vs_threshold_summary.csv").unlink()
    redraw_network_figures(tmp_path, only="mc", quick=True)
    assert (tmp_path / "mc_rate_vs_threshold_summary.csv").read_text() == summary
    assert (tmp_path / "mc_rate_vs_threshold.png").read_bytes()[:4] == b"\x89PNG"


def test_running_min_bound_only_over_provably_monotone_points():
    from ipsac.network.figures.make import running_min_bound

    def row(g, tl, ub, duration=40.0):
        return {
            "gain_threshold": g,
            "frame_length": tl,
            "duration": duration,
            "scheme": "optimal",
            "upper_bound": ub,
            "average_rate": 0.0,
            "valid": True,
            "seconds": 0.0,
            "status": "ok",
        }

    rows = [
        row(0.0, 20.0, 12.0),
        row(1e-5, 20.0, 12.5),
        row(2e-5, 20.0, 11.0),  # 0, 1, 2
        row(0.0, 5.0, 12.8),
        row(1e-5, 5.0, 12.9),  # 3, 4: 20 = 4 x 5
        row(1e-5, 15.0, 10.0),  # 5: 15 = 3 x 5, not of 20
        row(2e-5, 20.0, 9.0, duration=80.0),
    ]  # 6: another T: never used
    got = running_min_bound(rows)
    # by hand: each row's min over rows with the same T, Gamma' <= Gamma, T_L' a multiple of T_L
    # (row 3 takes row 0; row 4 takes row 5; rows 0 and 5 have no other multiple)
    want = [12.0, 12.0, 11.0, 12.0, 10.0, 10.0, 9.0]
    np.testing.assert_allclose(got, want)
    assert running_min_bound([rows[4], rows[5]]).tolist() == [10.0, 10.0]
    assert running_min_bound([rows[5], rows[1]]).tolist() == [10.0, 12.5]  # 20 is no multiple of 15


def test_rate_figures_say_their_bound_is_a_running_minimum(tmp_path, monkeypatch):
    import ipsac.network.figures.rates as rates
    from ipsac.engine.run import SweepResult
    from ipsac.network.figures.make import NETWORK_FIGURES

    drawn = {}
    monkeypatch.setattr(
        rates, "save_png_pdf", lambda fig, out, stem: drawn.setdefault(stem, fig) and []
    )
    figs = {f.key: f for f in NETWORK_FIGURES}

    def result(x, values):
        rows = [
            {
                "gain_threshold": 6e-5,
                "frame_length": 20.0,
                "duration": 40.0,
                "pathloss_exponent": 2.0,
                x: v,
                "scheme": "optimal",
                "average_rate": 10.0,
                "upper_bound": ub,
                "valid": True,
                "seconds": 0.0,
                "status": "ok",
            }
            for v, ub in values
        ]
        return SweepResult(rows=tuple(rows), columns=tuple(rows[0]), inputs={}, version="test")

    rates.draw_rate_figure(
        figs["9b"], result("gain_threshold", [(2e-9, 11.0), (4e-9, 11.2)]), tmp_path, False
    )
    rates.draw_rate_figure(
        figs["8b"], result("duration", [(40.0, 11.0), (80.0, 11.2)]), tmp_path, False
    )
    ax9, ax8 = (
        drawn["fig9b_rate_vs_threshold_pathloss4"].axes[0],
        drawn["fig8b_rate_vs_duration"].axes[0],
    )
    legend9 = " ".join(t.get_text() for t in ax9.get_legend().get_texts())
    assert "running min" in legend9 and "smaller" in legend9
    assert [11.0, 11.0] in [list(ln.get_ydata()) for ln in ax9.lines]  # 11.2 tightened to 11.0
    assert "running min" not in " ".join(t.get_text() for t in ax8.get_legend().get_texts())
    assert [11.0, 11.2] in [list(ln.get_ydata()) for ln in ax8.lines]  # T: each point's own bound
    assert "optimal" in figs["8b"].schemes


def test_quick_stamp_keeps_a_figure_title():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ipsac.letter.plotting import stamp
    from ipsac.network import solve
    from ipsac.network.figures.make import NETWORK_FIGURES
    from ipsac.network.figures.plots import plot_trajectory_schedule

    fig7 = {f.key: f for f in NETWORK_FIGURES}["7"]
    sol = solve(Scenario(duration=20.0, frame_length=20.0, slot=1.0), "straight-flight")
    figure = plot_trajectory_schedule(sol, title=fig7.title)
    stamp(figure, "quick run: 1 s slots")
    assert "1e-4" in figure._suptitle.get_text() and "printed 1e-3" in figure._suptitle.get_text()
    assert figure._supxlabel.get_text() == "quick run: 1 s slots"
    bare = plt.figure()
    stamp(bare, "quick")
    assert bare._suptitle.get_text() == "quick"
    plt.close("all")


def test_cli_network_sweep_plots_seed_means(tmp_path, capsys):
    png = tmp_path / "mc.png"
    argv = [
        "network",
        "sweep",
        "--seeds",
        "3",
        "--vary",
        "gain_threshold=2e-5,6e-5",
        "--scheme",
        "straight-flight",
        "--set",
        "duration=20",
        "--set",
        "frame_length=20",
        "--set",
        "slot=1",
        "--workers",
        "1",
        "--no-cache",
        "--quiet",
        "--out",
        str(tmp_path / "mc.csv"),
    ]
    assert main(argv + ["--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    for bad, msg in (
        (["--plot", str(tmp_path / "x.jpg")], "does not end in one of .png, .pdf, .svg"),
    ):
        assert main(argv + bad) == 2
        assert msg in capsys.readouterr().err
    assert main(argv[:4] + argv[6:] + ["--plot", str(png)]) == 2  # no axis besides seed
    assert "got 0 axes besides seed" in capsys.readouterr().err
