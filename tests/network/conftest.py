"""Fixtures shared by the network model's tests."""

from __future__ import annotations

import pytest

from ipsac.network import Scenario


@pytest.fixture(scope="module")
def small() -> Scenario:
    """T = 20 s, dt = 0.5 s, two frames, K = J = 2 (the default geometry's first two)."""
    base = Scenario()
    return base.replace(
        users=base.users[:2],
        targets=base.targets[:2],
        duration=20.0,
        frame_length=10.0,
        slot=0.5,
        end=(400.0, 200.0),
    )


@pytest.fixture(scope="module")
def tl40() -> Scenario:
    """T = T_L = 40 s (the journal's Figs. 5 and 7), 1 s slots, K = J = 2: one frame of 40 slots."""
    base = Scenario()
    return base.replace(
        users=base.users[:2], targets=base.targets[:2], duration=40.0, frame_length=40.0, slot=1.0
    )
