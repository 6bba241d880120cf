"""Signal model: geometry, channels, rates and the optimal sensing precoder.

Pure, vectorized numpy kernels over UAV positions ``x`` of any shape. Equation
numbers refer to Meng et al. (2022); conventions and misprints are those of
``docs/theory/letter.md`` (the project's description of the model).

Notation: ``e_c = a(x, u) / sqrt(M)`` and ``e_r = a(x, v) / sqrt(M)`` are the unit
steering directions toward user and target, ``rho = |e_c^H e_r|`` their correlation,
and ``u_s = Γ̃ d_v^2 / (M P_max)`` the fraction of the power budget that the sensing
constraint (P1a) needs along ``e_r``. Sensing is feasible iff ``u_s <= 1``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core import beamforming
from ipsac.core.errors import InfeasibleError
from ipsac.letter.params import SystemParams

__all__ = [
    "steering_vector",
    "user_channel",
    "sensing_channel",
    "correlation",
    "communication_rate",
    "communication_snr",
    "sensing_feasible",
    "sensing_snr",
    "sensing_rate",
    "beam_pattern_gain",
    "require_sensing_feasible",
    "optimal_precoder",
    "mrt_precoder",
]

_LN2 = math.log(2.0)
# Positions whose power fraction u_s exceeds 1 by less than this are treated as on
# the feasibility boundary (u_s = 1) rather than infeasible: it absorbs the rounding
# of a boundary position computed as D - r. One value for both models.
_FEASIBLE_RTOL = beamforming.FEASIBLE_RTOL


def _sine(params: SystemParams, x: NDArray[np.float64], point: ArrayLike) -> NDArray[np.float64]:
    """Direction sine ``s(x, p)`` of eq. (2): ``H / d`` (vertical) or ``(p - x) / d``."""
    dx = np.asarray(point, dtype=float) - x
    dist = np.hypot(dx, params.altitude)
    if params.array == "vertical":
        return params.altitude / dist
    return dx / dist


def steering_vector(params: SystemParams, x: ArrayLike, point: ArrayLike) -> NDArray[np.complex128]:
    """Array response ``a(x, p)`` toward ground point ``p`` (eq. 2).

    ``a_m = exp(-j pi m s(x, p))``, ``m = 0..M-1``, with ``s = H / sqrt((x-p)^2 + H^2)``
    for the paper's (vertical) array.

    Parameters
    ----------
    params : SystemParams
    x : array_like, shape (...)
        UAV positions [m].
    point : array_like, broadcastable to ``x``
        Ground point on the x-axis [m] (0 for the user, ``D`` for the target).

    Returns
    -------
    ndarray, shape (..., M), complex
    """
    x = np.asarray(x, dtype=float)
    s = _sine(params, x, point)
    m = np.arange(params.antennas)
    return np.exp(-1j * np.pi * s[..., None] * m)


def user_channel(params: SystemParams, x: ArrayLike) -> NDArray[np.complex128]:
    """User channel ``h_c = sqrt(beta0 / (x^2 + H^2)) a(x, u)`` (eq. 3, common phase dropped).

    Returns shape ``x.shape + (M,)``.
    """
    x = np.asarray(x, dtype=float)
    gain = np.sqrt(params.beta0 / (x**2 + params.altitude**2))
    return gain[..., None] * steering_vector(params, x, 0.0)


def sensing_channel(params: SystemParams, x: ArrayLike) -> NDArray[np.complex128]:
    """Sensing vector ``h_r = a(x, v) / d_v`` of (P2); (P1a) reads ``|h_r^H w|^2 >= Γ̃``.

    Returns shape ``x.shape + (M,)``.
    """
    x = np.asarray(x, dtype=float)
    d_v = np.hypot(params.target_distance - x, params.altitude)
    return steering_vector(params, x, params.target_distance) / d_v[..., None]


def correlation(params: SystemParams, x: ArrayLike) -> NDArray[np.float64]:
    """Correlation ``rho = |a(x,u)^H a(x,v)| / M`` of Proposition 1.

    Evaluated by the Dirichlet kernel ``|sin(pi M Δ/2) / (M sin(pi Δ/2))|`` with
    ``Δ = s(x, u) - s(x, v)``, written as a ratio of ``sinc`` functions so that it is
    exact (limit 1) as ``Δ -> 0``. ``|Δ| < 2`` always, so the denominator never
    vanishes.

    Parameters
    ----------
    x : array_like, shape (...)

    Returns
    -------
    ndarray, shape (...), values in [0, 1]
    """
    x = np.asarray(x, dtype=float)
    delta = _sine(params, x, 0.0) - _sine(params, x, params.target_distance)
    m = params.antennas
    return np.abs(np.sinc(0.5 * m * delta) / np.sinc(0.5 * delta))


def communication_snr(params: SystemParams, x: ArrayLike) -> NDArray[np.float64]:
    """User SNR with MRT at full power: ``gamma0 P_max M / (x^2 + H^2)``."""
    x = np.asarray(x, dtype=float)
    return params.gamma0 * params.max_power * params.antennas / (x**2 + params.altitude**2)


def communication_rate(params: SystemParams, x: ArrayLike) -> NDArray[np.float64]:
    """Rate ``f(x) = log2(1 + gamma0 P_max M / (x^2 + H^2))`` [bit/s/Hz] outside sensing.

    MRT to the user is optimal there (Section III-A). The paper's expression for
    ``f`` drops the factor ``P_max M`` (misprint; ``P_max M = 1`` in its defaults).
    """
    return np.log1p(communication_snr(params, x)) / _LN2


def power_fraction(params: SystemParams, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``u_s = Γ̃ d_v^2 / (M P_max)``: power share the sensing constraint needs."""
    d2 = (params.target_distance - x) ** 2 + params.altitude**2
    return params.gain_threshold * d2 / (params.antennas * params.max_power)


def sensing_feasible(params: SystemParams, x: ArrayLike) -> NDArray[np.bool_]:
    """Mask of positions where (P1a) can be met: ``M P_max / d_v^2 >= Γ̃``."""
    x = np.asarray(x, dtype=float)
    return beamforming.sensing_feasible(power_fraction(params, x))


def _sensing_gain_factor(params: SystemParams, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``|e_c^H w*|^2 / P_max`` of the optimal precoder; NaN where infeasible."""
    return beamforming.gain_factor(correlation(params, x), power_fraction(params, x))


def sensing_snr(params: SystemParams, x: ArrayLike) -> NDArray[np.float64]:
    """Optimal user SNR while sensing at ``x`` (Proposition 1, eq. (6)).

    ``gamma* = gamma0 P_max M / (x^2+H^2)`` (MRT) if ``M P_max rho^2 / d_v^2 >= Γ̃``,
    else ``gamma0 M P_max (rho sqrt(u_s) + sqrt(1-rho^2) sqrt(1-u_s))^2 / (x^2+H^2)``,
    which is the paper's ``g(x)`` (the paper's MRT case omits ``/ sigma^2``).

    Returns
    -------
    ndarray, shape (...)
        Linear SNR; **NaN where sensing is infeasible** (``u_s > 1``: no precoder
        meets (P1a); use :func:`sensing_feasible` to mask).
    """
    x = np.asarray(x, dtype=float)
    return communication_snr(params, x) * _sensing_gain_factor(params, x)


def sensing_rate(params: SystemParams, x: ArrayLike) -> NDArray[np.float64]:
    """User rate ``R_s(x) = log2(1 + gamma*(x))`` while sensing [bit/s/Hz]; NaN if infeasible.

    This is the quantity the paper calls ``g(x)`` in eq. (7),
    eq. (9) and Lemmas 2-3 (where ``g`` must be read as a rate).
    """
    return np.log1p(sensing_snr(params, x)) / _LN2


def beam_pattern_gain(
    params: SystemParams, x: ArrayLike, w: ArrayLike, point: ArrayLike
) -> NDArray[np.float64]:
    """Transmit beam pattern gain ``|a(x, p)^H w|^2`` (eq. (5)).

    Parameters
    ----------
    x : array_like, shape (...)
    w : array_like, shape (..., M), broadcastable
        Precoders [sqrt(W)].
    point : array_like
        Ground point [m].
    """
    a = steering_vector(params, x, point)
    return np.abs(np.sum(np.conj(a) * np.asarray(w), axis=-1)) ** 2


def mrt_precoder(params: SystemParams, x: ArrayLike, point: ArrayLike) -> NDArray[np.complex128]:
    """Full-power MRT beam toward ``point``: ``sqrt(P_max) a(x, p) / sqrt(M)``; shape ``(..., M)``."""
    a = steering_vector(params, x, point)
    return math.sqrt(params.max_power / params.antennas) * a


def require_sensing_feasible(params: SystemParams, x: ArrayLike) -> None:
    """Raise :class:`InfeasibleError` naming the feasible interval if sensing is
    infeasible at any of the positions ``x``."""
    x = np.asarray(x, dtype=float)
    bad = ~sensing_feasible(params, x)
    if not np.any(bad):
        return
    lo, hi = params.sensing_interval
    where = x[bad].ravel()
    region = (
        f"no position (gain_threshold exceeds M*P_max/H^2 = {params.max_gain_threshold:.6g})"
        if math.isnan(lo)
        else f"positions in [{lo:.6g}, {hi:.6g}] m"
    )
    raise InfeasibleError(
        f"sensing is infeasible at x = {where[0]:.6g} m"
        + (f" (and {where.size - 1} more)" if where.size > 1 else "")
        + f"; the beam pattern gain constraint can be met at {region}"
    )


def optimal_precoder(params: SystemParams, x: ArrayLike) -> NDArray[np.complex128]:
    """Closed-form optimal precoder of (P2) at positions ``x``.

    The optimum lies in the span of ``e_c`` and ``e_r`` (computed by
    :func:`ipsac.core.beamforming.optimal_precoder`, shared with the network model). With
    ``e_r' = e_r exp(j arg(e_r^H e_c))`` (so that ``e_c^H e_r' = rho`` is real and
    non-negative) and ``e_perp = (e_c - rho e_r') / sqrt(1 - rho^2)``:

    - MRT ``w = sqrt(P_max) e_c`` if it already meets (P1a) (``rho^2 >= u_s``);
    - otherwise ``w = sqrt(P_max) (sqrt(u_s) e_r' + sqrt(1 - u_s) e_perp)``, which meets
      (P1a) with equality, uses the whole power and attains Proposition 1's SNR.

    The phase of the ``e_r`` component is that of ``e_r^H e_c`` (see docs/theory/letter.md), not a
    rotation by ``arccos(rho)``.

    Parameters
    ----------
    x : array_like, shape (...)

    Returns
    -------
    ndarray, shape (..., M), complex

    Raises
    ------
    InfeasibleError
        If sensing is infeasible at any requested position; the message gives the
        feasible interval of positions.
    """
    x = np.asarray(x, dtype=float)
    require_sensing_feasible(params, x)
    m = params.antennas
    e_c = steering_vector(params, x, 0.0) / math.sqrt(m)
    e_r = steering_vector(params, x, params.target_distance) / math.sqrt(m)
    return beamforming.optimal_precoder(e_c, e_r, power_fraction(params, x), params.max_power)
