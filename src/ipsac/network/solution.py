"""NetworkSolution: one position, user, target, precoder and rate per slot; JSON round trip."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import ParameterError
from ipsac.network import model
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import Schedule, evaluate_schedule, schedule

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["NetworkSolution", "jsonable"]


def jsonable(obj: Any) -> Any:
    """Strict-JSON copy of ``obj``: numpy values to Python, NaN and infinities to None."""
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj


def _frozen(a: ArrayLike, dtype) -> NDArray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


def _exact(name: str, arr: NDArray, dtype) -> NDArray:
    """``arr`` as ``dtype``, refusing what the cast would change: a fraction, a bool or a
    non-finite value as an index, an imaginary part as a real."""
    if dtype is int and arr.size and not np.issubdtype(arr.dtype, np.integer):
        flat = arr.ravel()
        bad = np.zeros(1, dtype=int)  # not real numbers at all: report the first
        if np.issubdtype(arr.dtype, np.floating):
            bad = np.flatnonzero(~np.isfinite(flat) | (flat != np.round(flat)))
        if bad.size:
            raise ParameterError(
                f"{name}: got {flat[bad[0]].item()!r}; indices must be integers "
                "(0-based, -1 for none)"
            )
    if dtype is float and np.iscomplexobj(arr) and np.any(arr.imag != 0):
        raise ParameterError(f"{name}: got complex values; must be real")
    return _frozen(arr, dtype)


@dataclass(frozen=True)
class NetworkSolution:
    """A solution of (J-12): trajectory, schedule and precoders, slot by slot.

    Attributes
    ----------
    scenario : Scenario
    scheme : str
        Name of the scheme that produced it (a key of ``ipsac.network.SCHEMES``).
    q : ndarray, shape (N, 2)
        UAV position in each slot [m]; ``q[0] = q_I``, ``q[N-1] = q_F``.
    user, target : ndarray of int, shape (N,)
        Served user and sensed target per slot (0-based), -1 for none.
    precoder : ndarray, shape (N, M), complex
        Transmit precoder per slot [sqrt(W)]; flat index ``m_x M_y + m_y``.
    rate : ndarray, shape (N,)
        Reported rate per slot [bit/s/Hz].
    info : dict
        Scheme-specific diagnostics (iterations, ``seconds``, ...). JSON-able values.
    certificate : dict or None
        ``{"upper_bound": float, "gap": float}`` from a bound, if any.
    """

    scenario: Scenario
    scheme: str
    q: NDArray[np.float64]
    user: NDArray[np.int_]
    target: NDArray[np.int_]
    precoder: NDArray[np.complex128]
    rate: NDArray[np.float64]
    info: dict[str, Any] = field(default_factory=dict)
    certificate: dict[str, float] | None = None

    def __post_init__(self) -> None:
        sc = self.scenario
        if not isinstance(sc, Scenario):
            raise ParameterError(f"scenario: expected a Scenario, got {type(sc).__name__}")
        n, m = sc.num_slots, sc.antennas

        def set_(name: str, value: Any) -> None:  # a frozen dataclass sets its own fields
            object.__setattr__(self, name, value)

        shapes = {
            "q": ((n, 2), float),
            "user": ((n,), int),
            "target": ((n,), int),
            "precoder": ((n, m), complex),
            "rate": ((n,), float),
        }
        for name, (shape, dtype) in shapes.items():
            try:
                arr = np.asarray(getattr(self, name))
            except (TypeError, ValueError) as exc:  # ragged nested lists
                raise ParameterError(f"{name}: not an array of shape {shape} ({exc})") from exc
            if arr.shape != shape:
                raise ParameterError(
                    f"{name}: expected shape {shape} for this scenario, got {arr.shape}"
                )
            try:
                set_(name, _exact(name, arr, dtype))
            except (TypeError, ValueError) as exc:
                if isinstance(exc, ParameterError):
                    raise
                raise ParameterError(f"{name}: not numbers of shape {shape} ({exc})") from exc
        set_("info", dict(self.info or {}))
        if self.certificate is not None:
            set_(
                "certificate",
                {
                    str(k): v if isinstance(v, str) else float(v)  # a note stays text
                    for k, v in dict(self.certificate).items()
                },
            )

    # ----------------------------------------------------------------- derived
    @property
    def average_rate(self) -> float:
        """Time-average sum rate ``(1/N) sum_n R[n]`` [bit/s/Hz] (objective of J-12)."""
        return float(np.mean(self.rate))

    @property
    def user_frame_rates(self) -> NDArray[np.float64]:
        """``(1/N_L) sum_{n in frame l} alpha_k[n] R[n]``, shape (L, K) [bit/s/Hz] (J-12c)."""
        sc = self.scenario
        served = (self.user[:, None] == np.arange(sc.num_users)) * self.rate[:, None]
        return (
            served.reshape(sc.num_frames, sc.slots_per_frame, sc.num_users).sum(axis=1)
            / sc.slots_per_frame
        )

    @property
    def schedule_gap(self) -> float:
        """Relative optimality gap of the exact scheduling (``info["scheduling_mip_gap"]``;
        0 when proved optimal or when the scheme scheduled itself)."""
        return float(self.info.get("scheduling_mip_gap", 0.0) or 0.0)

    @property
    def sensing_slots(self) -> NDArray[np.int_]:
        """Indices of the slots that sense a target, shape (L J,)."""
        return np.flatnonzero(self.target >= 0)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_schedule(
        cls,
        sc: Scenario,
        scheme: str,
        q: ArrayLike,
        sched: Schedule,
        info: dict[str, Any] | None = None,
        certificate: dict[str, float] | None = None,
    ) -> NetworkSolution:
        """Assemble a solution from a trajectory and a schedule: Proposition 1 precoders
        (MRT in communication-only slots, MRT toward the target in sensing-only slots,
        zero in idle slots) and the schedule's rates."""
        q = np.asarray(q, dtype=float)
        w = model.slot_precoders(sc, q, sched.user, sched.target)
        info = dict(info or {})
        if sched.method and sched.method[0] != "given":  # exact scheduling: its proved gap
            info.setdefault("scheduling_mip_gap", sched.mip_gap)
        return cls(sc, scheme, q, sched.user, sched.target, w, sched.rate, info, certificate)

    @classmethod
    def from_trajectory(
        cls,
        sc: Scenario,
        scheme: str,
        q: ArrayLike,
        info: dict[str, Any] | None = None,
        *,
        own_schedule: tuple[ArrayLike, ArrayLike] | None = None,
        certificate: dict[str, float] | None = None,
    ) -> NetworkSolution:
        """Exactly schedule the trajectory ``q`` (:func:`ipsac.network.schedule.schedule`)
        and build the solution.

        Parameters
        ----------
        sc : Scenario
        scheme : str
        q : array_like, shape (N, 2)
        info : dict, optional
            The scheme's diagnostics; ``scheduling_seconds``, ``scheduling_methods``
            are added.
        own_schedule : (user, target), optional
            The scheme's own scheduling for ``q``. Then ``info`` also records its
            average rate (``own_schedule_rate``) and what exact scheduling adds
            (``scheduling_gain`` = exact - own, >= 0 up to the MILP gap).

        Raises
        ------
        InfeasibleError
            If ``q`` admits no feasible schedule.
        """
        q = np.asarray(q, dtype=float)
        info = dict(info or {})
        sched = schedule(sc, q)
        info["scheduling_seconds"] = sched.seconds
        info["scheduling_methods"] = list(sched.method)
        info["scheduling_mip_gap"] = sched.mip_gap
        if own_schedule is not None:
            own = evaluate_schedule(sc, q, *own_schedule)
            info["own_schedule_rate"] = own.average_rate
            info["scheduling_gain"] = sched.average_rate - own.average_rate
        return cls.from_schedule(sc, scheme, q, sched, info, certificate)

    # ----------------------------------------------------------------- drawing
    def plot(self, path: str | PathLike[str] | None = None) -> Figure:
        """:func:`ipsac.network.plotting.plot_network_solution` of this solution: the Figure."""
        from ipsac.network.plotting import plot_network_solution  # matplotlib's gate

        return plot_network_solution(self, path)

    def animate(self, path: str | PathLike[str], **kwargs: Any) -> Path:
        """:func:`ipsac.network.animate.animate_network_solution` of this solution: the
        GIF (or MP4) written to ``path``."""
        from ipsac.network.animate import animate_network_solution  # matplotlib's gate

        return animate_network_solution(self, path, **kwargs)

    # -------------------------------------------------------------------- JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``scheme``, ``scenario`` (every field), ``average_rate``, ``slots``
        {``q``, ``user``, ``target``, ``precoder`` {``re``, ``im``}, ``rate``},
        ``user_frame_rates``, ``info`` and ``certificate`` when present."""
        out = {
            "scheme": self.scheme,
            "scenario": self.scenario.to_dict(),
            "average_rate": self.average_rate,
            "slots": {
                "q": self.q.tolist(),
                "user": self.user.tolist(),
                "target": self.target.tolist(),
                "precoder": {"re": self.precoder.real.tolist(), "im": self.precoder.imag.tolist()},
                "rate": self.rate.tolist(),
            },
            "user_frame_rates": self.user_frame_rates.tolist(),
            "schedule_gap": self.schedule_gap,
            "info": jsonable(self.info),
        }
        if self.certificate is not None:
            out["certificate"] = jsonable(self.certificate)
        return out

    def to_json(self, **kwargs: Any) -> str:
        """``json.dumps(self.to_dict())`` (strict JSON, floats exact)."""
        return json.dumps(self.to_dict(), allow_nan=False, **kwargs)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NetworkSolution:
        """Inverse of :meth:`to_dict` (extra keys such as ``validation`` are ignored)."""
        if not isinstance(data, dict):
            raise ParameterError(
                f"solution: expected a mapping (the JSON object of to_dict), got "
                f"{type(data).__name__}"
            )
        try:
            sc = Scenario.from_dict(data["scenario"])
            slots = data["slots"]
            shape = (sc.num_slots, sc.antennas)
            parts = {k: np.asarray(slots["precoder"][k], dtype=float) for k in ("re", "im")}
            for k, part in parts.items():  # each part on its own: re + 1j im would broadcast
                if part.shape != shape:
                    raise ParameterError(
                        f"precoder: {k} has shape {part.shape}; expected {shape} for this "
                        "scenario (one row of M antennas per slot)"
                    )
            return cls(
                sc,
                str(data["scheme"]),
                np.asarray(slots["q"], dtype=float),
                np.asarray(slots["user"]),
                np.asarray(slots["target"]),
                parts["re"] + 1j * parts["im"],
                np.asarray(slots["rate"], dtype=float),
                dict(data.get("info") or {}),
                data.get("certificate"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(
                f"solution: malformed solution data ({type(exc).__name__}: {exc})"
            ) from exc

    @classmethod
    def from_json(cls, text: str) -> NetworkSolution:
        """Inverse of :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"solution: not valid JSON: {exc}") from exc
        return cls.from_dict(data)
