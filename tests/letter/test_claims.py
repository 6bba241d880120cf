"""check_claims decides each of the paper's claims from every point of its curves.

Reference verdicts come from the synthetic numbers built here: a trend that holds at
every step is "yes", one that never holds "no", one that holds at the ends but not
in between "mixed".
"""

from types import SimpleNamespace

import pytest

import ipsac
from ipsac.letter.figures.make import Claim, check_claims, claims_markdown

BASE = ipsac.SystemParams().to_dict() | {"start": 400.0, "end": 400.0}

GAIN_2A = 'Gain over "Optimal precoder only" grows as the sensing frequency falls'
BEATS_TD = 'Proposed beats "Time division" at high sensing frequency'
HURTS = "Higher Γ̃ hurts more at high sensing frequency"
CLOSE = "Proposed is close to the upper bound (within 5%)"
DEGRADES = "As Γ̃ grows, the rate at higher sensing frequency degrades faster"
GAIN_3 = 'Gain over "Optimal precoder only" grows with V_max'


def _rows(points):
    """points: iterable of (changes, {scheme: rate})."""
    rows = []
    for changes, rates in points:
        for scheme, rate in rates.items():
            rows.append(
                BASE
                | changes
                | {
                    "scheme": scheme,
                    "average_rate": rate,
                    "status": "ok",
                    "valid": True,
                    "seconds": 0.0,
                }
            )
    return SimpleNamespace(rows=rows)


TF = (0.5, 1.0, 5.0, 20.0)  # sensing frequencies 2, 1, 0.2, 0.05 Hz


def _fig2a(gain, loss):
    """gain[tf]: Proposed - precoder-only; loss[tf]: Proposed's loss from Γ̃ 4e-5 to 1e-4."""
    pts = []
    for tf, base in zip(TF, (6.0, 6.5, 7.0, 9.0)):
        for g in (4e-5, 1e-4):
            p = base - (loss[tf] if g == 1e-4 else 0.0)
            pts.append(
                (
                    {"frame_length": tf, "gain_threshold": g},
                    {
                        "upper-bound": p + 0.05,
                        "proposed": p,
                        "optimal": p + 0.01,
                        "precoder-only": p - gain[tf],
                        "time-division": p - gain[tf] - 0.5,
                    },
                )
            )
    return _rows(pts)


GROWING = {0.5: 1.0, 1.0: 1.5, 5.0: 2.0, 20.0: 3.0}  # grows as the frequency falls
SHRINKING = {0.5: 3.0, 1.0: 2.5, 5.0: 2.0, 20.0: 1.0}
HIGH_HURTS = {0.5: 0.6, 1.0: 0.5, 5.0: 0.3, 20.0: 0.3}
# Agrees at the two ends (0.6 at 2 Hz > 0.3 at 0.05 Hz) but not in between.
ENDS_ONLY = {0.5: 0.6, 1.0: 0.8, 5.0: 0.2, 20.0: 0.3}


def _claims(results):
    return {c.claim: c for c in check_claims(results)}


def test_claims_hold_on_numbers_that_bear_them_out():
    claims = _claims({"2a": _fig2a(GROWING, HIGH_HURTS)})
    for name in (CLOSE, GAIN_2A, BEATS_TD, HURTS):
        assert claims[name].verdict == "yes", claims[name]
        assert claims[name].holds
    assert "| yes |" in claims_markdown(list(claims.values()))


def test_claims_fail_on_numbers_that_contradict_them():
    claims = _claims({"2a": _fig2a(SHRINKING, {tf: 0.9 - v for tf, v in HIGH_HURTS.items()})})
    assert claims[GAIN_2A].verdict == "no"
    assert claims[HURTS].verdict == "no"
    far = _rows(
        [
            ({"target_distance": d, "gain_threshold": g}, {"proposed": r})
            for d, rates in ((50.0, (12.0, 11.0)), (400.0, (8.0, 7.0)))
            for g, r in zip((4e-5, 1e-4), rates)
        ]
    )
    (claim,) = check_claims({"2c": far})
    assert claim.verdict == "no"  # an 8% spread at D = 50 m is no coincidence


def test_a_trend_that_holds_only_at_the_ends_is_mixed():
    """The issue's case: the two ends agree with the claim, the middle does not."""
    claims = _claims({"2a": _fig2a(GROWING, ENDS_ONLY)})
    hurts = claims[HURTS]
    assert hurts.verdict == "mixed" and not hurts.holds
    assert "2 of 3 steps go the other way" in hurts.evidence
    assert "| **mixed** |" in claims_markdown([hurts])
    # One non-monotone step in the gain curve is enough, too.
    bumpy = GROWING | {1.0: 0.5}
    assert _claims({"2a": _fig2a(bumpy, HIGH_HURTS)})[GAIN_2A].verdict == "mixed"


def test_time_division_must_be_behind_at_every_point():
    fig = _fig2a(GROWING, HIGH_HURTS)
    for r in fig.rows:
        if r["scheme"] == "time-division" and r["frame_length"] == 5.0:
            r["average_rate"] += 10.0
    assert _claims({"2a": fig})[BEATS_TD].verdict == "mixed"


def _fig2b(losses):
    """losses[tf]: Proposed's loss at each Γ̃ of the axis since the first."""
    gammas = (1e-5, 1e-4, 2e-4, 4e-4)
    pts = []
    for tf, loss in losses.items():
        for g, lo in zip(gammas, (0.0, *loss)):
            pts.append(({"frame_length": tf, "gain_threshold": g}, {"proposed": 8.0 - lo}))
    return _rows(pts)


@pytest.mark.parametrize(
    ("losses", "verdict"),
    [
        ({1.0: (1, 2, 4), 5.0: (0.5, 1.5, 3), 20.0: (0.2, 1, 2)}, "yes"),
        ({1.0: (0.2, 1, 2), 5.0: (0.5, 1.5, 3), 20.0: (1, 2, 4)}, "no"),
        # 1 Hz loses less than 0.2 Hz, 0.2 Hz more than 0.05 Hz: the regenerated figure's pattern
        ({1.0: (0.5, 1.4, 2.9), 5.0: (0.6, 1.5, 3), 20.0: (0.2, 1, 2)}, "mixed"),
        # ordered at the last Γ̃ only
        ({1.0: (0.1, 1, 4), 5.0: (0.5, 1.5, 3), 20.0: (0.2, 1, 2)}, "mixed"),
    ],
)
def test_degrades_faster_uses_every_threshold_and_frequency(losses, verdict):
    (claim,) = [c for c in check_claims({"2b": _fig2b(losses)}) if c.claim == DEGRADES]
    assert claim.verdict == verdict, claim.evidence


def test_speed_gain_trend_and_verdict_validation():
    pts = [
        ({"max_speed": v, "gain_threshold": 6e-5}, {"proposed": 7.0 + gain, "precoder-only": 7.0})
        for v, gain in ((5.0, 1.0), (30.0, 2.0), (60.0, 1.5))
    ]
    assert _claims({"3": _rows(pts)})[GAIN_3].verdict == "mixed"
    with pytest.raises(ipsac.ParameterError, match="verdict"):
        Claim("c", "2a", "partly", "")


def test_figures_only_merges_the_claims_of_figures_not_rerun(tmp_path):
    from ipsac.letter.figures.make import make_figures, read_results

    make_figures(
        tmp_path,
        only="3",
        quick=True,
        workers=1,
        progress=False,
        cache_dir=None,
        schemes=["upper-bound", "proposed", "precoder-only"],
    )
    first = (tmp_path / "claims.md").read_text(encoding="utf-8")
    assert GAIN_3 in first
    make_figures(
        tmp_path,
        only="2c",
        quick=True,
        workers=1,
        progress=False,
        schemes=["upper-bound", "proposed", "precoder-only"],
    )
    merged = (tmp_path / "claims.md").read_text(encoding="utf-8")
    assert GAIN_3 in merged  # Fig. 3's claim survives a run of Fig. 2(c) alone
    assert "| 2c, 3 |" in merged  # and the closeness claim counts both figures' points
    assert sorted(read_results(tmp_path, quick=True)) == ["2c", "3"]
    assert read_results(tmp_path) == {}  # quick CSVs are not the full figures'
