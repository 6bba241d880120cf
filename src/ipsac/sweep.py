"""``ipsac.sweep``: the public sweep over either model (see :mod:`ipsac.engine`)."""

from ipsac.engine.run import (
    NETWORK_RESULT_COLUMNS,
    RESULT_COLUMNS,
    ConfidenceInterval,
    SweepResult,
    confidence_interval,
    max_workers,
    seed_summary,
    sweep,
    worker_pool,
)

__all__ = [
    "sweep",
    "SweepResult",
    "RESULT_COLUMNS",
    "NETWORK_RESULT_COLUMNS",
    "ConfidenceInterval",
    "confidence_interval",
    "seed_summary",
    "max_workers",
    "worker_pool",
]
