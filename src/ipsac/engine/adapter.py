"""How the sweep engine sees a model: a :class:`ModelAdapter` and a registry of them.

An adapter names a model, its parameter type, its schemes, how one task is solved
and checked (``run``, returning the record of its row), the cost estimate used to
schedule tasks, its result columns and column types, and, for a model with a seed
axis, its random placement. :func:`register_model` adds one; :func:`adapter_for`
picks the one a sweep runs, :func:`adapter_of` the one a result table was made by.
:func:`task_record` is the shared body of an adapter's ``run``. The engine imports
no model: ``ipsac.sweep`` registers the package's models. Design notes are in
``docs/engine.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from ipsac.core.errors import InfeasibleError, ParameterError, SolverError

__all__ = [
    "JSON_COLUMN",
    "TASK_COLUMNS",
    "ModelParams",
    "ModelAdapter",
    "register_model",
    "unregister_model",
    "registered_models",
    "adapter_named",
    "adapter_for",
    "adapter_of",
    "default_model",
    "recorded_name",
    "one_line",
    "task_record",
]

#: Column kind whose cells are JSON (points, lists of points) in a sweep CSV.
JSON_COLUMN = "json"

#: Columns every model's result columns must hold: the first is ``scheme``; the
#: engine reads ``status`` (a record whose status starts ``"failed"`` is not cached).
TASK_COLUMNS = ("scheme", "valid", "seconds", "status")


class ModelParams(Protocol):
    """What the engine uses of a model's parameters (:class:`ipsac.core.paramset.ParamSet`)."""

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the fields, in order (the varied fields must be among them)."""
        ...

    def replace(self, **changes: Any) -> Any:
        """A validated copy with ``changes``; :class:`ParameterError` if invalid."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (hashed for the cache, written to the CSV)."""
        ...


@dataclass(frozen=True)
class ModelAdapter:
    """A model as the sweep engine sees it.

    Every callable must be a module-level function: a task carries its adapter to
    worker processes and Dask workers by pickle, which imports the function's module
    there (so the model is loaded and registered in the worker by that import).

    Attributes
    ----------
    name : str
        The model's name (``sweep(model=...)``, the ``model`` header of a CSV).
    params_type : type
        Its parameter class; a sweep whose base parameters are an instance runs it.
    params_label : str
        How error messages name ``params_type``.
    schemes : tuple of str
        The scheme names a sweep accepts, in the order error messages list them.
    default_schemes : tuple of str
        Swept when ``schemes`` is ``None``.
    base : callable
        ``base(params) -> params_type``: ``None`` gives the defaults, a mapping goes
        through ``from_dict``; anything else raises :class:`ParameterError`.
    run : callable
        ``run(params, scheme, options) -> record``: one task's record, keyed by
        ``result_columns[1:]`` (see :func:`task_record`).
    cost : callable
        ``cost(params, scheme) -> float``: relative cost; the longest tasks go first.
    result_columns : tuple of str
        Columns following the parameter fields (and ``seed``) in every row; must
        start with ``scheme`` and hold :data:`TASK_COLUMNS`.
    column_types : mapping
        Type of every column (``int``, ``float``, ``bool``, ``str`` or
        :data:`JSON_COLUMN`), parameter fields and result columns alike.
    row : callable
        ``row(params) -> dict``: the parameter cells of a row.
    place : callable or None
        ``place(points, seeds, placement) -> (points, rule)`` for a ``seed`` axis;
        ``None``: the model has no seed axis.
    placement_fields : tuple of str
        Fields a placement draws (left out of :func:`ipsac.engine.result.seed_summary`).
    """

    name: str
    params_type: type
    params_label: str
    schemes: tuple[str, ...]
    default_schemes: tuple[str, ...]
    base: Callable[[Any], Any]
    run: Callable[[Any, str, Mapping[str, Any]], dict[str, Any]]
    cost: Callable[[Any, str], float]
    result_columns: tuple[str, ...]
    column_types: Mapping[str, Any]
    row: Callable[[Any], dict[str, Any]]
    place: Callable[..., tuple[list[Any], dict[str, Any]]] | None = None
    placement_fields: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        cols = self.result_columns
        if not cols or cols[0] != "scheme" or not set(TASK_COLUMNS) <= set(cols):
            raise ParameterError(
                f"model {self.name!r}: result_columns {cols!r} must start with 'scheme' "
                f"and hold {', '.join(TASK_COLUMNS)}"
            )
        unknown = [s for s in self.default_schemes if s not in self.schemes]
        if unknown:
            raise ParameterError(
                f"model {self.name!r}: default scheme(s) {', '.join(unknown)} not in schemes"
            )

    @property
    def seeded(self) -> bool:
        """Whether the model takes a ``seed`` axis (it has a ``place``)."""
        return self.place is not None


# ---------------------------------------------------------------------- registry
_MODELS: dict[str, ModelAdapter] = {}
_DEFAULT: list[str] = []


def register_model(adapter: ModelAdapter, *, default: bool = False) -> ModelAdapter:
    """Add ``adapter`` to the registry (again: replace it); return it.

    ``default=True`` makes it the model of a sweep whose ``params`` is ``None`` or a
    mapping, and of a CSV or cache record without a ``model`` entry (its name is
    then not written).
    """
    _MODELS[adapter.name] = adapter
    if default:
        _DEFAULT[:] = [adapter.name]
    return adapter


def unregister_model(name: str) -> None:
    """Remove a model from the registry (a test's toy model, say)."""
    _MODELS.pop(name, None)
    if _DEFAULT == [name]:
        _DEFAULT.clear()


def registered_models() -> tuple[str, ...]:
    """Names of the registered models, in the order they were registered."""
    return tuple(_MODELS)


def default_model() -> ModelAdapter:
    """The default model (see :func:`register_model`)."""
    if not _DEFAULT:
        raise ParameterError("model: no default model is registered (import ipsac.sweep)")
    return _MODELS[_DEFAULT[0]]


def adapter_named(name: str) -> ModelAdapter:
    """The adapter registered as ``name``; :class:`ParameterError` if none is."""
    try:
        return _MODELS[name]
    except (KeyError, TypeError):
        known = " or ".join(repr(n) for n in _MODELS)
        raise ParameterError(f"model: got {name!r}; must be {known}") from None


def adapter_for(params: Any, model: str | None = None) -> ModelAdapter:
    """The model a sweep runs: ``model`` if given, else the type of ``params``
    (the default model for ``None`` or a mapping)."""
    if model is not None:
        return adapter_named(model)
    if params is None or isinstance(params, Mapping):
        return default_model()
    for adapter in _MODELS.values():
        if isinstance(params, adapter.params_type):
            return adapter
    labels = ", ".join(a.params_label for a in _MODELS.values())
    raise ParameterError(f"params: expected {labels} or a mapping, got {type(params).__name__}")


def adapter_of(inputs: Mapping[str, Any]) -> ModelAdapter:
    """The model of a result table, from its ``inputs`` (``model`` or the default)."""
    name = inputs.get("model")
    return default_model() if name is None else adapter_named(name)


def recorded_name(adapter: ModelAdapter) -> str | None:
    """The model's name as written in results and cache records: ``None`` (not
    written) for the default model."""
    return None if _DEFAULT == [adapter.name] else adapter.name


# ------------------------------------------------------------------- one task
S = TypeVar("S")


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name if empty)."""
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def task_record(
    scheme: str,
    solve: Callable[[], S],
    record: Callable[[S, float], dict[str, Any]],
    columns: Sequence[str],
) -> dict[str, Any]:
    """Solve one task and make its row's record; the shared body of an adapter's ``run``.

    Parameters
    ----------
    scheme : str
        The task's scheme (named in the error of a rejected option).
    solve : callable
        ``solve() -> solution``.
    record : callable
        ``record(solution, t0) -> dict``: the record of a solved task, ``t0`` the
        ``time.perf_counter()`` before the solve.
    columns : sequence of str
        The model's result columns; a task without a solution gets ``valid`` False,
        ``seconds``, ``status`` ``"infeasible: <reason>"`` or ``"failed: <error>"``,
        and NaN in every other column.

    Raises
    ------
    ParameterError
        If the scheme rejects its options (an error of the sweep's specification).
    """
    t0 = time.perf_counter()
    try:
        sol = solve()
    except InfeasibleError as exc:
        status = f"infeasible: {one_line(exc)}"
    except SolverError as exc:
        status = f"failed: {type(exc).__name__}: {one_line(exc)}"
    except ParameterError as exc:
        raise ParameterError(f"scheme {scheme!r}: {exc}") from exc
    else:
        return record(sol, t0)
    fixed = {"valid": False, "seconds": time.perf_counter() - t0, "status": status}
    return {c: fixed.get(c, math.nan) for c in columns[1:]}
