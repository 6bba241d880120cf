"""Elementary bounds of :mod:`ipsac.certificate`: sensing rate, flights, one free frame.

Steps 2 and 3 of the argument written out in :mod:`ipsac.certificate`: the interval
bound on the sensing rate (:func:`sensing_rate_bound`, Proposition 1's gain factor
bounded over an interval of ``x``) and on the best MRT flight between two position
intervals (:func:`flight_bound`, via ``J(r, d)``), and step 1's free-endpoint frame
value ``C* = max_x C(x)`` bracketed in one dimension (:func:`frame_bound`). The chain
and boundary bounds (:mod:`ipsac.certificate_chain`,
:mod:`ipsac.certificate_boundary`) are built on these; every public name is
re-exported by :mod:`ipsac.certificate`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .flight import connection_throughput
from .model import sensing_rate
from .params import SystemParams

__all__ = ["sensing_rate_bound", "flight_bound", "frame_bound"]

_NEG = -np.inf
_SAFETY = 1e-12  # relative margin added to every upper bound


def _min_abs(lo: NDArray[np.float64], hi: NDArray[np.float64], c: float = 0.0) -> NDArray[np.float64]:
    """``min |x - c|`` over ``[lo, hi]``."""
    return np.maximum.reduce([lo - c, c - hi, np.zeros_like(lo)])


def _rho(m: int, delta: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.abs(np.sinc(0.5 * m * delta) / np.sinc(0.5 * delta))


def sensing_rate_bound(params: SystemParams, lo: NDArray[np.float64],
                       hi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Upper bound on ``R_s(x)`` [bit/s/Hz] over each interval ``[lo, hi]`` (step 3 of the module).

    ``-inf`` where no position of the interval is sensing-feasible.

    Parameters
    ----------
    lo, hi : ndarray, shape (N,)
        Interval ends [m], ``lo <= hi``.
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    h, d, m = params.altitude, params.target_distance, params.antennas
    dc = _min_abs(lo, hi)
    dr = _min_abs(lo, hi, d)
    u = params.gain_threshold * (dr**2 + h * h) / (m * params.max_power)
    feasible = u <= 1.0 + 1e-12
    u = np.minimum(u, 1.0)
    far_c = np.maximum(np.abs(lo), np.abs(hi))
    far_r = np.maximum(np.abs(lo - d), np.abs(hi - d))
    sc_max, sc_min = h / np.hypot(dc, h), h / np.hypot(far_c, h)
    sr_max, sr_min = h / np.hypot(dr, h), h / np.hypot(far_r, h)
    d1, d2 = sc_min - sr_max, sc_max - sr_min
    rho = 0.5 * (_rho(m, d1) + _rho(m, d2)) + 0.25 * math.pi * (m - 1) * (d2 - d1)
    rho = np.minimum(rho, 1.0)
    phi = np.where(rho**2 >= u, 1.0,
                   (np.sqrt(u) * rho + np.sqrt(np.maximum(1.0 - rho**2, 0.0)) * np.sqrt(1.0 - u)) ** 2)
    snr = params.gamma0 * params.max_power * m / (dc**2 + h * h) * np.minimum(phi, 1.0)
    out = np.log1p(snr) / math.log(2.0)
    return np.where(feasible, out * (1 + _SAFETY), _NEG)


def _j(params: SystemParams, r: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """``J(r, s)``: fly from ``|x| = r`` toward the user for ``s`` seconds, then hover."""
    r = np.abs(r)
    s = np.maximum(s, 0.0)
    return connection_throughput(params, r, np.maximum(r - params.max_speed * s, 0.0), s)


def flight_bound(params: SystemParams, alpha: NDArray[np.float64], beta: NDArray[np.float64],
                 d: NDArray[np.float64]) -> NDArray[np.float64]:
    """``Gub(alpha, beta, d) = ∫_0^d f(max(alpha - V s, beta - V (d - s), 0)) ds`` (step 2).

    An upper bound on every MRT flight of duration at most ``d`` from ``|a| >= alpha``
    to ``|b| >= beta``; equal to the optimal flight when ``|alpha - beta| <= V d``.
    """
    alpha, beta, d = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (alpha, beta, d)))
    d = np.maximum(d, 0.0)
    ok = np.abs(alpha - beta) <= params.max_speed * d
    # Otherwise J(max(alpha, beta), d) = the flight from r = max(alpha, beta) to
    # max(r - V d, 0) in d (one call for both cases).
    r = np.maximum(np.abs(alpha), np.abs(beta))
    a_ = np.where(ok, alpha, r)
    b_ = np.where(ok, beta, np.maximum(r - params.max_speed * d, 0.0))
    return connection_throughput(params, a_, b_, d)


# ------------------------------------------------------------------------- C* in 1-D
def _frame_value(params: SystemParams, x: NDArray[np.float64]) -> NDArray[np.float64]:
    rs = sensing_rate(params, x)
    return np.where(np.isfinite(rs), params.sensing_time * rs
                    + _j(params, x, np.full_like(x, params.frame_length - params.sensing_time)), _NEG)


def _position_range(params: SystemParams) -> tuple[float, float]:
    """Sensing-feasible positions every (P3) hover lies in: S within reach of x_I and x_F."""
    lo_s, hi_s = params.sensing_interval
    reach = params.max_speed * params.duration
    lo = max(lo_s, max(params.x_start, params.x_end) - reach)
    hi = min(hi_s, min(params.x_start, params.x_end) + reach)
    return lo, hi


def frame_bound(params: SystemParams, *, tol: float = 1e-10, max_iter: int = 200) -> tuple[float, float]:
    """Rigorous bracket ``(lower, upper)`` of ``C* = max_x C(x)`` [bit/Hz] over the
    positions (P3) can use; 1-D branch and bound with the bounds of steps 2-3."""
    lo, hi = _position_range(params)
    tau0, fly = params.sensing_time, params.frame_length - params.sensing_time
    a = np.linspace(lo, hi, 257)
    xl, xh = a[:-1], a[1:]
    best = _NEG
    ub = np.inf
    for _ in range(max_iter):
        mid = 0.5 * (xl + xh)
        best = max(best, float(np.max(np.r_[_frame_value(params, mid), _NEG])))
        bound = (tau0 * sensing_rate_bound(params, xl, xh)
                 + _j(params, _min_abs(xl, xh), np.full_like(xl, fly)) * (1 + _SAFETY))
        ub = float(np.max(bound))
        keep = bound >= best
        scale = max(abs(best), 1e-300)
        if ub - best <= tol * scale or not np.any(keep):
            break
        split = keep & (bound > best + 0.25 * tol * scale)
        xl_k, xh_k = xl[keep & ~split], xh[keep & ~split]
        c = 0.5 * (xl[split] + xh[split])
        xl = np.concatenate([xl_k, xl[split], c])
        xh = np.concatenate([xh_k, c, xh[split]])
        if xl.size > 200_000:
            break
    return best, max(ub, best)
