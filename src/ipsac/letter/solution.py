"""Solution objects: trajectory, sensing schedule and the rate they achieve.

A :class:`Solution` is what every scheme of :func:`ipsac.solve` returns. Its rate is
computed here, from its own trajectory and sensing schedule only, so whatever a
scheme did to find it, the reported figure follows from what it reports
(:func:`ipsac.validate` recomputes it independently from the signal model).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import ParameterError
from ipsac.letter.certificate.result import Certificate
from ipsac.letter.flight import connection_breakpoints, segment_throughput
from ipsac.letter.model import communication_rate
from ipsac.letter.params import SystemParams

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["SensingInterval", "Solution"]

_LN2 = math.log(2.0)


@dataclass(frozen=True)
class SensingInterval:
    """One sensing interval ``[start, end]`` of the schedule, ``end - start = tau0``.

    Attributes
    ----------
    frame : int
        ISAC frame index ``l`` (1-based); the interval lies in
        ``[(l-1) T_f, l T_f]``.
    start, end : float
        Interval [s].
    position : float
        Hover position [m] during sensing.
    precoder : ndarray, shape (M,), complex
        Transmit precoder ``w`` used during the interval [sqrt(W)].
    snr : float
        User SNR during the interval (linear); 0 when ``data`` is False.
    data : bool
        Whether the user receives data during sensing (False for "time-division").
    """

    frame: int
    start: float
    end: float
    position: float
    precoder: NDArray[np.complex128]
    snr: float
    data: bool = True

    @property
    def rate(self) -> float:
        """User rate [bit/s/Hz] during the interval."""
        return math.log1p(self.snr) / _LN2 if self.data else 0.0

    def to_dict(self) -> dict[str, Any]:
        w = np.asarray(self.precoder)
        return {
            "frame": self.frame,
            "start": self.start,
            "end": self.end,
            "x": self.position,
            "snr": self.snr,
            "data": self.data,
            "precoder": {"re": w.real.tolist(), "im": w.imag.tolist()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SensingInterval:
        w = np.asarray(d["precoder"]["re"], dtype=float) + 1j * np.asarray(
            d["precoder"]["im"], dtype=float
        )
        return cls(
            frame=int(d["frame"]),
            start=float(d["start"]),
            end=float(d["end"]),
            position=float(d["x"]),
            precoder=w,
            snr=float(d["snr"]),
            data=bool(d.get("data", True)),
        )


@dataclass(frozen=True, eq=False)
class Solution:
    """A trajectory and sensing schedule for (P1), with its exact average rate.

    Attributes
    ----------
    scheme : str
        Name of the scheme that produced it (as :func:`ipsac.solve` takes it).
    params : SystemParams
    times, positions : ndarray, shape (K,)
        Trajectory breakpoints; ``x(t)`` is linear between them, ``times[0] = 0``,
        ``times[-1] = T``.
    sensing : tuple of SensingInterval
        One interval per frame, in time order.
    throughput : float
        ``∫_0^T R(t) dt`` [bit/Hz], exact for the reported trajectory and precoders.
    average_rate : float
        ``throughput / T`` [bit/s/Hz], the objective of (P1).
    free_endpoints : bool
        True for the upper bound of (SP2), which ignores (P1d).
    info : dict
        Scheme-specific diagnostics (e.g. the sensing location ``x_r``).
    certificate : Certificate or None
        For ``"optimal"``: the certificate, a rigorous upper bound on (P3), and the relative gap of
        this solution to it (:mod:`ipsac.letter.certificate.certify`); None otherwise.
    """

    scheme: str
    params: SystemParams
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    sensing: tuple[SensingInterval, ...]
    throughput: float
    average_rate: float
    free_endpoints: bool = False
    info: dict[str, Any] = field(default_factory=dict)
    certificate: Certificate | None = None

    # ------------------------------------------------------------- construction
    @classmethod
    def build(
        cls,
        params: SystemParams,
        scheme: str,
        times: ArrayLike,
        positions: ArrayLike,
        sensing: Sequence[SensingInterval],
        *,
        free_endpoints: bool = False,
        info: Mapping[str, Any] | None = None,
    ) -> Solution:
        """Assemble a solution and compute its exact throughput.

        Breakpoints are cleaned (repeated times dropped, collinear runs merged).
        Throughput = exact MRT flight integral of every segment, with each sensing
        interval's ``tau0 * f(x)`` replaced by ``tau0 * rate`` of its precoder.
        """
        t, x = _clean_breakpoints(
            np.asarray(times, dtype=float), np.asarray(positions, dtype=float), params
        )
        sensing = tuple(sensing)
        flight = _throughput(params, t, x, sensing)
        return cls(
            scheme=scheme,
            params=params,
            times=t,
            positions=x,
            sensing=sensing,
            throughput=flight,
            average_rate=flight / params.duration,
            free_endpoints=free_endpoints,
            info=dict(info or {}),
        )

    # ---------------------------------------------------------------- evaluation
    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """UAV position ``x(t)`` [m], vectorized over ``t`` in ``[0, T]``.

        Raises
        ------
        ParameterError
            If some ``t`` lies outside ``[0, T]`` by more than rounding (``1e-9 T``)
            or is NaN.
        """
        return np.interp(self._check_times(t), self.times, self.positions)

    def _check_times(self, t: ArrayLike) -> NDArray[np.float64]:
        try:
            t = np.asarray(t, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"t: expected times in s, got {t!r}") from exc
        T = self.params.duration
        tol = 1e-9 * T
        bad = ~((t >= -tol) & (t <= T + tol))
        if np.any(bad):
            first = float(t[bad].flat[0])
            raise ParameterError(f"t: got {first!r} s; must lie in [0, T] = [0, {T:g}] s")
        return np.clip(t, 0.0, T)

    def rate(self, t: ArrayLike) -> NDArray[np.float64]:
        """User rate ``R(t)`` [bit/s/Hz], vectorized: sensing rate inside sensing
        intervals (half-open ``[start, end)``), ``f(x(t))`` elsewhere."""
        t = self._check_times(t)
        out = communication_rate(self.params, self.position(t))
        if self.sensing:
            starts = np.array([s.start for s in self.sensing])
            ends = np.array([s.end for s in self.sensing])
            rates = np.array([s.rate for s in self.sensing])
            k = np.searchsorted(starts, t, side="right") - 1
            inside = (k >= 0) & (t < ends[np.clip(k, 0, None)])
            out = np.where(inside, rates[np.clip(k, 0, None)], out)
        return out

    @property
    def sensing_positions(self) -> NDArray[np.float64]:
        """Sensing positions ``x_l`` [m], one per frame."""
        return np.array([s.position for s in self.sensing])

    @property
    def sensing_starts(self) -> NDArray[np.float64]:
        """Sensing start instants ``t_l`` [s], one per frame."""
        return np.array([s.start for s in self.sensing])

    # ------------------------------------------------------------------ drawing
    def plot(self, path: str | PathLike[str] | None = None, **kwargs: Any) -> Figure:
        """:func:`ipsac.letter.plotting.plot_solution` of this solution: the Figure."""
        from ipsac.letter.plotting import plot_solution  # matplotlib's gate

        return plot_solution(self, path, **kwargs)

    def animate(self, path: str | PathLike[str], **kwargs: Any) -> Path:
        """:func:`ipsac.letter.animate.animate_solution` of this solution: the GIF
        (or MP4) written to ``path``."""
        from ipsac.letter.animate import animate_solution  # matplotlib's gate

        return animate_solution(self, path, **kwargs)

    # ------------------------------------------------------------ serialization
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``scheme``, ``params``, ``average_rate``, ``throughput``,
        ``trajectory`` {``t``, ``x``}, ``sensing`` [...], ``free_endpoints``, ``info``."""
        return {
            "scheme": self.scheme,
            "params": self.params.to_dict(),
            "average_rate": self.average_rate,
            "throughput": self.throughput,
            "free_endpoints": self.free_endpoints,
            "trajectory": {"t": self.times.tolist(), "x": self.positions.tolist()},
            "sensing": [s.to_dict() for s in self.sensing],
            "info": _jsonable(self.info),
            "certificate": None
            if self.certificate is None
            else _jsonable(self.certificate.to_dict()),
        }

    def to_json(self, **kwargs: Any) -> str:
        """``json.dumps(self.to_dict())``."""
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Solution:
        """Inverse of :meth:`to_dict` (the rate is taken as stored, not recomputed).

        Raises
        ------
        ParameterError
            If ``d`` is not a mapping, lacks a key or holds a value of the wrong
            type (the message names the key).
        """
        if not isinstance(d, Mapping):
            raise ParameterError(
                f"solution: expected a mapping (Solution.to_dict), got {type(d).__name__}"
            )
        try:
            return cls._from_dict(d)
        except ParameterError:
            raise
        except KeyError as exc:
            raise ParameterError(
                f"solution: missing key {exc.args[0]!r}; a solution has "
                "scheme, params, average_rate, throughput, trajectory {t, x} "
                "and sensing"
            ) from exc
        except (TypeError, ValueError, AttributeError, IndexError) as exc:
            raise ParameterError(f"solution: malformed value: {exc}") from exc

    @classmethod
    def _from_dict(cls, d: Mapping[str, Any]) -> Solution:
        return cls(
            scheme=str(d["scheme"]),
            params=SystemParams.from_dict(d["params"]),
            times=np.asarray(d["trajectory"]["t"], dtype=float),
            positions=np.asarray(d["trajectory"]["x"], dtype=float),
            sensing=tuple(SensingInterval.from_dict(s) for s in d["sensing"]),
            throughput=float(d["throughput"]),
            average_rate=float(d["average_rate"]),
            free_endpoints=bool(d.get("free_endpoints", False)),
            info=dict(d.get("info", {})),
            certificate=(
                Certificate.from_dict(d["certificate"])
                if d.get("certificate") is not None
                else None
            ),
        )

    @classmethod
    def from_json(cls, text: str) -> Solution:
        """Inverse of :meth:`to_json`; ParameterError for text that is not one."""
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"solution: not JSON: {exc}") from exc
        return cls.from_dict(data)

    def __repr__(self) -> str:
        return (
            f"Solution(scheme={self.scheme!r}, average_rate={self.average_rate:.6f} bit/s/Hz, "
            f"frames={len(self.sensing)}, breakpoints={self.times.size})"
        )


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _throughput(
    params: SystemParams,
    t: NDArray[np.float64],
    x: NDArray[np.float64],
    sensing: Sequence[SensingInterval],
) -> float:
    """``∫_0^T R(t) dt`` [bit/Hz]: exact MRT flight integral outside the sensing
    intervals plus ``(end - start) * rate`` inside them.

    The trajectory is cut at every sensing edge and the pieces inside an interval are
    left out, rather than integrated and subtracted: the subtraction cancels (a
    time-division schedule with ``tau0`` near ``T_f`` loses every digit of the tiny
    remainder, and could even report a negative rate).
    """
    if t.size < 2:
        return 0.0
    if not sensing:
        return float(segment_throughput(params, x[:-1], x[1:], np.diff(t)).sum())
    starts = np.array([s.start for s in sensing], dtype=float)
    ends = np.array([s.end for s in sensing], dtype=float)
    rates = np.array([s.rate for s in sensing], dtype=float)
    cuts = np.unique(np.concatenate([t, np.clip(starts, t[0], t[-1]), np.clip(ends, t[0], t[-1])]))
    xc = np.interp(cuts, t, x)
    mid = 0.5 * (cuts[:-1] + cuts[1:])
    k = np.searchsorted(starts, mid, side="right") - 1
    inside = (k >= 0) & (mid < ends[np.clip(k, 0, None)])
    pieces = segment_throughput(params, xc[:-1], xc[1:], np.diff(cuts))
    dur = np.maximum(ends - starts, 0.0)
    return float(pieces[~inside].sum() + np.sum(dur * rates))


def _clean_breakpoints(
    t: NDArray[np.float64], x: NDArray[np.float64], params: SystemParams | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Snap times into ``[0, T]``, drop negligible steps, merge collinear segments.

    A step is negligible when it lasts at most ``1e-12 T`` and moves at most ``1e-12``
    of the scenario's length scale (rounding debris such as a last breakpoint one
    float step past ``T`` or a 1e-15 s piece between two hovers); the first and the
    last point are always kept, so ``x(0)`` and ``x(T)`` are exact. Steps that are
    short in time but long in space are kept: they are speed violations, for
    :func:`ipsac.validate` to report.
    """
    if params is not None and t.size:
        T = params.duration
        # Rounding debris only: anything further outside [0, T] is left for validate.
        snap = 1e-12 * T
        t = t.copy()
        t[(t > T) & (t <= T + snap)] = T
        t[(t < 0) & (t >= -snap)] = 0.0
        t_tol = snap
        x_tol = 1e-12 * max(1.0, float(np.max(np.abs(x))), params.altitude, params.target_distance)
    else:
        t_tol = x_tol = 0.0
    if t.size <= 1:
        return t, x
    dt, dx = np.diff(t), np.abs(np.diff(x))
    tiny = ((dt <= t_tol) & (dx <= x_tol)) | (dt == 0)  # zero-length steps: always dropped
    keep = np.concatenate([[True], ~tiny])
    if not keep[-1]:
        # The step into the last point is negligible: keep the last point (x(T) exact)
        # and drop the previous kept one instead, unless that is the first point.
        prev = np.flatnonzero(keep[:-1])[-1]
        keep[-1] = True
        if prev > 0:
            keep[prev] = False
    t, x = t[keep], x[keep]
    if t.size <= 2:
        return t, x
    dt = np.diff(t)
    if np.any(dt <= 0):  # not a trajectory (times decrease): leave it for validate
        return t, x
    vel = np.diff(x) / dt
    scale = max(1.0, float(np.max(np.abs(vel))))
    same = np.abs(np.diff(vel)) <= 1e-12 * scale
    inner = np.concatenate([[True], ~same, [True]])
    return t[inner], x[inner]


def plan_breakpoints(
    params: SystemParams, xs: ArrayLike, ts: ArrayLike, start: float, end: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Trajectory of a sensing plan: hover ``tau0`` at ``(xs[l], ts[l])``, optimal MRT
    flights (:func:`ipsac.letter.flight.connection_breakpoints`) in between, from ``start`` at
    0 to ``end`` at ``T``. Returns breakpoints ``(t, x)`` before cleaning."""
    xs = np.asarray(xs, dtype=float)
    ts = np.asarray(ts, dtype=float)
    tau0 = params.sensing_time
    a = np.concatenate([[start], xs])
    b = np.concatenate([xs, [end]])
    ta = np.concatenate([[0.0], ts + tau0])
    tb = np.concatenate([ts, [params.duration]])
    s, x = connection_breakpoints(params, a, b, np.maximum(tb - ta, 0.0))
    t = ta[:, None] + s
    t[:, -1] = tb  # exact instants at the sensing starts and at T
    return t.ravel(), x.ravel()
