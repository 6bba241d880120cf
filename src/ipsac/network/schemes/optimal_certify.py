"""Step 4 of the scheme ``optimal`` within its budgets: which bound to run, and why it may be loose.

:func:`plan_certificate` picks, before anything is allocated
(:mod:`ipsac.network.schemes.optimal_budget`), the line spacing and the box of the
bound: the reachable region when it fits (no trajectory leaves it, so there is no
exterior state: :func:`ipsac.network.certificate.cells.reachable_box`), else the scene's
box plus the margin, else coarser faces; on small scenarios finer faces
(:data:`FINER`). :func:`certify_plan` runs
:func:`ipsac.network.certificate.certify.certify` on that plan and, if the maximizing relaxed
paths used the merged exterior (a path may leave the box and come back anywhere on
its border), once more on the widest box that fits; the certificate is the smaller
(each is a bound). What the budget made looser is returned as notes, which
``optimal`` reports as the certificate's ``loose_because``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ipsac.network.certificate.certify import NetworkCertificate, certify
from ipsac.network.scenario import Scenario
from ipsac.network.schemes.optimal_budget import default_margin, fit_bound, widest_margin

__all__ = ["CertificatePlan", "plan_certificate", "certify_plan"]


@dataclass
class CertificatePlan:
    """Spacing [m] and margin [m] (inf: the reachable region) of the bound, the budgets it had, and notes."""

    spacing: float
    margin: float
    memory: float
    work: float
    notes: list[str] = field(default_factory=list)


#: Without a ``bound_spacing``, finer lines (``V_max dt / k``, ``k`` in :data:`FINER`) are used
#: while their estimated work stays below :data:`FINE_WORK` (small scenarios, where the
#: faces' reward slack dominates the gap; the defaults keep ``V_max dt``).
FINER, FINE_WORK = (4, 3, 2), 1e10


def plan_certificate(
    sc: Scenario, spacing: float | None, memory: float, work: float, refine: int = 1
) -> CertificatePlan | None:
    """The bound's plan within ``memory`` bytes and ``work`` (None: not even the coarsest faces fit)."""
    c = sc.step if spacing is None else float(spacing)
    got = fit_bound(sc, c, default_margin(sc), memory, work, refine=refine)
    if got is None:
        return None
    if spacing is None and refine == 1:  # finer faces, but never on a smaller box
        for k in FINER:
            fine = fit_bound(sc, sc.step / k, default_margin(sc), memory, min(work, FINE_WORK))
            if fine is not None and not fine[2] and fine[1] >= got[1]:
                return CertificatePlan(spacing=fine[0], margin=fine[1], memory=memory, work=work)
    c2, margin, notes = got
    return CertificatePlan(spacing=c2, margin=margin, memory=memory, work=work, notes=list(notes))


def certify_plan(
    sc: Scenario, plan: CertificatePlan, **options
) -> tuple[NetworkCertificate | None, list[str]]:
    """:func:`~ipsac.network.certificate.certify.certify` on ``plan``, widened once if its relaxed paths used the exterior.

    Returns the smaller bound and the notes of what kept it loose; ``(None, notes)``
    if an allocation failed all the same (a safety net: the plan's estimate fits).
    """
    try:
        return _certify(sc, plan, **options)
    except MemoryError:
        return None, plan.notes + [
            "the bound ran out of memory beyond its estimate; lower memory_budget"
        ]


def _certify(
    sc: Scenario, plan: CertificatePlan, **options
) -> tuple[NetworkCertificate, list[str]]:
    if plan.spacing > sc.step:  # coarsened faces: the dual's cells too (its backtrack is per slot)
        options = dict(options, dual_spacing=plan.spacing)
    nb = certify(sc, spacing=plan.spacing, margin=plan.margin, **options)
    notes = list(plan.notes)
    if nb.uses_outside and math.isfinite(plan.margin):
        wide = widest_margin(sc, plan.spacing, plan.margin, plan.memory, plan.work)
        if wide > 1.5 * plan.margin:
            nb2 = certify(sc, spacing=plan.spacing, margin=wide, **options)
            if nb2.value < nb.value:
                nb = nb2
    if nb.uses_outside:
        notes.append(
            "exterior used: the box is smaller than the reachable region (memory or work budget)"
        )
    return nb, notes
