"""Scenario parameters: one frozen dataclass with the paper's defaults.

The defaults are those of Section IV of Meng et al. (2022). Values are validated
once, here, at the edge; the numerical kernels downstream trust them. dB values
are converted to linear scale by the properties of :class:`SystemParams`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Any

from ipsac.core.errors import ParameterError
from ipsac.core.paramset import ParameterSet, check_range, checked_init

__all__ = ["SystemParams", "ARRAY_ORIENTATIONS", "BOUNDS", "MAX_FRAMES"]

#: Array orientations understood by the steering vector (see ``SystemParams.array``).
ARRAY_ORIENTATIONS = ("vertical", "horizontal")

# Relative tolerance for "T is an integer multiple of T_f".
_MULTIPLE_RTOL = 1e-9

#: Allowed ranges of the numeric fields, ``name -> (low, high)`` (inclusive; the
#: positive fields also exclude 0). Generous bounds that no physical scenario of the
#: model needs to exceed; beyond them the numerics overflow, run out of memory or
#: lose every digit, so they are errors rather than silent garbage.
BOUNDS: dict[str, tuple[float, float]] = {
    "antennas": (1, 4096),  # elements of the ULA
    "altitude": (0.0, 1e5),  # [m], up to 100 km
    "target_distance": (0.0, 1e6),  # [m], up to 1000 km
    "max_power": (0.0, 1e6),  # [W]
    "beta0_db": (-200.0, 50.0),  # [dB]
    "noise_db": (-300.0, 50.0),  # [dB]
    "gain_threshold": (0.0, 1e12),  # linear; above M P_max / H^2 nothing is feasible
    "duration": (0.0, 1e6),  # [s], up to 11.6 days
    "frame_length": (1e-3, 1e6),  # [s]
    "sensing_time": (1e-6, 1e6),  # [s], and <= frame_length
    "max_speed": (0.0, 1e4),  # [m/s]
    "start": (-1e6, 1e6),  # [m]
    "end": (-1e6, 1e6),  # [m]
}
#: Largest number of frames ``L = T / T_f``.
MAX_FRAMES = 100_000


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@checked_init
@dataclass(frozen=True)
class SystemParams(ParameterSet):
    """The UAV-enabled IPSAC scenario of Meng et al. (2022), Section II.

    Ground user at ``u = [0, 0]``, sensing target at ``v = [D, 0]``; the UAV flies
    along the x-axis at altitude ``H`` for ``T`` seconds and senses the target once
    per ISAC frame of length ``T_f`` for ``tau0`` seconds while hovering.

    Parameters
    ----------
    antennas : int
        Number of ULA elements ``M`` (half-wavelength spacing), >= 1.
    altitude : float
        UAV altitude ``H`` [m], > 0.
    target_distance : float
        Target position ``D`` on the x-axis [m], >= 0.
    max_power : float
        Transmit power budget ``P_max`` [W], > 0 (constraint P1b).
    beta0_db : float
        Channel power gain at 1 m, ``beta0`` [dB].
    noise_db : float
        Receiver noise power ``sigma^2`` [dB].
    gain_threshold : float
        Beam pattern gain threshold, the paper's ``Γ̃`` (constraint P1a:
        ``|a(x, v)^H w|^2 >= d_v^2 Γ̃``), >= 0. The paper's "6 × e^-5" is 6e-5.
    duration : float
        Flight duration ``T`` [s], > 0, an integer multiple of ``frame_length``.
    frame_length : float
        ISAC frame length ``T_f`` [s], > 0. Sensing frequency is ``1 / T_f``.
    sensing_time : float
        Sensing period ``tau0`` [s], ``0 < tau0 <= T_f``.
    max_speed : float
        Maximum UAV speed ``V_max`` [m/s], > 0 (constraint P1c).
    start : float or None
        Initial position ``x_I`` [m] (constraint P1d); ``None`` means the target's
        position ``D``.
    end : float or None
        Final position ``x_F`` [m] (constraint P1d); ``None`` means ``D``.
    array : {"vertical", "horizontal"}
        Array mounting. ``"vertical"`` (the paper's eq. 2 and the default): the
        element phase is ``pi * m * H / d``. ``"horizontal"``: ``pi * m * (p - x) / d``.

    Raises
    ------
    ParameterError
        If a value has the wrong type or lies outside its allowed range, or an
        argument is not a field. Besides the model's own constraints every numeric
        field has generous physical bounds (:data:`BOUNDS`: M <= 4096, H <= 100 km,
        |D|, |x_I|, |x_F| <= 1000 km, P_max <= 1 MW, beta0 in [-200, 50] dB,
        sigma^2 in [-300, 50] dB, T <= 1e6 s, T_f >= 1 ms, tau0 >= 1 us,
        V_max <= 10 km/s) and at most :data:`MAX_FRAMES` = 100,000 frames; beyond
        them the numerics overflow or lose every digit.

    Examples
    --------
    >>> p = SystemParams()
    >>> p.frames, round(p.gamma0)
    (100, 10000000)
    >>> SystemParams.from_dict({"frame_length": 2.0}).frames
    250
    """

    antennas: int = 10
    altitude: float = 50.0
    target_distance: float = 400.0
    max_power: float = 0.1
    beta0_db: float = -30.0
    noise_db: float = -100.0
    gain_threshold: float = 6e-5
    duration: float = 500.0
    frame_length: float = 5.0
    sensing_time: float = 0.1
    max_speed: float = 30.0
    start: float | None = None
    end: float | None = None
    array: str = field(default="vertical")

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        self._check_antennas()
        self._check_reals()
        self._check_endpoints()
        self._check_frames()
        if self.array not in ARRAY_ORIENTATIONS:
            raise ParameterError(
                f"array: got {self.array!r}; must be one of {', '.join(ARRAY_ORIENTATIONS)}"
            )

    def _check_antennas(self) -> None:
        """``antennas``: an integer (an integral float is accepted) within its bounds."""
        m = self.antennas
        if isinstance(m, bool) or not isinstance(m, numbers.Integral):
            if _is_real(m) and math.isfinite(m) and float(m).is_integer():
                object.__setattr__(self, "antennas", int(m))
            else:
                raise ParameterError(f"antennas: got {m!r}; must be an integer >= 1")
        object.__setattr__(self, "antennas", int(self.antennas))
        if not 1 <= self.antennas <= BOUNDS["antennas"][1]:
            raise ParameterError(
                f"antennas: got {self.antennas}; must be an integer in [1, {BOUNDS['antennas'][1]}]"
            )

    def _check_reals(self) -> None:
        """The real-valued fields: real, finite, positive where they must be, in range."""
        positive = (
            "altitude",
            "max_power",
            "duration",
            "frame_length",
            "sensing_time",
            "max_speed",
        )
        finite = ("target_distance", "beta0_db", "noise_db", "gain_threshold")
        for name in positive + finite:
            value = getattr(self, name)
            if not _is_real(value):
                raise ParameterError(
                    f"{name}: got {value!r} of type {type(value).__name__}; must be a real number"
                )
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(f"{name}: got {value!r}; must be finite")
            if name in positive and value <= 0:
                raise ParameterError(f"{name}: got {value!r}; must be > 0")
            object.__setattr__(self, name, value)
        for name in positive + finite:
            _check_range(
                name, getattr(self, name), open_low=name in positive and BOUNDS[name][0] == 0
            )
        if self.target_distance < 0:
            raise ParameterError(
                f"target_distance: got {self.target_distance!r}; must be >= 0 "
                "(the target lies on the positive x-axis, the user at 0)"
            )
        if self.gain_threshold < 0:
            raise ParameterError(f"gain_threshold: got {self.gain_threshold!r}; must be >= 0")

    def _check_endpoints(self) -> None:
        """``start`` and ``end``: None (= target_distance) or a finite position in range."""
        for name in ("start", "end"):
            value = getattr(self, name)
            if value is None:
                continue
            if not _is_real(value) or not math.isfinite(float(value)):
                raise ParameterError(
                    f"{name}: got {value!r}; must be a finite position in m or None (= target_distance)"
                )
            object.__setattr__(self, name, float(value))
            _check_range(name, float(value), open_low=False)

    def _check_frames(self) -> None:
        """``tau0 <= T_f`` and ``T = L T_f`` with an integer ``1 <= L <= MAX_FRAMES``."""
        if self.sensing_time > self.frame_length:
            raise ParameterError(
                f"sensing_time: got {self.sensing_time!r}; must be <= frame_length "
                f"({self.frame_length!r})"
            )
        ratio = self.duration / self.frame_length
        if abs(ratio - round(ratio)) > _MULTIPLE_RTOL * max(1.0, ratio) or round(ratio) < 1:
            raise ParameterError(
                f"duration: got {self.duration!r}; must be an integer multiple of "
                f"frame_length ({self.frame_length!r}), T = L * T_f with integer L >= 1; "
                + _multiple_hint(self.duration, self.frame_length)
            )
        if round(ratio) > MAX_FRAMES:
            raise ParameterError(
                f"duration: T / T_f = {self.duration!r} / {self.frame_length!r} gives "
                f"{round(ratio)} frames; at most {MAX_FRAMES} are allowed"
            )

    # ----------------------------------------------------------- derived quantities
    @property
    def frames(self) -> int:
        """Number of ISAC frames ``L = T / T_f``."""
        return int(round(self.duration / self.frame_length))

    @property
    def x_start(self) -> float:
        """Resolved initial position ``x_I`` [m]."""
        return self.target_distance if self.start is None else self.start

    @property
    def x_end(self) -> float:
        """Resolved final position ``x_F`` [m]."""
        return self.target_distance if self.end is None else self.end

    @property
    def max_gain_threshold(self) -> float:
        """Largest ``Γ̃`` for which sensing is feasible anywhere: ``M P_max / H^2``."""
        return self.antennas * self.max_power / self.altitude**2

    @property
    def sensing_radius(self) -> float:
        """Half-width ``r`` [m] of the sensing-feasible interval ``[D - r, D + r]``.

        Sensing at ``x`` is feasible iff ``M P_max / d_v(x)^2 >= Γ̃`` (Proposition 1),
        i.e. ``(D - x)^2 <= M P_max / Γ̃ - H^2``. NaN if no position is feasible,
        ``inf`` if ``Γ̃ = 0``.
        """
        if self.gain_threshold == 0:
            return math.inf
        budget = self.antennas * self.max_power / self.gain_threshold
        r2 = budget - self.altitude**2
        # At Γ̃ = M P_max / H^2 exactly, r^2 may round to -1e-13: that is the single
        # feasible position D (the same 1e-12 tolerance as model.sensing_feasible).
        if -1e-12 * budget <= r2 < 0:
            r2 = 0.0
        return math.sqrt(r2) if r2 >= 0 else math.nan

    @property
    def sensing_interval(self) -> tuple[float, float]:
        """The sensing-feasible positions ``(D - r, D + r)`` [m]; NaNs if empty."""
        r = self.sensing_radius
        return (self.target_distance - r, self.target_distance + r)

    # ------------------------------------------------------------- construction
    def to_dict(self) -> dict[str, Any]:
        """All fields by name; ``SystemParams.from_dict(p.to_dict()) == p``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _check_range(name: str, value: float, *, open_low: bool) -> None:
    check_range(name, value, BOUNDS, "ipsac.letter.params.BOUNDS", open_low=open_low)


def _multiple_hint(duration: float, frame_length: float) -> str:
    """Nearest valid durations for this frame length and frame lengths for this duration."""
    ratio = duration / frame_length
    counts = sorted({max(1, math.floor(ratio)), max(1, math.ceil(ratio))})
    durations = " or ".join(f"{n * frame_length:.10g}" for n in counts)
    lengths = sorted({duration / n for n in counts})
    return (
        f"nearest valid: duration={durations} (with frame_length={frame_length:g}), or "
        f"frame_length={' or '.join(f'{v:.10g}' for v in lengths)} (with duration={duration:g})"
    )
