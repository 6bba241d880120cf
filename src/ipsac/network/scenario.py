"""The network scenario: K users, J targets, a planar array, one frozen dataclass.

Defaults are those of Section V of Meng et al., "Throughput Maximization for
UAV-Enabled Integrated Periodic Sensing and Communication" (IEEE TWC, 2023), with
the user, target, start and end coordinates *assumed* (the journal draws them but
does not print them; see ``docs/theory/network.md``). Values are validated once, here;
the kernels of :mod:`ipsac.network.model` trust them. Besides the model's own
constraints every field has generous physical bounds (:data:`BOUNDS`), and the sizes
K, J, M and N are bounded so that no scheme's arrays grow without limit; implausible
values that are still valid (an altitude under 1 m, ``beta0_db`` above 0, ``noise_db``
above -30) give a :class:`~ipsac.core.errors.PlausibilityWarning`. dB values are converted
by the properties.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.beamforming import FEASIBLE_RTOL
from ipsac.core.errors import ParameterError, PlausibilityWarning
from ipsac.core.paramset import ParameterSet, check_range, checked_init

__all__ = ["Scenario", "BOUNDS", "MAX_SLOT_ANTENNAS", "MAX_SLOT_PAIRS"]

#: Allowed ranges, ``name -> (low, high)``, inclusive (the positive fields, whose low
#: is 0, exclude it). Field names bound the field (``users``, ``targets``, ``start``,
#: ``end``: every coordinate); ``num_users`` (K), ``num_targets`` (J) and ``num_slots``
#: (N) bound derived sizes. Generous: no physical scenario of the model needs to
#: exceed them; beyond them the numerics overflow (``10**(beta0_db/10)``,
#: ``d**pathloss_exponent``) or the arrays of the schemes outgrow any memory (the
#: optimal scheme's and the bound's DPs keep ``2**J`` sets of targets per cell).
BOUNDS: dict[str, tuple[float, float]] = {
    "users": (-1e6, 1e6),  # [m], every coordinate: 1000 km
    "targets": (-1e6, 1e6),  # [m]
    "start": (-1e6, 1e6),  # [m]
    "end": (-1e6, 1e6),  # [m]
    "num_users": (1, 64),  # K
    "num_targets": (1, 16),  # J
    "antennas_x": (1, 64),  # M_x (M = M_x M_y <= 4096, as the letter's ULA)
    "antennas_y": (1, 64),  # M_y
    "altitude": (0.0, 1e5),  # [m], up to 100 km
    "max_power": (0.0, 1e6),  # [W]
    "beta0_db": (-200.0, 50.0),  # [dB]
    "noise_db": (-300.0, 50.0),  # [dB]
    "gain_threshold": (0.0, 1e12),  # linear
    "min_rate": (0.0, 1e3),  # [bit/s/Hz]
    "duration": (0.0, 1e6),  # [s], up to 11.6 days
    "frame_length": (0.0, 1e6),  # [s]
    "slot": (1e-6, 1e6),  # [s]
    "max_speed": (0.0, 1e4),  # [m/s]
    "pathloss_exponent": (0.0, 10.0),  # free space 2, the journal's Fig. 9: 4
    "num_slots": (1, 100_000),  # N
}
#: Largest ``N M``: every solution holds an (N, M) complex precoder array (16 bytes an entry).
MAX_SLOT_ANTENNAS = 10_000_000
#: Largest ``N K J``: the rates of every (slot, user, target), float64 (8 bytes an entry).
MAX_SLOT_PAIRS = 10_000_000
# Below these a value is valid but likely a mistake of units or sign (PlausibilityWarning).
_PLAUSIBLE_ALTITUDE = 1.0  # [m]
_PLAUSIBLE_BETA0_DB = 0.0  # [dB]: a channel gain above 1 at 1 m
_PLAUSIBLE_NOISE_DB = -30.0  # [dB]: a receiver noise of 1 mW

# Relative tolerance for "T is a whole number of frames" and "a frame is a whole
# number of slots", and for "q_F is reachable from q_I in time".
_MULTIPLE_RTOL = 1e-9

Point = tuple[float, float]

_DEFAULT_USERS: tuple[Point, ...] = ((250.0, 400.0), (350.0, 450.0), (450.0, 450.0), (550.0, 400.0))
_DEFAULT_TARGETS: tuple[Point, ...] = (
    (320.0, 160.0),
    (360.0, 120.0),
    (440.0, 120.0),
    (480.0, 160.0),
)


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _point(name: str, value: Any, field: str | None = None) -> Point:
    if (
        isinstance(value, (str, bytes))
        or not isinstance(value, (Sequence, np.ndarray))
        or len(value) != 2
        or not all(_is_real(v) and math.isfinite(float(v)) for v in value)
    ):
        raise ParameterError(
            f"{name}: got {value!r}; must be a point [x, y] of two finite numbers in m"
        )
    lo, hi = BOUNDS[field or name]
    if not all(lo <= float(v) <= hi for v in value):
        raise ParameterError(
            f"{name}: got {list(value)!r}; every coordinate must lie in [{lo:g}, {hi:g}] m "
            "(ipsac.network.BOUNDS: generous physical bounds): move the point, "
            "or shift the whole scenario nearer the origin"
        )
    return (float(value[0]), float(value[1]))


def _points(name: str, value: Any, count: str) -> tuple[Point, ...]:
    if (
        isinstance(value, (str, bytes))
        or not isinstance(value, (Sequence, np.ndarray))
        or len(value) < 1
    ):
        raise ParameterError(
            f"{name}: got {value!r}; must be a non-empty list of points "
            f"[[x1, y1], [x2, y2], ...] in m"
        )
    most = int(BOUNDS[count][1])
    if len(value) > most:
        raise ParameterError(
            f"{name}: got {len(value)} points; at most {most} are allowed "
            f"(ipsac.network.BOUNDS[{count!r}]): give fewer {name}"
        )
    return tuple(_point(f"{name}[{i}]", v, name) for i, v in enumerate(value))


def _check_range(name: str, value: float, *, open_low: bool) -> None:
    check_range(name, value, BOUNDS, "ipsac.network.BOUNDS", open_low=open_low)


@checked_init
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
        sensed from any position, an end that cannot be reached in time, an unknown
        argument. Every field has generous physical bounds (:data:`BOUNDS`: every
        coordinate within 1000 km, H <= 100 km, P_max <= 1 MW, beta0 in [-200, 50] dB,
        sigma^2 in [-300, 50] dB, a <= 10, V_max <= 10 km/s, ...), and the sizes are
        bounded: K <= 64, J <= 16, M_x, M_y <= 64, N <= 100,000,
        ``N M <= MAX_SLOT_ANTENNAS`` and ``N K J <= MAX_SLOT_PAIRS`` (1e7 each).

    Warns
    -----
    PlausibilityWarning
        An altitude under 1 m, ``beta0_db`` above 0 or ``noise_db`` above -30: valid,
        but likely a mistake of units or sign (:meth:`implausible` lists them).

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
        self._check_fields()
        self._check_sizes()
        self._check_feasible()
        for text in self.implausible():
            warnings.warn(text, PlausibilityWarning, stacklevel=5)  # at the Scenario(...) call

    def _check_fields(self) -> None:
        """Types and :data:`BOUNDS` of every field, each on its own."""

        def set_(name: str, value: Any) -> None:  # a frozen dataclass sets its own fields
            object.__setattr__(self, name, value)

        set_("users", _points("users", self.users, "num_users"))
        set_("targets", _points("targets", self.targets, "num_targets"))
        for name in ("antennas_x", "antennas_y"):
            m, most = getattr(self, name), int(BOUNDS[name][1])
            if _is_real(m) and math.isfinite(m) and float(m).is_integer() and 1 <= m <= most:
                set_(name, int(m))
            else:
                raise ParameterError(f"{name}: got {m!r}; must be an integer in [1, {most}]")
        positive = (
            "altitude",
            "max_power",
            "duration",
            "frame_length",
            "slot",
            "max_speed",
            "pathloss_exponent",
        )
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
        for name in positive + ("beta0_db", "noise_db", "min_rate"):
            _check_range(
                name, getattr(self, name), open_low=name in positive and BOUNDS[name][0] == 0
            )
        set_("gain_threshold", self._thresholds_field(self.gain_threshold))
        set_("start", _point("start", self.start))
        set_("end", _point("end", self.end))

    def _check_sizes(self) -> None:
        """Whole numbers of frames and slots, and the sizes N, N M and N K J."""
        frames = self.duration / self.frame_length
        if abs(frames - round(frames)) > _MULTIPLE_RTOL * max(1.0, frames) or round(frames) < 1:
            raise ParameterError(
                f"duration: got {self.duration!r}; must be a whole number of frames "
                f"(frame_length = {self.frame_length!r} s): change duration or frame_length"
            )
        slots = self.frame_length / self.slot
        if abs(slots - round(slots)) > _MULTIPLE_RTOL * max(1.0, slots) or round(slots) < 1:
            raise ParameterError(
                f"frame_length: got {self.frame_length!r}; must be a whole number of slots "
                f"(slot = {self.slot!r} s): change frame_length or slot"
            )
        n, most = round(frames) * round(slots), int(BOUNDS["num_slots"][1])
        if n > most:
            raise ParameterError(
                f"slot: duration {self.duration:g} s in slots of {self.slot:g} s gives N = {n} slots; at "
                f"most {most} are allowed (ipsac.network.BOUNDS['num_slots']): lengthen slot or "
                "shorten duration"
            )
        if n * self.antennas > MAX_SLOT_ANTENNAS:
            raise ParameterError(
                f"antennas_x: N M = {n} slots x {self.antennas} antennas = {n * self.antennas} precoder "
                f"entries; at most {MAX_SLOT_ANTENNAS} are allowed (ipsac.network.MAX_SLOT_ANTENNAS): "
                "fewer antennas, or fewer slots (lengthen slot or shorten duration)"
            )
        pairs = n * self.num_users * self.num_targets
        if pairs > MAX_SLOT_PAIRS:
            raise ParameterError(
                f"users: N K J = {n} slots x {self.num_users} users x {self.num_targets} targets = {pairs} "
                f"rates; at most {MAX_SLOT_PAIRS} are allowed (ipsac.network.MAX_SLOT_PAIRS): fewer "
                "users or targets, or fewer slots (lengthen slot or shorten duration)"
            )
        if self.slots_per_frame < self.num_targets:
            raise ParameterError(
                f"frame_length: {self.frame_length!r} s holds {self.slots_per_frame} slot(s) but there "
                f"are {self.num_targets} targets, each sensed in its own slot of every frame: "
                "lengthen frame_length or shorten slot"
            )

    def _check_feasible(self) -> None:
        """Every target sensible from above, and ``end`` reachable from ``start``."""
        # A target is sensible somewhere iff it is from directly above: Gamma H^a <= M P.
        budget = self.antennas * self.max_power
        above = self.thresholds * self.altitude**self.pathloss_exponent / budget
        bad = np.flatnonzero(above > 1.0 + FEASIBLE_RTOL)
        if bad.size:
            j = int(bad[0])
            limit = budget / self.altitude**self.pathloss_exponent
            raise ParameterError(
                f"gain_threshold: {self.thresholds[j]:.6g} for target {j + 1} (of {self.num_targets}) cannot "
                f"be met from any position (even directly above it, M*P_max/H^a = {limit:.6g}): lower "
                f"gain_threshold below {limit:.6g}, or lower altitude, or raise max_power or the antennas"
            )
        dist = math.dist(self.start, self.end)
        reach = self.step * (self.num_slots - 1)
        if dist > reach * (1.0 + _MULTIPLE_RTOL) + 1e-9:
            raise ParameterError(
                f"end: {list(self.end)} is {dist:.6g} m from start {list(self.start)} but the UAV "
                f"can fly at most {reach:.6g} m in {self.num_slots - 1} moves of {self.step:.6g} m: "
                "move end closer, or raise duration or max_speed"
            )

    def implausible(self) -> tuple[str, ...]:
        """Why a valid value is likely a mistake of units or sign, one message per field
        (empty if none); each is also a :class:`PlausibilityWarning` at construction."""
        found = []
        if self.altitude < _PLAUSIBLE_ALTITUDE:
            found.append(
                f"altitude {self.altitude:g} m is under {_PLAUSIBLE_ALTITUDE:g} m: km given for m?"
            )
        if self.beta0_db > _PLAUSIBLE_BETA0_DB:
            found.append(
                f"beta0_db {self.beta0_db:g} dB is above {_PLAUSIBLE_BETA0_DB:g} dB (a channel gain "
                "above 1 at 1 m): sign dropped (the journal's -30 dB)?"
            )
        if self.noise_db > _PLAUSIBLE_NOISE_DB:
            found.append(
                f"noise_db {self.noise_db:g} dB is above {_PLAUSIBLE_NOISE_DB:g} dB (a noise power of "
                f"{self.noise_power:.3g} W): sign dropped (the journal's -100 dB)?"
            )
        return tuple(found)

    def _thresholds_field(self, value: Any) -> float | tuple[float, ...]:
        hi = BOUNDS["gain_threshold"][1]
        if _is_real(value):
            if not math.isfinite(float(value)) or not 0 <= value <= hi:
                raise ParameterError(
                    f"gain_threshold: got {value!r}; must be a finite number in [0, {hi:g}] "
                    "(ipsac.network.BOUNDS)"
                )
            return float(value)
        j = len(self.targets)
        if (
            isinstance(value, (str, bytes))
            or not isinstance(value, (Sequence, np.ndarray))
            or len(value) != j
            or not all(_is_real(v) and math.isfinite(float(v)) and 0 <= v <= hi for v in value)
        ):
            raise ParameterError(
                f"gain_threshold: got {value!r}; must be a number in [0, {hi:g}] or a list "
                f"of {j} such numbers (one per target; ipsac.network.BOUNDS)"
            )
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
        return np.broadcast_to(
            np.asarray(self.gain_threshold, dtype=float), (self.num_targets,)
        ).copy()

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
