"""check_claims decides each of the paper's claims from the numbers, both ways."""

from types import SimpleNamespace

import ipsac
from ipsac.figures import check_claims, claims_markdown

BASE = ipsac.SystemParams().to_dict() | {"start": 400.0, "end": 400.0}


def _rows(points):
    """points: iterable of (changes, {scheme: rate})."""
    rows = []
    for changes, rates in points:
        for scheme, rate in rates.items():
            rows.append(BASE | changes | {"scheme": scheme, "average_rate": rate, "status": "ok",
                                          "valid": True, "seconds": 0.0})
    return SimpleNamespace(rows=rows)


def _fig2a(gain_grows):
    pts = []
    for tf, base in ((0.5, 6.0), (5.0, 7.0), (20.0, 9.0)):
        for g, loss in ((4e-5, 0.0), (1e-4, 0.6 if tf == 0.5 else 0.3)):
            gain = {0.5: 1.0, 5.0: 2.0, 20.0: 3.0}[tf] if gain_grows else {0.5: 3.0, 5.0: 2.0, 20.0: 1.0}[tf]
            p = base - loss
            pts.append(({"frame_length": tf, "gain_threshold": g},
                        {"upper-bound": p + 0.05, "proposed": p, "optimal": p + 0.01,
                         "precoder-only": p - gain, "time-division": p - gain - 0.5}))
    return _rows(pts)


def test_claims_hold_on_numbers_that_bear_them_out():
    claims = {c.claim: c for c in check_claims({"2a": _fig2a(True)})}
    assert claims["Proposed is close to the upper bound"].holds
    assert claims["Gain of Proposed over Optimal precoder only grows as the sensing frequency falls"].holds
    assert claims["Proposed beats Time division at high sensing frequency"].holds
    assert claims["Higher Γ̃ hurts more at high sensing frequency"].holds
    assert "| yes |" in claims_markdown(list(claims.values()))


def test_claims_fail_on_numbers_that_contradict_them():
    claims = {c.claim: c for c in check_claims({"2a": _fig2a(False)})}
    assert not claims["Gain of Proposed over Optimal precoder only grows as the sensing frequency falls"].holds
    far = _rows([({"target_distance": d, "gain_threshold": g}, {"proposed": r})
                 for d, rates in ((50.0, (12.0, 11.0)), (400.0, (8.0, 7.0)))
                 for g, r in zip((4e-5, 1e-4), rates)])
    (claim,) = check_claims({"2c": far})
    assert not claim.holds  # an 8% spread at D = 50 m is no coincidence
