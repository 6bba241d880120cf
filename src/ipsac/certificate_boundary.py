"""Boundary-state chain of :mod:`ipsac.certificate`: frames joined at their boundary positions.

Step 5 of the argument written out in :mod:`ipsac.certificate`: the interval bound
``F_UB`` on the one-frame value between boundary positions
(:func:`frame_operator_bound`), its max-plus powers with the two-frame growth
extrapolation for long horizons (``_powers``, ``_growth``, ``_extend``) and the
refinement loop :func:`boundary_bound` (:class:`BoundaryBound`). The flight and
sensing-rate bounds come from :mod:`ipsac.certificate_bounds`; every public name is
re-exported by :mod:`ipsac.certificate`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .certificate_bounds import (_NEG, _SAFETY, _j, _min_abs, _position_range, flight_bound, frame_bound,
                                 sensing_rate_bound)
from .params import SystemParams

__all__ = ["BoundaryBound", "frame_operator_bound", "boundary_bound"]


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
