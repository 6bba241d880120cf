"""Boundary-state chain of :mod:`ipsac.letter.certificate.certify`: frames joined at their boundary positions.

Step 5 of the certificate (``docs/theory/letter-certificate.md``): the interval bound
``F_UB`` on the one-frame value between boundary positions
(:func:`frame_operator_bound`), chained by the capped max-plus powers and the two-frame
growth extrapolation of :mod:`ipsac.letter.certificate.powers`, and the refinement loop
:func:`boundary_bound` (:class:`BoundaryBound`). The flight and
sensing-rate bounds come from :mod:`ipsac.letter.certificate.bounds`; every public name is
re-exported by :mod:`ipsac.letter.certificate.certify`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.letter.certificate.bounds import (
    NEG,
    SAFETY,
    envelope_end_bound,
    envelope_head_bound,
    frame_bound,
    frame_envelopes,
    min_abs,
    position_range,
    sensing_rate_bound,
    sensing_sup_table,
    toward_user_throughput,
)
from ipsac.letter.certificate.powers import capped_powers, extend_powers, growths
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
    ap, ax = min_abs(pl, ph), min_abs(xl, xh)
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
        best = np.full((near.size, near.size), NEG)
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
            np.maximum(best, rest.T + first[None, :], out=best)  # (b): x -> p'_j in d2
        yield c, near, np.where(ok, np.minimum(best + node[c], cap[c]) * (1 + SAFETY), NEG)


def frame_operator_bound(
    params: SystemParams,
    pl: NDArray[np.float64],
    ph: NDArray[np.float64],
    xl: NDArray[np.float64],
    xh: NDArray[np.float64],
    *,
    keep_tensor: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float32] | None]:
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
    out = np.full((n, n), NEG)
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


@dataclass(frozen=True)
class BoundaryBound:
    """Outcome of :func:`boundary_bound` (throughputs in bit/Hz)."""

    upper: float
    states: int
    sensing_intervals: int
    iterations: int
    steps: int


def _state_partition(
    params: SystemParams,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float]:
    """Initial boundary-state intervals ``[pl, ph]`` over the reachable range ``[slo, shi]``."""
    v = params.max_speed
    fly = params.frame_length - params.sensing_time
    xi, xf = params.x_start, params.x_end
    xlo, xhi = position_range(params)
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
    return pl, ph, slo, shi


def _sensing_partition(
    params: SystemParams, xlo: float, xhi: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Initial sensing intervals ``[xl, xh]`` covering ``[xlo, xhi]``, cut at 0 and ``D``."""
    xcuts = sorted({xlo, xhi} | {c for c in (0.0, params.target_distance) if xlo < c < xhi})
    xp = np.unique(
        np.concatenate(
            [np.linspace(a, b, 33) for a, b in zip(xcuts[:-1], xcuts[1:])] or [np.array([xlo, xhi])]
        )
    )
    return (xp[:-1], xp[1:]) if xp.size > 1 else (xp, xp)


@dataclass(frozen=True)
class _Caps:
    """Envelope caps (step 6) on the first ``kc`` frames from ``x_I`` and the last from ``x_F``."""

    params: SystemParams
    kc: int
    c_star: float
    rbar: Any
    fe_i: Any
    fe_f: Any
    env_i: NDArray[np.float64]
    env_f: NDArray[np.float64]

    @classmethod
    def build(cls, params: SystemParams, kc: int, c_star: float) -> _Caps:
        xi, xf = params.x_start, params.x_end
        rbar = sensing_sup_table(params)
        fe_i = frame_envelopes(params, xi, kc)
        fe_f = fe_i if xf == xi else frame_envelopes(params, xf, kc)
        env_i = envelope_head_bound(params, xi, kc, c_star, rbar, fe_i)
        env_f = env_i if xf == xi else envelope_head_bound(params, xf, kc, c_star, rbar, fe_f)
        return cls(params, kc, c_star, rbar, fe_i, fe_f, env_i, env_f)

    def on_states(
        self, sl: NDArray[np.float64], sh: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Caps ``(kc + 1, N)`` on the forward and backward powers, free end and ending
        in each state (its point nearest the user)."""
        p, xi, xf = self.params, self.params.x_start, self.params.x_end
        r_end = min_abs(sl, sh)
        args = (self.kc, self.c_star, self.rbar)
        cap_i = np.minimum(self.env_i[:, None], envelope_end_bound(p, xi, r_end, *args, self.fe_i))
        if xf == xi:
            return cap_i, cap_i
        cap_f = np.minimum(self.env_f[:, None], envelope_end_bound(p, xf, r_end, *args, self.fe_f))
        return cap_i, cap_f


@dataclass
class _Round:
    """One round's chain over the current intervals: the bound and what pruning needs."""

    ub: float
    fwd: list[NDArray[np.float64]]
    bwd: list[NDArray[np.float64]]
    g_f: dict[int, float]
    g_b: dict[int, float]
    tensor: NDArray[np.float32] | None
    sl: NDArray[np.float64]
    sh: NDArray[np.float64]


def _chain_round(
    params: SystemParams,
    pl: NDArray[np.float64],
    ph: NDArray[np.float64],
    xl: NDArray[np.float64],
    xh: NDArray[np.float64],
    caps: _Caps,
    ks: int,
) -> _Round:
    """``max_i U_a(i) + V_{L-a}(i)`` over the intervals (``x_I``, ``x_F`` as states 0, 1)."""
    L, xi, xf = params.frames, params.x_start, params.x_end
    sl = np.r_[xi, xf, pl]
    sh = np.r_[xi, xf, ph]
    want_tensor = sl.size * sl.size * xl.size <= 3.0e7
    mat, tensor = frame_operator_bound(params, sl, sh, xl, xh, keep_tensor=want_tensor)
    # No frame beats the free-endpoint frame C* (superadditivity, step 1).
    np.minimum(mat, caps.c_star, out=mat)
    if tensor is not None:
        np.minimum(tensor, np.float32(caps.c_star * (1 + 1e-6)), out=tensor)
    n = sl.size
    e_i = np.full(n, NEG)
    e_i[0] = 0.0
    e_f = np.full(n, NEG)
    e_f[1] = 0.0
    cap_i, cap_f = caps.on_states(sl, sh)
    fwd = capped_powers(e_i, mat, ks, cap=cap_i)
    bwd = capped_powers(e_f, mat.T, ks, cap=cap_f)
    g_f, g_b = growths(fwd, mat), growths(bwd, mat.T)
    a = min(ks, L)
    total = fwd[a] + extend_powers(bwd, L - a, g_b)
    fin = np.isfinite(total)
    ub = float(np.max(total[fin])) if np.any(fin) else (NEG if np.all(total == NEG) else np.inf)
    return _Round(ub, fwd, bwd, g_f, g_b, tensor, sl, sh)


def _through_bounds(
    params: SystemParams, r: _Round, xl: NDArray[np.float64], xh: NDArray[np.float64], ks: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bounds on the chains through each state interval and each sensing interval.

    Between the exact ends both extensions are linear in ``l`` for each parity of
    ``l``, so the max over the middle boundaries is at the ends of each parity class:
    the boundaries near either end suffice.
    """
    L, n = params.frames, r.sl.size
    edge_l = sorted({l for l in range(0, L + 1) if l <= ks + 3 or l >= L - ks - 3})
    ef = {l: extend_powers(r.fwd, l, r.g_f) for l in edge_l}
    eb = {l: extend_powers(r.bwd, l, r.g_b) for l in edge_l}
    thr_s = np.full(n, NEG)
    for l in edge_l:
        if 1 <= l <= L - 1:
            thr_s = np.maximum(thr_s, ef[l] + eb[L - l])
    # Frame l (1..L) senses in X_k: the frame's box values plus W[i, j] = max_l (bound
    # on the first l-1 frames ending in P_i) + (bound on the last L-l frames from P_j).
    wmat = np.full((n, n), NEG)
    for l in edge_l:
        if 1 <= l <= L:
            u = ef[l - 1] if l - 1 in ef else extend_powers(r.fwd, l - 1, r.g_f)
            np.maximum(wmat, u[:, None] + eb[L - l][None, :], out=wmat)
    thr_x = np.full(xl.size, NEG)
    if r.tensor is not None:
        fin_w = np.isfinite(wmat)
        if np.any(fin_w):
            rows = np.flatnonzero(fin_w.any(axis=1))
            cols = np.flatnonzero(fin_w.any(axis=0))
            wsub = wmat[np.ix_(rows, cols)]
            tsub = r.tensor[rows][:, :, cols]
            for c0 in range(0, xl.size, 64):
                thr_x[c0 : c0 + 64] = np.max(
                    tsub[:, c0 : c0 + 64, :] + wsub[:, None, :], axis=(0, 2)
                )
    else:
        # Too many (state, sensing, state) triples to keep: a second pass over the
        # frame values, reduced on the fly (the same bounds, twice the cost).
        for c, near, val in _frame_values(params, r.sl, r.sh, xl, xh):
            thr_x[c] = np.max(val + wmat[np.ix_(near, near)])
    return thr_s[2:], thr_x


def _halve(
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    thr: NDArray[np.float64],
    target: float,
    min_width: float,
    max_count: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Halve the intervals whose bound is above ``target`` (the highest first, up to
    ``max_count`` intervals in all); whether any was halved."""
    split = (thr > target) & (hi - lo > min_width)
    if lo.size + split.sum() > max_count:
        room = max(max_count - lo.size, 0)
        order = np.argsort(np.where(split, thr, NEG))[::-1][:room]
        chosen = np.zeros_like(split)
        chosen[order] = True
        split &= chosen
    if not np.any(split):
        return lo, hi, False
    m = 0.5 * (lo[split] + hi[split])
    return np.r_[lo[~split], lo[split], m], np.r_[hi[~split], m, hi[split]], True


def _exact_steps(params: SystemParams, steps: int, kc: int, width: float) -> int:
    """Frames of exact (capped) powers: ``steps``, or enough for a chain to cross a state
    range of ``width`` [m] after the ``kc`` capped frames, at most ``L``."""
    v, fly = params.max_speed, params.frame_length - params.sensing_time
    crossing = int(math.ceil(width / max(v * fly, 1e-300))) if fly > 0 else 0
    return min(params.frames, max(steps, kc + min(crossing, 400) + 8))


def _prune(
    lo: NDArray[np.float64], hi: NDArray[np.float64], thr: NDArray[np.float64], floor: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], bool]:
    """Drop the intervals whose bound ``thr`` is below ``floor``; whether any was dropped.
    A ``floor`` of ``-inf`` (no incumbent) keeps them all."""
    if not math.isfinite(floor):
        return lo, hi, thr, False
    live = thr >= floor
    if np.all(live):
        return lo, hi, thr, False
    return lo[live], hi[live], thr[live], True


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
    max_work: float = math.inf,
) -> BoundaryBound:
    """Rigorous upper bound on (P3)'s optimal throughput by a max-plus chain over the
    positions at the frame boundaries (certificate, step 5).

    The one-frame value between boundary positions is bounded over intervals
    (:func:`frame_operator_bound`), chained by max-plus powers capped by the envelope
    bounds (step 6; ``cap_steps`` frames), extended past ``steps`` frames by the
    two-frame induction, and refined by branch and bound: intervals through which no
    chain beats ``incumbent`` are dropped, those above it by more than ``tol``
    (relative) are halved, until the bracket is below ``tol``, after ``max_iter``
    rounds, before a round would take the cells (state x sensing intervals) summed over
    the rounds past ``max_work`` (the next round's cells predicted from the last
    round's growth), or at the size caps ``max_states`` and ``max_sensing`` (``deadline``,
    ``time.perf_counter``, is a safety stop only). Proof:
    ``docs/theory/letter-certificate.md``, step 5.
    """
    xlo, xhi = position_range(params)
    if xhi < xlo:
        return BoundaryBound(NEG, 0, 0, 0, 0)
    pl, ph, slo, shi = _state_partition(params)
    xl, xh = _sensing_partition(params, xlo, xhi)
    upper = np.inf
    it = work = 0
    prev = math.inf
    scale = max(abs(incumbent), 1.0) if math.isfinite(incumbent) else 1.0
    # Envelope caps on the first (last) kc frames; exact powers until the chains from
    # every state have had time to cross the state range (the capped vectors' transient
    # must settle before the two-frame growth is read off), then the induction.
    kc = min(cap_steps, params.frames)
    ks = _exact_steps(params, steps, kc, shi - slo)
    caps = _Caps.build(params, kc, frame_bound(params)[1])
    while True:
        it += 1
        cells = (pl.size + 2) * xl.size
        work += cells
        r = _chain_round(params, pl, ph, xl, xh, caps, ks)
        if not np.isnan(r.ub):
            upper = min(upper, max(r.ub, incumbent))
        # Work budget: max_iter rounds and max_work cells (the next round's cells are
        # predicted from the last growth); the deadline is a safety stop.
        if (
            upper - incumbent <= tol * scale
            or it >= max_iter
            or work + cells * max(1.0, cells / prev) > max_work
            or time.perf_counter() > deadline
        ):
            break
        s_thr, thr_x = _through_bounds(params, r, xl, xh, ks)
        # Prune: no chain better than the incumbent passes through these intervals, so
        # the chains that avoid them bound the optimum (with the incumbent).
        floor = incumbent - 1e-12 * scale
        xl, xh, thr_x, _ = _prune(xl, xh, thr_x, floor)
        pl, ph, s_thr, grew = _prune(pl, ph, s_thr, floor)
        target = incumbent + 0.5 * tol * scale
        pl, ph, grew_s = _halve(pl, ph, s_thr, target, 1e-9 * max(1.0, abs(shi)), max_states)
        xl, xh, grew_x = _halve(xl, xh, thr_x, target, 1e-9 * max(1.0, abs(xhi)), max_sensing)
        if not (grew or grew_s or grew_x):
            break
        prev = cells
    return BoundaryBound(
        upper=upper,
        states=int(pl.size) + 2,
        sensing_intervals=int(xl.size),
        iterations=it,
        steps=ks,
    )
