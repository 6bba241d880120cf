"""What the two models' parameter dataclasses share, written once.

:class:`ipsac.SystemParams` (the letter) and :class:`ipsac.network.Scenario` (the
network model) are frozen dataclasses validated in ``__post_init__``. This base gives
both the dB fields as linear quantities (converted once, at the edge) and the same
constructors: :meth:`~ParameterSet.replace`, :meth:`~ParameterSet.field_names`,
:meth:`~ParameterSet.from_dict` and :meth:`~ParameterSet.from_toml`, which reject
unknown names and unreadable files with a :class:`~ipsac.core.errors.ParameterError`.
:func:`checked_init` makes the class's own constructor do the same for unknown or
surplus arguments (a dataclass ``__init__`` raises ``TypeError`` for them).
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Mapping
from os import PathLike
from typing import Any, TypeVar

from ipsac.core.errors import ParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ParameterSet", "checked_init", "check_range"]

_P = TypeVar("_P", bound="ParameterSet")


class ParameterSet:
    """Base of a frozen parameter dataclass with fields ``beta0_db`` and ``noise_db`` [dB].

    A subclass sets ``_TABLE`` (the TOML table that may hold its fields), ``_WHAT``
    (how errors name a mapping of it) and ``_UNKNOWN`` (how errors name unknown fields).
    """

    __slots__ = ()
    _TABLE = "params"
    _WHAT = "parameters"
    _UNKNOWN = "parameter(s)"
    beta0_db: float
    noise_db: float

    @property
    def beta0(self) -> float:
        """Reference channel power gain ``beta0`` (linear)."""
        return 10.0 ** (self.beta0_db / 10.0)

    @property
    def noise_power(self) -> float:
        """Noise power ``sigma^2`` (linear) [W]."""
        return 10.0 ** (self.noise_db / 10.0)

    @property
    def gamma0(self) -> float:
        """Reference SNR ``gamma0 = beta0 / sigma^2`` (linear)."""
        return 10.0 ** ((self.beta0_db - self.noise_db) / 10.0)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of all fields, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    @classmethod
    def _unknown_message(cls, unknown: set[str]) -> str:
        names = ", ".join(sorted(map(str, unknown)))
        return f"unknown {cls._UNKNOWN}: {names}; known fields are {', '.join(cls.field_names())}"

    def replace(self: _P, **changes: Any) -> _P:
        """Return a validated copy with ``changes`` applied (unknown names are rejected)."""
        unknown = set(changes) - set(self.field_names())
        if unknown:
            raise ParameterError(self._unknown_message(unknown))
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    @classmethod
    def from_dict(cls: type[_P], data: Mapping[str, Any]) -> _P:
        """Build from a mapping of field names to values; unknown names are rejected."""
        if not isinstance(data, Mapping):
            raise ParameterError(
                f"{cls._WHAT}: expected a mapping of field names, got {type(data).__name__}"
            )
        unknown = set(data) - set(cls.field_names())
        if unknown:
            raise ParameterError(cls._unknown_message(unknown))
        return cls(**dict(data))

    @classmethod
    def from_toml(cls: type[_P], path: str | PathLike[str]) -> _P:
        """Read the fields from a TOML file: at top level, or all in the ``_TABLE`` table."""
        if not isinstance(path, (str, bytes, PathLike)):
            raise ParameterError(
                f"config: expected a path to a TOML file, got {path!r} "
                f"of type {type(path).__name__}"
            )
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except OSError as exc:
            raise ParameterError(
                f"config: cannot read {str(path)!r}: {exc.strerror or exc}"
            ) from exc
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"config: {str(path)!r} is not valid TOML: {exc}") from exc
        except UnicodeDecodeError as exc:
            raise ParameterError(
                f"config: {str(path)!r} is not UTF-8 text (binary or UTF-16?): "
                f"{exc.reason} at byte {exc.start}"
            ) from exc
        table = cls._TABLE
        if table in data and isinstance(data[table], Mapping):
            extra = sorted(k for k in data if k != table)
            if extra:
                raise ParameterError(
                    f"config: {str(path)!r} has a [{table}] table and top-level "
                    f"keys {', '.join(extra)}; put every field in one place"
                )
            data = data[table]
        return cls.from_dict(data)


_C = TypeVar("_C", bound="type[ParameterSet]")


def checked_init(cls: _C) -> _C:
    """Class decorator over ``@dataclass``: unknown, surplus or doubled constructor
    arguments raise :class:`~ipsac.core.errors.ParameterError` (not ``TypeError``), with the
    message of :meth:`ParameterSet.from_dict`."""
    init = vars(cls)["__init__"]  # the dataclass's own
    names = cls.field_names()

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        unknown = set(kwargs) - set(names)
        if unknown:
            raise ParameterError(cls._unknown_message(unknown))
        if len(args) > len(names):
            raise ParameterError(
                f"{cls.__name__} takes at most {len(names)} positional "
                f"arguments ({', '.join(names)}); got {len(args)}"
            )
        twice = sorted(set(names[: len(args)]) & set(kwargs))
        if twice:
            raise ParameterError(
                f"{cls.__name__}: {', '.join(twice)} given by position and by name"
            )
        init(self, *args, **kwargs)

    cls.__init__ = __init__  # type: ignore[method-assign]
    return cls


def check_range(
    name: str,
    value: float,
    bounds: Mapping[str, tuple[float, float]],
    where: str,
    *,
    open_low: bool,
) -> None:
    """Raise a :class:`~ipsac.core.errors.ParameterError` unless ``bounds[name]`` holds ``value``.

    ``where`` names the table in the message (``"ipsac.letter.params.BOUNDS"``); ``open_low``
    shows the lower limit as excluded (a field that must be > 0).
    """
    lo, hi = bounds[name]
    if value > hi or value < lo:
        low = f"({lo:g}" if open_low else f"[{lo:g}"
        raise ParameterError(
            f"{name}: got {value!r}; must lie in {low}, {hi:g}] ({where}: generous physical bounds)"
        )
