"""Validation reports shared by both models' independent validators.

A :class:`ValidationReport` holds one :class:`Check` per constraint of the problem
and the rate recomputed from the signal model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["RTOL", "Check", "ValidationReport"]

#: Relative tolerance of the constraint checks and of the rate comparison.
RTOL = 1e-9


@dataclass(frozen=True)
class Check:
    """Outcome of one check: ``name``, ``ok``, a human ``detail`` and the ``worst`` margin."""

    name: str
    ok: bool
    detail: str
    worst: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The check as a JSON-ready dict."""
        return {"name": self.name, "ok": self.ok, "detail": self.detail, "worst": self.worst}


@dataclass(frozen=True)
class ValidationReport:
    """Result of :func:`validate`.

    Attributes
    ----------
    ok : bool
        True iff every check passed.
    checks : tuple of Check
    reported_rate, recomputed_rate : float
        The solution's ``average_rate`` and the one recomputed here [bit/s/Hz].
    """

    ok: bool
    checks: tuple[Check, ...]
    reported_rate: float
    recomputed_rate: float
    rtol: float = RTOL
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.ok)

    def to_dict(self) -> dict[str, Any]:
        """The report as a JSON-ready dict, its checks included."""
        return {
            "ok": self.ok,
            "reported_rate": self.reported_rate,
            "recomputed_rate": self.recomputed_rate,
            "rtol": self.rtol,
            "checks": [c.to_dict() for c in self.checks],
        }

    def __str__(self) -> str:
        head = "valid" if self.ok else f"INVALID ({len(self.failed)} check(s) failed)"
        lines = [
            f"{head}: recomputed rate {self.recomputed_rate:.10g} vs reported "
            f"{self.reported_rate:.10g} bit/s/Hz"
        ]
        lines += [f"  [{'ok' if c.ok else 'FAIL'}] {c.name}: {c.detail}" for c in self.checks]
        return "\n".join(lines)
