"""The journal's figures: claims on synthetic curves (yes / no / mixed), a quick figure
through the CLI, a missing scheme as a clear error."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ipsac import ParameterError
from ipsac.cli import main
from ipsac.network import Scenario
from ipsac.network.figures import (NETWORK_FIGURE_KEYS, bound_gap, check_network_claims,
                                   make_network_figures, read_slots)


def _result(rows):
    return SimpleNamespace(rows=[{"status": "ok", **r} for r in rows])


def _fig4(rates_by_scheme, gammas=(0.0, 2e-5, 6e-5)):
    return _result([{"scheme": s, "gain_threshold": g, "frame_length": 20.0, "average_rate": r}
                    for s, rates in rates_by_scheme.items() for g, r in zip(gammas, rates)])


def _verdict(claims, start):
    (c,) = [c for c in claims if c.claim.startswith(start)]
    return c.verdict


@pytest.mark.parametrize("rates, verdict", [
    ([10.0, 9.0, 8.0], "yes"),     # monotone: falls as Gamma grows at every step
    ([8.0, 9.0, 10.0], "no"),      # reversed
    ([10.0, 8.0, 9.0], "mixed"),   # not monotone
])
def test_rate_falls_with_gamma(rates, verdict):
    claims = check_network_claims({"4": _fig4({"penalty-sca": rates})})
    assert _verdict(claims, "Rate falls as Γ grows") == verdict


@pytest.mark.parametrize("sf, verdict", [
    ([7.0, 7.0, 7.0], "yes"),       # gain 3, 2, 1: grows as Gamma falls
    ([9.0, 7.0, 5.0], "no"),        # gain 1, 2, 3
    ([7.0, 7.5, 6.0], "mixed"),     # gain 3, 1.5, 2
])
def test_gain_over_sf_grows_as_sensing_loosens(sf, verdict):
    res = _fig4({"penalty-sca": [10.0, 9.0, 8.0], "straight-flight": sf})
    claims = check_network_claims({"4": res})
    assert _verdict(claims, "Gain over SF grows as sensing gets looser (Γ") == verdict


def _fig6(prim, fhf, periods=(40.0, 20.0, 10.0)):
    rows = []
    for s, rates in (("penalty-sca", prim), ("fly-hover-fly", fhf)):
        rows += [{"scheme": s, "gain_threshold": 6e-5, "frame_length": t, "average_rate": r}
                 for t, r in zip(periods, rates)]
    return _result(rows)


@pytest.mark.parametrize("prim, verdict", [
    ([12.0, 11.0, 10.0], "yes"),    # gain 4, 3, 2: largest at the lowest frequency (T_L = 40 s)
    ([9.0, 11.0, 12.0], "no"),      # gain 1, 3, 4
    ([11.0, 12.0, 9.5], "mixed"),   # gain 3, 4, 1.5
])
def test_gain_over_fhf_largest_at_low_frequency(prim, verdict):
    claims = check_network_claims({"6": _fig6(prim, [8.0, 8.0, 8.0])})
    assert _verdict(claims, "Gain over FHF is largest") == verdict


def test_nearest_user_claim_counts_every_isac_slot():
    sc = Scenario()
    near = [int(np.argmin(np.hypot(*(sc.user_xy - v).T))) for v in sc.target_xy]
    far = [(k + 2) % sc.num_users for k in near]
    rows = lambda users: [{"scheme": "penalty-sca", "user": k, "target": j, "panel": {}}  # noqa: E731
                          for j, k in enumerate(users)] + [{"scheme": "penalty-sca", "user": 0,
                                                            "target": -1, "panel": {}}]
    for users, verdict in ((near, "yes"), (far, "no"), (near[:2] + far[2:], "mixed")):
        claims = check_network_claims({"3": {"scenario": sc, "rows": rows(users)}})
        assert _verdict(claims, "The UAV serves the user nearest") == verdict


def test_missing_scheme_is_a_clear_error(monkeypatch, tmp_path):
    import ipsac.network.dispatch as dispatch

    monkeypatch.setattr(dispatch, "SCHEMES", {k: v for k, v in dispatch.SCHEMES.items()
                                              if k != "penalty-sca"})
    with pytest.raises(ParameterError, match="needs scheme.*penalty-sca.*not registered"):
        make_network_figures(tmp_path, only="4", quick=True)
    with pytest.raises(ParameterError, match="unknown figure"):
        make_network_figures(tmp_path, only="2a")


def test_cli_quick_figure_writes_png_pdf_csv(tmp_path, capsys):
    out = tmp_path / "fig"
    code = main(["network", "figures", "--out", str(out), "--quick", "--only", "4",
                 "--scheme", "straight-flight,fly-hover-fly", "--workers", "1", "--quiet"])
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
    make_network_figures(tmp_path, only="9a", quick=True, schemes=["straight-flight"], progress=False)
    got = read_slots(tmp_path / "fig9a_trajectories_pathloss4.csv")
    assert got["scenario"].pathloss_exponent == 4.0
    assert len(got["rows"]) == got["scenario"].num_slots
    # Lemma 2's bound in the ISAC slots never exceeds the true rate (J-21)
    from ipsac.network import solve

    sol = solve(Scenario(duration=20.0, frame_length=20.0, slot=1.0), "straight-flight")
    true, lower = bound_gap(sol)
    assert true == sol.average_rate and lower <= true + 1e-12
    assert set(NETWORK_FIGURE_KEYS) >= {"3", "4", "5", "6", "7", "8a", "8b", "9a", "9b", "mc"}
