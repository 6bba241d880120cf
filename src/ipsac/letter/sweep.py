"""The letter's side of :func:`ipsac.sweep`: its :class:`~ipsac.engine.adapter.ModelAdapter`.

:data:`ADAPTER` tells the sweep engine how to sweep :class:`~ipsac.SystemParams`:
one task is :func:`ipsac.solve` then :func:`ipsac.validate`
(:func:`run_letter_task`); a row shows ``start`` and ``end`` resolved to
``x_start`` and ``x_end`` [m]; the optimal scheme's cost grows with the frames.
:mod:`ipsac.sweep` registers it as the default model.
"""

from __future__ import annotations

import time
import typing
from collections.abc import Mapping
from typing import Any

from ipsac.core.errors import ParameterError
from ipsac.engine.adapter import ModelAdapter, task_record
from ipsac.letter.dispatch import SCHEMES, solve
from ipsac.letter.params import SystemParams
from ipsac.letter.solution import Solution
from ipsac.letter.validate import validate

__all__ = ["RESULT_COLUMNS", "ADAPTER", "base_params", "run_letter_task", "task_cost", "row_cells"]

#: Columns that follow the :class:`~ipsac.SystemParams` fields in every row.
RESULT_COLUMNS = ("scheme", "average_rate", "valid", "seconds", "status")


def base_params(params: Any) -> SystemParams:
    """The base of a letter sweep: ``None`` -> defaults, a mapping -> ``from_dict``."""
    if params is None:
        return SystemParams()
    if isinstance(params, SystemParams):
        return params
    if isinstance(params, Mapping):
        return SystemParams.from_dict(params)
    raise ParameterError(
        f"params: expected SystemParams for the letter's model, got {type(params).__name__}"
    )


def _record(sol: Solution, t0: float) -> dict[str, Any]:
    return {
        "average_rate": float(sol.average_rate),
        "valid": bool(validate(sol).ok),
        "seconds": float(sol.info.get("seconds", time.perf_counter() - t0)),
        "status": "ok",
    }


def run_letter_task(
    params: SystemParams, scheme: str, options: Mapping[str, Any]
) -> dict[str, Any]:
    """Solve one (point, scheme) of a letter sweep; the record of its row.

    Returns
    -------
    dict
        ``average_rate`` [bit/s/Hz] (NaN unless solved), ``valid``
        (:func:`ipsac.validate`), ``seconds``, ``status`` (``"ok"``,
        ``"infeasible: ..."``, ``"failed: ..."``).

    Raises
    ------
    ParameterError
        If the scheme rejects its options.
    """
    return task_record(scheme, lambda: solve(params, scheme, **options), _record, RESULT_COLUMNS)


def task_cost(params: SystemParams, scheme: str) -> float:
    """Relative cost of a task: the optimal scheme's DP and refinement grow with the
    frames; every other scheme is nearly free."""
    return float(params.frames) * (100.0 if scheme == "optimal" else 1.0)


def row_cells(params: SystemParams) -> dict[str, Any]:
    """A row's parameter cells: every field, ``start``/``end`` resolved [m]."""
    row = params.to_dict()
    row.update(start=params.x_start, end=params.x_end)
    return row


def _column_types() -> dict[str, Any]:
    """Python type of each column; optional fields are stored resolved."""
    hints = typing.get_type_hints(SystemParams)
    out: dict[str, Any] = {}
    for name in SystemParams.field_names():
        hint = hints[name]
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:  # Optional[X]: start/end are written as x_start/x_end
            hint = args[0]
        out[name] = hint if hint in (int, float, str, bool) else str
    return {
        **out,
        "scheme": str,
        "average_rate": float,
        "valid": bool,
        "seconds": float,
        "status": str,
    }


def _run(params: SystemParams, scheme: str, options: Mapping[str, Any]) -> dict[str, Any]:
    # Looked up at call time, so that a test can stand in for run_letter_task.
    return run_letter_task(params, scheme, options)


#: The letter's model as the sweep engine sees it.
ADAPTER = ModelAdapter(
    name="letter",
    params_type=SystemParams,
    params_label="SystemParams",
    schemes=tuple(SCHEMES),
    default_schemes=("proposed",),
    base=base_params,
    run=_run,
    cost=task_cost,
    result_columns=RESULT_COLUMNS,
    column_types=_column_types(),
    row=row_cells,
)
