"""The link budget both models share: their dB fields as linear quantities.

:class:`ipsac.SystemParams` (the letter) and :class:`ipsac.network.Scenario` (the
network model) both carry ``beta0_db`` (reference channel power gain at 1 m) and
``noise_db`` (noise power); this mixin converts them once, at the edge.
"""

from __future__ import annotations

__all__ = ["LinkBudget"]


class LinkBudget:
    """Mixin for a frozen parameter dataclass with fields ``beta0_db`` and ``noise_db`` [dB]."""

    __slots__ = ()
    beta0_db: float
    noise_db: float

    @property
    def beta0(self) -> float:
        """Reference channel power gain ``beta0`` (linear)."""
        return 10.0 ** (self.beta0_db / 10.0)

    @property
    def noise_power(self) -> float:
        """Noise power ``sigma^2`` (linear) [W]."""
        return 10.0 ** (self.noise_db / 10.0)

    @property
    def gamma0(self) -> float:
        """Reference SNR ``gamma0 = beta0 / sigma^2`` (linear)."""
        return 10.0 ** ((self.beta0_db - self.noise_db) / 10.0)
