"""Claims of a paper checked on sweep results: the verdicts, the curves, the table.

Both models' figure modules build their claims from these pieces: :class:`Claim`
with a verdict in :data:`VERDICTS`, :func:`curve` and :func:`paired` to read rates
off a :class:`~ipsac.engine.result.SweepResult`, :func:`trend_claim` for "grows
along x" claims, and :func:`claims_markdown` for the table.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ipsac.core.errors import ParameterError

__all__ = [
    "VERDICTS",
    "FLAT",
    "Claim",
    "combine_verdicts",
    "short_number",
    "curve",
    "paired",
    "values",
    "trend_claim",
    "claims_markdown",
]


# ---------------------------------------------------------------------- claims
#: The verdicts of a claim: it holds at every point, at none, or at some.
VERDICTS = ("yes", "no", "mixed")


# Rate differences below this [bit/s/Hz] count as flat: they neither support nor
# contradict a trend (the solvers agree to far better than this).
FLAT = 1e-6


@dataclass(frozen=True)
class Claim:
    """One claim of the paper's Section IV checked on the regenerated numbers.

    Attributes
    ----------
    claim : str
        The claim, in the paper's words (shortened).
    figure : str
        The figure(s) whose numbers decide it (``"2a"``, or ``"2a, 2b, 2c, 3"``).
    verdict : {"yes", "no", "mixed"}
        ``"yes"``: the claim holds at every point (every step of every curve) it
        speaks about; ``"no"``: at none; ``"mixed"``: at some and not at others
        (for a trend: the curve is not monotone).
    evidence : str
        The numbers that decide it, including where a trend breaks.
    """

    claim: str
    figure: str
    verdict: str
    evidence: str

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ParameterError(
                f"verdict: got {self.verdict!r}; must be one of {', '.join(VERDICTS)}"
            )

    @property
    def holds(self) -> bool:
        """True when the verdict is ``"yes"``."""
        return self.verdict == "yes"


def curve(result: Any, scheme: str, x: str, **fixed: Any) -> tuple[np.ndarray, np.ndarray]:
    """A scheme's ``ok`` rows at the ``fixed`` column values, sorted by ``x``: the x
    values and the average rates, shapes (n,) and (n,)."""
    rows = [
        r
        for r in result.rows
        if r["scheme"] == scheme
        and r["status"] == "ok"
        and all(r[k] == v for k, v in fixed.items())
    ]
    rows.sort(key=lambda r: r[x])
    return (
        np.array([r[x] for r in rows], dtype=float),
        np.array([r["average_rate"] for r in rows], dtype=float),
    )


def paired(result: Any, a: str, b: str, x: str, **fixed: Any) -> tuple[np.ndarray, np.ndarray]:
    """``rate_a - rate_b`` at the values of ``x`` where both schemes have a rate."""
    xa, ra = curve(result, a, x, **fixed)
    xb, rb = curve(result, b, x, **fixed)
    common, ia, ib = np.intersect1d(xa, xb, return_indices=True)
    return common, ra[ia] - rb[ib]


def values(result: Any, name: str) -> list[Any]:
    """The distinct values of a column, sorted."""
    return sorted({r[name] for r in result.rows})


def combine_verdicts(verdicts: Sequence[str]) -> str:
    """One verdict from several: all the same, or mixed."""
    return verdicts[0] if len(set(verdicts)) == 1 else "mixed"


def _trend(y: np.ndarray) -> tuple[str, list[int]]:
    """Whether ``y`` increases along its points: verdict and the steps that go down.

    ``"yes"``: no step down (and some step up); ``"no"``: no step up; ``"mixed"``:
    steps both ways. Steps smaller than ``FLAT`` count as neither.
    """
    step = np.diff(np.asarray(y, dtype=float))
    up, down = step > FLAT, step < -FLAT
    verdict = "no" if not np.any(up) else ("yes" if not np.any(down) else "mixed")
    return verdict, [int(i) for i in np.nonzero(down)[0]]


def short_number(v: float) -> str:
    """A number in a claim's text, in its shortest form (``%g``)."""
    return f"{v:g}"


def trend_claim(
    claim: str,
    figure: str,
    curves: Sequence[tuple[str, np.ndarray, np.ndarray]],
    unit: str,
    what: str,
    increasing_x: bool,
) -> Claim | None:
    """A claim that ``what`` grows along ``x`` (or as ``x`` falls), on every curve.

    ``curves``: (label, x, y) with x ascending. Every step of every curve counts.
    """
    verdicts, parts = [], []
    for label, x, y in curves:
        if x.size < 2:
            continue
        xs, ys = (x, y) if increasing_x else (x[::-1], y[::-1])
        verdict, breaks = _trend(ys)
        verdicts.append(verdict)
        text = (
            f"{label}: {ys[0]:.3f} at {short_number(xs[0])} {unit} to {ys[-1]:.3f} at "
            f"{short_number(xs[-1])} {unit}"
        )
        if verdict == "mixed":
            top = int(np.argmax(ys))
            i = breaks[0]
            text += (
                f", but {len(breaks)} of {ys.size - 1} steps go the other way (first: "
                f"{ys[i]:.3f} at {short_number(xs[i])} to {ys[i + 1]:.3f} at {short_number(xs[i + 1])} {unit}); "
                f"largest {ys[top]:.3f} at {short_number(xs[top])} {unit}"
            )
        elif verdict == "no":
            text += ", never growing"
        parts.append(text)
    if not verdicts:
        return None
    steps = sum(c[1].size - 1 for c in curves if c[1].size >= 2)
    return Claim(
        claim,
        figure,
        combine_verdicts(verdicts),
        f"{what} [bit/s/Hz] over {steps} steps of {len(verdicts)} curve(s): " + "; ".join(parts),
    )


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The claims as a Markdown table (verdicts other than "yes" in bold)."""
    lines = ["| claim | figure | holds | evidence |", "|---|---|---|---|"]
    lines += [
        f"| {c.claim} | {c.figure} | {c.verdict if c.verdict == 'yes' else f'**{c.verdict}**'} "
        f"| {c.evidence} |"
        for c in claims
    ]
    return "\n".join(lines) + "\n"
