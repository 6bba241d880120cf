"""Elementary bounds of :mod:`ipsac.letter.certificate.certify`: sensing rate, flights, one free frame.

Steps 2 and 3 of the certificate (``docs/theory/letter-certificate.md``): the interval
bound on the sensing rate (:func:`sensing_rate_bound`, Proposition 1's gain factor
bounded over an interval of ``x``) and on the best MRT flight between two position
intervals (:func:`flight_bound`, via ``J(r, d)``), and step 1's free-endpoint frame
value ``C* = max_x C(x)`` bracketed in one dimension (:func:`frame_bound`), and step
6's speed-limit envelopes of the first frames (:func:`envelope_head_bound`,
:func:`envelope_end_bound`, with :func:`sensing_sup_table`). The chain
and boundary bounds (:mod:`ipsac.letter.certificate.chain`,
:mod:`ipsac.letter.certificate.boundary`) are built on these; every public name is
re-exported by :mod:`ipsac.letter.certificate.certify`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.letter.flight import connection_throughput
from ipsac.letter.model import sensing_rate
from ipsac.letter.params import SystemParams

__all__ = [
    "NEG",
    "SAFETY",
    "min_abs",
    "position_range",
    "frame_envelopes",
    "sensing_rate_bound",
    "toward_user_throughput",
    "flight_bound",
    "frame_bound",
    "sensing_sup_table",
    "envelope_head_bound",
    "envelope_end_bound",
]

#: The value of an infeasible chain, box or flight.
NEG = -np.inf
_Table = Callable[[NDArray[np.float64]], NDArray[np.float64]]
#: Relative margin added to every upper bound against floating-point error.
SAFETY = 1e-12


def min_abs(
    lo: NDArray[np.float64], hi: NDArray[np.float64], c: float = 0.0
) -> NDArray[np.float64]:
    """``min |x - c|`` over ``[lo, hi]``."""
    return np.maximum.reduce([lo - c, c - hi, np.zeros_like(lo)])


def _rho(m: int, delta: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.abs(np.sinc(0.5 * m * delta) / np.sinc(0.5 * delta))


def sensing_rate_bound(
    params: SystemParams, lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.float64]:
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
    dc = min_abs(lo, hi)
    dr = min_abs(lo, hi, d)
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
    phi = np.where(
        rho**2 >= u,
        1.0,
        (np.sqrt(u) * rho + np.sqrt(np.maximum(1.0 - rho**2, 0.0)) * np.sqrt(1.0 - u)) ** 2,
    )
    snr = params.gamma0 * params.max_power * m / (dc**2 + h * h) * np.minimum(phi, 1.0)
    out = np.log1p(snr) / math.log(2.0)
    return np.where(feasible, out * (1 + SAFETY), NEG)


def toward_user_throughput(
    params: SystemParams, r: NDArray[np.float64], s: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``J(r, s)`` [bit/Hz]: fly from ``|x| = r`` toward the user for ``s`` seconds, then hover.

    The best MRT flight of duration ``s`` with a free end (certificate, step 1);
    ``r`` and ``s`` broadcast together.
    """
    r = np.abs(r)
    s = np.maximum(s, 0.0)
    return connection_throughput(params, r, np.maximum(r - params.max_speed * s, 0.0), s)


def flight_bound(
    params: SystemParams,
    alpha: ArrayLike,
    beta: ArrayLike,
    d: ArrayLike,
) -> NDArray[np.float64]:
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
    return np.where(
        np.isfinite(rs),
        params.sensing_time * rs
        + toward_user_throughput(
            params, x, np.full_like(x, params.frame_length - params.sensing_time)
        ),
        NEG,
    )


def position_range(params: SystemParams) -> tuple[float, float]:
    """Sensing-feasible positions every (P3) hover lies in: S within reach of x_I and x_F."""
    lo_s, hi_s = params.sensing_interval
    reach = params.max_speed * params.duration
    lo = max(lo_s, max(params.x_start, params.x_end) - reach)
    hi = min(hi_s, min(params.x_start, params.x_end) + reach)
    return lo, hi


def frame_bound(
    params: SystemParams, *, tol: float = 1e-10, max_iter: int = 200
) -> tuple[float, float]:
    """Rigorous bracket ``(lower, upper)`` of ``C* = max_x C(x)`` [bit/Hz] over the
    positions (P3) can use; 1-D branch and bound with the bounds of steps 2-3."""
    lo, hi = position_range(params)
    tau0, fly = params.sensing_time, params.frame_length - params.sensing_time
    a = np.linspace(lo, hi, 257)
    xl, xh = a[:-1], a[1:]
    best = NEG
    ub = np.inf
    for _ in range(max_iter):
        mid = 0.5 * (xl + xh)
        best = max(best, float(np.max(np.r_[_frame_value(params, mid), NEG])))
        bound = tau0 * sensing_rate_bound(params, xl, xh) + toward_user_throughput(
            params, min_abs(xl, xh), np.full_like(xl, fly)
        ) * (1 + SAFETY)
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


# ------------------------------------------------------------- envelope of the head
def sensing_sup_table(params: SystemParams, intervals: int = 65536) -> _Table:
    """``Rbar(e) >= sup{R_s(x) : x sensing-feasible in the (P3) range, |x| >= e}`` [bit/s/Hz]
    for arrays ``e`` (nonincreasing in ``e``; ``-inf`` where no such ``x``).

    The range is cut into ``intervals`` equal intervals, each bounded by
    :func:`sensing_rate_bound`; ``Rbar(e)`` is the largest bound over the intervals that
    meet ``{|x| >= e}`` (those whose farthest point from the user is at least ``e``).
    """
    lo, hi = position_range(params)
    if not hi >= lo:
        return lambda e: np.full(np.shape(e), NEG)
    g = np.linspace(lo, hi, intervals + 1)
    b = sensing_rate_bound(params, g[:-1], g[1:])
    far = np.maximum(np.abs(g[:-1]), np.abs(g[1:]))
    order = np.argsort(-far)
    far_s, b_s = far[order], np.maximum.accumulate(b[order])  # far_s decreasing

    def rbar(e: NDArray[np.float64]) -> NDArray[np.float64]:
        e = np.asarray(e, dtype=float)
        # Intervals with far >= e are a prefix of the sorted order.
        n = np.searchsorted(-far_s, -e, side="right")
        return np.where(n > 0, b_s[np.maximum(n - 1, 0)], NEG)

    return rbar


def frame_envelopes(
    params: SystemParams, r0: float, frames: int, intervals: int = 16384
) -> NDArray[np.float64]:
    """Bounds ``B_j`` (``j = 1 .. frames``) on frame ``j``'s throughput for every trajectory
    from ``|x(0)| = r0``, with the sensing position tied to the flight.

    Frame ``j`` starts at ``|x| >= R_j`` (:func:`envelope_head_bound`). If it senses at
    radius ``rho`` after ``a`` seconds of its flight, its flight before the hover stays
    at ``|x| >= max(R_j - V s, rho - V (a - s))`` (speed limit from both ends), which
    earns at most ``Gub(R_j, rho, a)`` (:func:`flight_bound`), and after the hover at
    ``|x| >= rho - V s``: at most ``J(rho, d - a)`` (``d = T_f - tau0``). The sum is
    convex in ``a`` (each term's derivative is ``f`` at a point that moves toward the user
    as its time grows), and ``a >= (R_j - rho)/V``, so it is largest at ``a = d``
    (``Gub(R_j, rho, d)``) or at the earliest ``a``: ``J(rho, d)`` if ``rho >= R_j``,
    ``J(R_j, d)`` otherwise (the two flights join into one straight flight). Over an
    interval of sensing positions these are bounded at its radius nearest the user,
    and ``tau0 R_s`` by :func:`sensing_rate_bound`; intervals wholly nearer the user than
    ``R_{j+1}`` cannot be reached before the hover and are skipped.
    """
    v, tf, tau0 = params.max_speed, params.frame_length, params.sensing_time
    d = tf - tau0
    lo, hi = position_range(params)
    out = np.full(frames, NEG)
    if not hi >= lo or frames == 0:
        return out
    g = np.linspace(lo, hi, intervals + 1)
    node = tau0 * sensing_rate_bound(params, g[:-1], g[1:])
    keep = np.isfinite(node)
    xl, xh, node = g[:-1][keep], g[1:][keep], node[keep]
    if node.size == 0:
        return out
    near = min_abs(xl, xh)
    far = np.maximum(np.abs(xl), np.abs(xh))
    r = np.maximum(abs(r0) - v * np.arange(frames + 1) * d, 0.0)  # r[j - 1] = R_j
    rj, rn = r[:-1, None], r[1:, None]  # (frames, 1)
    shape = (frames, near.size)
    e1 = flight_bound(
        params, np.broadcast_to(rj, shape), np.broadcast_to(near, shape), np.full(shape, d)
    )
    e2 = np.where(
        near[None, :] >= rj,
        toward_user_throughput(params, near, np.full_like(near, d))[None, :],
        toward_user_throughput(params, r[:-1], np.full(frames, d))[:, None],
    )
    val = np.where(far[None, :] >= rn, node[None, :] + np.maximum(e1, e2) * (1 + SAFETY), NEG)
    out[:] = np.max(val, axis=1)
    return out


def envelope_end_bound(
    params: SystemParams,
    r0: float,
    r_end: NDArray[np.float64],
    frames: int,
    frame_cap: float = np.inf,
    rbar: _Table | None = None,
    frame_env: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Bounds ``H[k, i]`` [bit/Hz] on the first ``k = 0 .. frames`` frames of every
    trajectory with ``|x(0)| = r0`` and ``|x(k T_f)| >= r_end[i]``.

    **Two-sided envelope.** In frame ``j <= k`` let ``a`` be the flight (non-sensing)
    time elapsed in the frame. Every earlier frame has hovered ``tau0`` and every later
    one (up to ``k``) will, so ``|x| >= F_j - V a`` with ``F_j = r0 - V (j - 1) d``
    (``d = T_f - tau0``) and, flying backward from the end, ``|x| >= B_jk + V a`` with
    ``B_jk = r_end - V (k - j + 1) d``. Over the frame's ``d`` seconds of flight
    ``f(|x|) <= f(max(F_j - V a, B_jk + V a, 0))``, whose integral is
    :func:`flight_bound` ``(max(F_j, 0), max(B_jk + V d, 0), d)``; the hover is at some
    ``a`` in ``[0, d]``, at ``|x| >= e_jk = max(0, F_j - V d, B_jk, (F_j + B_jk) / 2)``
    (the least of the convex envelope ``max(F_j - V a, B_jk + V a)``), so it earns at
    most ``tau0 Rbar(e_jk)`` (:func:`sensing_sup_table`). Each frame is also capped by
    ``frame_cap`` and, if given, by ``frame_env[j - 1]`` (any bound on frame ``j`` of
    every trajectory from ``r0``, e.g. :func:`frame_envelopes`). With ``r_end = 0``
    this is the free-end :func:`envelope_head_bound` up to the resolution of ``Rbar``.

    Returns
    -------
    ndarray, shape (frames + 1, N)
    """
    v, tf, tau0 = params.max_speed, params.frame_length, params.sensing_time
    d = tf - tau0
    r_end = np.abs(np.asarray(r_end, dtype=float))
    rbar = sensing_sup_table(params) if rbar is None else rbar
    out = np.zeros((frames + 1, r_end.size))
    if frames == 0:
        return out
    k = np.arange(1, frames + 1)[:, None, None]  # (k, 1, 1)
    j = np.arange(1, frames + 1)[None, :, None]  # (1, j, 1)
    fj = abs(r0) - v * (j - 1) * d
    bjk = r_end[None, None, :] - v * (k - j + 1) * d  # (k, j, N)
    live = np.broadcast_to(j <= k, bjk.shape)
    fjb = np.broadcast_to(fj, bjk.shape)
    comm = flight_bound(
        params,
        np.maximum(fjb, 0.0)[live],
        np.maximum(bjk + v * d, 0.0)[live],
        np.full(int(live.sum()), d),
    )
    e = np.maximum.reduce([np.zeros_like(bjk), fjb - v * d, bjk, 0.5 * (fjb + bjk)])[live]
    sens = rbar(e)
    term = np.full(bjk.shape, 0.0)
    cap = (
        frame_cap
        if frame_env is None
        else np.minimum(frame_cap, np.broadcast_to(frame_env[None, :, None], bjk.shape)[live])
    )
    val = np.where(np.isfinite(sens), np.minimum((comm + tau0 * sens) * (1 + SAFETY), cap), NEG)
    term[live] = val
    out[1:] = term.sum(axis=1)
    return out


def envelope_head_bound(
    params: SystemParams,
    r0: float,
    frames: int,
    frame_cap: float = np.inf,
    rbar: _Table | None = None,
    frame_env: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Bounds ``H[k]`` [bit/Hz] on the throughput of the first ``k = 0 .. frames`` frames
    of every trajectory that starts at ``|x(0)| = r0`` (its end is free).

    **Envelope.** A frame's sensing hover ends inside the frame, so by the start of frame
    ``j`` the UAV has hovered ``(j - 1) tau0`` and flown at most ``V ((j - 1)(T_f - tau0))``:
    ``|x| >= R_j = max(r0 - V (j - 1)(T_f - tau0), 0)`` there; during frame ``j`` outside
    its own hover it keeps moving at speed ``<= V``, so at the ``s``-th second of its
    non-sensing time ``|x| >= max(R_j - V s, 0)``, and it senses at ``|x| >= R_{j+1}``
    (the farthest the envelope can get before the hover ends). ``f`` decreases in
    ``|x|``, hence frame ``j`` earns at most

    ``B_j = J(R_j, T_f - tau0) + tau0 sup{R_s(x): |x| >= R_{j+1}}``

    whatever its sensing instant (``J`` of :func:`toward_user_throughput`, ``Rbar`` of
    :func:`sensing_sup_table`, or ``rbar`` if given; the comm part is the same for
    every instant because ``J(R, a) + J(max(R - V a, 0), b) = J(R, a + b)``). Every
    frame also earns at most ``frame_cap`` (pass ``C*``, module step 1 of
    :mod:`ipsac.letter.certificate.certify`), so ``H[k] = sum_{j <= k} min(B_j, frame_cap)``. The
    bound is exact while the optimum flies at full speed toward the user (the long
    transients of short frames), where interval bounds lose a box width per frame.
    By time reversal the same bounds hold for the last ``k`` frames with
    ``r0 = |x_F|``. ``H[k] = -inf`` once a frame has no sensing-feasible position.
    """
    v, tf, tau0 = params.max_speed, params.frame_length, params.sensing_time
    j = np.arange(frames + 1, dtype=float)
    r = np.maximum(abs(r0) - v * j * (tf - tau0), 0.0)  # r[j] = R_{j+1}
    comm = toward_user_throughput(params, r[:-1], np.full(frames, tf - tau0))
    sens = (sensing_sup_table(params) if rbar is None else rbar)(r[1:])
    b = (comm + tau0 * sens) * (1 + SAFETY)
    env = frame_envelopes(params, r0, frames) if frame_env is None else frame_env
    b = np.where(np.isfinite(sens), np.minimum(np.minimum(b, frame_cap), env), NEG)
    return np.r_[0.0, np.cumsum(b)]
