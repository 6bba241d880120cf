"""Score a user's letter trajectory: optimal precoders, validation, what breaks.

:func:`evaluate` takes a trajectory designed elsewhere, as breakpoints ``(t, x)``
(``x(t)`` linear between them) and one sensing start instant per frame, gives it the
optimal precoders (Proposition 1 while sensing, MRT otherwise), builds the
:class:`~ipsac.letter.solution.Solution` (scheme ``"user"``), validates it
(:func:`ipsac.validate`) and lists every constraint of (P1) it breaks as a
:class:`~ipsac.core.evaluation.Violation`. ``certify=True`` adds the gap to the
letter's certified upper bound (:func:`ipsac.letter.certificate.certify.p3_upper_bound`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.checks import RTOL
from ipsac.core.errors import ParameterError
from ipsac.core.evaluation import Evaluation, Violation
from ipsac.letter.certificate import certify as letter_certify
from ipsac.letter.model import (
    mrt_precoder,
    optimal_precoder,
    sensing_feasible,
    user_channel,
)
from ipsac.letter.params import SystemParams
from ipsac.letter.solution import SensingInterval, Solution
from ipsac.letter.validate import validate

__all__ = ["evaluate", "trajectory_breakpoints"]

#: Checks of the rate itself: a consequence of a broken constraint when there is one
#: (the solution's rate assumes a feasible trajectory), listed only when there is none.
_DERIVED = ("rate",)

#: The validator's checks that :func:`evaluate` reports as violations of its own.
_NAMED = {
    "frames": ("sensing window",),
    "sensing gain": ("sensing gain",),
    "hover": ("hover",),
}


def _vector(name: str, value: ArrayLike, unit: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: not an array of numbers [{unit}]") from None
    if arr.ndim != 1:
        raise ParameterError(f"{name}: got shape {arr.shape}; expected a 1-D array [{unit}]")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ParameterError(
            f"{name}: entry {bad[0] + 1} is {arr[bad[0]]!r}; every value must be finite [{unit}]"
        )
    return arr


def trajectory_breakpoints(
    p: SystemParams, times: ArrayLike, positions: ArrayLike, sensing_starts: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Check a letter trajectory's form; ``(t, x, starts)`` as float arrays.

    ``times`` (K,) [s] increase strictly from 0 to ``T`` (to 1e-9 T), ``positions``
    (K,) [m] are ``x(times)``, ``sensing_starts`` (L,) [s] hold one start ``t_l`` per
    frame, in frame order.

    Raises
    ------
    ParameterError
        Not 1-D finite numbers, fewer than two breakpoints, lengths that differ,
        times that do not increase from 0 to T, or not one sensing start per frame.
    """
    t = _vector("times", times, "s")
    x = _vector("positions", positions, "m")
    starts = _vector("sensing_starts", sensing_starts, "s")
    if t.size < 2 or t.shape != x.shape:
        raise ParameterError(
            f"times, positions: got {t.size} and {x.size} values; need the same number, "
            "at least 2 (x(t) is linear between breakpoints)"
        )
    T, tol = p.duration, RTOL * p.duration
    if abs(t[0]) > tol or abs(t[-1] - T) > tol:
        raise ParameterError(
            f"times: run from {t[0]:g} to {t[-1]:g} s; must start at 0 and end at T = {T:g} s"
        )
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ParameterError(
            f"times: breakpoint {i + 2} (t = {t[i + 1]:g} s) does not come after breakpoint "
            f"{i + 1} (t = {t[i]:g} s); times must increase strictly"
        )
    if starts.size != p.frames:
        raise ParameterError(
            f"sensing_starts: got {starts.size} instant(s); need one per frame, "
            f"L = T / T_f = {p.frames}"
        )
    return t, x, starts


def _flight(p: SystemParams, t: NDArray[np.float64], x: NDArray[np.float64]) -> list[Violation]:
    """Speed (P1c) per segment and the endpoints x(0) = x_I, x(T) = x_F (P1d)."""
    out: list[Violation] = []
    xtol = RTOL * max(1.0, float(np.max(np.abs(x))), p.target_distance, p.altitude)
    dt = np.diff(t)
    excess = np.abs(np.diff(x)) - p.max_speed * dt * (1 + RTOL)
    for i in np.flatnonzero(excess > xtol):
        speed = abs(x[i + 1] - x[i]) / dt[i]
        out.append(
            Violation(
                "speed",
                f"segment {i + 1} (t = {t[i]:.6g}..{t[i + 1]:.6g} s)",
                float(speed - p.max_speed),
                f"|dx/dt| = {speed:.6g} m/s, limit V_max = {p.max_speed:g} m/s",
            )
        )
    for name, value, want, at in (
        ("start", x[0], p.x_start, "x(0)"),
        ("end", x[-1], p.x_end, "x(T)"),
    ):
        if abs(value - want) > xtol:
            out.append(
                Violation(
                    name,
                    f"t = {0.0 if name == 'start' else p.duration:g} s",
                    float(abs(value - want)),
                    f"{at} = {value:.6g} m, x_{'I' if name == 'start' else 'F'} = {want:g} m",
                )
            )
    return out


def _sensing(
    p: SystemParams, t: NDArray[np.float64], x: NDArray[np.float64], starts: NDArray[np.float64]
) -> list[Violation]:
    """Each frame's interval inside its frame, the hover during it, the gain (P1a)."""
    out: list[Violation] = []
    tf, tau0, ttol = p.frame_length, p.sensing_time, RTOL * p.duration
    xtol = RTOL * max(1.0, float(np.max(np.abs(x))), p.target_distance, p.altitude)
    frame = np.arange(1, starts.size + 1)
    late = np.maximum((frame - 1) * tf - starts, starts + tau0 - frame * tf)
    for i in np.flatnonzero(late > ttol):
        out.append(
            Violation(
                "sensing window",
                f"frame {i + 1}",
                float(late[i]),
                f"[{starts[i]:.6g}, {starts[i] + tau0:.6g}] s leaves frame {i + 1} = "
                f"[{(i) * tf:g}, {(i + 1) * tf:g}] s by {late[i]:.6g} s",
            )
        )
    xs = np.interp(starts, t, x)
    inner = (t[None, :] > starts[:, None]) & (t[None, :] < starts[:, None] + tau0)
    probe = np.where(inner, x[None, :], xs[:, None])
    drift = np.maximum(
        np.abs(np.interp(starts + tau0, t, x) - xs), np.max(np.abs(probe - xs[:, None]), axis=1)
    )
    for i in np.flatnonzero(drift > xtol):
        out.append(
            Violation(
                "hover",
                f"frame {i + 1}",
                float(drift[i]),
                f"moves up to {drift[i]:.6g} m from x(t_l) = {xs[i]:.6g} m while sensing",
            )
        )
    lo, hi = p.sensing_interval
    for i in np.flatnonzero(~sensing_feasible(p, xs)):
        off = math.inf if math.isnan(lo) else float(max(lo - xs[i], xs[i] - hi))
        out.append(
            Violation(
                "sensing gain",
                f"frame {i + 1}",
                off,
                f"sensing at x = {xs[i]:.6g} m: no precoder meets (P1a) there; "
                + (
                    f"it is {off:.6g} m outside the feasible [{lo:.6g}, {hi:.6g}] m"
                    if math.isfinite(off)
                    else "no position is feasible"
                ),
            )
        )
    return out


def _intervals(
    p: SystemParams, xs: NDArray[np.float64], starts: NDArray[np.float64]
) -> list[SensingInterval]:
    """Proposition 1 precoders where sensing is feasible, MRT toward the target (the
    largest gain, still short of (P1a)) where it is not."""
    feas = sensing_feasible(p, xs)
    w = mrt_precoder(p, xs, p.target_distance)
    if np.any(feas):
        w[feas] = optimal_precoder(p, xs[feas])
    h = user_channel(p, xs)
    snr = np.abs(np.sum(np.conj(h) * w, axis=-1)) ** 2 / p.noise_power
    return [
        SensingInterval(
            frame=i + 1,
            start=float(starts[i]),
            end=float(starts[i] + p.sensing_time),
            position=float(xs[i]),
            precoder=w[i],
            snr=float(snr[i]),
        )
        for i in range(starts.size)
    ]


def evaluate(
    p: SystemParams,
    times: ArrayLike,
    positions: ArrayLike,
    sensing_starts: ArrayLike,
    *,
    certify: bool = False,
) -> Evaluation:
    """Build, validate and score a letter trajectory on the scenario ``p`` (P1).

    Parameters
    ----------
    p : SystemParams
    times, positions : array_like, shape (K,)
        Breakpoints [s], [m] (:func:`trajectory_breakpoints`).
    sensing_starts : array_like, shape (L,)
        Sensing start ``t_l`` of each frame [s]; the UAV senses at ``x(t_l)`` for ``tau0``.
    certify : bool
        Also compute the letter's certified upper bound on (P3)
        (:func:`ipsac.letter.certificate.certify.p3_upper_bound`) and the gap to it.

    Returns
    -------
    Evaluation
        ``violations`` name each broken constraint: ``speed`` (segment, m/s too
        fast), ``start``/``end`` (m), ``sensing window`` (frame l, s outside it),
        ``hover`` (frame l, m moved while sensing), ``sensing gain`` (frame l, m
        outside the feasible interval of (P1a)).

    Raises
    ------
    ParameterError
        ``p`` is not a SystemParams, or the trajectory is malformed.
    """
    if not isinstance(p, SystemParams):
        raise ParameterError(f"params: expected a SystemParams, got {type(p).__name__}")
    t, x, starts = trajectory_breakpoints(p, times, positions, sensing_starts)
    violations = _flight(p, t, x) + _sensing(p, t, x, starts)
    xs = np.interp(starts, t, x)
    sol = Solution.build(p, "user", t, x, _intervals(p, xs, starts))
    report = validate(sol)
    named = {v.constraint for v in violations}
    for check in report.failed:
        if check.name in _DERIVED and violations:
            continue
        if not set(_NAMED.get(check.name, (check.name,))) & named:
            worst = math.nan if check.worst is None else float(check.worst)
            violations.append(Violation(check.name, "solution", worst, check.detail))
    bound = None
    if certify:  # a bound on the optimum of (P3), the same whatever the trajectory
        bound = float(letter_certify.p3_upper_bound(p).upper / p.duration)
    return Evaluation(sol, report, tuple(violations), bound)
