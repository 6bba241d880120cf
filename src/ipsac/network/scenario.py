"""The network scenario: K users, J targets, a planar array, one frozen dataclass.

Defaults are those of Section V of Meng et al., "Throughput Maximization for
UAV-Enabled Integrated Periodic Sensing and Communication" (IEEE TWC, 2023), with
the user, target, start and end coordinates *assumed* (the journal draws them but
does not print them; see ``docs/network.md``). Values are validated once, here;
the kernels of :mod:`ipsac.network.model` trust them. dB values are converted by
the properties.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..beamforming import FEASIBLE_RTOL
from ..errors import ParameterError
from ..paramset import ParameterSet

__all__ = ["Scenario"]

# Relative tolerance for "T is a whole number of frames" and "a frame is a whole
# number of slots", and for "q_F is reachable from q_I in time".
_MULTIPLE_RTOL = 1e-9

Point = tuple[float, float]

_DEFAULT_USERS: tuple[Point, ...] = ((250.0, 400.0), (350.0, 450.0), (450.0, 450.0), (550.0, 400.0))
_DEFAULT_TARGETS: tuple[Point, ...] = ((320.0, 160.0), (360.0, 120.0), (440.0, 120.0), (480.0, 160.0))


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _point(name: str, value: Any) -> Point:
    if (isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray))
            or len(value) != 2 or not all(_is_real(v) and math.isfinite(float(v)) for v in value)):
        raise ParameterError(f"{name}: got {value!r}; must be a point [x, y] of two finite numbers in m")
    return (float(value[0]), float(value[1]))


def _points(name: str, value: Any) -> tuple[Point, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) < 1:
        raise ParameterError(f"{name}: got {value!r}; must be a non-empty list of points "
                             f"[[x1, y1], [x2, y2], ...] in m")
    return tuple(_point(f"{name}[{i}]", v) for i, v in enumerate(value))


@dataclass(frozen=True)
class Scenario(ParameterSet):
    """A network IPSAC scenario (journal Section II); all lengths in m, times in s.

    Parameters
    ----------
    users : sequence of (x, y)
        Ground positions ``u_k`` of the K >= 1 single-antenna users [m].
    targets : sequence of (x, y)
        Ground positions ``v_j`` of the J >= 1 sensing targets [m].
    antennas_x, antennas_y : int
        Elements ``M_x``, ``M_y`` >= 1 of the uniform planar array (half-wave
        spacing, parallel to the ground); ``M = M_x M_y``. ``M_y = 1`` is a ULA along x.
    altitude : float
        Flight altitude ``H`` [m], > 0.
    max_power : float
        Transmit power budget ``P_max`` [W], > 0 (J-12d).
    beta0_db, noise_db : float
        Channel power gain at 1 m ``beta0`` and noise power ``sigma^2`` [dB].
    gain_threshold : float or sequence of float
        Sensing threshold ``Gamma_j`` >= 0 of (J-12a): ``|a(q, v_j)^H w|^2 / d_j^a >= Gamma_j``.
        One value for every target, or one per target. The journal's "6e^-5" is 6e-5.
    min_rate : float
        Per-user per-frame QoS ``R_th`` >= 0 [bit/s/Hz] (J-12c).
    duration : float
        Flight time ``T`` [s], a whole number ``L`` of frames.
    frame_length : float
        ISAC frame (sensing period) ``T_L`` [s], a whole number ``N_L`` of slots, ``N_L >= J``.
    slot : float
        Slot length ``dt`` [s], > 0; the UAV position is constant within a slot.
    max_speed : float
        ``V_max`` [m/s], > 0 (J-12e: ``||q[n] - q[n-1]|| <= V_max dt``).
    start, end : (x, y)
        ``q_I = q[1]`` and ``q_F = q[N]`` [m] (J-12f); ``end`` must be reachable
        from ``start`` in ``N - 1`` moves.
    pathloss_exponent : float
        Sensing path-loss exponent ``a`` > 0 in ``d_j^a`` (2 by default; the
        journal's Fig. 9 uses 4).

    Raises
    ------
    ParameterError
        Naming the field, the value and what to change: wrong type or range, a
        duration that is not a whole number of frames, a frame that is not a whole
        number of slots or has fewer slots than targets, a target that cannot be
        sensed from any position, an end that cannot be reached in time.

    Examples
    --------
    >>> sc = Scenario()
    >>> sc.num_slots, sc.num_frames, sc.slots_per_frame, sc.antennas
    (320, 4, 80, 16)
    >>> Scenario.from_dict({"users": [[0, 0]], "targets": [[100, 0]]}).num_users
    1
    """

    users: tuple[Point, ...] = _DEFAULT_USERS
    targets: tuple[Point, ...] = _DEFAULT_TARGETS
    antennas_x: int = 4
    antennas_y: int = 4
    altitude: float = 40.0
    max_power: float = 0.1
    beta0_db: float = -30.0
    noise_db: float = -100.0
    gain_threshold: float | tuple[float, ...] = 6e-5
    min_rate: float = 0.25
    duration: float = 80.0
    frame_length: float = 20.0
    slot: float = 0.25
    max_speed: float = 30.0
    start: Point = (270.0, 200.0)
    end: Point = (530.0, 200.0)
    pathloss_exponent: float = 2.0

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("users", _points("users", self.users))
        set_("targets", _points("targets", self.targets))
        for name in ("antennas_x", "antennas_y"):
            m = getattr(self, name)
            if _is_real(m) and math.isfinite(m) and float(m).is_integer() and m >= 1:
                set_(name, int(m))
            else:
                raise ParameterError(f"{name}: got {m!r}; must be an integer >= 1")
        positive = ("altitude", "max_power", "duration", "frame_length", "slot", "max_speed",
                    "pathloss_exponent")
        for name in positive + ("beta0_db", "noise_db", "min_rate"):
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(float(value)):
                raise ParameterError(f"{name}: got {value!r}; must be a finite real number")
            value = float(value)
            if name in positive and value <= 0:
                raise ParameterError(f"{name}: got {value!r}; must be > 0")
            set_(name, value)
        if self.min_rate < 0:
            raise ParameterError(f"min_rate: got {self.min_rate!r}; must be >= 0 bit/s/Hz")
        set_("gain_threshold", self._thresholds_field(self.gain_threshold))
        set_("start", _point("start", self.start))
        set_("end", _point("end", self.end))

        frames = self.duration / self.frame_length
        if abs(frames - round(frames)) > _MULTIPLE_RTOL * max(1.0, frames) or round(frames) < 1:
            raise ParameterError(
                f"duration: got {self.duration!r}; must be a whole number of frames "
                f"(frame_length = {self.frame_length!r} s): change duration or frame_length")
        slots = self.frame_length / self.slot
        if abs(slots - round(slots)) > _MULTIPLE_RTOL * max(1.0, slots) or round(slots) < 1:
            raise ParameterError(
                f"frame_length: got {self.frame_length!r}; must be a whole number of slots "
                f"(slot = {self.slot!r} s): change frame_length or slot")
        if self.slots_per_frame < self.num_targets:
            raise ParameterError(
                f"frame_length: {self.frame_length!r} s holds {self.slots_per_frame} slot(s) but there "
                f"are {self.num_targets} targets, each sensed in its own slot of every frame: "
                "lengthen frame_length or shorten slot")
        # A target is sensible somewhere iff it is from directly above: Gamma H^a <= M P.
        budget = self.antennas * self.max_power
        above = self.thresholds * self.altitude**self.pathloss_exponent / budget
        bad = np.flatnonzero(above > 1.0 + FEASIBLE_RTOL)
        if bad.size:
            j = int(bad[0])
            limit = budget / self.altitude**self.pathloss_exponent
            raise ParameterError(
                f"gain_threshold: {self.thresholds[j]:.6g} for target {j} cannot be met from any position "
                f"(even directly above it, M*P_max/H^a = {limit:.6g}): lower gain_threshold below "
                f"{limit:.6g}, or lower altitude, or raise max_power or the antennas")
        dist = math.dist(self.start, self.end)
        reach = self.step * (self.num_slots - 1)
        if dist > reach * (1.0 + _MULTIPLE_RTOL) + 1e-9:
            raise ParameterError(
                f"end: {list(self.end)} is {dist:.6g} m from start {list(self.start)} but the UAV "
                f"can fly at most {reach:.6g} m in {self.num_slots - 1} moves of {self.step:.6g} m: "
                "move end closer, or raise duration or max_speed")

    def _thresholds_field(self, value: Any) -> float | tuple[float, ...]:
        if _is_real(value):
            if not math.isfinite(float(value)) or value < 0:
                raise ParameterError(f"gain_threshold: got {value!r}; must be a finite number >= 0")
            return float(value)
        j = len(self.targets)
        if (isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray))
                or len(value) != j
                or not all(_is_real(v) and math.isfinite(float(v)) and v >= 0 for v in value)):
            raise ParameterError(f"gain_threshold: got {value!r}; must be a number >= 0 or a list of "
                                 f"{j} numbers >= 0 (one per target)")
        return tuple(float(v) for v in value)

    # ----------------------------------------------------------- derived quantities
    @property
    def user_xy(self) -> NDArray[np.float64]:
        """User positions ``u_k``, shape (K, 2) [m]."""
        return np.array(self.users, dtype=float).reshape(-1, 2)

    @property
    def target_xy(self) -> NDArray[np.float64]:
        """Target positions ``v_j``, shape (J, 2) [m]."""
        return np.array(self.targets, dtype=float).reshape(-1, 2)

    @property
    def start_xy(self) -> NDArray[np.float64]:
        """``q_I``, shape (2,) [m]."""
        return np.array(self.start, dtype=float)

    @property
    def end_xy(self) -> NDArray[np.float64]:
        """``q_F``, shape (2,) [m]."""
        return np.array(self.end, dtype=float)

    @property
    def thresholds(self) -> NDArray[np.float64]:
        """``Gamma_j`` per target, shape (J,)."""
        return np.broadcast_to(np.asarray(self.gain_threshold, dtype=float), (self.num_targets,)).copy()

    @property
    def num_users(self) -> int:
        """K."""
        return len(self.users)

    @property
    def num_targets(self) -> int:
        """J."""
        return len(self.targets)

    @property
    def antennas(self) -> int:
        """``M = M_x M_y``."""
        return self.antennas_x * self.antennas_y

    @property
    def num_slots(self) -> int:
        """``N = T / dt``."""
        return self.num_frames * self.slots_per_frame

    @property
    def slots_per_frame(self) -> int:
        """``N_L = T_L / dt``."""
        return int(round(self.frame_length / self.slot))

    @property
    def num_frames(self) -> int:
        """``L = T / T_L``."""
        return int(round(self.duration / self.frame_length))

    @property
    def step(self) -> float:
        """Largest move per slot ``V_max dt`` [m]."""
        return self.max_speed * self.slot

    @property
    def sensing_radius(self) -> NDArray[np.float64]:
        """Horizontal radius ``r_j`` [m] within which target j can be sensed, shape (J,).

        ``M P_max / d_j^a >= Gamma_j`` iff ``||q - v_j||^2 <= (M P_max / Gamma_j)^(2/a) - H^2``;
        ``inf`` where ``Gamma_j = 0`` (and where it is so small that the power overflows).
        """
        g = self.thresholds
        with np.errstate(divide="ignore", over="ignore"):
            reach = (self.antennas * self.max_power / g) ** (2.0 / self.pathloss_exponent)
        return np.sqrt(np.maximum(reach - self.altitude**2, 0.0))

    # ------------------------------------------------------------- construction
    # How ParameterSet's constructors and errors name this class's TOML table and fields.
    _TABLE = "scenario"
    _WHAT = "scenario"
    _UNKNOWN = "scenario field(s)"

    def to_dict(self) -> dict[str, Any]:
        """Every field by name, JSON-ready (points as lists); ``from_dict`` inverts it."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("users", "targets"):
                value = [list(p) for p in value]
            elif f.name in ("start", "end") or isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out
