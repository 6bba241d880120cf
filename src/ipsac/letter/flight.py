"""Exact evaluation of piecewise-linear flights and optimal connecting paths.

Outside sensing the UAV sends data with MRT at rate ``f(x)``
(:func:`ipsac.letter.model.communication_rate`). Over a straight segment flown at constant
speed, ``∫ f(x(t)) dt`` follows from the closed-form antiderivative of ``f`` (the paper
says there is none; docs/theory/letter.md), so the rate of any piecewise-linear flight is exact.

Between two sensing hovers, the best flight with MRT from ``A`` (at time 0) to ``B``
(at time ``tau``) under ``|dx/dt| <= V`` is the point of the reachable interval
``[lo(s), hi(s)]`` closest to the user at every instant ``s``:
``x(s) = clip(0, lo(s), hi(s))`` with ``lo(s) = max(A - V s, B - V (tau - s))`` and
``hi(s) = min(A + V s, B + V (tau - s))``. It maximizes ``f`` pointwise (``f``
decreases in ``|x|``) and is V-Lipschitz, so it is optimal: fly toward the user,
hover over it if reached, fly back. This is the structure of Lemmas 2-3.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.letter.model import communication_rate
from ipsac.letter.params import SystemParams

__all__ = [
    "rate_antiderivative",
    "segment_throughput",
    "connection_breakpoints",
    "connection_throughput",
]

_LN2 = math.log(2.0)
# Gauss-Legendre nodes for short segments, where the difference quotient of the
# antiderivative cancels. f is analytic within distance H of the real axis, so on a
# segment of length <= H/8 the 6-point rule is exact to far below double precision.
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)
_SHORT_FRACTION = 0.125


def rate_antiderivative(params: SystemParams, x: ArrayLike) -> NDArray[np.float64]:
    """Antiderivative ``F`` of ``f(x) = log2(1 + K / (x^2 + H^2))``, ``K = gamma0 P_max M``.

    ``F(x) = [x ln(1 + K/(x^2+H^2)) + 2 A arctan(x/A) - 2 H arctan(x/H)] / ln 2`` with
    ``A = sqrt(H^2 + K)`` (from ``∫ ln(x^2 + c^2) dx = x ln(x^2+c^2) - 2x + 2c arctan(x/c)``).
    """
    x = np.asarray(x, dtype=float)
    h = params.altitude
    k = params.gamma0 * params.max_power * params.antennas
    a = math.sqrt(h * h + k)
    # 2A arctan(x/A) - 2H arctan(x/H) without cancellation at low SNR (K << H^2):
    # with d = A - H = K / (A + H), it is 2 d arctan(x/A) + 2 H arctan(-x d / (A H + x^2)).
    d = k / (a + h)
    return (
        x * np.log1p(k / (x * x + h * h))
        + 2 * d * np.arctan(x / a)
        - 2 * h * np.arctan(x * d / (a * h + x * x))
    ) / _LN2


def segment_throughput(
    params: SystemParams, x0: ArrayLike, x1: ArrayLike, duration: ArrayLike
) -> NDArray[np.float64]:
    """``∫ f(x(t)) dt`` [bit/Hz] over straight segments from ``x0`` to ``x1`` in ``duration``.

    Exact: ``duration * (F(x1) - F(x0)) / (x1 - x0)``; hovers (``x0 == x1``) give
    ``duration * f(x0)``, and for other segments shorter than ``H/8`` a 6-point
    Gauss-Legendre rule, exact to rounding there, replaces the cancelling difference
    quotient.

    Parameters
    ----------
    x0, x1, duration : array_like, broadcastable
        End positions [m] and durations [s] (>= 0).
    """
    x0, x1, duration = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (x0, x1, duration))
    )
    return _polyline(
        params, x0, x1, duration, rate_antiderivative(params, x0), rate_antiderivative(params, x1)
    )


def _polyline(
    params: SystemParams,
    x0: NDArray[np.float64],
    x1: NDArray[np.float64],
    duration: NDArray[np.float64],
    f0: NDArray[np.float64],
    f1: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Segment throughputs given the antiderivative ``f0 = F(x0)``, ``f1 = F(x1)``."""
    length = x1 - x0
    alen = np.abs(length)
    out = np.zeros(np.shape(length))
    # "Short" relative to the distance from the segment to f's nearest singularity
    # (x = ±iH): far from the user the difference quotient cancels on segments much
    # longer than H, and the 6-point rule stays exact there.
    near = np.where(x0 * x1 > 0, np.minimum(np.abs(x0), np.abs(x1)), 0.0)
    long = alen > _SHORT_FRACTION * np.hypot(near, params.altitude)
    out[long] = duration[long] * (f1[long] - f0[long]) / length[long]
    hover = (alen == 0) & (duration > 0)
    out[hover] = duration[hover] * communication_rate(params, x0[hover])
    short = ~long & ~hover & (duration > 0)
    if np.any(short):
        mid = 0.5 * (x0[short] + x1[short])
        nodes = mid[:, None] + 0.5 * length[short][:, None] * _GL_NODES
        out[short] = duration[short] * (0.5 * communication_rate(params, nodes) @ _GL_WEIGHTS)
    return out


def connection_breakpoints(
    params: SystemParams, a: ArrayLike, b: ArrayLike, tau: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Breakpoints of the optimal MRT flight from ``a`` to ``b`` in time ``tau``.

    Parameters
    ----------
    a, b : array_like, shape (...)
        Start and end positions [m], with ``|a - b| <= V_max tau``.
    tau : array_like, shape (...)
        Flight time [s], >= 0.

    Returns
    -------
    s, x : ndarray, shape (..., 8)
        Sorted times relative to the start (``s[..., 0] = 0``, ``s[..., -1] = tau``) and
        positions; the path is linear between them. Repeated times may occur.
    """
    a, b, tau = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, b, tau)))
    v = params.max_speed
    cand = np.stack(
        [
            np.zeros_like(tau),
            tau,
            (a - b + v * tau) / (2 * v),
            (b - a + v * tau) / (2 * v),  # lo and hi switch branch
            a / v,
            tau - b / v,
            -a / v,
            tau + b / v,  # a branch crosses x = 0
        ],
        axis=-1,
    )
    s = np.sort(np.clip(cand, 0.0, tau[..., None]), axis=-1)
    lo = np.maximum(a[..., None] - v * s, b[..., None] - v * (tau[..., None] - s))
    hi = np.minimum(a[..., None] + v * s, b[..., None] + v * (tau[..., None] - s))
    x = np.minimum(np.maximum(0.0, lo), hi)
    # Pin the ends exactly (rounding in lo/hi could move them by an ulp).
    x[..., 0] = a
    x[..., -1] = b
    return s, x


def connection_throughput(
    params: SystemParams, a: ArrayLike, b: ArrayLike, tau: ArrayLike
) -> NDArray[np.float64]:
    """Throughput [bit/Hz] of the optimal MRT flight from ``a`` to ``b`` in ``tau`` seconds.

    The path runs from ``|a|`` down to ``m = max((|a| + |b| - V tau) / 2, 0)`` and up to
    ``|b|`` at ``V_max``, hovering over the user for what time is left (``f`` is even,
    ``F`` odd), so

    ``J = [F(|a|) + F(|b|) - 2 F(m)] / V + (tau - (|a| + |b| - 2 m) / V) f(0)``.

    Its absolute rounding error is ``~eps |F| / V`` whatever the segment lengths.
    Vectorized over broadcast shapes; meaningful where ``|a - b| <= V_max tau``.
    """
    a, b, tau = (
        np.abs(np.asarray(v, dtype=float)) if i < 2 else np.asarray(v, dtype=float)
        for i, v in enumerate((a, b, tau))
    )
    v = params.max_speed
    m = np.maximum(0.5 * (a + b - v * tau), 0.0)
    big_f = rate_antiderivative(params, np.stack(np.broadcast_arrays(a, b, m)))
    hover = tau - (a + b - 2 * m) / v
    return (big_f[0] + big_f[1] - 2 * big_f[2]) / v + hover * communication_rate(params, 0.0)
