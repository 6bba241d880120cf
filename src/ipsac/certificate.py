"""A rigorous upper bound on (P3), endpoints included, by branch and bound.

What is bounded
---------------
Every solution of (P3) is, without loss, a sensing plan ``z_l = (x_l, t_l)`` (hover
position and sensing start of frame ``l``) joined by optimal MRT flights
(:mod:`ipsac.flight`), with throughput

``Phi = G(x_I, x_1, t_1) + sum_l tau0 R_s(x_l) + sum_l G(x_l, x_{l+1}, t_{l+1} - t_l - tau0)
+ G(x_L, x_F, T - t_L - tau0)``

where ``G(a, b, d)`` is the best MRT flight from ``a`` to ``b`` in time ``d``.

The bound (every step an inequality)
------------------------------------
1. **Cutting the horizon.** Split ``[0, T]`` at ``K1 T_f`` and ``T - K2 T_f``. The
   throughput of any feasible trajectory over the first ``K1`` frames is at most
   ``Head(K1, x_I)``, the optimum of the same chain with a free end at ``K1 T_f``
   (its last flight ends anywhere, so the best one flies toward the user:
   ``J(|x|, s)`` below). By time reversal (the constraints of (P3) are symmetric in
   time, frame ``l`` <-> ``L + 1 - l``), the last ``K2`` frames give at most
   ``Head(K2, x_F)``. Each middle frame, with free endpoints, gives at most ``C* =
   max_x C(x)``, ``C(x) = tau0 R_s(x) + J(|x|, T_f - tau0)`` (Lemma 2's frame:
   sensing at ``x`` at instant ``t`` earns ``tau0 R_s(x) + J(|x|, a) + J(|x|, b)``
   with ``a + b = T_f - tau0``, and ``J(r, .)`` is convex with ``J(r, 0) = 0``, hence
   superadditive). So ``Phi <= Head(K1, x_I) + (L - K1 - K2) C* + Head(K2, x_F)``
   for every ``K1 + K2 <= L``; for small ``L`` the whole chain is bounded at once.
   ``Head(1)`` and ``Head(2)`` use that a plan's value is convex in its sensing
   instants for fixed positions (each flight value ``G`` is convex in its duration),
   so the instants sit at vertices (frame ends, or full-speed arrival/departure):
   :func:`head_one_bound`, :func:`head_two_bound`. The least of all these is kept.

   Known slack: free-end heads ignore the parity of the (SP2) two-frame cycle in
   the middle (for odd ``L`` with ``x_I = x_F`` a frame is lost that the bound
   does not see: the 20 s frames of the figures), and transients longer than two
   frames (short frames) are cut after two frames. Step 5 removes both.
2. **Flights.** For every ``a`` in an interval ``A``, ``b`` in ``B`` and ``d <= d_max``,
   the optimal flight satisfies ``|x(s)| >= e(s) = max(alpha - V s, beta - V (d - s), 0)``
   with ``alpha = min_A |x|``, ``beta = min_B |x|`` (speed limit), and ``f`` decreases
   in ``|x|``, so ``G(a, b, d) <= Gub(alpha, beta, d) = ∫_0^d f(e(s)) ds``, which is
   nondecreasing in ``d`` (the integrand grows with ``d`` and ``f > 0``): evaluate it
   at ``d_max``. ``Gub`` equals :func:`ipsac.flight.connection_throughput` when
   ``|alpha - beta| <= V d`` and ``J(max(alpha, beta), d)`` otherwise, with
   ``J(r, d) = ∫_0^d f(max(r - V s, 0)) ds``. A box pair whose positions are farther
   apart than ``V d_max`` (or with ``d_max < 0``) admits no flight: ``-inf``.
3. **Sensing rate.** ``R_s = log2(1 + gamma0 P_max M / (x^2 + H^2) * phi(u, rho))``
   (Proposition 1) with ``phi = 1`` if ``rho^2 >= u``, else
   ``(sqrt(u) rho + sqrt(1-rho^2) sqrt(1-u))^2``. Writing ``u = sin^2 a``,
   ``rho = cos b`` the second branch is ``sin^2(a + b)`` on ``a + b >= pi/2``, so
   ``phi`` is nonincreasing in ``u`` and nondecreasing in ``rho``. Over an interval
   of ``x``: ``x^2 + H^2`` and ``u`` (proportional to ``(x - D)^2 + H^2``) take
   their minima in closed form; ``Delta = s_c - s_r`` (difference of the direction
   sines) lies in ``[min s_c - max s_r, max s_c - min s_r]`` (each sine is
   monotone in the distance to its point); ``rho(Delta) = |(1/M) sum_m exp(j pi m
   Delta)|`` is ``pi (M-1)/2``-Lipschitz, so on ``[D1, D2]`` it is at most
   ``(rho(D1) + rho(D2))/2 + pi (M-1)/4 (D2 - D1)``, and at most 1.
4. **Branch and bound.** Each frame's ``(x, t)`` domain is cut into boxes. With the
   node bound (3) and the edge bounds (2), a max-plus forward and backward pass gives,
   for every box, an upper bound on every plan through it; the largest is an upper
   bound on the chain. A box whose bound is below a feasible chain's value (the
   incumbent) holds no optimum and is dropped; the others are halved (in ``x`` or
   in ``t``, whichever is wider in units of ``V t``) until the bracket is below the
   tolerance or the budget is spent. The incumbent is the best of the plans handed
   in and of the box centres chosen jointly by a Viterbi pass (exact values).
   ``C*`` is bounded the same way in one dimension.

5. **Boundary-state chain** (:func:`boundary_bound`, the tightest route when ``L >= 2``).
   Frames interact only through the positions ``p_l = x(l T_f)`` at their boundaries,
   so the optimum is exactly the max-plus chain ``F(x_I, p_1) + ... + F(p_{L-1}, x_F)``
   of the one-frame value ``F(p, p')`` (one frame from ``p`` to ``p'`` with one sensing
   hover; the same function for every frame). Its interval bound ``F_UB``
   (:func:`frame_operator_bound`) uses the vertex argument of step 1 for the sensing
   instant, ties the two flights' durations (their sum is ``T_f - tau0``; the sum of
   two flight bounds is convex in the split, so the split's ends suffice), and caps
   each sensing box by its own free-endpoint value ``tau0 R_s + J(|x|, T_f - tau0)``
   (step 1's superadditivity), which makes the periodic middle exact. Long horizons
   cost a few frames: ``V_{k+2m} <= V_k + 2 m g'`` with ``g' = max (V_k - V_{k-2})/2``
   (two-frame steps, so the parity of the (SP2) cycle is kept). State and sensing
   intervals through which no chain can beat the incumbent are dropped, the others
   halved.

Every bound is rounded up by a relative ``1e-12`` against floating-point error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .flight import connection_throughput, rate_antiderivative
from .model import communication_rate, sensing_rate
from .params import SystemParams

__all__ = ["Certificate", "sensing_rate_bound", "flight_bound", "frame_bound", "chain_bound",
           "head_one_bound", "head_two_bound", "frame_operator_bound", "boundary_bound",
           "p3_upper_bound"]

_NEG = -np.inf
_SAFETY = 1e-12  # relative margin added to every upper bound


@dataclass(frozen=True)
class Certificate:
    """Bracket of the optimum of (P3): ``rate <= optimum <= upper_bound``.

    Attributes
    ----------
    upper_bound : float
        Rigorous upper bound on the average rate of (P3) [bit/s/Hz].
    rate : float
        Average rate of the reported (feasible) solution [bit/s/Hz].
    gap : float
        ``(upper_bound - rate) / rate``, relative.
    tol : float
        The gap that was asked for.
    converged : bool
        ``gap <= tol``.
    seconds : float
        Wall time spent on the bound.
    method : str
        How the bound was obtained (``"boundary"``, ``"chain"``,
        ``"head<k>+middle+tail<k>"``, ``"frame"``).
    """

    upper_bound: float
    rate: float
    gap: float
    tol: float
    converged: bool
    seconds: float
    method: str

    def to_dict(self) -> dict[str, Any]:
        return {"upper_bound": self.upper_bound, "rate": self.rate, "gap": self.gap,
                "tol": self.tol, "converged": self.converged, "seconds": self.seconds,
                "method": self.method}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Certificate":
        return cls(upper_bound=float(d["upper_bound"]), rate=float(d["rate"]), gap=float(d["gap"]),
                   tol=float(d.get("tol", math.nan)), converged=bool(d.get("converged", False)),
                   seconds=float(d.get("seconds", math.nan)), method=str(d.get("method", "")))


# ------------------------------------------------------------------ elementary bounds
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


# ------------------------------------------------------------------ chain B&B
@dataclass
class _Boxes:
    xl: NDArray[np.float64]
    xh: NDArray[np.float64]
    tl: NDArray[np.float64]
    th: NDArray[np.float64]

    @property
    def size(self) -> int:
        return int(self.xl.size)

    def take(self, idx: NDArray[np.bool_] | NDArray[np.intp]) -> "_Boxes":
        return _Boxes(self.xl[idx], self.xh[idx], self.tl[idx], self.th[idx])

    def split(self, idx: NDArray[np.bool_], speed: float) -> "_Boxes":
        """Halve the boxes ``idx`` along their wider side (``x`` vs ``V t``); keep the rest."""
        keep = self.take(~idx)
        s = self.take(idx)
        along_x = (s.xh - s.xl) >= speed * (s.th - s.tl)
        xm, tm = 0.5 * (s.xl + s.xh), 0.5 * (s.tl + s.th)
        a = _Boxes(s.xl, np.where(along_x, xm, s.xh), s.tl, np.where(along_x, s.th, tm))
        b = _Boxes(np.where(along_x, xm, s.xl), s.xh, np.where(along_x, s.tl, tm), s.th)
        return _Boxes(*(np.concatenate([getattr(keep, f), getattr(a, f), getattr(b, f)])
                        for f in ("xl", "xh", "tl", "th")))


def _edge_bound(params: SystemParams, a: _Boxes, b: _Boxes) -> NDArray[np.float64]:
    v, tau0 = params.max_speed, params.sensing_time
    dmax = b.th[None, :] - a.tl[:, None] - tau0
    gap = np.maximum.reduce([b.xl[None, :] - a.xh[:, None], a.xl[:, None] - b.xh[None, :],
                             np.zeros((a.size, b.size))])
    ok = (dmax >= 0) & (gap <= v * np.maximum(dmax, 0.0) * (1 + 1e-12) + 1e-9)
    val = flight_bound(params, _min_abs(a.xl, a.xh)[:, None], _min_abs(b.xl, b.xh)[None, :], dmax)
    return np.where(ok, val * (1 + _SAFETY), _NEG)


def _edge_exact(params: SystemParams, xa, ta, xb, tb) -> NDArray[np.float64]:
    v, tau0 = params.max_speed, params.sensing_time
    d = tb[None, :] - ta[:, None] - tau0
    dist = np.abs(xb[None, :] - xa[:, None])
    ok = (d >= 0) & (dist <= v * np.maximum(d, 0.0))
    val = connection_throughput(params, xa[:, None], xb[None, :], np.maximum(d, 0.0))
    return np.where(ok, val, _NEG)


def _maxplus(score: NDArray[np.float64], edge: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    tot = score[:, None] + edge
    arg = np.argmax(tot, axis=0)
    return tot[arg, np.arange(edge.shape[1])], arg


def _initial_boxes(params: SystemParams, l: int, x0: float, nx: int, nt: int) -> _Boxes:
    tf, tau0, v = params.frame_length, params.sensing_time, params.max_speed
    lo, hi = _position_range(params)
    reach = v * (l * tf - l * tau0)
    lo, hi = max(lo, x0 - reach), min(hi, x0 + reach)
    if hi < lo:
        return _Boxes(*(np.empty(0) for _ in range(4)))
    xs = np.linspace(lo, hi, nx + 1)
    ts = np.linspace((l - 1) * tf, l * tf - tau0, nt + 1)
    X, T = np.meshgrid(np.arange(nx), np.arange(nt), indexing="ij")
    X, T = X.ravel(), T.ravel()
    return _Boxes(xs[X], xs[X + 1], ts[T], ts[T + 1])


@dataclass(frozen=True)
class ChainBound:
    """Outcome of :func:`chain_bound` (throughputs in bit/Hz)."""

    lower: float
    upper: float
    plan_x: NDArray[np.float64]
    plan_t: NDArray[np.float64]
    boxes: int
    iterations: int


def chain_bound(params: SystemParams, frames: int, start: float, end: float | None = None, *,
                incumbent: float = -np.inf, tol: float = 1e-9, deadline: float = math.inf,
                max_boxes: int = 1500, nx: int = 48, nt: int = 4) -> ChainBound:
    """Bracket the optimum of the chain of the first ``frames`` frames from ``start`` at 0.

    ``end=None``: free end at ``frames * T_f`` (``Head`` of the module docstring);
    otherwise the UAV must be at ``end`` at ``T`` (then ``frames`` must be ``L``).
    ``incumbent`` is the value of a known feasible chain (it only speeds pruning).
    Stops when ``upper - lower <= tol * |lower|``, at ``deadline`` (``time.perf_counter``)
    or when the boxes per frame would exceed ``max_boxes``.
    """
    tf, tau0 = params.frame_length, params.sensing_time
    t_end = frames * tf if end is None else params.duration
    boxes = [_initial_boxes(params, l, start, nx, nt) for l in range(1, frames + 1)]
    if any(b.size == 0 for b in boxes):
        return ChainBound(-np.inf, -np.inf, np.empty(0), np.empty(0), 0, 0)
    lower = incumbent
    best_x = best_t = np.empty(0)
    upper = np.inf
    it = 0
    while True:
        it += 1
        node = [tau0 * sensing_rate_bound(params, b.xl, b.xh) for b in boxes]
        b0 = boxes[0]
        gap0 = _min_abs(b0.xl, b0.xh, start)
        first = np.where(gap0 <= params.max_speed * b0.th * (1 + 1e-12) + 1e-9,
                         flight_bound(params, abs(start), _min_abs(b0.xl, b0.xh), b0.th) * (1 + _SAFETY),
                         _NEG)
        bl = boxes[-1]
        d_last = t_end - bl.tl - tau0
        alpha = _min_abs(bl.xl, bl.xh)
        if end is None:
            last = np.where(d_last >= 0, _j(params, alpha, d_last) * (1 + _SAFETY), _NEG)
        else:
            gap1 = _min_abs(bl.xl, bl.xh, end)
            last = np.where((d_last >= 0) & (gap1 <= params.max_speed * np.maximum(d_last, 0) * (1 + 1e-12) + 1e-9),
                            flight_bound(params, alpha, abs(end), d_last) * (1 + _SAFETY), _NEG)
        edges = [_edge_bound(params, boxes[l], boxes[l + 1]) for l in range(frames - 1)]
        fwd = [first + node[0]]
        for l in range(frames - 1):
            fwd.append(_maxplus(fwd[-1], edges[l])[0] + node[l + 1])
        bwd = [last]
        for l in range(frames - 2, -1, -1):
            bwd.insert(0, np.max(edges[l] + (node[l + 1] + bwd[0])[None, :], axis=1))
        through = [f + b for f, b in zip(fwd, bwd)]
        upper = float(np.max(through[0]))
        # Incumbent: Viterbi over the box centres with exact values.
        cx = [0.5 * (b.xl + b.xh) for b in boxes]
        ct = [0.5 * (b.tl + b.th) for b in boxes]
        rs = [params.sensing_time * np.nan_to_num(sensing_rate(params, x), nan=-np.inf) for x in cx]
        ok0 = np.abs(cx[0] - start) <= params.max_speed * ct[0]
        score = np.where(ok0, connection_throughput(params, start, cx[0], ct[0]), _NEG) + rs[0]
        backs = []
        for l in range(frames - 1):
            score, arg = _maxplus(score, _edge_exact(params, cx[l], ct[l], cx[l + 1], ct[l + 1]))
            score = score + rs[l + 1]
            backs.append(arg)
        dl = t_end - ct[-1] - tau0
        if end is None:
            fin = np.where(dl >= 0, _j(params, cx[-1], dl), _NEG)
        else:
            fin = np.where((dl >= 0) & (np.abs(cx[-1] - end) <= params.max_speed * np.maximum(dl, 0)),
                           connection_throughput(params, cx[-1], end, np.maximum(dl, 0)), _NEG)
        total = score + fin
        k = int(np.argmax(total))
        if total[k] > lower:
            lower = float(total[k])
            idx = [k]
            for l in range(frames - 2, -1, -1):
                idx.insert(0, int(backs[l][idx[0]]))
            best_x = np.array([cx[l][i] for l, i in enumerate(idx)])
            best_t = np.array([ct[l][i] for l, i in enumerate(idx)])
        scale = max(abs(lower), 1.0)
        if not np.isfinite(upper) or upper - lower <= tol * scale or time.perf_counter() > deadline:
            break
        margin = 1e-12 * scale
        new = []
        grow = False
        for b, th in zip(boxes, through):
            keep = th >= lower - margin
            b, th = b.take(keep), th[keep]
            split = th > lower + 0.5 * tol * scale
            if b.size + int(split.sum()) > max_boxes:
                # Split the most promising boxes only.
                room = max(max_boxes - b.size, 0)
                order = np.argsort(th)[::-1][:room]
                split = np.zeros(b.size, dtype=bool)
                split[order] = th[order] > lower + 0.5 * tol * scale
            grow |= bool(np.any(split))
            new.append(b.split(split, params.max_speed) if np.any(split) else b)
        boxes = new
        if not grow:
            break
    return ChainBound(lower=lower, upper=max(upper, lower), plan_x=best_x, plan_t=best_t,
                      boxes=sum(b.size for b in boxes), iterations=it)


def _head_one_values(params: SystemParams, x0: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact best one-frame head through a sensing position ``x`` (both vertex instants)."""
    from .flight import segment_throughput
    v, fly, tau0 = params.max_speed, params.frame_length - params.sensing_time, params.sensing_time
    rs = np.nan_to_num(sensing_rate(params, x), nan=-np.inf)
    d0 = np.abs(x - x0) / v
    ok = d0 <= fly
    a = segment_throughput(params, np.full_like(x, x0), x, d0) + _j(params, x, np.maximum(fly - d0, 0.0))
    b = connection_throughput(params, np.full_like(x, x0), x, np.full_like(x, fly))
    return np.where(ok, np.maximum(a, b) + tau0 * rs, _NEG)


def head_one_bound(params: SystemParams, x0: float, *, tol: float = 1e-10,
                   max_iter: int = 200, max_intervals: int = 400_000) -> tuple[float, float]:
    """Rigorous bracket of ``Head(1, x0)`` [bit/Hz] by a 1-D branch and bound.

    For a fixed sensing position ``x`` the head ``G(x0, x, t) + tau0 R_s(x) +
    J(|x|, T_f - tau0 - t)`` is convex in ``t`` (``G`` and ``J`` are convex in their
    time: their derivatives ``f(m)`` and ``f(max(r - V s, 0))`` grow with it), so its
    maximum over ``t in [|x - x0|/V, T_f - tau0]`` is at an end: (a) arrive at full
    speed and sense at once, or (b) sense at the frame's end. Over an interval ``I``
    of positions: (b) <= ``Gub(|x0|, min_I |x|, T_f - tau0) + tau0 max_I R_s``; (a) <=
    ``Gub(|x0|, min_I |x|, max_I d0) + J(min_I |x|, T_f - tau0 - min_I d0) + tau0
    max_I R_s`` with ``d0 = |x - x0|/V``, and when ``I`` lies on the straight path
    from ``x0`` toward the user, (a) is exactly ``J(|x0|, T_f - tau0) + tau0 R_s(x)``
    (the flights before and after sensing join into one flight toward the user).
    """
    v, fly, tau0 = params.max_speed, params.frame_length - params.sensing_time, params.sensing_time
    lo, hi = _position_range(params)
    lo, hi = max(lo, x0 - v * fly), min(hi, x0 + v * fly)
    if hi < lo:
        return _NEG, _NEG
    cuts = sorted({lo, hi} | {c for c in (0.0, x0, x0 - math.copysign(v * fly, x0)) if lo < c < hi})
    if len(cuts) < 2:
        cuts = [lo, hi]
    pieces = [np.linspace(a, b, 65) for a, b in zip(cuts[:-1], cuts[1:])]
    xl = np.concatenate([g[:-1] for g in pieces])
    xh = np.concatenate([g[1:] for g in pieces])
    j_full = float(_j(params, np.array([abs(x0)]), np.array([fly]))[0])
    best, ub = _NEG, np.inf
    for _ in range(max_iter):
        mid = 0.5 * (xl + xh)
        best = max(best, float(np.max(np.r_[_head_one_values(params, x0, np.r_[mid, xl, xh]), _NEG])))
        rs = tau0 * sensing_rate_bound(params, xl, xh)
        alpha = _min_abs(xl, xh)
        d_lo = _min_abs(xl, xh, x0) / v
        d_hi = np.maximum(np.abs(xl - x0), np.abs(xh - x0)) / v
        b = flight_bound(params, abs(x0), alpha, np.full_like(xl, fly))
        a = (flight_bound(params, abs(x0), alpha, np.minimum(d_hi, fly))
             + _j(params, alpha, np.maximum(fly - d_lo, 0.0)))
        on_path = ((np.sign(xl) * np.sign(x0) >= 0) & (np.sign(xh) * np.sign(x0) >= 0)
                   & (np.maximum(np.abs(xl), np.abs(xh)) <= abs(x0))
                   & (abs(x0) - np.minimum(np.abs(xl), np.abs(xh)) <= v * fly))
        a = np.where(on_path, np.minimum(a, j_full), a)
        bound = (np.maximum(a, b) * (1 + _SAFETY) + rs)
        ub = float(np.max(bound))
        scale = max(abs(best), 1.0)
        keep = bound >= best - 1e-12 * scale
        if ub - best <= tol * scale or not np.any(keep):
            break
        split = keep & (bound > best + 0.25 * tol * scale)
        xl_k, xh_k = xl[keep & ~split], xh[keep & ~split]
        c = 0.5 * (xl[split] + xh[split])
        xl = np.concatenate([xl_k, xl[split], c])
        xh = np.concatenate([xh_k, c, xh[split]])
        if xl.size > max_intervals:
            break
    return best, max(ub, best)


def _far(lo: NDArray[np.float64], hi: NDArray[np.float64], c) -> NDArray[np.float64]:
    """``max |x - c|`` over ``[lo, hi]``."""
    return np.maximum(np.abs(lo - c), np.abs(hi - c))


def _pair_gap(al, ah, bl, bh):
    """min and max of ``|a - b|`` over interval pairs (broadcast)."""
    gap = np.maximum.reduce(np.broadcast_arrays(bl - ah, al - bh, 0.0 * (al + bl)))
    span = np.maximum(np.abs(bh - al), np.abs(ah - bl))
    return gap, span


def head_two_bound(params: SystemParams, x0: float, *, incumbent: float = -np.inf,
                   tol: float = 1e-9, deadline: float = math.inf, max_intervals: int = 2500,
                   max_iter: int = 40) -> tuple[float, float]:
    """Rigorous bracket of ``Head(2, x0)`` [bit/Hz]: two frames from ``x0``, free end.

    Stages: the first sensing position ``x1``, the position ``y`` at ``T_f`` and the
    second sensing position ``x2``, each cut into intervals. Frame 1 given ``(x1, y)``
    is convex in its sensing instant (as in :func:`head_one_bound`), so it is at most
    the larger of its two vertices: arrive at ``x1`` at full speed, or leave it at
    full speed for ``y``; over an interval pair every flight is bounded by
    :func:`flight_bound` at the nearest-to-the-user positions and the longest times.
    Frame 2 given ``y`` is the one-frame head of :func:`head_one_bound` from ``y``.
    The bound is the max over ``y`` of the best frame-1 pair plus the best frame-2
    pair (a max-plus chain over the three stages); intervals whose bound is below
    ``incumbent`` are dropped and the others halved.
    """
    v, tf, tau0 = params.max_speed, params.frame_length, params.sensing_time
    fly = tf - tau0
    lo, hi = _position_range(params)
    a1, b1 = max(lo, x0 - v * fly), min(hi, x0 + v * fly)
    ay, by = x0 - v * fly, x0 + v * fly
    a2, b2 = max(lo, ay - v * fly), min(hi, by + v * fly)
    if b1 < a1 or b2 < a2:
        return _NEG, _NEG
    X1 = np.linspace(a1, b1, 65)
    Y = np.linspace(ay, by, 65)
    X2 = np.linspace(a2, b2, 65)
    x1l, x1h, yl, yh, x2l, x2h = X1[:-1], X1[1:], Y[:-1], Y[1:], X2[:-1], X2[1:]
    ax0 = abs(x0)
    lower, upper = incumbent, np.inf
    for _ in range(max_iter):
        n1 = tau0 * sensing_rate_bound(params, x1l, x1h)
        n2 = tau0 * sensing_rate_bound(params, x2l, x2h)
        al1, aly, al2 = _min_abs(x1l, x1h), _min_abs(yl, yh), _min_abs(x2l, x2h)
        d01l, d01h = _min_abs(x1l, x1h, x0) / v, _far(x1l, x1h, x0) / v
        g1y, s1y = _pair_gap(x1l[:, None], x1h[:, None], yl[None, :], yh[None, :])
        d1yl, d1yh = g1y / v, s1y / v
        ok1 = (d01l[:, None] + d1yl <= fly * (1 + 1e-12) + 1e-12)
        va = (flight_bound(params, ax0, al1, np.minimum(d01h, fly))[:, None]
              + flight_bound(params, al1[:, None], aly[None, :], np.maximum(fly - d01l, 0.0)[:, None]))
        vb = (flight_bound(params, ax0, al1[:, None], np.maximum(fly - d1yl, 0.0))
              + flight_bound(params, al1[:, None], aly[None, :], np.minimum(d1yh, fly)))
        e1 = np.where(ok1, np.maximum(va, vb) * (1 + _SAFETY) + n1[:, None], _NEG)      # (N1, NY)
        gy2, sy2 = _pair_gap(yl[:, None], yh[:, None], x2l[None, :], x2h[None, :])
        dy2l, dy2h = gy2 / v, sy2 / v
        ok2 = dy2l <= fly * (1 + 1e-12) + 1e-12
        wa = (flight_bound(params, aly[:, None], al2[None, :], np.minimum(dy2h, fly))
              + _j(params, np.broadcast_to(al2[None, :], dy2l.shape), np.maximum(fly - dy2l, 0.0)))
        wb = flight_bound(params, aly[:, None], al2[None, :], np.full(dy2l.shape, fly))
        e2 = np.where(ok2, np.maximum(wa, wb) * (1 + _SAFETY) + n2[None, :], _NEG)      # (NY, N2)
        best1 = np.max(e1, axis=0)            # over x1, per y
        best2 = np.max(e2, axis=1)            # over x2, per y
        thr_y = best1 + best2
        upper = float(np.max(thr_y))
        thr_1 = np.max(e1 + best2[None, :], axis=1)
        thr_2 = np.max(e2 + best1[:, None], axis=0)
        scale = max(abs(lower), 1.0)
        if upper - lower <= tol * scale or time.perf_counter() > deadline:
            break
        new = []
        for l_, h_, thr in ((x1l, x1h, thr_1), (yl, yh, thr_y), (x2l, x2h, thr_2)):
            keep = thr >= lower - 1e-12 * scale
            split = keep & (thr > lower + 0.5 * tol * scale)
            if keep.sum() + split.sum() > max_intervals:
                order = np.argsort(thr)[::-1]
                room = max(max_intervals - int(keep.sum()), 0)
                chosen = np.zeros_like(split)
                chosen[order[:room]] = True
                split &= chosen
            k = keep & ~split
            m = 0.5 * (l_[split] + h_[split])
            new.append((np.concatenate([l_[k], l_[split], m]), np.concatenate([h_[k], m, h_[split]])))
        if all(n[0].size == o.size for n, o in zip(new, (x1l, yl, x2l))) and not any(
                np.any(n[0] != o) for n, o in zip(new, (x1l, yl, x2l))):
            break
        (x1l, x1h), (yl, yh), (x2l, x2h) = new
    return lower, max(upper, lower)


@dataclass(frozen=True)
class P3Bound:
    """Outcome of :func:`p3_upper_bound` (throughputs in bit/Hz)."""

    upper: float
    method: str
    parts: dict[str, float]
    plan: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None


def p3_upper_bound(params: SystemParams, *, incumbent_plan: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                   tol: float = 1e-7, deadline: float = math.inf, chain_frames: int = 3,
                   max_boxes: int = 600, head_two_intervals: int = 1000) -> P3Bound:
    """Rigorous upper bound on the optimal throughput of (P3) (module docstring).

    The smallest of: ``L C*``; ``Head(K1, x_I) + (L - K1 - K2) C* + Head(K2, x_F)``
    for ``K1, K2 in {1, 2}``, ``K1 + K2 <= L`` (``Head(1)`` by :func:`head_one_bound`,
    ``Head(2)`` by :func:`head_two_bound` while time is left before ``deadline``);
    and, for ``L <= chain_frames``, the whole chain (:func:`chain_bound`).
    ``incumbent_plan`` (sensing positions and starts of a feasible plan) seeds the
    pruning with the value of its own frames.
    """
    from .schemes import plan_terms  # lower layer; no cycle

    L, tf = params.frames, params.frame_length
    xi, xf = params.x_start, params.x_end

    def head_incumbent(k: int, reverse: bool) -> float:
        if incumbent_plan is None or k > L:
            return -np.inf
        xs, ts = incumbent_plan
        if reverse:
            xs, ts = xs[::-1], params.duration - ts[::-1] - params.sensing_time
        x0 = xf if reverse else xi
        node, edge, first, _ = plan_terms(params, xs[:k, None], ts[:k, None], x0, x0)
        fin = _j(params, np.array([xs[k - 1]]), np.array([k * tf - ts[k - 1] - params.sensing_time]))
        return float(node.sum() + edge.sum() + first[0] + fin[0])

    c_lo, c_hi = frame_bound(params)
    cands: dict[str, float] = {"frame": L * c_hi}
    plan = None
    heads: dict[tuple[bool, int], float] = {}
    for rev, x0 in ((False, xi), (True, xf)):
        heads[(rev, 1)] = (heads[(False, 1)] if rev and xi == xf
                           else head_one_bound(params, x0, tol=0.1 * tol)[1])

    def combine() -> None:
        for (r1, k1), h1 in heads.items():
            for (r2, k2), h2 in heads.items():
                if not r1 and r2 and k1 + k2 <= L:
                    cands[f"head{k1}+middle+tail{k2}"] = h1 + (L - k1 - k2) * c_hi + h2
        if L == 1:
            cands["head1"] = min(heads[(False, 1)], heads[(True, 1)])

    combine()
    if L <= chain_frames:
        inc = -np.inf
        if incumbent_plan is not None:
            xs, ts = incumbent_plan
            node, edge, first, last = plan_terms(params, xs[:, None], ts[:, None], xi, xf)
            inc = float(node.sum() + edge.sum() + first[0] + last[0])
        left = deadline - time.perf_counter()
        cb = chain_bound(params, L, xi, xf, incumbent=inc, tol=tol,
                         deadline=time.perf_counter() + 0.5 * left if math.isfinite(left) else deadline,
                         max_boxes=max_boxes)
        cands["chain"] = cb.upper
        plan = (cb.plan_x, cb.plan_t)
    if L >= 2 and min(cands.values()) > 0:
        for rev, x0 in ((False, xi), (True, xf)):
            if rev and xi == xf:
                heads[(True, 2)] = heads[(False, 2)]
                continue
            left = deadline - time.perf_counter()
            if left <= 0:
                break
            dl = time.perf_counter() + (0.5 * left if not rev else left)
            heads[(rev, 2)] = head_two_bound(params, x0, incumbent=head_incumbent(2, rev), tol=tol,
                                             deadline=dl, max_intervals=head_two_intervals)[1]
        combine()
    # A valid bound is finite and not below a feasible plan; anything else would be a
    # numerical failure of one route, and is dropped (L C* always remains).
    floor = -np.inf
    if incumbent_plan is not None:
        xs, ts = incumbent_plan
        node, edge, first, last = plan_terms(params, xs[:, None], ts[:, None], xi, xf)
        floor = float(node.sum() + edge.sum() + first[0] + last[0])
        floor -= 1e-9 * abs(floor)
    cands = {k: v for k, v in cands.items() if math.isfinite(v) and v >= floor} or {"frame": L * c_hi}
    method = min(cands, key=cands.get)
    parts = dict(cands, frame_lower=c_lo, frame_upper=c_hi)
    return P3Bound(upper=cands[method], method=method, parts=parts, plan=plan)


def certify_solution(sol: "Solution", *, gap_tol: float = 1e-6, deadline: float = math.inf,  # noqa: F821
                     refine: Any = None) -> "Solution":  # noqa: F821
    """Attach a :class:`Certificate` to a feasible (P3) solution (a new ``Solution``).

    The bound is the least of :func:`p3_upper_bound` and (``L >= 2``, when the first
    round of the former is not within ``gap_tol``, with 80% of the time left)
    :func:`boundary_bound`, each with the solution as incumbent, until ``(upper - rate) / rate <= gap_tol`` or ``deadline``
    (``time.perf_counter``). For a whole-horizon chain the best plan the bound finds
    is polished by ``refine(xs, ts) -> (xs, ts, value)`` (given by
    :func:`ipsac.optimal.optimal`) and replaces the solution if better.
    """
    import dataclasses

    from .schemes import plan_solution, plan_throughput

    params = sol.params
    t0 = time.perf_counter()
    plan = (sol.sensing_positions, sol.sensing_starts)
    # The chains stop at a fraction of the tolerance: the rest of the gap is the plan's.
    # Finer partitions (x1.5 intervals per round) while the gap is above the tolerance
    # and the deadline allows another round (each round costs about 2.7x the last).
    bound, n, last = None, 300, 0.0
    tried_boundary = False
    while True:
        t_round = time.perf_counter()
        b = p3_upper_bound(params, incumbent_plan=plan, tol=0.5 * gap_tol, deadline=deadline,
                           head_two_intervals=n)
        if bound is None or b.upper < bound.upper:
            bound = b
        if (not tried_boundary and params.frames >= 2
                and bound.upper - sol.throughput > gap_tol * abs(sol.throughput)):
            # The boundary-state chain sees what the cut at the heads cannot (the
            # parity of the two-frame cycle, long transients): most of the time left.
            tried_boundary = True
            left = deadline - time.perf_counter()
            if left > 0:
                bb = boundary_bound(params, incumbent=sol.throughput, tol=gap_tol,
                                    deadline=time.perf_counter() + 0.8 * left if math.isfinite(left) else deadline)
                floor_ = sol.throughput * (1 - 1e-9)
                if math.isfinite(bb.upper) and floor_ <= bb.upper < bound.upper:
                    bound = dataclasses.replace(bound, upper=bb.upper, method="boundary",
                                                parts=dict(bound.parts, boundary=bb.upper))
        last = time.perf_counter() - t_round
        if (bound.upper - sol.throughput) <= gap_tol * abs(sol.throughput):
            break
        if time.perf_counter() + 3.0 * last > deadline:
            break
        n = int(1.5 * n)
    best = sol
    if refine is not None and bound.plan is not None and bound.plan[0].size == params.frames:
        xs, ts = bound.plan
        v0 = plan_throughput(params, xs, ts, params.x_start, params.x_end)
        if np.isfinite(v0) and v0 > sol.throughput * (1 - 1e-3):
            rx, rt, value = refine(xs, ts)
            if value > sol.throughput:
                info = dict(sol.info, refined_from="certificate")
                best = plan_solution(params, sol.scheme, rx, rt, start=params.x_start,
                                     end=params.x_end, info=info)
    rate = best.average_rate
    ub = max(bound.upper / params.duration, rate)
    gap = (ub - rate) / abs(rate) if rate != 0 else (0.0 if ub == rate else math.inf)
    cert = Certificate(upper_bound=float(ub), rate=float(rate), gap=float(gap), tol=float(gap_tol),
                       converged=bool(gap <= gap_tol), seconds=time.perf_counter() - t0,
                       method=bound.method)
    info = dict(best.info, certificate_parts=dict(bound.parts), certificate_intervals=n)
    return dataclasses.replace(best, certificate=cert, info=info)


# ------------------------------------------------- boundary-state max-plus chain
def _dist_range(al: NDArray[np.float64], ah: NDArray[np.float64], bl: NDArray[np.float64],
                bh: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """min and max of ``|a - b|`` over ``a in [al, ah]`` (rows), ``b in [bl, bh]`` (columns)."""
    al, ah, bl, bh = al[:, None], ah[:, None], bl[None, :], bh[None, :]
    lo = np.maximum(np.maximum(bl - ah, al - bh), 0.0)
    hi = np.maximum(np.abs(bh - al), np.abs(ah - bl))
    return lo, hi


def frame_operator_bound(params: SystemParams, pl: NDArray[np.float64], ph: NDArray[np.float64],
                         xl: NDArray[np.float64], xh: NDArray[np.float64], *,
                         keep_tensor: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """``F_UB[i, j] >= F(p, p')`` for every ``p in [pl_i, ph_i]``, ``p' in [pl_j, ph_j]``.

    ``F(p, p')`` is the best throughput [bit/Hz] of one frame flown from ``p`` (at the
    frame's start) to ``p'`` (at its end) with one ``tau0`` sensing hover inside it;
    the sensing position ranges over the intervals ``[xl_k, xh_k]`` (they must cover
    the sensing-feasible positions). For fixed ``(p, x, p')`` the frame's value
    ``G(p, x, t) + tau0 R_s(x) + G(x, p', T_f - tau0 - t)`` is convex in the sensing
    instant ``t`` (each ``G`` is convex in its duration), so it is largest at an end of
    ``t in [|x - p|/V, T_f - tau0 - |p' - x|/V]``: (a) arrive at full speed, or (b)
    leave at full speed. At (a) the flights last ``d1 = |x - p|/V`` and ``T_f - tau0 -
    d1``; over the boxes ``d1 in [dmin(P, X), dmax(P, X)]/V`` and each flight is at
    most :func:`flight_bound` at the nearest-to-the-user positions (``Gub`` is
    nondecreasing and convex in its duration: its derivative is ``f`` at a point that
    moves toward the user), so ``Gub(|P|, |X|, d1) + Gub(|X|, |P'|, T_f - tau0 - d1)``
    is convex in ``d1`` and at most its value at one end of the range; (b) is the same
    with ``d2 = |p' - x|/V``. The sensing term is :func:`sensing_rate_bound`, and the
    frame is capped by the sensing box's free-endpoint value ``tau0 max R_s +
    J(min |X|, T_f - tau0)`` (no frame through ``X`` earns more, module step 1).
    ``-inf`` where ``dmin(P, X) + dmin(X, P') > V (T_f - tau0)`` (no such frame).

    Returns
    -------
    F_UB : ndarray, shape (N, N)
    tensor : ndarray, shape (N, K, N), float32, or None
        The per-sensing-interval values (for choosing what to split), if asked.
    """
    v, tau0 = params.max_speed, params.sensing_time
    fly = params.frame_length - tau0
    ap, ax = _min_abs(pl, ph), _min_abs(xl, xh)
    node = tau0 * sensing_rate_bound(params, xl, xh)              # (K,)
    # Whatever the endpoints, a frame sensing in X_k earns at most its free-endpoint
    # value tau0 R_s + J(|x|, T_f - tau0) (superadditivity of J, module step 1).
    cap = node + _j(params, ax, np.full_like(ax, fly))
    dpx_lo, dpx_hi = _dist_range(pl, ph, xl, xh)                  # (N, K)
    dlo_t, dhi_t = np.minimum(dpx_lo / v, fly), np.minimum(dpx_hi / v, fly)
    n, k = ap.size, ax.size
    out = np.full((n, n), _NEG)
    tensor = np.empty((n, k, n), dtype=np.float32) if keep_tensor else None
    slack = v * fly * (1 + 1e-12) + 1e-9
    for c in range(k):
        if tensor is not None:
            tensor[:, c, :] = -np.inf
        if not np.isfinite(node[c]):
            continue
        near = np.flatnonzero(dpx_lo[:, c] <= slack)   # states within one frame's flight
        if near.size == 0:
            continue
        dl = dpx_lo[near, c]
        ok = (dl[:, None] + dl[None, :]) <= slack
        apn = ap[near]
        best = np.full((near.size, near.size), _NEG)
        # d1 = |x - p| / V in [dlo, dhi]: (a) flies p -> x in d1 and x -> p' in fly - d1;
        # the sum of two flight bounds convex in d1 is largest at d1 = dlo or dhi.
        # (b) is the same with the roles of p and p' exchanged (d2 = |p' - x| / V).
        for d1 in (dlo_t[near, c], dhi_t[near, c]):
            first = flight_bound(params, apn, ax[c], d1)                       # (n,)
            rest = flight_bound(params, ax[c], apn[None, :], (fly - d1)[:, None])  # (n, n): [i, j]
            np.maximum(best, first[:, None] + rest, out=best)                  # (a)
            rest_b = flight_bound(params, apn[:, None], ax[c], (fly - d1)[None, :])  # [i, j]: p_i -> x
            np.maximum(best, rest_b + first[None, :], out=best)                # (b): x -> p'_j in d2
        val = np.where(ok, np.minimum(best + node[c], cap[c]) * (1 + _SAFETY), _NEG)
        sub = np.ix_(near, near)
        out[sub] = np.maximum(out[sub], val)
        if tensor is not None:
            # float32, rounded up (it is used to prune, so it must stay a bound).
            v32 = val.astype(np.float32)
            tensor[near[:, None], c, near[None, :]] = np.where(
                np.isfinite(v32), np.nextafter(v32, np.float32(np.inf)), v32)
    return out, tensor


def _maxplus_vec(vec: NDArray[np.float64], mat: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[j] = max_i vec[i] + mat[i, j]``."""
    fin = np.isfinite(vec)
    if not np.any(fin):
        return np.full(mat.shape[1], _NEG)
    return np.max(vec[fin, None] + mat[fin], axis=0)


def _powers(vec: NDArray[np.float64], mat: NDArray[np.float64], k: int) -> list[NDArray[np.float64]]:
    out = [vec]
    for _ in range(k):
        out.append(_maxplus_vec(out[-1], mat))
    return out


def _growth(seq: list[NDArray[np.float64]], k: int) -> float:
    """``g' = max_i (V_k(i) - V_{k-2}(i)) / 2`` (``+inf`` if some ``V_k(i) > V_{k-2}(i) = -inf``)."""
    a, b = seq[k], seq[k - 2]
    fa = np.isfinite(a)
    if np.any(fa & ~np.isfinite(b)):
        return math.inf
    if not np.any(fa):
        return _NEG
    return float(np.max(a[fa] - b[fa])) / 2.0


def _extend(seq: list[NDArray[np.float64]], n: int) -> NDArray[np.float64]:
    """Pointwise upper bound on ``V_n`` from ``V_0 .. V_K`` (``seq``) by the induction
    ``V_k <= V_{k-2} + 2 g'  =>  V_{k+2m} <= V_k + 2 m g'``."""
    kmax = len(seq) - 1
    if n <= kmax:
        return seq[n]
    best = np.full(seq[0].shape, np.inf)
    for k in (kmax, kmax - 1):
        if k < 2 or (n - k) % 2:
            continue
        g = _growth(seq, k)
        if g == _NEG:
            return np.full(seq[0].shape, _NEG)
        if math.isfinite(g):
            best = np.minimum(best, seq[k] + (n - k) * g)
    return best


@dataclass(frozen=True)
class BoundaryBound:
    """Outcome of :func:`boundary_bound` (throughputs in bit/Hz)."""

    upper: float
    states: int
    sensing_intervals: int
    iterations: int
    steps: int


def boundary_bound(params: SystemParams, *, incumbent: float = -np.inf, tol: float = 1e-7,
                   deadline: float = math.inf, max_states: int = 700, max_sensing: int = 2000,
                   steps: int = 40, max_iter: int = 60) -> BoundaryBound:
    """Rigorous upper bound on (P3)'s optimal throughput by a max-plus chain over the
    positions at the frame boundaries (branch and bound over intervals).

    Frames interact only through ``p_l = x(l T_f)``: the optimum of (P3) is exactly
    ``max F(x_I, p_1) + F(p_1, p_2) + ... + F(p_{L-1}, x_F)`` with the one-frame value
    ``F`` of :func:`frame_operator_bound` (the same for every frame). Cover the
    positions by intervals (plus the points ``x_I`` and ``x_F``) and replace ``F`` by
    its interval bound ``F_UB``: the max-plus chain over intervals is an upper bound
    (every feasible ``p_1 .. p_{L-1}`` lies in some chain of intervals). With the
    one-frame operator ``(T V)(i) = max_j F_UB[i, j] + V(j)`` (monotone, and ``T(V + c)
    = T V + c``), ``V_k = T^k e_{x_F}`` bounds the last ``k`` frames and ``U_a`` (the
    same from ``x_I``, forward) the first ``a``; the bound is ``max_i U_a(i) +
    V_{L-a}(i)``. When ``L`` exceeds the ``2 steps`` frames computed, ``V_n`` is bounded
    by induction: if ``V_k <= V_{k-2} + 2 g'`` pointwise (``g'`` = the largest
    half-difference) then ``V_{k+2} = T^2 V_k <= T^2 (V_{k-2} + 2 g') = V_k + 2 g'``,
    hence ``V_{k+2m} <= V_k + 2 m g'`` (two-frame steps, so the parity of a period-2
    pattern is kept; odd counts start from ``V_{k-1}``). For every state interval the
    bound on the chains through it at boundary ``l`` is ``U_l + V_{L-l}`` (each exact or
    extended as above), and for every sensing interval it is the frame's box value
    plus ``max_l U_{l-1}(i) + V_{L-l}(j)``; intervals below the incumbent for every
    ``l`` carry no chain better than it and are dropped (the bound is then that of the
    other chains, or the incumbent), those above it by more than ``tol`` are halved,
    until the bracket is below ``tol`` (relative), ``deadline``, ``max_iter`` or the
    size caps.
    """
    from .params import SystemParams as _SP  # noqa: F401  (type only)

    L, v = params.frames, params.max_speed
    fly = params.frame_length - params.sensing_time
    xi, xf = params.x_start, params.x_end
    xlo, xhi = _position_range(params)
    if xhi < xlo:
        return BoundaryBound(_NEG, 0, 0, 0, 0)
    slo = max(xlo - v * fly, max(xi, xf) - v * params.duration)
    shi = min(xhi + v * fly, min(xi, xf) + v * params.duration)
    if shi < slo:
        slo = shi = 0.5 * (slo + shi)
    cuts = sorted({slo, shi} | {c for c in (0.0, xi, xf) if slo < c < shi})
    sp = np.unique(np.concatenate([np.linspace(a, b, max(2, int(48 * (b - a) / max(shi - slo, 1e-300)) + 1))
                                   for a, b in zip(cuts[:-1], cuts[1:])] or [np.array([slo, shi])]))
    pl, ph = (sp[:-1], sp[1:]) if sp.size > 1 else (sp, sp)
    xcuts = sorted({xlo, xhi} | {c for c in (0.0, params.target_distance) if xlo < c < xhi})
    xp = np.unique(np.concatenate([np.linspace(a, b, 33) for a, b in zip(xcuts[:-1], xcuts[1:])]
                                  or [np.array([xlo, xhi])]))
    xl, xh = (xp[:-1], xp[1:]) if xp.size > 1 else (xp, xp)
    upper = np.inf
    it = 0
    scale = max(abs(incumbent), 1.0) if math.isfinite(incumbent) else 1.0
    ks = min(steps, L)
    c_star = frame_bound(params)[1]
    while True:
        it += 1
        t_round = time.perf_counter()
        # Points x_I and x_F are their own states (index 0 and 1).
        sl = np.r_[xi, xf, pl]
        sh = np.r_[xi, xf, ph]
        want_tensor = sl.size * sl.size * xl.size <= 3.0e7
        mat, tensor = frame_operator_bound(params, sl, sh, xl, xh, keep_tensor=want_tensor)
        # No frame beats the free-endpoint frame C* (superadditivity, step 1 above).
        np.minimum(mat, c_star, out=mat)
        if tensor is not None:
            np.minimum(tensor, np.float32(c_star * (1 + 1e-6)), out=tensor)
        n = sl.size
        e_i = np.full(n, _NEG)
        e_i[0] = 0.0
        e_f = np.full(n, _NEG)
        e_f[1] = 0.0
        fwd = _powers(e_i, mat, ks)
        bwd = _powers(e_f, mat.T, ks)
        a = min(ks, L)
        total = fwd[a] + _extend(bwd, L - a)
        fin = np.isfinite(total)
        ub = float(np.max(total[fin])) if np.any(fin) else (_NEG if np.all(total == _NEG) else np.inf)
        if not np.isnan(ub):
            upper = min(upper, max(ub, incumbent))
        now = time.perf_counter()
        # The next round costs about as much as the last: stop if it would overrun.
        if (upper - incumbent <= tol * scale) or now + (now - t_round) > deadline or it >= max_iter:
            break
        # Bound on the chains through each state interval, at every boundary l (each
        # term an upper bound: exact powers, or their extension by the induction).
        # Between the exact ends, both extensions are linear in l for each parity of l,
        # so the max over the middle boundaries is at the ends of each parity class:
        # the boundaries near either end suffice.
        edge_l = sorted({l for l in range(0, L + 1) if l <= ks + 3 or l >= L - ks - 3})
        ef = {l: _extend(fwd, l) for l in edge_l}
        eb = {l: _extend(bwd, l) for l in edge_l}
        thr_s = np.full(n, _NEG)
        for l in edge_l:
            if 1 <= l <= L - 1:
                thr_s = np.maximum(thr_s, ef[l] + eb[L - l])
        # Bound on the chains whose frame l (1..L) senses in X_k: the frame's box values
        # plus W[i, j] = max_l (bound on the first l-1 frames ending in P_i) + (bound on
        # the last L-l frames from P_j), every term an upper bound.
        if tensor is not None:
            wmat = np.full((n, n), _NEG)
            for l in edge_l:
                if 1 <= l <= L:
                    u = ef[l - 1] if l - 1 in ef else _extend(fwd, l - 1)
                    np.maximum(wmat, u[:, None] + eb[L - l][None, :], out=wmat)
            fin_w = np.isfinite(wmat)
            thr_x = np.full(xl.size, _NEG)
            if np.any(fin_w):
                rows = np.flatnonzero(fin_w.any(axis=1))
                cols = np.flatnonzero(fin_w.any(axis=0))
                wsub = wmat[np.ix_(rows, cols)]
                tsub = tensor[rows][:, :, cols]
                for c0 in range(0, xl.size, 64):
                    thr_x[c0:c0 + 64] = np.max(tsub[:, c0:c0 + 64, :] + wsub[:, None, :], axis=(0, 2))
        else:
            thr_x = np.full(xl.size, np.inf)
        if math.isfinite(incumbent):
            live_x = thr_x >= incumbent - 1e-12 * scale
            if not np.all(live_x):
                xl, xh, thr_x = xl[live_x], xh[live_x], thr_x[live_x]
        target = incumbent + 0.5 * tol * scale
        grew = False
        s_thr = thr_s[2:]
        # Prune: no chain better than the incumbent passes through these states at any
        # boundary, so the chains that avoid them bound the optimum (with the incumbent).
        if math.isfinite(incumbent):
            live = s_thr >= incumbent - 1e-12 * scale
            if not np.all(live):
                pl, ph, s_thr = pl[live], ph[live], s_thr[live]
                grew = True
        split_s = (s_thr > target) & (ph - pl > 1e-9 * max(1.0, abs(shi)))
        if pl.size + split_s.sum() > max_states:
            room = max(max_states - pl.size, 0)
            order = np.argsort(np.where(split_s, s_thr, _NEG))[::-1][:room]
            chosen = np.zeros_like(split_s)
            chosen[order] = True
            split_s &= chosen
        if np.any(split_s):
            m = 0.5 * (pl[split_s] + ph[split_s])
            pl, ph = np.r_[pl[~split_s], pl[split_s], m], np.r_[ph[~split_s], m, ph[split_s]]
            grew = True
        split_x = (thr_x > target) & (xh - xl > 1e-9 * max(1.0, abs(xhi)))
        if xl.size + split_x.sum() > max_sensing:
            room = max(max_sensing - xl.size, 0)
            order = np.argsort(np.where(split_x, thr_x, _NEG))[::-1][:room]
            chosen = np.zeros_like(split_x)
            chosen[order] = True
            split_x &= chosen
        if np.any(split_x):
            m = 0.5 * (xl[split_x] + xh[split_x])
            xl, xh = np.r_[xl[~split_x], xl[split_x], m], np.r_[xh[~split_x], m, xh[split_x]]
            grew = True
        if not grew:
            break
    return BoundaryBound(upper=upper, states=int(pl.size) + 2, sensing_intervals=int(xl.size),
                         iterations=it, steps=ks)
