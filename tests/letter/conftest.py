"""Fixtures shared by the letter's tests."""

from __future__ import annotations

import pytest

import ipsac


@pytest.fixture
def default_params() -> ipsac.SystemParams:
    """The paper's Section IV scenario."""
    return ipsac.SystemParams()
