"""Shared fixtures for the ipsac test suite."""

from __future__ import annotations

import numpy as np
import pytest

import ipsac


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every test that draws random numbers is reproducible."""
    return np.random.default_rng(20220613)


@pytest.fixture
def default_params() -> ipsac.SystemParams:
    """The paper's Section IV scenario."""
    return ipsac.SystemParams()
