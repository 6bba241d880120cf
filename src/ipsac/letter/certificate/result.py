"""The certificate a solution carries: the bracket ``rate <= optimum <= upper_bound``.

A module of its own, below :mod:`ipsac.letter.solution` (which stores it) and
:mod:`ipsac.letter.certificate.certify` (which computes it), so that neither imports the other's
importers. :mod:`ipsac.letter.certificate.certify` re-exports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["Certificate"]


@dataclass(frozen=True)
class Certificate:
    """Bracket of the optimum of (P3): ``rate <= optimum <= upper_bound``.

    Attributes
    ----------
    upper_bound : float
        Rigorous upper bound on the average rate of (P3) [bit/s/Hz].
    rate : float
        Average rate of the reported (feasible) solution [bit/s/Hz].
    gap : float
        ``(upper_bound - rate) / rate``, relative.
    tol : float
        The gap that was asked for.
    converged : bool
        ``gap <= tol``.
    seconds : float
        Wall time spent on the bound.
    method : str
        How the bound was obtained (``"boundary"``, ``"chain"``,
        ``"head<k>+middle+tail<k>"``, ``"frame"``).
    """

    upper_bound: float
    rate: float
    gap: float
    tol: float
    converged: bool
    seconds: float
    method: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "upper_bound": self.upper_bound,
            "rate": self.rate,
            "gap": self.gap,
            "tol": self.tol,
            "converged": self.converged,
            "seconds": self.seconds,
            "method": self.method,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Certificate:
        return cls(
            upper_bound=float(d["upper_bound"]),
            rate=float(d["rate"]),
            gap=float(d["gap"]),
            tol=float(d.get("tol", math.nan)),
            converged=bool(d.get("converged", False)),
            seconds=float(d.get("seconds", math.nan)),
            method=str(d.get("method", "")),
        )
