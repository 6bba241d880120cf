"""The result of scoring a user's trajectory: solution, validation, violations, gap.

Shared by :func:`ipsac.evaluate` (the letter) and :func:`ipsac.network.evaluate`
(the network model): a :class:`Violation` names one broken constraint, where it is
broken (frames, slots, users and targets counted from 1, as the validators' messages
count them) and by how much; an :class:`Evaluation` gathers them with the solution,
its :class:`~ipsac.core.checks.ValidationReport` and, on request, the gap to the
scenario's certified upper bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ipsac.core.checks import ValidationReport

__all__ = ["Violation", "Evaluation"]


@dataclass(frozen=True)
class Violation:
    """One constraint a trajectory breaks.

    Attributes
    ----------
    constraint : str
        The constraint: ``"speed"``, ``"start"``, ``"end"``, ``"area"``, ``"QoS"``,
        ``"sensing gain"``, ``"sensing window"``, ``"hover"``, ``"schedule"``, or the
        name of a failed validation check.
    where : str
        Its location, 1-based: ``"slots 3-4"``, ``"frame 2, user 1"``,
        ``"segment 5 (t = 10..12 s)"``, ...
    amount : float
        By how much it is broken, in the unit ``detail`` names (m, m/s, s, bit/s/Hz,
        or the gain's unit); NaN where no single number says it.
    detail : str
        One human sentence with the numbers.
    """

    constraint: str
    where: str
    amount: float
    detail: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (a NaN amount becomes None)."""
        amount = float(self.amount)
        return {
            "constraint": self.constraint,
            "where": self.where,
            "amount": amount if math.isfinite(amount) else None,
            "detail": self.detail,
        }

    def __str__(self) -> str:
        return f"{self.constraint} at {self.where}: {self.detail}"


@dataclass(frozen=True)
class Evaluation:
    """A trajectory scored on a scenario.

    Attributes
    ----------
    solution : Solution, NetworkSolution or None
        The solution built from the trajectory (scheme ``"user"``); None when the
        trajectory admits none (a network trajectory that cannot be scheduled).
    report : ValidationReport or None
        The independent validation of ``solution`` (None without a solution).
    violations : tuple of Violation
        Every broken constraint found; empty for a valid trajectory.
    upper_bound : float or None
        With ``certify=True``: the scenario's certified upper bound [bit/s/Hz].
    """

    solution: Any
    report: ValidationReport | None
    violations: tuple[Violation, ...]
    upper_bound: float | None = None

    @property
    def ok(self) -> bool:
        """True iff a solution exists, it validates and no constraint is broken."""
        return (
            self.solution is not None
            and bool(self.report and self.report.ok)
            and not self.violations
        )

    @property
    def rate(self) -> float:
        """The solution's average rate [bit/s/Hz]; NaN without a solution."""
        return math.nan if self.solution is None else float(self.solution.average_rate)

    @property
    def gap(self) -> float | None:
        """``(upper_bound - rate) / rate`` of a valid trajectory; None without a bound,
        NaN for an invalid trajectory (its rate is not that of a feasible solution)."""
        if self.upper_bound is None:
            return None
        if not self.ok:
            return math.nan
        rate = self.rate
        return (self.upper_bound - rate) / rate if rate > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``ok``, ``rate``, ``upper_bound``, ``gap``, ``violations``,
        ``validation`` and ``solution`` (its ``to_dict``), None where absent."""

        def number(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "ok": self.ok,
            "rate": number(self.rate),
            "upper_bound": number(self.upper_bound),
            "gap": number(self.gap),
            "violations": [v.to_dict() for v in self.violations],
            "validation": None if self.report is None else self.report.to_dict(),
            "solution": None if self.solution is None else self.solution.to_dict(),
        }

    def __str__(self) -> str:
        head = "valid" if self.ok else f"INVALID ({len(self.violations)} violation(s))"
        lines = [f"{head}: rate {self.rate:.10g} bit/s/Hz"]
        if self.upper_bound is not None:
            lines.append(f"  certified upper bound {self.upper_bound:.10g}, gap {self.gap:.3g}")
        lines += [f"  {v}" for v in self.violations]
        return "\n".join(lines)
