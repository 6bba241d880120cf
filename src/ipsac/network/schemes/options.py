"""The network schemes' options: declared types and ranges, checked before a scheme runs.

:data:`OPTION_SPECS` declares, per scheme, every keyword option: its kind (a real
bool, an integer, a finite real, a name from a list, a cvxpy solver, a list of
scheme names, (spacing, angle) pairs, a trajectory) and, for every option that sizes
an array or a count of work, its allowed range. :func:`check_options` checks the
options against it and returns them normalized (numpy scalars to Python ones, pairs
to tuples), so that a scheme receives what its signature says.

Why a declared table rather than the signatures' annotations or defaults: they say
``int`` or ``float | None`` but not the range (``grid`` in [3, 1001]), the shape of a
sequence, that a solver must be installed and handle exponential cones, or that a
length is relative to ``V_max dt``. The table is tied to the signatures by a test
(the same names, every default accepted). A scheme without a declared table (one
registered by a user) gets one derived from its defaults (:func:`derived_spec`).

The limits are generous: at least twice every documented value (README, the docs,
``bench/``, tests: ``grid=121``, ``refine=4``, lattices of ``V_max dt / 3``,
``polish_iterations=40``); they refuse, cheaply and first, the values that ask for tens
of gigabytes or hours. Memory budgets inside the schemes are the second line. Beyond
them the message names the option, its allowed range and what the limit protects.
"""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ipsac.core.errors import ParameterError
from ipsac.network.scenario import BOUNDS, Scenario

__all__ = ["Option", "OPTION_SPECS", "check_options", "derived_spec", "conic_solvers"]


@dataclass(frozen=True)
class Option:
    """How one scheme option is checked.

    Attributes
    ----------
    kind : {"bool", "int", "real", "choice", "solver", "names", "lattices", "init"}
    low, high : float, optional
        Inclusive limits (of the value, of a sequence's length for ``"names"`` and
        ``"lattices"``); in units of ``V_max dt`` if ``per_step``.
    open_low, open_high : bool
        The limit itself is excluded.
    none : bool
        ``None`` is accepted (the scheme's default then applies).
    per_step : bool
        ``low``, ``high`` (for ``"lattices"``: of each spacing) are multiples of ``V_max dt`` [m].
    choices : tuple of str
        The names accepted by ``"choice"`` and, besides an array, by ``"init"``.
    why : str
        What the limit protects and what to change, appended to the message.
    """

    kind: str
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    none: bool = False
    per_step: bool = False
    choices: tuple[str, ...] = ()
    why: str = ""


_WORK = "a count of work, each a convex solve"
_MIN_FACE = 1 / 8  # the finest lattice or bound face: V_max dt / 8 (documented: / 4)

_SCA = {
    "eta0": Option("real", 0.0, None, open_low=True, none=True),
    "shrink": Option("real", 0.0, 1.0, open_low=True, open_high=True),
    "xi": Option("real", 0.0, 0.5, open_low=True, open_high=True),
    "eps1": Option("real", 0.0, None, open_low=True),
    "max_inner": Option("int", 1, 1000, why=f"sweeps per penalty value, {_WORK}: lower max_inner"),
    "max_sweeps": Option("int", 1, 10_000, why=f"sweeps in all, {_WORK}: lower max_sweeps"),
    "solver": Option("solver"),
}
_GRID = Option(
    "int",
    3,
    1001,
    why="grid points per axis of the hover-position search; its arrays grow as grid^2: lower grid",
)

_BUDGET = Option(
    "real",
    0.0,
    1e13,
    open_low=True,
    why="bytes the scheme may allocate; the machine's memory is the limit",
)

#: Scheme name -> option name -> :class:`Option`, for every registered scheme.
OPTION_SPECS: dict[str, dict[str, Option]] = {
    "straight-flight": {},
    "fly-hover-fly": {
        "grid": _GRID,
        "candidates": Option(
            "int",
            1,
            100,
            why="hover positions refined and scheduled exactly, one "
            "full schedule each: lower candidates",
        ),
        "point_budget": Option(
            "int",
            9,
            10**8,
            why="hover positions scored in all; a larger grid is "
            "lowered to fit: lower point_budget",
        ),
        "memory_budget": _BUDGET,
    },
    "penalty-sca": {
        "init": Option("init", choices=("fly-hover-fly", "straight-flight", "low-complexity")),
        **{k: v for k, v in _SCA.items() if k in ("eta0", "shrink")},
        "eta_min": Option("real", 0.0, None, open_low=True, none=True),
        **{k: v for k, v in _SCA.items() if k not in ("eta0", "shrink")},
        "max_solver_calls": Option("int", 1, 100_000, why=f"{_WORK}: lower max_solver_calls"),
        "memory_budget": _BUDGET,
        "backend": Option("choice", choices=("cvxpy", "direct")),
    },
    "low-complexity": {
        "alignment": Option("choice", choices=("frames", "immediate")),
        **_SCA,
        "grid": _GRID,
        "frame_budget": Option(
            "int",
            1,
            10**7,
            why="variables N_L K J of the one-frame problem; a larger "
            "frame is solved on coarser slots: lower frame_budget",
        ),
        "memory_budget": _BUDGET,
    },
    "optimal": {
        "spacing": Option(
            "real",
            _MIN_FACE,
            1.0,
            none=True,
            per_step=True,
            why="the search lattice's points grow as 1/spacing^2: raise spacing",
        ),
        "lattices": Option(
            "lattices",
            1,
            16,
            none=True,
            per_step=True,
            why="each spacing sizes a lattice DP as 1/spacing^2: raise the spacings",
        ),
        "bound_spacing": Option(
            "real",
            _MIN_FACE,
            16.0,
            none=True,
            per_step=True,
            why="the bound's faces grow as 1/bound_spacing^2: raise bound_spacing",
        ),
        "starts": Option("names", 0, 16, none=True),
        "polish_iterations": Option("int", 0, 10_000, why=f"{_WORK}: lower polish_iterations"),
        "start_iterations": Option("int", 0, 10_000, why=f"{_WORK}: lower start_iterations"),
        "polish_best": Option("int", 0, 1000, none=True, why="starts polished: lower polish_best"),
        "certify": Option("bool"),
        "tight_bound": Option("bool"),
        "refine": Option(
            "int",
            1,
            8,
            none=True,
            why="the refined faces grow as refine^2 (4 certifies "
            "0.99% on the defaults): lower refine",
        ),
        "gap_tol": Option("real", 0.0, 1.0, open_high=True),
        "workers": Option("int", 1, 64, why="threads: lower workers"),
        "memory_budget": _BUDGET,
        "work_budget": Option(
            "real",
            0.0,
            1e16,
            open_low=True,
            why="elementary DP steps of the lattices and the bound; over it they are "
            "coarsened or dropped, and info says so",
        ),
    },
}


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _interval(opt: Option, sc: Scenario) -> tuple[str, float, float]:
    """The allowed range as text, and its limits [m or as given]."""
    unit = sc.step if opt.per_step else 1.0
    lo = -math.inf if opt.low is None else opt.low * unit
    hi = math.inf if opt.high is None else opt.high * unit

    def show(v: float | None, scaled: float) -> str:
        if v is None:
            return "inf"
        return f"V_max dt * {v:g} = {scaled:.6g}" if opt.per_step else f"{scaled:g}"

    text = (
        ("(" if opt.open_low else "[")
        + show(opt.low, lo)
        + ", "
        + show(opt.high, hi)
        + (")" if opt.open_high or opt.high is None else "]")
    )
    return text, lo, hi


def _in_range(value: float, opt: Option, lo: float, hi: float) -> bool:
    above = value > lo if opt.open_low else value >= lo
    below = value < hi if opt.open_high else value <= hi
    return above and below


def _fail(where: str, value: Any, must: str, opt: Option) -> ParameterError:
    why = f" ({opt.why})" if opt.why else ""
    shown = f"an array of shape {np.shape(value)}" if isinstance(value, np.ndarray) else repr(value)
    return ParameterError(
        f"{where}: got {shown}; must be {must}{' or None' if opt.none else ''}{why}"
    )


def _number(where: str, value: Any, opt: Option, sc: Scenario, integer: bool) -> int | float:
    text, lo, hi = _interval(opt, sc)
    what = "an integer" if integer else "a length [m]" if opt.per_step else "a finite real number"
    must = f"{what} in {text}" if opt.low is not None or opt.high is not None else what
    if not _is_real(value) or not math.isfinite(float(value)):
        raise _fail(where, value, must, opt)
    if integer and not float(value).is_integer():
        raise _fail(where, value, must, opt)
    out = int(value) if integer else float(value)
    if not _in_range(out, opt, lo, hi):
        raise _fail(where, value, must, opt)
    return out


def _solver(where: str, value: Any, opt: Option) -> str:
    names = conic_solvers()
    if isinstance(value, str) and value.upper() in names:
        return value.upper()
    raise _fail(
        where,
        value,
        f"an installed cvxpy solver of exponential-cone programs: one of "
        f"{', '.join(names) or '(none installed)'}",
        opt,
    )


def conic_solvers() -> tuple[str, ...]:
    """Installed cvxpy solvers that handle second-order and exponential cones (the
    trajectory step of ``penalty-sca`` is such a program); cvxpy is imported here."""
    import cvxpy
    from cvxpy.constraints import SOC, ExpCone
    from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC

    return tuple(
        n
        for n in cvxpy.installed_solvers()
        if n in SOLVER_MAP_CONIC
        and {SOC, ExpCone} <= set(SOLVER_MAP_CONIC[n].SUPPORTED_CONSTRAINTS)
    )


def _sequence(value: Any) -> bool:
    return isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))


def _names(where: str, value: Any, opt: Option) -> tuple[str, ...]:
    most = int(opt.high or 0)
    if not _sequence(value) or len(value) > most or not all(isinstance(v, str) for v in value):
        raise _fail(
            where, value, f'a list of at most {most} scheme names, such as ["fly-hover-fly"]', opt
        )
    return tuple(value)


def _lattices(where: str, value: Any, opt: Option, sc: Scenario) -> tuple[tuple[float, float], ...]:
    lo, hi = int(opt.low or 1), int(opt.high or 1)
    must = (
        f"a list of {lo} to {hi} (spacing [m], angle [deg]) pairs, such as [[2.5, 0], [3.75, 45]]"
    )
    if not _sequence(value) or not lo <= len(value) <= hi:
        raise _fail(where, value, must, opt)
    spacing = Option("real", _MIN_FACE, 1.0, per_step=True, why=opt.why)
    angle = Option("real", -360.0, 360.0)
    out = []
    for i, pair in enumerate(value):
        if not _sequence(pair) or len(pair) != 2:
            raise _fail(
                f"{where}[{i}]", pair, "a pair (spacing [m], angle [deg])", Option("lattices")
            )
        out.append(
            (
                _number(f"{where}[{i}] spacing", pair[0], spacing, sc, False),
                _number(f"{where}[{i}] angle", pair[1], angle, sc, False),
            )
        )
    return tuple(out)


def _init(where: str, value: Any, opt: Option, sc: Scenario) -> Any:
    if isinstance(value, str):
        if value in opt.choices:
            return value
        raise _fail(
            where,
            value,
            f"one of {', '.join(opt.choices)} or an array of shape ({sc.num_slots}, 2)",
            opt,
        )
    lo, hi = BOUNDS["start"]
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if (
        arr.shape != (sc.num_slots, 2)
        or not np.all(np.isfinite(arr))
        or not np.all((arr >= lo) & (arr <= hi))
    ):
        raise _fail(
            where,
            value,
            f"one of {', '.join(opt.choices)} or a finite array of shape "
            f"({sc.num_slots}, 2) [m] within [{lo:g}, {hi:g}]",
            opt,
        )
    return arr


def check_value(where: str, opt: Option, value: Any, sc: Scenario) -> Any:
    """``value`` checked against ``opt`` and normalized; ``where`` names it in errors."""
    if value is None and opt.none:
        return None
    if opt.kind == "bool":
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise _fail(where, value, "true or false (a bool, not a string or a number)", opt)
    if opt.kind in ("int", "real"):
        return _number(where, value, opt, sc, opt.kind == "int")
    if opt.kind == "choice":
        if isinstance(value, str) and value in opt.choices:
            return value
        raise _fail(where, value, f"one of {', '.join(opt.choices)}", opt)
    if opt.kind == "solver":
        return _solver(where, value, opt)
    if opt.kind == "names":
        return _names(where, value, opt)
    if opt.kind == "lattices":
        return _lattices(where, value, opt, sc)
    if opt.kind == "init":
        return _init(where, value, opt, sc)
    raise ParameterError(
        f"{where}: option kind {opt.kind!r} is not known to ipsac.network.schemes.options"
    )


def derived_spec(fn: Callable[..., Any]) -> dict[str, Option]:
    """A spec from the defaults of ``fn``'s keyword options: a bool default makes a bool
    option, an int an integer, a float a finite real; other options are not checked."""
    out: dict[str, Option] = {}
    for p in list(inspect.signature(fn).parameters.values())[1:]:
        if p.kind not in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD):
            continue
        d = p.default
        kind = (
            "bool"
            if isinstance(d, bool)
            else "int"
            if isinstance(d, int)
            else "real"
            if isinstance(d, float)
            else None
        )
        if kind is not None:
            out[p.name] = Option(kind)
    return out


def check_options(
    scheme: str, spec: Mapping[str, Option], sc: Scenario, options: Mapping[str, Any]
) -> dict[str, Any]:
    """Every option of ``options`` checked against ``spec`` (names not in ``spec`` pass
    unchanged); returns them normalized.

    Raises
    ------
    ParameterError
        Naming the option, the value, the allowed kind and range and what to change.
    """
    out = {
        name: check_value(f"{scheme} option {name}", spec[name], value, sc)
        if name in spec
        else value
        for name, value in options.items()
    }
    if scheme == "optimal":
        _check_finest_faces(out, sc)
    return out


def _check_finest_faces(opts: Mapping[str, Any], sc: Scenario) -> None:
    """``refine`` divides the bound's faces: the finest, ``bound_spacing / refine``, is
    at least ``V_max dt / 8`` like every other face."""
    refine = opts.get("refine") or (2 if opts.get("tight_bound") else 1)
    spacing = opts.get("bound_spacing") or sc.step
    if spacing / refine < _MIN_FACE * sc.step * (1 - 1e-12):
        raise ParameterError(
            f"optimal option refine: bound_spacing / refine = {spacing:.6g} / {refine} = "
            f"{spacing / refine:.6g} m is below V_max dt * {_MIN_FACE:g} = {_MIN_FACE * sc.step:.6g} m "
            "(the refined faces grow as (refine / bound_spacing)^2): lower refine or raise bound_spacing"
        )
