"""Boundary-state chain of :mod:`ipsac.letter.certificate.certify`: frames joined at their boundary positions.

Step 5 of the argument written out in :mod:`ipsac.letter.certificate.certify`: the interval bound
``F_UB`` on the one-frame value between boundary positions
(:func:`frame_operator_bound`), its max-plus powers with the two-frame growth
extrapolation for long horizons (``_powers``, ``_growth``, ``_extend``) and the
refinement loop :func:`boundary_bound` (:class:`BoundaryBound`). The flight and
sensing-rate bounds come from :mod:`ipsac.letter.certificate.bounds`; every public name is
re-exported by :mod:`ipsac.letter.certificate.certify`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ipsac.letter.certificate.bounds import (
    _NEG,
    _SAFETY,
    _frame_envelopes,
    _min_abs,
    _position_range,
    envelope_end_bound,
    envelope_head_bound,
    frame_bound,
    sensing_rate_bound,
    sensing_sup_table,
    toward_user_throughput,
)
from ipsac.letter.flight import rate_antiderivative
from ipsac.letter.model import communication_rate
from ipsac.letter.params import SystemParams

__all__ = ["BoundaryBound", "frame_operator_bound", "boundary_bound"]


def _dist_range(
    al: NDArray[np.float64],
    ah: NDArray[np.float64],
    bl: NDArray[np.float64],
    bh: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """min and max of ``|a - b|`` over ``a in [al, ah]`` (rows), ``b in [bl, bh]`` (columns)."""
    al, ah, bl, bh = al[:, None], ah[:, None], bl[None, :], bh[None, :]
    lo = np.maximum(np.maximum(bl - ah, al - bh), 0.0)
    hi = np.maximum(np.abs(bh - al), np.abs(ah - bl))
    return lo, hi


def _gub(
    params: SystemParams,
    a: NDArray[np.float64],
    fa: NDArray[np.float64],
    b: NDArray[np.float64],
    fb: NDArray[np.float64],
    d: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:func:`flight_bound` ``(a, b, d)`` for ``a, b >= 0`` from precomputed antiderivatives
    ``fa = F(a)``, ``fb = F(b)`` (:func:`ipsac.letter.flight.rate_antiderivative`), broadcast.

    The same closed form as :func:`ipsac.letter.flight.connection_throughput`: when
    ``|a - b| <= V d`` the flight turns at ``m = max((a + b - V d)/2, 0)`` and earns
    ``(F(a) + F(b) - 2 F(m))/V + (d - (a + b - 2 m)/V) f(0)`` (the hover term is nonzero
    only when ``m = 0``); otherwise ``J(r, d)`` with ``r = max(a, b)``, which is
    ``(F(r) - F(r - V d))/V`` if ``r >= V d`` and ``F(r)/V + (d - r/V) f(0)`` if not.
    Only the turning point's ``F`` is evaluated here, and only where it is not 0.
    """
    v = params.max_speed
    f0 = float(communication_rate(params, 0.0))
    a, fa, b, fb, d = np.broadcast_arrays(a, fa, b, fb, d)
    ok = np.abs(a - b) <= v * d
    m = np.maximum(0.5 * (a + b - v * d), 0.0)
    r = np.maximum(a, b)
    fr = np.where(a >= b, fa, fb)
    z = np.where(ok, m, np.maximum(r - v * d, 0.0))
    fz = np.zeros(z.shape)
    pos = z > 0
    fz[pos] = rate_antiderivative(params, z[pos])
    val_ok = (fa + fb - 2.0 * fz) / v + (d - (a + b - 2.0 * m) / v) * f0
    val_no = (fr - fz) / v + np.maximum(d - r / v, 0.0) * f0
    return np.where(ok, val_ok, val_no)


def _frame_values(
    params: SystemParams,
    pl: NDArray[np.float64],
    ph: NDArray[np.float64],
    xl: NDArray[np.float64],
    xh: NDArray[np.float64],
):
    """Yield ``(c, near, val)``: the bound of :func:`frame_operator_bound` for frames that
    sense in ``[xl_c, xh_c]``, on the states ``near`` within one frame's flight of it
    (``val[i, j]`` for ``near[i] -> near[j]``)."""
    v, tau0 = params.max_speed, params.sensing_time
    fly = params.frame_length - tau0
    ap, ax = _min_abs(pl, ph), _min_abs(xl, xh)
    f_ap, f_ax = rate_antiderivative(params, ap), rate_antiderivative(params, ax)
    node = tau0 * sensing_rate_bound(params, xl, xh)  # (K,)
    # Whatever the endpoints, a frame sensing in X_k earns at most its free-endpoint
    # value tau0 R_s + J(|x|, T_f - tau0) (superadditivity of J, module step 1).
    cap = node + toward_user_throughput(params, ax, np.full_like(ax, fly))
    dpx_lo, dpx_hi = _dist_range(pl, ph, xl, xh)  # (N, K)
    dlo_t, dhi_t = np.minimum(dpx_lo / v, fly), np.minimum(dpx_hi / v, fly)
    slack = v * fly * (1 + 1e-12) + 1e-9
    for c in range(ax.size):
        if not np.isfinite(node[c]):
            continue
        near = np.flatnonzero(dpx_lo[:, c] <= slack)  # states within one frame's flight
        if near.size == 0:
            continue
        dl = dpx_lo[near, c]
        ok = (dl[:, None] + dl[None, :]) <= slack
        apn = ap[near]
        best = np.full((near.size, near.size), _NEG)
        # d1 = |x - p| / V in [dlo, dhi]: (a) flies p -> x in d1 and x -> p' in fly - d1;
        # the sum of two flight bounds convex in d1 is largest at d1 = dlo or dhi.
        # (b) is the same with the roles of p and p' exchanged (d2 = |p' - x| / V).
        fapn = f_ap[near]
        for d1 in (dlo_t[near, c], dhi_t[near, c]):
            first = _gub(params, apn, fapn, ax[c], f_ax[c], d1)  # (n,)
            rest = _gub(
                params, ax[c], f_ax[c], apn[None, :], fapn[None, :], (fly - d1)[:, None]
            )  # [i, j]
            np.maximum(best, first[:, None] + rest, out=best)  # (a)
            # [i, j] = Gub(|P_i|, |X|, fly - d1_j) = rest[j, i]: Gub is symmetric in its
            # two positions (substitute s -> d - s in its integral).
            np.maximum(
                best, rest.T + first[None, :], out=best
            )  # (b): x -> p'toward_user_throughput in d2
        yield c, near, np.where(ok, np.minimum(best + node[c], cap[c]) * (1 + _SAFETY), _NEG)


def frame_operator_bound(
    params: SystemParams,
    pl: NDArray[np.float64],
    ph: NDArray[np.float64],
    xl: NDArray[np.float64],
    xh: NDArray[np.float64],
    *,
    keep_tensor: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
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
    n, k = pl.size, xl.size
    out = np.full((n, n), _NEG)
    tensor = np.full((n, k, n), -np.inf, dtype=np.float32) if keep_tensor else None
    for c, near, val in _frame_values(params, pl, ph, xl, xh):
        sub = np.ix_(near, near)
        out[sub] = np.maximum(out[sub], val)
        if tensor is not None:
            # float32, rounded up (it is used to prune, so it must stay a bound).
            v32 = val.astype(np.float32)
            tensor[near[:, None], c, near[None, :]] = np.where(
                np.isfinite(v32), np.nextafter(v32, np.float32(np.inf)), v32
            )
    return out, tensor


def _maxplus_vec(vec: NDArray[np.float64], mat: NDArray[np.float64]) -> NDArray[np.float64]:
    """``out[j] = max_i vec[i] + mat[i, j]``."""
    fin = np.isfinite(vec)
    if not np.any(fin):
        return np.full(mat.shape[1], _NEG)
    return np.max(vec[fin, None] + mat[fin], axis=0)


def _powers(
    vec: NDArray[np.float64],
    mat: NDArray[np.float64],
    k: int,
    cap: NDArray[np.float64] | None = None,
) -> list[NDArray[np.float64]]:
    """``out[l + 1] = min(T out[l], cap[l + 1])`` for ``l < k`` (``T`` the max-plus product
    with ``mat``; no cap if ``cap`` is None or past its end). With ``V*_l <= cap[l]`` pointwise each
    ``out[l]`` bounds ``V*_l``: ``V*_{l+1} <= T V*_l <= T out[l]`` (``T`` is monotone)."""
    ncap = 0 if cap is None else len(cap)
    out = [vec if ncap == 0 else np.minimum(vec, cap[0])]
    for l in range(k):
        nxt = _maxplus_vec(out[-1], mat)
        out.append(nxt if l + 1 >= ncap else np.minimum(nxt, cap[l + 1]))
    return out


def _growth(
    seq: list[NDArray[np.float64]], k: int, mat: NDArray[np.float64] | None = None
) -> float:
    """``g'`` with ``T^2 W <= W + 2 g'`` pointwise for ``W = seq[k]``.

    Without ``mat`` the sequence must be the exact powers (``seq[k] = T^2 seq[k-2]``):
    ``g' = max_i (V_k(i) - V_{k-2}(i)) / 2``, since ``V_k <= V_{k-2} + 2 g'`` gives
    ``T^2 V_k <= T^2 V_{k-2} + 2 g' = V_k + 2 g'``. With ``mat`` (capped sequences, where
    ``seq[k]`` may lie below ``T^2 seq[k-2]``) ``T^2 W`` is computed:
    ``g' = max_i (T^2 W - W)(i) / 2``. ``+inf`` if ``T^2 W`` is finite where ``W`` is not.
    """
    if mat is None:
        a, b = seq[k], seq[k - 2]
    else:
        b = seq[k]
        a = _maxplus_vec(_maxplus_vec(b, mat), mat)
    fa = np.isfinite(a)
    if np.any(fa & ~np.isfinite(b)):
        return math.inf
    if not np.any(fa):
        return _NEG
    return float(np.max(a[fa] - b[fa])) / 2.0


def _growths(
    seq: list[NDArray[np.float64]], mat: NDArray[np.float64] | None = None
) -> dict[int, float]:
    """:func:`_growth` at the last two steps (one per parity), for :func:`_extend`."""
    kmax = len(seq) - 1
    return {k: _growth(seq, k, mat) for k in (kmax, kmax - 1) if k >= 2}


def _extend(
    seq: list[NDArray[np.float64]], n: int, growth: dict[int, float] | None = None
) -> NDArray[np.float64]:
    """Pointwise upper bound on ``V_n`` from ``V_0 .. V_K`` (``seq``) by the induction
    ``T^2 V_k <= V_k + 2 g'  =>  V_{k+2m} <= T^{2m} V_k <= V_k + 2 m g'`` (``T`` monotone,
    ``T(V + c) = T V + c``); ``growth`` from :func:`_growths` (default: ``seq`` holds the
    exact powers)."""
    kmax = len(seq) - 1
    if n <= kmax:
        return seq[n]
    if growth is None:
        growth = _growths(seq)
    best = np.full(seq[0].shape, np.inf)
    for k in (kmax, kmax - 1):
        if k < 2 or (n - k) % 2:
            continue
        g = growth[k]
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


def boundary_bound(
    params: SystemParams,
    *,
    incumbent: float = -np.inf,
    tol: float = 1e-7,
    deadline: float = math.inf,
    max_states: int = 700,
    max_sensing: int = 4000,
    steps: int = 40,
    cap_steps: int = 40,
    max_iter: int = 60,
) -> BoundaryBound:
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
    sp = np.unique(
        np.concatenate(
            [
                np.linspace(a, b, max(2, int(48 * (b - a) / max(shi - slo, 1e-300)) + 1))
                for a, b in zip(cuts[:-1], cuts[1:])
            ]
            or [np.array([slo, shi])]
        )
    )
    pl, ph = (sp[:-1], sp[1:]) if sp.size > 1 else (sp, sp)
    xcuts = sorted({xlo, xhi} | {c for c in (0.0, params.target_distance) if xlo < c < xhi})
    xp = np.unique(
        np.concatenate(
            [np.linspace(a, b, 33) for a, b in zip(xcuts[:-1], xcuts[1:])] or [np.array([xlo, xhi])]
        )
    )
    xl, xh = (xp[:-1], xp[1:]) if xp.size > 1 else (xp, xp)
    upper = np.inf
    it = 0
    scale = max(abs(incumbent), 1.0) if math.isfinite(incumbent) else 1.0
    # Envelope caps on the first (last) kc frames; exact powers until the chains from
    # every state have had time to cross the state range (the capped vectors' transient
    # must settle before the two-frame growth is read off), then the induction.
    kc = min(cap_steps, L)
    crossing = int(math.ceil((shi - slo) / max(v * fly, 1e-300))) if fly > 0 else 0
    ks = min(L, max(steps, kc + min(crossing, 400) + 8))
    c_star = frame_bound(params)[1]
    # Envelope bounds on the first / last l frames (time reversal for the last).
    rbar = sensing_sup_table(params)
    fe_i = _frame_envelopes(params, xi, kc)
    fe_f = fe_i if xf == xi else _frame_envelopes(params, xf, kc)
    env_i = envelope_head_bound(params, xi, kc, c_star, rbar, fe_i)
    env_f = env_i if xf == xi else envelope_head_bound(params, xf, kc, c_star, rbar, fe_f)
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
        # Each power is capped by the envelope bounds on the first (last) l frames: free
        # end, and ending in the state (its point nearest the user).
        r_end = _min_abs(sl, sh)
        cap_i = np.minimum(
            env_i[:, None], envelope_end_bound(params, xi, r_end, kc, c_star, rbar, fe_i)
        )
        cap_f = (
            cap_i
            if xf == xi
            else np.minimum(
                env_f[:, None], envelope_end_bound(params, xf, r_end, kc, c_star, rbar, fe_f)
            )
        )
        fwd = _powers(e_i, mat, ks, cap=cap_i)
        bwd = _powers(e_f, mat.T, ks, cap=cap_f)
        g_f, g_b = _growths(fwd, mat), _growths(bwd, mat.T)
        a = min(ks, L)
        total = fwd[a] + _extend(bwd, L - a, g_b)
        fin = np.isfinite(total)
        ub = (
            float(np.max(total[fin]))
            if np.any(fin)
            else (_NEG if np.all(total == _NEG) else np.inf)
        )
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
        ef = {l: _extend(fwd, l, g_f) for l in edge_l}
        eb = {l: _extend(bwd, l, g_b) for l in edge_l}
        thr_s = np.full(n, _NEG)
        for l in edge_l:
            if 1 <= l <= L - 1:
                thr_s = np.maximum(thr_s, ef[l] + eb[L - l])
        # Bound on the chains whose frame l (1..L) senses in X_k: the frame's box values
        # plus W[i, j] = max_l (bound on the first l-1 frames ending in P_i) + (bound on
        # the last L-l frames from P_j), every term an upper bound.
        wmat = np.full((n, n), _NEG)
        for l in edge_l:
            if 1 <= l <= L:
                u = ef[l - 1] if l - 1 in ef else _extend(fwd, l - 1, g_f)
                np.maximum(wmat, u[:, None] + eb[L - l][None, :], out=wmat)
        thr_x = np.full(xl.size, _NEG)
        if tensor is not None:
            fin_w = np.isfinite(wmat)
            if np.any(fin_w):
                rows = np.flatnonzero(fin_w.any(axis=1))
                cols = np.flatnonzero(fin_w.any(axis=0))
                wsub = wmat[np.ix_(rows, cols)]
                tsub = tensor[rows][:, :, cols]
                for c0 in range(0, xl.size, 64):
                    thr_x[c0 : c0 + 64] = np.max(
                        tsub[:, c0 : c0 + 64, :] + wsub[:, None, :], axis=(0, 2)
                    )
        else:
            # Too many (state, sensing, state) triples to keep: a second pass over the
            # frame values, reduced on the fly (the same bounds, twice the cost).
            for c, near, val in _frame_values(params, sl, sh, xl, xh):
                thr_x[c] = np.max(val + wmat[np.ix_(near, near)])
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
    return BoundaryBound(
        upper=upper,
        states=int(pl.size) + 2,
        sensing_intervals=int(xl.size),
        iterations=it,
        steps=ks,
    )
