"""Trajectory and sensing schemes for (P1): the paper's four and the certified optimum.

Every scheme reduces to a *sensing plan*: one hover position ``x_l`` and start
instant ``t_l`` per frame. Between the hovers the UAV sends data with MRT along the
optimal connecting flight (:mod:`ipsac.letter.flight`: toward the user and back), which is
optimal for any plan, so a plan determines the whole solution. Only the benchmarks
differ in what they send during sensing.

Schemes (names as :func:`solve` takes them):

``"upper-bound"``
    (SP2) without (P1d), Lemmas 2-3: hover at ``x_r*`` and fly toward the user,
    frames alternating in time.
``"proposed"``
    The paper's location-constrained design for (P3), Section III-C, made explicit
    (see :func:`proposed`).
``"optimal"``
    Best plan of (P3) from a time-position lattice DP and a continuous refinement,
    bracketed by the certificate (:mod:`ipsac.letter.schemes.optimal`,
    :mod:`ipsac.letter.certificate.certify`).
``"precoder-only"``, ``"time-division"``
    The benchmarks of Section IV.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from ipsac.core.errors import InfeasibleError
from ipsac.letter.flight import connection_throughput, segment_throughput
from ipsac.letter.model import (
    communication_rate,
    mrt_precoder,
    optimal_precoder,
    sensing_feasible,
    sensing_rate,
    sensing_snr,
)
from ipsac.letter.params import SystemParams
from ipsac.letter.solution import SensingInterval, Solution, plan_breakpoints

__all__ = [
    "require_sensing_region",
    "proposed_plan",
    "proposed_plan_toward",
    "frame_throughput",
    "plan_throughput",
    "plan_solution",
    "sensing_location",
    "rate_stationary_points",
    "sensing_windows",
    "plan_terms",
    "viterbi",
]


# ----------------------------------------------------------------------------- helpers
def require_sensing_region(params: SystemParams) -> tuple[float, float]:
    """The sensing-feasible interval ``(D - r, D + r)``; InfeasibleError if it is empty."""
    lo, hi = params.sensing_interval
    if math.isnan(lo):
        raise InfeasibleError(
            f"gain_threshold = {params.gain_threshold:g} exceeds M*P_max/H^2 = "
            f"{params.max_gain_threshold:.6g}: no UAV position can meet the beam pattern "
            "gain constraint (P1a)"
        )
    return lo, hi


def _distance_to_interval(x: float, lo: float, hi: float) -> float:
    return max(lo - x, 0.0, x - hi)


def plan_throughput(
    params: SystemParams, xs: NDArray[np.float64], ts: NDArray[np.float64], start: float, end: float
) -> float:
    """Throughput [bit/Hz] of the sensing plan ``(xs, ts)`` with optimal flights between.

    ``sum_l tau0 R_s(x_l)`` plus the optimal MRT flights start -> x_1 -> ... -> x_L -> end;
    ``-inf`` if some flight would exceed ``V_max``.
    """
    node, edge, first, last = plan_terms(
        params, np.asarray(xs, float)[:, None], np.asarray(ts, float)[:, None], start, end
    )
    return float(node.sum() + edge.sum() + first[0] + last[0])


def plan_solution(
    params: SystemParams,
    scheme: str,
    xs: NDArray[np.float64],
    ts: NDArray[np.float64],
    *,
    start: float,
    end: float,
    data: bool = True,
    free_endpoints: bool = False,
    info: dict[str, Any] | None = None,
) -> Solution:
    """Solution of a sensing plan: hovers at ``(xs, ts)``, optimal flights in between.

    With ``data=True`` the optimal precoder (Proposition 1) serves the user during
    sensing; with ``data=False`` (time division) all power is beamed to the target
    (MRT toward ``v``) and the user receives nothing then.
    """
    xs = np.asarray(xs, dtype=float)
    ts = np.asarray(ts, dtype=float)
    tau0 = params.sensing_time
    if data:
        w = optimal_precoder(params, xs)
        snr = sensing_snr(params, xs)
    else:
        if not np.all(sensing_feasible(params, xs)):
            raise InfeasibleError("time-division: sensing is infeasible at a planned position")
        w = mrt_precoder(params, xs, params.target_distance)
        snr = np.zeros_like(xs)
    frames = np.floor(ts / params.frame_length + 1e-9).astype(int) + 1
    sensing = [
        SensingInterval(
            frame=int(l),
            start=float(t),
            end=float(t + tau0),
            position=float(x),
            precoder=w[i],
            snr=float(snr[i]),
            data=data,
        )
        for i, (l, t, x) in enumerate(zip(frames, ts, xs))
    ]
    t, x = plan_breakpoints(params, xs, ts, start, end)
    return Solution.build(params, scheme, t, x, sensing, free_endpoints=free_endpoints, info=info)


def plan_terms(
    params: SystemParams, xs: NDArray[np.float64], ts: NDArray[np.float64], start: float, end: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Node values ``tau0 R_s(x_l)``, and inner, first and last flight values of plans.

    ``xs``, ``ts`` have shape (L, C) (C candidate points per frame). Returns node (L, C),
    edge (L-1, C, C) (-inf where the flight is too fast), first (C,), last (C,).
    """
    tau0, v, T = params.sensing_time, params.max_speed, params.duration
    node = params.sensing_time * sensing_rate(params, xs)
    gap = ts[1:, None, :] - ts[:-1, :, None] - tau0
    # Back-to-back hovers (t_{l+1} = t_l + tau0) leave a gap of a few ulps either way.
    gap = np.where(np.abs(gap) <= 1e-12 * params.frame_length, 0.0, gap)
    dist = np.abs(xs[1:, None, :] - xs[:-1, :, None])
    edge = connection_throughput(params, xs[:-1, :, None], xs[1:, None, :], np.maximum(gap, 0.0))
    # Rounding of points placed exactly on a max-speed line, or computed by two routes.
    slack, tol = 1 + 1e-12, 1e-12 * max(1.0, abs(params.target_distance), abs(start), abs(end))
    edge = np.where((gap >= 0) & (dist <= v * gap * slack + tol), edge, -np.inf)
    first = connection_throughput(params, start, xs[0], ts[0])
    first = np.where(np.abs(xs[0] - start) <= v * ts[0] * slack + tol, first, -np.inf)
    g_last = T - ts[-1] - tau0
    last = connection_throughput(params, xs[-1], end, np.maximum(g_last, 0.0))
    reach = v * np.maximum(g_last, 0.0) * slack + tol
    last = np.where((g_last >= -tol) & (np.abs(end - xs[-1]) <= reach), last, -np.inf)
    return node, edge, first, last


def viterbi(
    node: NDArray[np.float64],
    edge: NDArray[np.float64],
    first: NDArray[np.float64],
    last: NDArray[np.float64],
) -> tuple[float, NDArray[np.intp]]:
    """Best choice of one candidate per frame: max of first + sum node + sum edge + last.

    Shapes: node (L, C), edge (L-1, C, C) (from candidate i of frame l to j of l+1),
    first and last (C,). Returns the best value and the chosen index per frame.
    """
    L, C = node.shape
    score = first + node[0]
    back = np.zeros((L, C), dtype=np.intp)
    cols = np.arange(C)
    for l in range(1, L):  # loop over frames on C x C arrays; the J evaluations are batched
        tot = score[:, None] + edge[l - 1]
        back[l] = np.argmax(tot, axis=0)
        score = tot[back[l], cols] + node[l]
    total = score + last
    choice = np.empty(L, dtype=np.intp)
    choice[-1] = int(np.argmax(total))
    for l in range(L - 1, 0, -1):
        choice[l - 1] = back[l, choice[l]]
    return float(total[choice[-1]]), choice


# ------------------------------------------------------------------------- upper bound
def frame_throughput(params: SystemParams, x_r: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Per-frame throughput ``C(x_r)`` [bit/Hz] of (SP2), eq. (7).

    ``C = tau0 R_s(x_r) + (1/V) ∫_{x'}^{|x_r|} f dx + (T_f - tau0 - (|x_r| - x')/V) f(0)``
    with ``x' = max(|x_r| - V (T_f - tau0), 0)``: sense at ``x_r``, then fly toward the
    user at ``V_max`` and hover over it if reached. (The paper's equation has the
    integral's limits reversed and the hover term misprinted; docs/theory/letter.md.) NaN where
    sensing is infeasible.
    """
    x_r = np.asarray(x_r, dtype=float)
    v = params.max_speed
    fly = params.frame_length - params.sensing_time
    r = np.abs(x_r)
    turn = np.maximum(r - v * fly, 0.0)
    flight_time = (r - turn) / v
    return (
        params.sensing_time * sensing_rate(params, x_r)
        + segment_throughput(params, r, turn, flight_time)
        + (fly - flight_time) * communication_rate(params, 0.0)
    )


def _maximize_1d(
    func: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    lo: float,
    hi: float,
    step: float,
    n_refine: int = 4,
) -> tuple[float, float]:
    """Global maximum of a 1-D function on ``[lo, hi]``: dense grid, then bounded Brent
    refinement around the best local maxima of the grid."""
    if hi - lo <= 1e-12 * max(1.0, abs(lo)):
        x = np.array([0.5 * (lo + hi)])
        return float(x[0]), float(func(x)[0])
    n = int(min(max(math.ceil((hi - lo) / step), 2000), 400_000)) + 1
    grid = np.linspace(lo, hi, n)
    vals = np.nan_to_num(func(grid), nan=-np.inf)
    peaks = np.flatnonzero(np.r_[True, vals[1:] >= vals[:-1]] & np.r_[vals[:-1] >= vals[1:], True])
    peaks = peaks[np.argsort(vals[peaks])[::-1][:n_refine]]
    best_x, best_v = float(grid[peaks[0]]), float(vals[peaks[0]])
    for i in peaks:
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, n - 1)]
        res = minimize_scalar(
            lambda z: -float(np.nan_to_num(func(np.array([z]))[0], nan=-np.inf)),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-10 * max(1.0, abs(b))},
        )
        if -res.fun > best_v:
            best_x, best_v = float(res.x), float(-res.fun)
    return best_x, best_v


def sensing_location(params: SystemParams) -> dict[str, float]:
    """Optimal sensing location ``x_r*`` of (SP2) by 1-D search (Lemma 3).

    Returns a dict with ``x_r`` [m], ``turn`` (``x'``, the point nearest the user
    reached in a frame) [m], ``frame_throughput`` ``C(x_r*)`` [bit/Hz], and
    ``condition_residual``: the relative residual of eq. (9),
    ``tau0 V R_s'(x_r*) = f(x') - f(x_r*)``, which vanishes at an interior optimum
    (``interior`` tells whether ``x_r*`` lies strictly inside the feasible set).
    """
    lo, hi = require_sensing_region(params)
    span = 2 * params.target_distance + 10 * params.altitude
    lo, hi = max(lo, -span), min(hi, span)
    step = params.altitude / (40 * params.antennas)
    x_r, c = _maximize_1d(lambda z: frame_throughput(params, z), lo, hi, step)
    v = params.max_speed
    turn = max(abs(x_r) - v * (params.frame_length - params.sensing_time), 0.0)
    h = 1e-5 * params.altitude
    a, b = max(x_r - h, lo), min(x_r + h, hi)
    deriv = float((sensing_rate(params, b) - sensing_rate(params, a)) / (b - a)) if b > a else 0.0
    lhs = params.sensing_time * v * deriv * math.copysign(1.0, x_r) if x_r != 0 else 0.0
    rhs = float(communication_rate(params, turn) - communication_rate(params, x_r))
    scale = max(abs(lhs), abs(rhs), 1e-300)
    interior = (x_r - lo > 10 * h) and (hi - x_r > 10 * h) and abs(x_r) > 10 * h
    return {
        "x_r": x_r,
        "turn": turn,
        "frame_throughput": c,
        "condition_residual": abs(lhs - rhs) / scale if interior else float("nan"),
        "interior": bool(interior),
    }


# ---------------------------------------------------------------------------- proposed
def sensing_windows(params: SystemParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-frame windows ``[t_lo, t_hi]`` of feasible sensing start instants for (P3).

    At instant ``t`` of frame ``l`` a sensing position is reachable from ``x_I`` and
    can still reach ``x_F`` iff ``d_I <= V (t - (l-1) tau0)`` and
    ``d_F <= V (T - t - (L-l+1) tau0)``, with ``d_I``, ``d_F`` the distances of
    ``x_I``, ``x_F`` from the sensing-feasible interval.

    Raises
    ------
    InfeasibleError
        If (P3) has no feasible solution, with the reason.
    """
    lo_s, hi_s = require_sensing_region(params)
    L, tf, tau0, v, T = (
        params.frames,
        params.frame_length,
        params.sensing_time,
        params.max_speed,
        params.duration,
    )
    d_i = _distance_to_interval(params.x_start, lo_s, hi_s)
    d_f = _distance_to_interval(params.x_end, lo_s, hi_s)
    l = np.arange(1, L + 1, dtype=float)
    t_lo = np.maximum((l - 1) * tf, d_i / v + (l - 1) * tau0)
    t_hi = np.minimum(l * tf - tau0, T - (L - l + 1) * tau0 - d_f / v)
    _check_p3_feasible(params, t_lo, t_hi, d_i, d_f)
    return t_lo, np.maximum(t_hi, t_lo)


def rate_stationary_points(params: SystemParams, max_points: int = 4) -> NDArray[np.float64]:
    """Local maxima of the sensing rate ``R_s`` inside the sensing-feasible interval [m].

    Lemma 3 (``MultipleSensingLocation``) allows a sensing location where ``g'(x) = 0``
    (``g`` read as ``R_s``): a UAV passing such a point at full speed loses nothing by
    sensing there. Dense grid (spacing ``H / (40 M)``) over the interval clipped to
    ``|x| <= 2 D + 10 H``, then bounded Brent around the grid's interior local maxima;
    at most ``max_points``, best first.
    """
    lo, hi = require_sensing_region(params)
    span = 2 * params.target_distance + 10 * params.altitude
    lo, hi = max(lo, -span), min(hi, span)
    if not hi > lo:
        return np.empty(0)
    step = params.altitude / (40 * params.antennas)
    n = int(min(max(math.ceil((hi - lo) / step), 2000), 400_000)) + 1
    grid = np.linspace(lo, hi, n)
    vals = np.nan_to_num(sensing_rate(params, grid), nan=-np.inf)
    inner = np.flatnonzero((vals[1:-1] > vals[:-2]) & (vals[1:-1] >= vals[2:])) + 1
    inner = inner[np.argsort(vals[inner])[::-1][:max_points]]
    out = []
    for i in inner:
        a, b = grid[i - 1], grid[i + 1]
        res = minimize_scalar(
            lambda z: -float(np.nan_to_num(sensing_rate(params, z), nan=-np.inf)),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-10 * max(1.0, abs(b))},
        )
        out.append(float(res.x) if -res.fun >= vals[i] else float(grid[i]))
    return np.array(out)


def proposed_plan_toward(
    params: SystemParams, x_target: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sensing plan ``(x_l, t_l)`` (two arrays of shape (L,), [m] and [s]) of the
    Proposed design steered toward the sensing position ``x_target`` [m].

    The UAV senses at the reachable point nearest ``x_target``, at the instants of
    Lemma 3 chosen by a Viterbi pass (:func:`ipsac.letter.schemes.closed_form.proposed`
    with ``x_target = x_r*`` of eq. (9)).
    """
    lo_s, hi_s = require_sensing_region(params)
    L, tau0, v, T = params.frames, params.sensing_time, params.max_speed, params.duration
    xi, xf = params.x_start, params.x_end
    t_lo, t_hi = sensing_windows(params)
    l = np.arange(1, L + 1, dtype=float)

    def reach(t: NDArray[np.float64], ll: NDArray[np.float64], target) -> NDArray[np.float64]:
        a = t - (ll - 1) * tau0  # flight time available since the start
        b = T - t - (L - ll + 1) * tau0  # flight time left to reach the end
        lo = np.maximum.reduce([xi - v * a, xf - v * b, np.full_like(t, lo_s)])
        hi = np.minimum.reduce([xi + v * a, xf + v * b, np.full_like(t, hi_s)])
        return np.clip(target, lo, np.maximum(lo, hi))

    def arrive_depart(x: float) -> list[NDArray[np.float64]]:
        t_arr = np.clip(abs(x - xi) / v + (l - 1) * tau0, t_lo, t_hi)
        t_dep = np.clip(T - (L - l + 1) * tau0 - abs(x - xf) / v, t_lo, t_hi)
        return [t_arr, t_dep]

    # Lemma 3 candidates per frame: start of frame, end of frame, the instants at
    # which x_r* is first reachable (arrival) and last left (departure), and the
    # instants at which the reach from x_I and the reach to x_F cross (the turn back
    # "at T/2" when x_r* cannot be reached and left in time).
    mid = 0.5 * ((l - 1) * tau0 + T - (L - l + 1) * tau0)
    t_down = np.clip(mid + 0.5 * (xi - xf) / v, t_lo, t_hi)
    t_up = np.clip(mid + 0.5 * (xf - xi) / v, t_lo, t_hi)
    cand_t = np.stack([t_lo, t_hi, *arrive_depart(x_target), t_down, t_up], axis=1)  # (L, 6)
    cand_x = reach(cand_t, l[:, None], x_target)
    # Lemma 3's other case: a stationary point x_s of R_s, sensed when the UAV passes
    # it (first reachable / last left) and, if it is out of reach, the nearest point.
    extra_t, extra_x = [], []
    for x_s in rate_stationary_points(params):
        if abs(x_s - x_target) <= 1e-9 * max(1.0, abs(x_target)):
            continue
        t_s = np.stack(arrive_depart(x_s), axis=1)
        extra_t.append(t_s)
        extra_x.append(reach(t_s, l[:, None], x_s))
    if extra_t:
        cand_t = np.concatenate([cand_t, *extra_t], axis=1)
        cand_x = np.concatenate([cand_x, *extra_x], axis=1)
    # Viterbi over the candidates of each frame; edges are optimal flights.
    _, choice = viterbi(*plan_terms(params, cand_x, cand_t, xi, xf))
    idx = np.arange(L)
    return cand_x[idx, choice], cand_t[idx, choice]


def _check_p3_feasible(
    params: SystemParams,
    t_lo: NDArray[np.float64],
    t_hi: NDArray[np.float64],
    d_i: float,
    d_f: float,
) -> None:
    """Raise InfeasibleError with the reason if (P3) has no feasible solution.

    (P3) is feasible iff for every frame some instant in it lets a sensing position be
    reached from ``x_I`` and still reach ``x_F`` (the windows ``[t_lo, t_hi]`` are
    nonempty) and ``|x_I - x_F| <= V (T - L tau0)``.
    """
    v, tau0 = params.max_speed, params.sensing_time
    reach = v * (params.frame_length - tau0)
    tol = 1e-9 * params.frame_length
    lo_s, hi_s = params.sensing_interval
    if d_i > reach * (1 + 1e-12):
        raise InfeasibleError(
            f"start = {params.x_start:g} m is {d_i:.6g} m from the sensing-feasible positions "
            f"[{lo_s:.6g}, {hi_s:.6g}] m, farther than the {reach:.6g} m the UAV can fly in the "
            "first frame before its sensing must begin"
        )
    if d_f > reach * (1 + 1e-12):
        raise InfeasibleError(
            f"end = {params.x_end:g} m is {d_f:.6g} m from the sensing-feasible positions "
            f"[{lo_s:.6g}, {hi_s:.6g}] m, farther than the {reach:.6g} m the UAV can fly in the "
            "last frame after its sensing"
        )
    if abs(params.x_start - params.x_end) > v * (params.duration - params.frames * tau0) * (
        1 + 1e-12
    ):
        raise InfeasibleError(
            "start and end are too far apart to fly between in the time left by sensing"
        )
    bad = np.flatnonzero(t_lo > t_hi + tol)
    if bad.size:
        raise InfeasibleError(
            f"frame {bad[0] + 1}: no sensing instant lets the UAV reach the sensing-feasible "
            f"positions [{lo_s:.6g}, {hi_s:.6g}] m from the start and still reach the end in time"
        )


def proposed_plan(params: SystemParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sensing positions and instants ``(x_l, t_l)`` of the Proposed design (see :func:`proposed`)."""
    return proposed_plan_toward(params, sensing_location(params)["x_r"])
