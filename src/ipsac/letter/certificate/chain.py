"""Chain and head bounds of :mod:`ipsac.letter.certificate.certify`: branch and bound over sensing boxes.

Steps 1 and 4 of the certificate (``docs/theory/letter-certificate.md``): the
branch-and-bound max-plus chain over ``(x, t)`` boxes of a few frames
(:func:`chain_bound`, :class:`ChainBound`) and the free-end heads ``Head(1)`` and
``Head(2)`` from the vertex argument on the sensing instants (:func:`head_one_bound`,
:func:`head_two_bound`). The node and edge bounds come from
:mod:`ipsac.letter.certificate.bounds`; every public name is re-exported by
:mod:`ipsac.letter.certificate.certify`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ipsac.letter.certificate.bounds import (
    NEG,
    SAFETY,
    flight_bound,
    min_abs,
    position_range,
    sensing_rate_bound,
    toward_user_throughput,
)
from ipsac.letter.flight import connection_throughput, segment_throughput
from ipsac.letter.model import sensing_rate
from ipsac.letter.params import SystemParams

__all__ = ["ChainBound", "chain_bound", "head_one_bound", "head_two_bound"]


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

    def take(self, idx: NDArray[np.bool_] | NDArray[np.intp]) -> _Boxes:
        return _Boxes(self.xl[idx], self.xh[idx], self.tl[idx], self.th[idx])

    def split(self, idx: NDArray[np.bool_], speed: float) -> _Boxes:
        """Halve the boxes ``idx`` along their wider side (``x`` vs ``V t``); keep the rest."""
        keep = self.take(~idx)
        s = self.take(idx)
        along_x = (s.xh - s.xl) >= speed * (s.th - s.tl)
        xm, tm = 0.5 * (s.xl + s.xh), 0.5 * (s.tl + s.th)
        a = _Boxes(s.xl, np.where(along_x, xm, s.xh), s.tl, np.where(along_x, s.th, tm))
        b = _Boxes(np.where(along_x, xm, s.xl), s.xh, np.where(along_x, s.tl, tm), s.th)
        return _Boxes(
            *(
                np.concatenate([getattr(keep, f), getattr(a, f), getattr(b, f)])
                for f in ("xl", "xh", "tl", "th")
            )
        )


def _edge_bound(params: SystemParams, a: _Boxes, b: _Boxes) -> NDArray[np.float64]:
    v, tau0 = params.max_speed, params.sensing_time
    dmax = b.th[None, :] - a.tl[:, None] - tau0
    gap = np.maximum.reduce(
        [b.xl[None, :] - a.xh[:, None], a.xl[:, None] - b.xh[None, :], np.zeros((a.size, b.size))]
    )
    ok = (dmax >= 0) & (gap <= v * np.maximum(dmax, 0.0) * (1 + 1e-12) + 1e-9)
    val = flight_bound(params, min_abs(a.xl, a.xh)[:, None], min_abs(b.xl, b.xh)[None, :], dmax)
    return np.where(ok, val * (1 + SAFETY), NEG)


def _edge_exact(params: SystemParams, xa, ta, xb, tb) -> NDArray[np.float64]:
    v, tau0 = params.max_speed, params.sensing_time
    d = tb[None, :] - ta[:, None] - tau0
    dist = np.abs(xb[None, :] - xa[:, None])
    ok = (d >= 0) & (dist <= v * np.maximum(d, 0.0))
    val = connection_throughput(params, xa[:, None], xb[None, :], np.maximum(d, 0.0))
    return np.where(ok, val, NEG)


def _maxplus(
    score: NDArray[np.float64], edge: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    tot = score[:, None] + edge
    arg = np.argmax(tot, axis=0)
    return tot[arg, np.arange(edge.shape[1])], arg


def _initial_boxes(params: SystemParams, l: int, x0: float, nx: int, nt: int) -> _Boxes:
    tf, tau0, v = params.frame_length, params.sensing_time, params.max_speed
    lo, hi = position_range(params)
    reach = v * (l * tf - l * tau0)
    lo, hi = max(lo, x0 - reach), min(hi, x0 + reach)
    if hi < lo:
        return _Boxes(*(np.empty(0) for _ in range(4)))
    xs = np.linspace(lo, hi, nx + 1)
    ts = np.linspace((l - 1) * tf, l * tf - tau0, nt + 1)
    gx, gt = np.meshgrid(np.arange(nx), np.arange(nt), indexing="ij")
    X, T = gx.ravel(), gt.ravel()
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


def chain_bound(
    params: SystemParams,
    frames: int,
    start: float,
    end: float | None = None,
    *,
    incumbent: float = -np.inf,
    tol: float = 1e-9,
    deadline: float = math.inf,
    max_boxes: int = 1500,
    nx: int = 48,
    nt: int = 4,
) -> ChainBound:
    """Bracket the optimum of the chain of the first ``frames`` frames from ``start`` at 0.

    ``end=None``: free end at ``frames * T_f`` (``Head`` of the module docstring);
    otherwise the UAV must be at ``end`` at ``T`` (then ``frames`` must be ``L``).
    ``incumbent`` is the value of a known feasible chain (it only speeds pruning).
    Stops when ``upper - lower <= tol * |lower|`` or when the boxes per frame would
    exceed ``max_boxes``; ``deadline`` (``time.perf_counter``) is a safety stop only.
    """
    tf = params.frame_length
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
        through = _box_bounds(params, boxes, start, end, t_end)
        upper = float(np.max(through[0]))
        value, cx, ct = _centre_plan(params, boxes, start, end, t_end)
        if value > lower:
            lower, best_x, best_t = value, cx, ct
        scale = max(abs(lower), 1.0)
        if not np.isfinite(upper) or upper - lower <= tol * scale or time.perf_counter() > deadline:
            break
        boxes, grow = _refine_boxes(params, boxes, through, lower, tol * scale, max_boxes)
        if not grow:
            break
    return ChainBound(
        lower=lower,
        upper=max(upper, lower),
        plan_x=best_x,
        plan_t=best_t,
        boxes=sum(b.size for b in boxes),
        iterations=it,
    )


def _box_bounds(
    params: SystemParams, boxes: list[_Boxes], start: float, end: float | None, t_end: float
) -> list[NDArray[np.float64]]:
    """Per frame, an upper bound on every chain through each box (forward + backward pass)."""
    tau0, frames = params.sensing_time, len(boxes)
    node = [tau0 * sensing_rate_bound(params, b.xl, b.xh) for b in boxes]
    b0 = boxes[0]
    gap0 = min_abs(b0.xl, b0.xh, start)
    first = np.where(
        gap0 <= params.max_speed * b0.th * (1 + 1e-12) + 1e-9,
        flight_bound(params, abs(start), min_abs(b0.xl, b0.xh), b0.th) * (1 + SAFETY),
        NEG,
    )
    bl = boxes[-1]
    d_last = t_end - bl.tl - tau0
    alpha = min_abs(bl.xl, bl.xh)
    if end is None:
        last = np.where(
            d_last >= 0, toward_user_throughput(params, alpha, d_last) * (1 + SAFETY), NEG
        )
    else:
        gap1 = min_abs(bl.xl, bl.xh, end)
        last = np.where(
            (d_last >= 0) & (gap1 <= params.max_speed * np.maximum(d_last, 0) * (1 + 1e-12) + 1e-9),
            flight_bound(params, alpha, abs(end), d_last) * (1 + SAFETY),
            NEG,
        )
    edges = [_edge_bound(params, boxes[l], boxes[l + 1]) for l in range(frames - 1)]
    fwd = [first + node[0]]
    for l in range(frames - 1):
        fwd.append(_maxplus(fwd[-1], edges[l])[0] + node[l + 1])
    bwd = [last]
    for l in range(frames - 2, -1, -1):
        bwd.insert(0, np.max(edges[l] + (node[l + 1] + bwd[0])[None, :], axis=1))
    return [f + b for f, b in zip(fwd, bwd)]


def _centre_plan(
    params: SystemParams, boxes: list[_Boxes], start: float, end: float | None, t_end: float
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """The best plan over the box centres (Viterbi, exact values): value, positions, starts."""
    tau0, frames = params.sensing_time, len(boxes)
    cx = [0.5 * (b.xl + b.xh) for b in boxes]
    ct = [0.5 * (b.tl + b.th) for b in boxes]
    rs = [params.sensing_time * np.nan_to_num(sensing_rate(params, x), nan=-np.inf) for x in cx]
    ok0 = np.abs(cx[0] - start) <= params.max_speed * ct[0]
    score = np.where(ok0, connection_throughput(params, start, cx[0], ct[0]), NEG) + rs[0]
    backs = []
    for l in range(frames - 1):
        score, arg = _maxplus(score, _edge_exact(params, cx[l], ct[l], cx[l + 1], ct[l + 1]))
        score = score + rs[l + 1]
        backs.append(arg)
    dl = t_end - ct[-1] - tau0
    if end is None:
        fin = np.where(dl >= 0, toward_user_throughput(params, cx[-1], dl), NEG)
    else:
        fin = np.where(
            (dl >= 0) & (np.abs(cx[-1] - end) <= params.max_speed * np.maximum(dl, 0)),
            connection_throughput(params, cx[-1], end, np.maximum(dl, 0)),
            NEG,
        )
    total = score + fin
    k = int(np.argmax(total))
    idx = [k]
    for l in range(frames - 2, -1, -1):
        idx.insert(0, int(backs[l][idx[0]]))
    plan_x = np.array([cx[l][i] for l, i in enumerate(idx)])
    plan_t = np.array([ct[l][i] for l, i in enumerate(idx)])
    return float(total[k]), plan_x, plan_t


def _refine_boxes(
    params: SystemParams,
    boxes: list[_Boxes],
    through: list[NDArray[np.float64]],
    lower: float,
    tol_abs: float,
    max_boxes: int,
) -> tuple[list[_Boxes], bool]:
    """Drop the boxes below ``lower``, halve those above it by more than ``tol_abs / 2``
    (the most promising first, up to ``max_boxes`` per frame); whether any was halved."""
    margin = 1e-12 * max(abs(lower), 1.0)
    new = []
    grow = False
    for b, th in zip(boxes, through):
        keep = th >= lower - margin
        b, th = b.take(keep), th[keep]
        split = th > lower + 0.5 * tol_abs
        if b.size + int(split.sum()) > max_boxes:
            # Split the most promising boxes only.
            room = max(max_boxes - b.size, 0)
            order = np.argsort(th)[::-1][:room]
            split = np.zeros(b.size, dtype=bool)
            split[order] = th[order] > lower + 0.5 * tol_abs
        grow |= bool(np.any(split))
        new.append(b.split(split, params.max_speed) if np.any(split) else b)
    return new, grow


def _head_one_values(
    params: SystemParams, x0: float, x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Exact best one-frame head through a sensing position ``x`` (both vertex instants)."""
    v, fly, tau0 = params.max_speed, params.frame_length - params.sensing_time, params.sensing_time
    rs = np.nan_to_num(sensing_rate(params, x), nan=-np.inf)
    d0 = np.abs(x - x0) / v
    ok = d0 <= fly
    a = segment_throughput(params, np.full_like(x, x0), x, d0) + toward_user_throughput(
        params, x, np.maximum(fly - d0, 0.0)
    )
    b = connection_throughput(params, np.full_like(x, x0), x, np.full_like(x, fly))
    return np.where(ok, np.maximum(a, b) + tau0 * rs, NEG)


def head_one_bound(
    params: SystemParams,
    x0: float,
    *,
    tol: float = 1e-10,
    max_iter: int = 200,
    max_intervals: int = 400_000,
) -> tuple[float, float]:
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
    lo, hi = position_range(params)
    lo, hi = max(lo, x0 - v * fly), min(hi, x0 + v * fly)
    if hi < lo:
        return NEG, NEG
    cuts = sorted({lo, hi} | {c for c in (0.0, x0, x0 - math.copysign(v * fly, x0)) if lo < c < hi})
    if len(cuts) < 2:
        cuts = [lo, hi]
    pieces = [np.linspace(a, b, 65) for a, b in zip(cuts[:-1], cuts[1:])]
    xl = np.concatenate([g[:-1] for g in pieces])
    xh = np.concatenate([g[1:] for g in pieces])
    j_full = float(toward_user_throughput(params, np.array([abs(x0)]), np.array([fly]))[0])
    best, ub = NEG, np.inf
    for _ in range(max_iter):
        mid = 0.5 * (xl + xh)
        best = max(
            best, float(np.max(np.r_[_head_one_values(params, x0, np.r_[mid, xl, xh]), NEG]))
        )
        rs = tau0 * sensing_rate_bound(params, xl, xh)
        alpha = min_abs(xl, xh)
        d_lo = min_abs(xl, xh, x0) / v
        d_hi = np.maximum(np.abs(xl - x0), np.abs(xh - x0)) / v
        b = flight_bound(params, abs(x0), alpha, np.full_like(xl, fly))
        a = flight_bound(params, abs(x0), alpha, np.minimum(d_hi, fly)) + toward_user_throughput(
            params, alpha, np.maximum(fly - d_lo, 0.0)
        )
        on_path = (
            (np.sign(xl) * np.sign(x0) >= 0)
            & (np.sign(xh) * np.sign(x0) >= 0)
            & (np.maximum(np.abs(xl), np.abs(xh)) <= abs(x0))
            & (abs(x0) - np.minimum(np.abs(xl), np.abs(xh)) <= v * fly)
        )
        a = np.where(on_path, np.minimum(a, j_full), a)
        bound = np.maximum(a, b) * (1 + SAFETY) + rs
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


def head_two_bound(
    params: SystemParams,
    x0: float,
    *,
    incumbent: float = -np.inf,
    tol: float = 1e-9,
    deadline: float = math.inf,
    max_intervals: int = 2500,
    max_iter: int = 40,
) -> tuple[float, float]:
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
    ``incumbent`` are dropped and the others halved, for at most ``max_iter`` rounds
    (``deadline``, ``time.perf_counter``, is a safety stop only).
    """
    v, tf, tau0 = params.max_speed, params.frame_length, params.sensing_time
    fly = tf - tau0
    lo, hi = position_range(params)
    a1, b1 = max(lo, x0 - v * fly), min(hi, x0 + v * fly)
    ay, by = x0 - v * fly, x0 + v * fly
    a2, b2 = max(lo, ay - v * fly), min(hi, by + v * fly)
    if b1 < a1 or b2 < a2:
        return NEG, NEG
    X1 = np.linspace(a1, b1, 65)
    Y = np.linspace(ay, by, 65)
    X2 = np.linspace(a2, b2, 65)
    x1l, x1h, yl, yh, x2l, x2h = X1[:-1], X1[1:], Y[:-1], Y[1:], X2[:-1], X2[1:]
    lower, upper = incumbent, np.inf
    for _ in range(max_iter):
        e1, e2 = _head_two_stages(params, x0, x1l, x1h, yl, yh, x2l, x2h)
        best1 = np.max(e1, axis=0)  # over x1, per y
        best2 = np.max(e2, axis=1)  # over x2, per y
        thr_y = best1 + best2
        upper = float(np.max(thr_y))
        thr_1 = np.max(e1 + best2[None, :], axis=1)
        thr_2 = np.max(e2 + best1[:, None], axis=0)
        scale = max(abs(lower), 1.0)
        if upper - lower <= tol * scale or time.perf_counter() > deadline:
            break
        new = [
            _prune_halve(l_, h_, thr, lower, tol * scale, max_intervals)
            for l_, h_, thr in ((x1l, x1h, thr_1), (yl, yh, thr_y), (x2l, x2h, thr_2))
        ]
        if all(n[0].size == o.size for n, o in zip(new, (x1l, yl, x2l))) and not any(
            np.any(n[0] != o) for n, o in zip(new, (x1l, yl, x2l))
        ):
            break
        (x1l, x1h), (yl, yh), (x2l, x2h) = new
    return lower, max(upper, lower)


def _head_two_stages(
    params: SystemParams,
    x0: float,
    x1l: NDArray[np.float64],
    x1h: NDArray[np.float64],
    yl: NDArray[np.float64],
    yh: NDArray[np.float64],
    x2l: NDArray[np.float64],
    x2h: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Interval bounds of ``Head(2)``'s two frames: ``e1`` (N1, NY) over (first sensing
    position, position at ``T_f``) and ``e2`` (NY, N2) over (that position, second
    sensing position), each at the larger of its two vertex instants."""
    v, tau0 = params.max_speed, params.sensing_time
    fly = params.frame_length - tau0
    ax0 = abs(x0)
    n1 = tau0 * sensing_rate_bound(params, x1l, x1h)
    n2 = tau0 * sensing_rate_bound(params, x2l, x2h)
    al1, aly, al2 = min_abs(x1l, x1h), min_abs(yl, yh), min_abs(x2l, x2h)
    d01l, d01h = min_abs(x1l, x1h, x0) / v, _far(x1l, x1h, x0) / v
    g1y, s1y = _pair_gap(x1l[:, None], x1h[:, None], yl[None, :], yh[None, :])
    d1yl, d1yh = g1y / v, s1y / v
    ok1 = d01l[:, None] + d1yl <= fly * (1 + 1e-12) + 1e-12
    va = flight_bound(params, ax0, al1, np.minimum(d01h, fly))[:, None] + flight_bound(
        params, al1[:, None], aly[None, :], np.maximum(fly - d01l, 0.0)[:, None]
    )
    vb = flight_bound(params, ax0, al1[:, None], np.maximum(fly - d1yl, 0.0)) + flight_bound(
        params, al1[:, None], aly[None, :], np.minimum(d1yh, fly)
    )
    e1 = np.where(ok1, np.maximum(va, vb) * (1 + SAFETY) + n1[:, None], NEG)
    gy2, sy2 = _pair_gap(yl[:, None], yh[:, None], x2l[None, :], x2h[None, :])
    dy2l, dy2h = gy2 / v, sy2 / v
    ok2 = dy2l <= fly * (1 + 1e-12) + 1e-12
    wa = flight_bound(
        params, aly[:, None], al2[None, :], np.minimum(dy2h, fly)
    ) + toward_user_throughput(
        params, np.broadcast_to(al2[None, :], dy2l.shape), np.maximum(fly - dy2l, 0.0)
    )
    wb = flight_bound(params, aly[:, None], al2[None, :], np.full(dy2l.shape, fly))
    e2 = np.where(ok2, np.maximum(wa, wb) * (1 + SAFETY) + n2[None, :], NEG)
    return e1, e2


def _prune_halve(
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    thr: NDArray[np.float64],
    lower: float,
    tol_abs: float,
    max_intervals: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Drop the intervals below ``lower``, halve those above it by more than
    ``tol_abs / 2`` (the highest first, up to ``max_intervals`` in all)."""
    scale = max(abs(lower), 1.0)
    keep = thr >= lower - 1e-12 * scale
    split = keep & (thr > lower + 0.5 * tol_abs)
    if keep.sum() + split.sum() > max_intervals:
        order = np.argsort(thr)[::-1]
        room = max(max_intervals - int(keep.sum()), 0)
        chosen = np.zeros_like(split)
        chosen[order[:room]] = True
        split &= chosen
    k = keep & ~split
    m = 0.5 * (lo[split] + hi[split])
    return np.concatenate([lo[k], lo[split], m]), np.concatenate([hi[k], m, hi[split]])
