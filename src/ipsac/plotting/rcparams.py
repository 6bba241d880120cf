"""The rcParams of ipsac's IEEE-column figures, as plain data (no matplotlib import).

:func:`ipsac.plotting.style.style` applies them while drawing; modules that only
save figures (:mod:`ipsac.plotting.output`) use them without importing the styles.
"""

from __future__ import annotations

from typing import Any

__all__ = ["RC_PARAMS"]

#: rcParams for IEEE-column figures: 8 pt text, thin lines, small markers.
RC_PARAMS: dict[str, Any] = {
    "font.size": 8,
    "axes.labelsize": 8,
    "axes.titlesize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "lines.linewidth": 1.1,
    "lines.markersize": 3.5,
    "axes.linewidth": 0.6,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
    "legend.frameon": True,
    "legend.framealpha": 0.85,
    "legend.handlelength": 2.6,
    "legend.borderpad": 0.3,
    "legend.labelspacing": 0.25,
    "savefig.dpi": 300,
    "savefig.bbox": "standard",
    "pdf.fonttype": 42,
    "mathtext.fontset": "dejavusans",
}
