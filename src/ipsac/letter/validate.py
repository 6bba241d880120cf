"""Independent validation of a solution against the signal model of (P1).

:func:`validate` trusts nothing a scheme computed: it rebuilds the channels from the
steering vectors (eqs. (1)-(3)), takes the reported trajectory and precoders, checks every
constraint of (P1) and recomputes the average rate by Gauss-Legendre quadrature of
``log2(1 + |h_c^H w|^2 / sigma^2)`` along the trajectory, with MRT outside the sensing
intervals. It shares no code with the schemes beyond :func:`ipsac.steering_vector`
and the parameters (in particular, not the closed-form antiderivative of ``f`` nor
Proposition 1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ipsac.core.checks import RTOL, Check, ValidationReport
from ipsac.core.errors import ParameterError
from ipsac.letter.model import steering_vector
from ipsac.letter.params import SystemParams
from ipsac.letter.solution import SensingInterval, Solution

__all__ = ["Check", "ValidationReport", "validate"]


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
_CHUNK = 8192
_LN2 = math.log(2.0)


def _check(name: str, ok: bool, detail: str, worst: float | None = None) -> Check:
    return Check(name, bool(ok), detail, None if worst is None else float(worst))


def validate(solution: Solution) -> ValidationReport:
    """Check a solution against every constraint of (P1) and recompute its rate.

    Checks: breakpoint times span ``[0, T]`` increasingly; speed ``|dx/dt| <= V_max``
    (P1c); ``x(0) = x_I`` and ``x(T) = x_F`` (P1d; skipped for free-endpoint
    solutions); every frame holds a sensing interval of length ``tau0`` inside it
    during which the UAV hovers; beam pattern gain ``|a(x,v)^H w|^2 >= d_v^2 Γ̃``
    (P1a) and power ``||w||^2 <= P_max`` (P1b) for every reported precoder; the
    reported SNRs; and the average rate to ``RTOL`` relative.

    Returns
    -------
    ValidationReport

    Raises
    ------
    ParameterError
        If ``solution`` is not a :class:`~ipsac.Solution`.
    """
    if not isinstance(solution, Solution):
        raise ParameterError(f"validate: expected a Solution, got {type(solution).__name__}")
    p = solution.params
    t = np.asarray(solution.times, dtype=float)
    x = np.asarray(solution.positions, dtype=float)
    ttol = RTOL * p.duration
    # Positions to 1e-9 of the scenario's length scale (the farthest of the trajectory,
    # the target and the altitude): a scheme that puts x_r* a few nanometres from the
    # user computes it by differences of such lengths.
    xtol = RTOL * max(
        1.0, float(np.max(np.abs(x))) if x.size else 1.0, p.target_distance, p.altitude
    )
    checks = [_time_check(p, t, x, ttol)]
    if not checks[0].ok:
        return ValidationReport(False, tuple(checks), solution.average_rate, math.nan)
    checks.append(_speed_check(p, t, x, xtol))
    checks += _endpoint_checks(solution, x, xtol)
    sens = solution.sensing
    starts = np.array([s.start for s in sens], dtype=float)
    ends = np.array([s.end for s in sens], dtype=float)
    checks.append(_frames_check(p, sens, starts, ends, ttol))
    if sens:
        checks.append(_hover_check(sens, t, x, starts, ends, ttol, xtol))
        w = np.array([s.precoder for s in sens])
        if w.ndim != 2 or w.shape[1] != p.antennas:
            checks.append(
                _check("precoder", False, f"precoders must have shape (M,) = ({p.antennas},)")
            )
            return ValidationReport(False, tuple(checks), solution.average_rate, math.nan)
        checks += _precoder_checks(p, sens, w)
        data = np.array([s.data for s in sens])
    else:
        w = np.zeros((0, p.antennas), dtype=complex)
        data = np.zeros(0, dtype=bool)
    recomputed = _recompute_throughput(p, t, x, starts, ends, w, data) / p.duration
    rel = abs(recomputed - solution.average_rate) / max(abs(recomputed), 1e-300)
    checks.append(
        _check(
            "rate",
            rel <= RTOL,
            f"recomputed {recomputed:.12g} vs reported {solution.average_rate:.12g} "
            f"bit/s/Hz (relative difference {rel:.2g})",
            rel,
        )
    )
    ok = all(c.ok for c in checks)
    return ValidationReport(ok, tuple(checks), solution.average_rate, recomputed)


def _time_check(
    p: SystemParams, t: NDArray[np.float64], x: NDArray[np.float64], ttol: float
) -> Check:
    """Breakpoint times increase strictly from 0 to T (and match the positions' shape)."""
    shape_ok = t.ndim == 1 and t.shape == x.shape and t.size >= 2
    increasing = shape_ok and bool(np.all(np.diff(t) > 0))
    span_ok = shape_ok and abs(t[0]) <= ttol and abs(t[-1] - p.duration) <= ttol
    return _check(
        "time",
        increasing and span_ok,
        "breakpoints increase from 0 to T"
        if increasing and span_ok
        else "breakpoint times must increase strictly from 0 to T",
    )


def _speed_check(
    p: SystemParams, t: NDArray[np.float64], x: NDArray[np.float64], xtol: float
) -> Check:
    """Speed limit (P1c) on every linear piece."""
    v = p.max_speed
    # A step may exceed V dt by rounding of its end positions (1e-9 of the scale of x).
    step = np.abs(np.diff(x))
    excess = step - v * np.diff(t) * (1 + RTOL)
    i = int(np.argmax(excess))
    speed = step / np.diff(t)
    return _check(
        "speed",
        excess[i] <= xtol,
        f"max |dx/dt| = {np.max(speed):.12g} m/s (limit {v:g}); largest excess over "
        f"V dt: {max(excess[i], 0.0):.3g} m at t = {t[i]:.6g} s",
        excess[i],
    )


def _endpoint_checks(solution: Solution, x: NDArray[np.float64], xtol: float) -> list[Check]:
    """``x(0) = x_I`` and ``x(T) = x_F`` (skipped for free-endpoint solutions)."""
    p = solution.params
    if solution.free_endpoints:
        return [_check("endpoints", True, "skipped: free-endpoint solution (upper bound)")]
    e0, e1 = abs(x[0] - p.x_start), abs(x[-1] - p.x_end)
    return [
        _check("start", e0 <= xtol, f"x(0) = {x[0]:.12g} m, x_I = {p.x_start:g} m", e0),
        _check("end", e1 <= xtol, f"x(T) = {x[-1]:.12g} m, x_F = {p.x_end:g} m", e1),
    ]


def _frames_check(
    p: SystemParams,
    sens: Sequence[SensingInterval],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    ttol: float,
) -> Check:
    """Every frame holds one sensing interval of length ``tau0`` inside it, in order."""
    tf, tau0 = p.frame_length, p.sensing_time
    if sens:
        frame_of = np.floor((starts + ttol) / tf).astype(int) + 1
        inside = (starts >= (frame_of - 1) * tf - ttol) & (ends <= frame_of * tf + ttol)
        length_ok = np.abs(ends - starts - tau0) <= ttol
        ordered = bool(np.all(starts[1:] >= ends[:-1] - ttol))
        covered = np.zeros(p.frames + 1, dtype=bool)
        covered[frame_of[inside & length_ok & (frame_of <= p.frames)]] = True
        missing = np.flatnonzero(~covered[1:]) + 1
        reported = np.array([s.frame for s in sens]) == frame_of
    else:
        missing = np.arange(1, p.frames + 1)
        reported = np.zeros(0, dtype=bool)
        ordered = True
    return _check(
        "frames",
        missing.size == 0 and bool(np.all(reported)) and ordered,
        "every frame has a sensing interval of length tau0 inside it"
        if missing.size == 0
        else f"{missing.size} frame(s) lack a sensing interval of length tau0 inside them, first: frame {missing[0]}"
        + ("" if np.all(reported) else "; a reported frame index is wrong"),
    )


def _hover_check(
    sens: Sequence[SensingInterval],
    t: NDArray[np.float64],
    x: NDArray[np.float64],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    ttol: float,
    xtol: float,
) -> Check:
    """The UAV hovers at the reported position during each sensing interval."""
    where = np.array([s.position for s in sens], dtype=float)
    probe = np.concatenate([starts, ends, 0.5 * (starts + ends)])
    drift = np.abs(np.interp(probe, t, x) - np.tile(where, 3))
    # Breakpoints strictly inside an interval must sit at its position too.
    k = np.searchsorted(starts, t, side="right") - 1
    inner = (
        (k >= 0) & (t > starts[np.clip(k, 0, None)] + ttol) & (t < ends[np.clip(k, 0, None)] - ttol)
    )
    if np.any(inner):
        drift = np.concatenate([drift, np.abs(x[inner] - where[k[inner]])])
    j = int(np.argmax(drift))
    return _check(
        "hover",
        drift[j] <= xtol,
        f"max distance from the reported sensing position while sensing: {drift[j]:.3g} m",
        drift[j],
    )


def _precoder_checks(
    p: SystemParams, sens: Sequence[SensingInterval], w: NDArray[np.complex128]
) -> list[Check]:
    """Power (P1b), beam pattern gain (P1a) and the reported SNRs, shape (K, M) precoders."""
    where = np.array([s.position for s in sens], dtype=float)
    power = np.sum(np.abs(w) ** 2, axis=1)
    j = int(np.argmax(power))
    checks = [
        _check(
            "power",
            power[j] <= p.max_power * (1 + RTOL),
            f"max ||w||^2 = {power[j]:.12g} W (limit {p.max_power:g}) in frame {sens[j].frame}",
            power[j] - p.max_power,
        )
    ]
    a_v = steering_vector(p, where, p.target_distance)
    gain = np.abs(np.sum(np.conj(a_v) * w, axis=1)) ** 2
    need = ((p.target_distance - where) ** 2 + p.altitude**2) * p.gain_threshold
    margin = gain / np.where(need > 0, need, 1.0) - 1.0
    j = int(np.argmin(margin))
    checks.append(
        _check(
            "sensing gain",
            bool(np.all(gain >= need * (1 - RTOL))),
            f"min |a^H w|^2 / (d_v^2 Γ) - 1 = {margin[j]:.3g} in frame {sens[j].frame}",
            margin[j],
        )
    )
    snr = _user_snr(p, where, w)
    data = np.array([s.data for s in sens])
    rep = np.array([s.snr for s in sens])
    err = np.where(data, np.abs(rep - snr) / np.maximum(snr, 1e-300), np.abs(rep))
    j = int(np.argmax(err))
    checks.append(
        _check(
            "snr",
            err[j] <= 1e-8,
            f"max relative error of the reported sensing SNR: {err[j]:.3g}",
            err[j],
        )
    )
    return checks


def _user_snr(
    p: SystemParams, x: NDArray[np.float64], w: NDArray[np.complex128]
) -> NDArray[np.float64]:
    """``|h_c^H w|^2 / sigma^2`` with ``h_c = sqrt(beta0/(x^2+H^2)) a(x, u)``."""
    h_c = np.sqrt(p.beta0 / (x**2 + p.altitude**2))[:, None] * steering_vector(p, x, 0.0)
    return np.abs(np.sum(np.conj(h_c) * w, axis=1)) ** 2 / p.noise_power


def _mrt_rate(p: SystemParams, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``log2(1 + |h_c^H w|^2/sigma^2)`` with the MRT beam ``w = sqrt(P) h_c/||h_c||``, by chunks."""
    out = np.empty(x.size)
    flat = x.ravel()
    for k in range(0, flat.size, _CHUNK):  # chunks bound the (n, M) temporaries
        xs = flat[k : k + _CHUNK]
        h_c = np.sqrt(p.beta0 / (xs**2 + p.altitude**2))[:, None] * steering_vector(p, xs, 0.0)
        norm = np.linalg.norm(h_c, axis=1)
        w = math.sqrt(p.max_power) * h_c / norm[:, None]
        snr = np.abs(np.sum(np.conj(h_c) * w, axis=1)) ** 2 / p.noise_power
        out[k : k + _CHUNK] = np.log1p(snr) / _LN2  # log1p: exact at tiny SNR
    return out.reshape(x.shape)


def _recompute_throughput(
    p: SystemParams,
    t: NDArray[np.float64],
    x: NDArray[np.float64],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    w: NDArray[np.complex128],
    data: NDArray[np.bool_],
) -> float:
    """``∫_0^T R(t) dt`` by composite 8-point Gauss-Legendre quadrature.

    The time axis is cut at every breakpoint and sensing edge, and each piece into
    sub-pieces no longer than ``H/4`` in distance, where the rate (analytic within
    ``H`` of the real axis) is integrated to rounding accuracy.
    """
    cuts = np.unique(np.concatenate([t, starts, ends]))
    cuts = cuts[(cuts >= t[0]) & (cuts <= t[-1])]
    xc = np.interp(cuts, t, x)
    n_sub = np.maximum(1, np.ceil(np.abs(np.diff(xc)) / (0.25 * p.altitude))).astype(int)
    piece = np.repeat(np.arange(cuts.size - 1), n_sub)
    offset = np.arange(piece.size) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    h = np.diff(cuts)[piece] / n_sub[piece]
    a = cuts[piece] + offset * h
    tn = a[:, None] + 0.5 * h[:, None] * (_GL_NODES + 1.0)
    xn = np.interp(tn, t, x)
    rate = _mrt_rate(p, xn)
    if starts.size:
        mid = a + 0.5 * h
        k = np.searchsorted(starts, mid, side="right") - 1
        kk = np.clip(k, 0, None)
        in_s = (k >= 0) & (mid < ends[kk])
        if np.any(in_s):
            idx = np.flatnonzero(in_s)
            snr = _user_snr(p, xn[idx].ravel(), np.repeat(w[kk[idx]], _GL_NODES.size, axis=0))
            sensing = np.where(np.repeat(data[kk[idx]], _GL_NODES.size), np.log1p(snr) / _LN2, 0.0)
            rate[idx] = sensing.reshape(-1, _GL_NODES.size)
    return float(np.sum(0.5 * h * (rate @ _GL_WEIGHTS)))
