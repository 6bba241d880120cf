"""``ipsac.sweep``: the public sweep over either model, on the engine of :mod:`ipsac.engine`.

This module registers the package's models with the engine (the letter's
:data:`ipsac.letter.sweep.ADAPTER`, the default, and the network's
:data:`ipsac.network.sweep.ADAPTER`) and re-exports the result types. Any process
that imports ``ipsac`` imports this module, so worker processes (spawn, forkserver
or fork) and Dask workers know both models.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from os import PathLike
from typing import Any

from ipsac.engine import run as engine
from ipsac.engine.adapter import register_model
from ipsac.engine.result import ConfidenceInterval, SweepResult, confidence_interval, seed_summary
from ipsac.engine.run import VaryKey, max_workers, worker_pool
from ipsac.letter import sweep as letter_sweep
from ipsac.letter.sweep import RESULT_COLUMNS
from ipsac.network import sweep as network_sweep
from ipsac.network.sweep import NETWORK_RESULT_COLUMNS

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

register_model(letter_sweep.ADAPTER, default=True)
register_model(network_sweep.ADAPTER)


def sweep(
    params: Any = None,
    vary: Mapping[VaryKey, Any] | None = None,
    schemes: str | Sequence[str] | None = None,
    *,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    workers: int | None = None,
    dask: Any = None,
    cache_dir: str | PathLike[str] | None = None,
    progress: bool | None = None,
    model: str | None = None,
    placement: Mapping[str, Any] | None = None,
) -> SweepResult:
    """Solve every point of a parameter grid with every scheme.

    Parameters
    ----------
    params : SystemParams, ipsac.network.Scenario, mapping or None, optional
        Base scenario; its type chooses the model (a mapping goes through
        ``from_dict`` of the model's class; ``None`` is the defaults of ``model``).
    vary : mapping, optional
        ``FIELD -> sequence of values``; the grid is the Cartesian product over the
        keys (the first key varies slowest). A tuple key zips fields together:
        ``{("target_distance", "start", "end"): [(50, 50, 50), (100, 100, 100)]}``
        gives two points. ``None`` or ``{}`` is the single point ``params``. The
        letter's ``start`` and ``end`` default to ``None``, which follows
        ``target_distance``. Network fields take points and lists of points
        (``{"start": [(270, 200), (300, 200)]}``) and the axis ``"seed"``
        (integers >= 0): each seed replaces ``users`` and ``targets`` by a random
        placement (see ``placement``), kept in the ``seed``, ``users`` and
        ``targets`` columns.
    schemes : str or sequence of str, optional
        Names from :data:`ipsac.SCHEMES` (network: :data:`ipsac.network.SCHEMES`);
        default ``("proposed",)`` (network: ``("fly-hover-fly",)``).
    options : mapping, optional
        Per-scheme solver options, ``{scheme: {option: value}}`` (JSON-like values).
    workers : int or None, optional
        Local processes: ``1`` runs serially here; ``None`` (default) uses every
        available CPU. Give either ``workers`` or ``dask``.
    dask : str or distributed.Client, optional
        A scheduler address (``"tcp://host:8786"``; opened and closed here) or a
        connected client (left open); needs ``pip install "ipsac[dask]"``.
    cache_dir : str or path-like, optional
        One checksummed JSON file per finished task; a rerun computes only the
        missing tasks, so an interrupted sweep resumes. ``None``: no cache.
    progress : bool or None, optional
        Progress bar on stderr: always, never, or (``None``) if stderr is a terminal.
    model : {"letter", "network"} or None, optional
        The model swept; ``None`` follows the type of ``params`` (the letter for a
        mapping or ``None``).
    placement : mapping, optional
        With a ``seed`` axis: ``area`` ``(x_min, y_min, x_max, y_max)`` [m] (default
        ``(0, 0, 1000, 1000)``) and ``radius`` [m] (default 0.9 x the smallest
        sensing radius over the sweep), the rule of
        :func:`ipsac.network.sweep.random_placement`; recorded in ``inputs``.

    Returns
    -------
    SweepResult
        One row per (point, scheme), in grid order, schemes in the order given.

    Raises
    ------
    ParameterError
        For a bad specification, before anything runs (every invalid point in one
        message, numbered from 1), or if a scheme rejects its options.
    IpsacError
        If the Dask scheduler cannot be reached.
    ClusterError
        On Dask, if the scheduler is lost, no worker is connected for
        ``IPSAC_DASK_WORKER_TIMEOUT`` seconds, or the workers of a task keep dying.

    Notes
    -----
    Infeasible points do not stop the sweep (``status`` ``"infeasible: ..."``,
    ``average_rate`` NaN); a :class:`~ipsac.SolverError` gives ``"failed: ..."`` and
    is not cached. Results do not depend on how the sweep runs; only ``seconds``
    differs. Local processes use ``"spawn"`` (a script needs the
    ``if __name__ == "__main__":`` guard) and exit when the parent dies; Ctrl-C
    cancels the rest and keeps the finished tasks. Details: ``docs/engine.md``.

    Examples
    --------
    >>> import numpy as np
    >>> from ipsac import SystemParams
    >>> res = sweep(SystemParams(duration=50), {"frame_length": [2.5, 5]},
    ...             ["proposed", "upper-bound"], workers=1, progress=False)
    >>> len(res), res.columns[-5:]
    (4, ('scheme', 'average_rate', 'valid', 'seconds', 'status'))
    >>> bool(np.all(res.filter(scheme="upper-bound").column("average_rate")
    ...             >= res.filter(scheme="proposed").column("average_rate")))
    True
    """
    return engine.sweep(
        params,
        vary,
        schemes,
        options=options,
        workers=workers,
        dask=dask,
        cache_dir=cache_dir,
        progress=progress,
        model=model,
        placement=placement,
    )
