"""Signal model of the network: planar array, correlations, channels, rates, Lemmas 1-2.

Pure numpy kernels vectorized over the leading dimensions of the UAV positions
``q`` (shape ``(..., 2)``, horizontal coordinates [m]; the altitude is
``sc.altitude``). Equation numbers (J-n) are those of Meng et al., IEEE TWC 2023;
conventions are stated in ``docs/theory/network.md``.

Array: a uniform planar array parallel to the ground, ``M = M_x M_y`` elements at
half-wave spacing. Toward a ground point ``p`` the direction cosines are
``Phi = (q_x - p_x) / d`` and ``Omega = (q_y - p_y) / d`` with
``d = sqrt(H^2 + ||q - p||^2)``, and the steering vector is
``a = kron(a_x, a_y)``, ``a_x[m] = exp(-j pi m Phi)``, ``a_y[m] = exp(-j pi m Omega)``:
element ``(m_x, m_y)`` sits at flat index ``m_x M_y + m_y``. This order is fixed
(precoders travel in JSON).

Proposition 1 (the optimal ISAC precoder and its SNR) is
:mod:`ipsac.core.beamforming`, shared with the letter; here it receives the planar
array's correlation ``rho_kj`` and the power fraction ``u_j = Gamma_j d_j^a / (M P_max)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from ipsac.core import beamforming
from ipsac.core.errors import InfeasibleError, ParameterError
from ipsac.network.scenario import Scenario

__all__ = [
    "steering_vector",
    "correlation",
    "user_channel",
    "comm_snr",
    "comm_rate",
    "power_fraction",
    "sensing_feasible",
    "isac_snr",
    "isac_rate",
    "isac_rate_bound",
    "isac_precoder",
    "mrt_precoder",
    "slot_precoders",
    "large_array_position",
    "beam_pattern_gain",
]

_LN2 = math.log(2.0)


def _q(q: ArrayLike) -> NDArray[np.float64]:
    q = np.asarray(q, dtype=float)
    if q.ndim < 1 or q.shape[-1] != 2:
        raise ParameterError(f"q: expected positions of shape (..., 2), got shape {q.shape}")
    return q


def _cosines(sc: Scenario, q: NDArray[np.float64], points: NDArray[np.float64]):
    """Direction cosines ``(Phi, Omega)`` and distance from ``q`` (..., 2) to points (P, 2).

    Returns three arrays of shape (..., P).
    """
    diff = q[..., None, :] - points  # (..., P, 2)
    d = np.sqrt(sc.altitude**2 + np.sum(diff**2, axis=-1))
    return diff[..., 0] / d, diff[..., 1] / d, d


def _dist2(
    q: NDArray[np.float64], points: NDArray[np.float64], altitude: float
) -> NDArray[np.float64]:
    """``H^2 + ||q - p||^2``, shape (..., P)."""
    return altitude**2 + np.sum((q[..., None, :] - points) ** 2, axis=-1)


def _steer(
    sc: Scenario, phi: NDArray[np.float64], omega: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """``kron(a_x(phi), a_y(omega))`` over leading dims, shape (..., M)."""
    ax = np.exp(-1j * np.pi * phi[..., None] * np.arange(sc.antennas_x))
    ay = np.exp(-1j * np.pi * omega[..., None] * np.arange(sc.antennas_y))
    return (ax[..., :, None] * ay[..., None, :]).reshape(ax.shape[:-1] + (sc.antennas,))


def steering_vector(sc: Scenario, q: ArrayLike, p: ArrayLike) -> NDArray[np.complex128]:
    """Planar-array steering vector ``a(q, p)`` toward ground point ``p``.

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (..., 2)
        UAV horizontal positions [m].
    p : array_like, shape (2,) or broadcastable with ``q``
        Ground point(s) [m].

    Returns
    -------
    ndarray, shape (..., M), complex
        ``a = kron(a_x, a_y)`` with ``a_x[m] = exp(-j pi m Phi)``, ``Phi = (q_x - p_x)/d``,
        ``a_y`` likewise with ``Omega = (q_y - p_y)/d``; ``||a||^2 = M``.
    """
    q = _q(q)
    diff = q - np.asarray(p, dtype=float)
    d = np.sqrt(sc.altitude**2 + np.sum(diff**2, axis=-1))
    return _steer(sc, diff[..., 0] / d, diff[..., 1] / d)


def _dirichlet(delta: NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """``|sin(m pi delta / 2) / (m sin(pi delta / 2))|``, exact (1) as delta -> 0."""
    return np.abs(np.sinc(0.5 * m * delta) / np.sinc(0.5 * delta))


def correlation(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """``rho_kj = |a(q, u_k)^H a(q, v_j)| / M`` as a product of two Dirichlet kernels (J-61).

    ``rho = D_{M_x}(dPhi) D_{M_y}(dOmega)`` with ``dPhi = Phi(q, v_j) - Phi(q, u_k)``,
    ``D_m(x) = |sin(m pi x / 2) / (m sin(pi x / 2))|``; ``|dPhi| < 2`` so the
    denominator never vanishes.

    Returns
    -------
    ndarray, shape (..., K, J), in [0, 1]
    """
    q = _q(q)
    pu, ou, _ = _cosines(sc, q, sc.user_xy)
    pt, ot, _ = _cosines(sc, q, sc.target_xy)
    dphi = pt[..., None, :] - pu[..., :, None]
    domega = ot[..., None, :] - ou[..., :, None]
    return _dirichlet(dphi, sc.antennas_x) * _dirichlet(domega, sc.antennas_y)


def user_channel(sc: Scenario, q: ArrayLike) -> NDArray[np.complex128]:
    """``h_k = sqrt(beta0 / d_k^2) a(q, u_k)`` (common phase dropped), shape (..., K, M)."""
    q = _q(q)
    phi, omega, d = _cosines(sc, q, sc.user_xy)
    return (math.sqrt(sc.beta0) / d)[..., None] * _steer(sc, phi, omega)


def comm_snr(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """MRT SNR at full power ``gamma0 M P_max / d_k^2``, shape (..., K)."""
    q = _q(q)
    return sc.gamma0 * sc.antennas * sc.max_power / _dist2(q, sc.user_xy, sc.altitude)


def comm_rate(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """Rate of a communication-only slot ``R^C_k = log2(1 + gamma0 M P_max / d_k^2)`` (J-19).

    Returns
    -------
    ndarray, shape (..., K) [bit/s/Hz]
    """
    return np.log1p(comm_snr(sc, q)) / _LN2


def power_fraction(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """``u_j = Gamma_j d_j^a / (M P_max)``: the power share sensing j needs, shape (..., J)."""
    q = _q(q)
    d2 = _dist2(q, sc.target_xy, sc.altitude)
    return sc.thresholds * d2 ** (0.5 * sc.pathloss_exponent) / (sc.antennas * sc.max_power)


def sensing_feasible(sc: Scenario, q: ArrayLike) -> NDArray[np.bool_]:
    """``M P_max / d_j^a >= Gamma_j`` (some precoder meets J-12a), shape (..., J) bool."""
    return beamforming.sensing_feasible(power_fraction(sc, q))


def isac_snr(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """Optimal SNR of user k while sensing j at q (Proposition 1; J-14, J-15).

    ``gamma0 M P_max / d_k^2`` (MRT) if ``M P_max rho^2 / d_j^a >= Gamma_j``, else
    ``gamma0 (d_j^a / d_k^2) (rho sqrt(Gamma_j) + sqrt(1-rho^2) sqrt(M P_max/d_j^a - Gamma_j))^2``.

    Returns
    -------
    ndarray, shape (..., K, J)
        Linear SNR; **NaN where sensing j is infeasible at q** (mask with
        :func:`sensing_feasible`).
    """
    q = _q(q)
    u = power_fraction(sc, q)[..., None, :]
    return comm_snr(sc, q)[..., :, None] * beamforming.gain_factor(correlation(sc, q), u)


def isac_rate(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """True ISAC rate ``R^I_kj = log2(1 + SNR*_kj)`` (J-20), shape (..., K, J); NaN if infeasible."""
    return np.log1p(isac_snr(sc, q)) / _LN2


def isac_rate_bound(sc: Scenario, q: ArrayLike) -> NDArray[np.float64]:
    """Lemma 2's lower bound ``log2(1 + gamma0 (M P_max - d_j^a Gamma_j) / d_k^2)`` (J-21).

    Independent of ``rho``; never above :func:`isac_rate`, tight as ``M`` grows.

    Returns
    -------
    ndarray, shape (..., K, J); NaN where sensing j is infeasible.
    """
    q = _q(q)
    u = power_fraction(sc, q)
    spare = np.where(beamforming.sensing_feasible(u), np.clip(1.0 - u, 0.0, None), np.nan)
    return np.log1p(comm_snr(sc, q)[..., :, None] * spare[..., None, :]) / _LN2


def _index(name: str, value: ArrayLike, size: int) -> NDArray[np.int_]:
    idx = np.asarray(value)
    if idx.size and (
        not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= size
    ):
        raise ParameterError(f"{name}: got {value!r}; must be integers in [0, {size - 1}]")
    return idx.astype(int)


def mrt_precoder(sc: Scenario, q: ArrayLike, p: ArrayLike) -> NDArray[np.complex128]:
    """Full-power MRT beam ``sqrt(P_max / M) a(q, p)`` toward ground point(s) ``p``, shape (..., M)."""
    return math.sqrt(sc.max_power / sc.antennas) * steering_vector(sc, q, p)


def isac_precoder(sc: Scenario, q: ArrayLike, k: ArrayLike, j: ArrayLike) -> NDArray[np.complex128]:
    """Optimal precoder of Proposition 1 for serving user ``k`` while sensing target ``j``.

    Parameters
    ----------
    q : array_like, shape (..., 2)
    k, j : array_like of int, broadcastable with ``q[..., 0]``
        User and target indices (0-based).

    Returns
    -------
    ndarray, shape (..., M), complex
        In ``span(a(q,u_k), a(q,v_j))``; meets (J-12a) with equality unless MRT suffices.

    Raises
    ------
    InfeasibleError
        If sensing ``j`` is infeasible at some ``q``.
    """
    q = _q(q)
    k = _index("k", k, sc.num_users)
    j = _index("j", j, sc.num_targets)
    k, j = np.broadcast_arrays(k, j)
    shape = np.broadcast_shapes(q.shape[:-1], k.shape)
    q = np.broadcast_to(q, shape + (2,))
    k, j = np.broadcast_to(k, shape), np.broadcast_to(j, shape)
    pu, pt = sc.user_xy[k], sc.target_xy[j]
    d2 = sc.altitude**2 + np.sum((q - pt) ** 2, axis=-1)
    u = sc.thresholds[j] * d2 ** (0.5 * sc.pathloss_exponent) / (sc.antennas * sc.max_power)
    bad = ~beamforming.sensing_feasible(u)
    if np.any(bad):
        first = tuple(np.argwhere(bad)[0])
        jf = int(j[first])
        raise InfeasibleError(
            f"sensing target {jf + 1} (index {jf}) is infeasible at q = {q[first].tolist()} "
            f"(more than {float(sc.sensing_radius[jf]):.6g} m away horizontally)"
        )
    root_m = math.sqrt(sc.antennas)
    e_c = steering_vector(sc, q, pu) / root_m
    e_r = steering_vector(sc, q, pt) / root_m
    return beamforming.optimal_precoder(e_c, e_r, u, sc.max_power)


def slot_precoders(
    sc: Scenario, q: ArrayLike, user: ArrayLike, target: ArrayLike
) -> NDArray[np.complex128]:
    """The precoder of each slot for a schedule: Proposition 1 by case.

    - serve ``k``, sense ``j``: :func:`isac_precoder`;
    - serve ``k`` only: MRT toward ``u_k`` (optimal without a sensing constraint);
    - sense ``j`` only: MRT toward ``v_j`` (the largest beam pattern gain, ``M P_max``);
    - idle: zero.

    Parameters
    ----------
    q : array_like, shape (N, 2)
    user, target : array_like of int, shape (N,)
        ``-1`` means none.

    Returns
    -------
    ndarray, shape (N, M), complex
    """
    q = _q(q)
    user = np.asarray(user, dtype=int)
    target = np.asarray(target, dtype=int)
    n = q.shape[0]
    w = np.zeros((n, sc.antennas), dtype=complex)
    both = (user >= 0) & (target >= 0)
    comm = (user >= 0) & (target < 0)
    sense = (user < 0) & (target >= 0)
    if np.any(both):
        w[both] = isac_precoder(sc, q[both], user[both], target[both])
    if np.any(comm):
        w[comm] = mrt_precoder(sc, q[comm], sc.user_xy[user[comm]])
    if np.any(sense):
        w[sense] = mrt_precoder(sc, q[sense], sc.target_xy[target[sense]])
    return w


def beam_pattern_gain(
    sc: Scenario, q: ArrayLike, w: ArrayLike, p: ArrayLike
) -> NDArray[np.float64]:
    """Transmit beam pattern gain ``|a(q, p)^H w|^2`` toward ground point ``p``.

    Parameters
    ----------
    q : array_like, shape (..., 2)
    w : array_like, shape (..., M), broadcastable
    p : array_like, shape (2,) or broadcastable with ``q``

    Returns
    -------
    ndarray, shape (...)
    """
    a = steering_vector(sc, q, p)
    return np.abs(np.sum(np.conj(a) * np.asarray(w), axis=-1)) ** 2


def large_array_position(sc: Scenario, k: int, j: int) -> NDArray[np.float64]:
    """Lemma 1 (J-17): the best position to serve user k while sensing target j as M grows.

    With ``rho -> 0`` the ISAC SNR tends to Lemma 2's ``gamma0 (M P_max - d_j^a Gamma_j) / d_k^2``;
    for ``a = 2`` its maximizer lies on the segment from ``u_k`` to ``v_j`` at distance
    ``x`` from ``u_k``, the positive root of ``x^2 + (M P_max / (Gamma_j D) - D) x - H^2 = 0``,
    ``D = ||v_j - u_k||``. (``Gamma_j = 0`` or ``D = 0``: ``u_k`` itself.) For other
    path-loss exponents the same ratio is maximized on the segment numerically
    (dense grid on ``[0, D]``, then bounded Brent). The point need not be sensing-feasible (check
    with :func:`sensing_feasible`).

    Returns
    -------
    ndarray, shape (2,) [m]
    """
    k = int(_index("k", k, sc.num_users))
    j = int(_index("j", j, sc.num_targets))
    uk, vj = sc.user_xy[k], sc.target_xy[j]
    gamma = float(sc.thresholds[j])
    dist = float(np.hypot(*(vj - uk)))
    if gamma == 0.0 or dist == 0.0:
        return uk.copy()
    budget = sc.antennas * sc.max_power
    h2 = sc.altitude**2
    if sc.pathloss_exponent == 2.0:
        b = budget / (gamma * dist) - dist
        x = (
            2.0 * h2 / (b + math.sqrt(b * b + 4.0 * h2))
            if b > 0
            else 0.5 * (-b + math.sqrt(b * b + 4.0 * h2))
        )
    else:
        a = sc.pathloss_exponent

        def neg(x: float) -> float:
            return -(budget - gamma * (h2 + (dist - x) ** 2) ** (0.5 * a)) / (h2 + x * x)

        grid = np.linspace(0.0, dist, 2001)
        vals = -(budget - gamma * (h2 + (dist - grid) ** 2) ** (0.5 * a)) / (h2 + grid**2)
        i = int(np.argmin(vals))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        res = minimize_scalar(
            neg, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10 * max(dist, 1.0)}
        )
        x = float(res.x) if res.fun <= vals[i] else float(grid[i])
    x = min(max(x, 0.0), dist)
    return uk + (vj - uk) * (x / dist)
