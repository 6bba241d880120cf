"""Scheme ``optimal``: a global search on a lattice, exact scheduling, a continuous polish, a certificate.

1. **Lattice DP with true moves.** Lattice points of spacing ``h`` anchored at the
   start ``q_I``; a move is any lattice vector of length ``<= V_max dt``, so every
   lattice path is a feasible trajectory. The last slot is ``q_F`` itself, joined
   from the lattice points within ``V_max dt`` of it. The state is (point, set of
   targets sensed in the current frame); rewards are the *true* rates at the points
   (``R^C_k``, Proposition 1's ``R^I_kj`` with the true correlation), weighted by
   ``1 + lambda_lk`` to price each user's QoS in each frame (a Lagrangian
   heuristic: the QoS itself is enforced by the exact scheduling of step 2). The
   DP runs over all ``N`` slots and all frames with the start and end constraints.
   Multipliers start at the bound's (``ipsac.network.bound``: frame 1 takes the
   first frame's, frame L the last's, the others the free frame's) and are raised,
   for all users alike, while the path admits no schedule that meets the QoS.
2. **Exact scheduling** of the trajectory (``ipsac.network.schedule.schedule``):
   association and sensing slots are then optimal for it, QoS included.
3. **Polish** (:func:`polish`): sequential convex programming on the trajectory with
   the schedule fixed. ``R^C_k`` is convex in ``z = ||q - u_k||^2 + H^2``, so its
   tangent in ``z``, ``R(z0) - s (z - z0)`` with ``s = -dR/dz(z0) > 0``, is a global
   lower bound and concave in ``q``; the few ISAC slots are linearized (true
   Proposition 1 rate) with a proximal term in a trust region, inside their sensing
   discs; QoS per user and frame on the same models; speed and endpoints exact.
   A step is kept only if the true rate rises with QoS and sensing intact; when
   the steps stall the trajectory is re-scheduled exactly and the loop continues
   while that helps. It starts from the lattice path and from other schemes'
   trajectories (``starts``); the best polished result is returned.
4. **Certificate.** :func:`ipsac.network.bound.upper_bound` on the same scenario;
   ``certificate = {"upper_bound": U, "gap": (U - R) / R}`` with ``R`` the reported rate.
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import InfeasibleError, ParameterError
from .. import model
from ..bound import NetworkBound, upper_bound
from ..scenario import Scenario
from ..schedule import QOS_RTOL, evaluate_schedule, schedule
from ..solution import NetworkSolution

__all__ = ["solve_optimal", "lattice_trajectory", "polish", "true_moves"]

_NEG = -np.inf


def true_moves(step: float, spacing: float) -> NDArray[np.int_]:
    """Lattice vectors ``(di, dj)`` with ``h sqrt(di^2 + dj^2) <= V_max dt``, shape (P, 2)."""
    r = int(math.floor(step / spacing + 1e-12))
    g = np.arange(-r, r + 1)
    di, dj = np.meshgrid(g, g, indexing="ij")
    ok = spacing * np.hypot(di, dj) <= step * (1.0 + 1e-12)
    return np.stack([di[ok], dj[ok]], axis=-1)


class _Grid:
    """Lattice points ``q_I + h (i - i0, j - j0)`` over a box."""

    def __init__(self, sc: Scenario, spacing: float, margin: float):
        pts = np.vstack([sc.user_xy, sc.target_xy, sc.start_xy[None], sc.end_xy[None]])
        lo = pts.min(axis=0) - margin
        hi = pts.max(axis=0) + margin
        q0 = sc.start_xy
        self.h = spacing
        self.i0 = np.floor((q0 - lo) / spacing).astype(int)
        n = self.i0 + np.floor((hi - q0) / spacing).astype(int) + 1
        self.shape = (int(n[0]), int(n[1]))
        xs = q0[0] + spacing * (np.arange(self.shape[0]) - self.i0[0])
        ys = q0[1] + spacing * (np.arange(self.shape[1]) - self.i0[1])
        self.points = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
        self.moves = true_moves(sc.step, spacing)
        r = int(np.abs(self.moves).max())
        fp = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
        fp[self.moves[:, 0] + r, self.moves[:, 1] + r] = True
        self.footprint = fp


def _rewards(sc: Scenario, pts: NDArray[np.float64], lam: NDArray[np.float64]):
    """Weighted true rewards: comm (..., ), sense (J, ...) with -inf where infeasible."""
    wgt = 1.0 + lam
    rc = model.comm_rate(sc, pts) * wgt                          # (..., K)
    ri = model.isac_rate(sc, pts)                                # (..., K, J)
    feas = model.sensing_feasible(sc, pts)                       # (..., J)
    ri = np.where(np.isnan(ri), 0.0, ri) * wgt[:, None]
    sens = np.where(feas, np.maximum(ri.max(axis=-2), 0.0), _NEG)
    return rc.max(axis=-1), np.moveaxis(sens, -1, 0)


def _best_pred(arr: NDArray[np.float64], cell, g: _Grid):
    """Cell within one move of ``cell`` maximizing ``arr`` (None if none is finite)."""
    pi = cell[0] - g.moves[:, 0]
    pj = cell[1] - g.moves[:, 1]
    ok = (pi >= 0) & (pi < g.shape[0]) & (pj >= 0) & (pj < g.shape[1])
    vals = arr[pi[ok], pj[ok]]
    if vals.size == 0 or not np.isfinite(vals.max()):
        return None
    k = int(np.argmax(vals))
    return (int(pi[ok][k]), int(pj[ok][k]))


def lattice_trajectory(sc: Scenario, spacing: float, multipliers: ArrayLike, *,
                       margin: float = 30.0) -> tuple[NDArray[np.float64], float]:
    """Best lattice trajectory for the Lagrangian with per-frame multipliers (step 1).

    Parameters
    ----------
    sc : Scenario
    spacing : float
        Lattice spacing ``h`` [m] (at most ``V_max dt``).
    multipliers : array_like, shape (L, K)
        ``lambda_lk >= 0`` weighting user k's rate in frame l by ``1 + lambda_lk``.
    margin : float
        Box of the lattice: bounding box of the scene plus this [m].

    Returns
    -------
    q : ndarray, shape (N, 2)
        A feasible trajectory (speed, start, end) [m].
    value : float
        Its weighted DP value (sum over slots, not averaged).

    Raises
    ------
    InfeasibleError
        If no lattice path senses every target in every frame and reaches ``q_F``.
    """
    from scipy.ndimage import maximum_filter

    lam = np.asarray(multipliers, dtype=float)
    L, K, J, nl = sc.num_frames, sc.num_users, sc.num_targets, sc.slots_per_frame
    if lam.shape != (L, K):
        raise ParameterError(f"multipliers: expected shape ({L}, {K}), got {lam.shape}")
    if spacing > sc.step:
        raise ParameterError(f"spacing: must not exceed V_max dt = {sc.step:g} m, got {spacing!r}")
    g = _Grid(sc, spacing, margin)
    S = 1 << J
    full = S - 1
    members = [[j for j in range(J) if s >> j & 1] for s in range(S)]
    rew = [_rewards(sc, g.points, lam[l]) for l in range(L)]
    end_c, end_s = zip(*[_rewards(sc, sc.end_xy, lam[l]) for l in range(L)])
    near_end = np.linalg.norm(g.points - sc.end_xy, axis=-1) <= sc.step * (1 + 1e-12)
    fp = g.footprint[None]
    N = sc.num_slots

    def step(V, comm, sens, reset):
        if reset:                                  # a new frame: only the full set carries over
            W0 = maximum_filter(V[full], footprint=g.footprint, mode="constant", cval=_NEG)
            W = np.full_like(V, _NEG)
            W[0] = W0
        else:
            W = maximum_filter(V, footprint=fp, mode="constant", cval=_NEG)
        new = W + comm[None]
        for s in range(1, S):
            for j in members[s]:
                np.maximum(new[s], W[s ^ (1 << j)] + sens[j], out=new[s])
        return new

    # slot 0 at q_I (a lattice point)
    V = np.full((S,) + g.shape, _NEG)
    i0 = tuple(g.i0)
    comm0, sens0 = rew[0][0][i0], rew[0][1][(slice(None),) + i0]
    V[0][i0] = comm0
    for j in range(J):
        V[1 << j][i0] = sens0[j]
    checkpoints = {0: V.copy()}
    for n in range(1, N - 1):
        l = n // nl
        V = step(V, rew[l][0], rew[l][1], reset=(n % nl == 0))
        if n % nl == 0:
            checkpoints[n] = V.copy()
    # last slot: q_F, from lattice points within a move of it
    l = L - 1
    best = (_NEG, None, None)
    for s_prev in range(S):
        cand = np.where(near_end, V[s_prev], _NEG)
        if not np.isfinite(cand.max()):
            continue
        idx = np.unravel_index(np.argmax(cand), g.shape)
        add = [(-1, s_prev)] + [(j, s_prev | (1 << j)) for j in range(J) if not s_prev >> j & 1]
        for j, s_new in add:
            if s_new != full:
                continue
            r = end_c[l] if j < 0 else end_s[l][j]
            if np.isfinite(r) and cand[idx] + r > best[0]:
                best = (cand[idx] + r, idx, s_prev)
    if not np.isfinite(best[0]):
        raise InfeasibleError("optimal: no lattice trajectory senses every target in every frame "
                              "and reaches the end; try a finer lattice")
    value, cell, s = best

    # backtrack frame by frame, recomputing each frame's values from its checkpoint
    path = np.zeros((N, 2), dtype=int)
    starts = sorted(checkpoints)
    first_cell = None
    for f in range(len(starts) - 1, -1, -1):
        fs = starts[f]
        fe = (starts[f + 1] - 1) if f + 1 < len(starts) else N - 2
        store = [checkpoints[fs]]
        for n in range(fs + 1, fe + 1):
            store.append(step(store[-1], rew[n // nl][0], rew[n // nl][1], reset=False))
        if first_cell is not None:              # end of this frame: predecessor of the next frame's first cell
            cell, s = _best_pred(store[-1][full], first_cell, g), full
        for n in range(fe, fs, -1):
            path[n] = cell
            comm, sens = rew[n // nl]
            prev = store[n - fs - 1]
            opts = [(prev[s], s, comm[cell])] + [(prev[s ^ (1 << j)], s ^ (1 << j), sens[j][cell])
                                                  for j in members[s]]
            bv, bc, bs = _NEG, None, None
            for arr, sp, r in opts:
                c = _best_pred(arr, cell, g)
                if c is not None and arr[c] + r > bv:
                    bv, bc, bs = arr[c] + r, c, sp
            cell, s = bc, bs
        path[fs] = cell
        first_cell = cell
    q = g.points[path[:, 0], path[:, 1]]
    q[0] = sc.start_xy
    q[N - 1] = sc.end_xy
    return q, float(value)


# ----------------------------------------------------------------------- polish
def _isac_grad(sc: Scenario, q: NDArray[np.float64], k: NDArray[np.int_], j: NDArray[np.int_],
               eps: float = 1e-4) -> NDArray[np.float64]:
    """Central-difference gradient of the true ``R^I_{k j}`` at ``q`` (P, 2) [bit/s/Hz/m]."""
    g = np.zeros_like(q)
    idx = np.arange(len(q))
    for axis in range(2):
        d = np.zeros(2)
        d[axis] = eps
        hi = model.isac_rate(sc, q + d)[idx, k, j]
        lo = model.isac_rate(sc, q - d)[idx, k, j]
        g[:, axis] = np.nan_to_num((hi - lo) / (2 * eps))
    return g


class _Polisher:
    """The convex subproblem of :func:`polish` in the displacement ``delta = q - q0``,
    built once with cvxpy parameters (DPP) and re-solved with new values."""

    def __init__(self, sc: Scenario):
        import cvxpy as cp

        self.sc = sc
        N, L, K = sc.num_slots, sc.num_frames, sc.num_users
        self.d = cp.Variable((N, 2))
        self.q0 = cp.Parameter((N, 2))
        self.c = cp.Parameter(N, nonneg=True)            # curvature of each slot's model
        self.b = cp.Parameter((N, 2))                    # gradient of each slot's model at q0
        self.center = cp.Parameter((N, 2))               # sensing disc centre minus q0
        self.radius = cp.Parameter(N, nonneg=True)
        self.tradius = cp.Parameter(N, nonneg=True)      # trust region |delta| <= t
        self.const = cp.Parameter(N)                     # each slot's model value at q0
        self.member = cp.Parameter((L * K, N), nonneg=True)   # slot n serves user k in frame l
        self.need = cp.Parameter(L * K)
        t = cp.Variable(N)                               # epigraph of each slot's model
        d = self.d
        sq = cp.sum(cp.square(d), axis=1)
        q = self.q0 + d
        cons = [d[0] == 0, d[N - 1] == 0,
                cp.norm(q[1:] - q[:-1], 2, axis=1) <= sc.step,
                cp.norm(d - self.center, 2, axis=1) <= self.radius,
                cp.norm(d, 2, axis=1) <= self.tradius]
        cons += [t <= self.const + cp.sum(cp.multiply(self.b, d), axis=1) - cp.multiply(self.c, sq),
                 self.member @ t >= self.need]
        self.problem = cp.Problem(cp.Maximize(cp.sum(t)), cons)

    def step(self, q0: NDArray[np.float64], user: NDArray[np.int_], target: NDArray[np.int_],
             tau: float, trust: float) -> NDArray[np.float64] | None:
        """One convex step from ``q0`` with the schedule fixed; None if the solver fails."""
        sc = self.sc
        N, L, K, nl = sc.num_slots, sc.num_frames, sc.num_users, sc.slots_per_frame
        H2 = sc.altitude**2
        A = sc.gamma0 * sc.antennas * sc.max_power
        u = sc.user_xy[np.maximum(user, 0)]
        z0 = H2 + np.sum((q0 - u) ** 2, axis=1)
        r0 = np.log1p(A / z0) / math.log(2.0)
        slope = A / (math.log(2.0) * z0 * (z0 + A))     # -dR/dz > 0; R >= r0 - slope (z - z0)
        # comm slot: R^C(q0 + d) >= r0 - slope (2 (q0 - u).d + |d|^2)   (R^C convex in z)
        c = slope.copy()
        b = -2 * slope[:, None] * (q0 - u)
        const = r0.copy()
        sens = target >= 0
        if sens.any():
            ks, js = np.maximum(user[sens], 0), target[sens]
            ri0 = np.nan_to_num(model.isac_rate(sc, q0[sens])[np.arange(sens.sum()), ks, js])
            # ISAC slot: linearized true rate with a proximal term, in a trust region
            c[sens] = 1.0 / (2 * tau)
            b[sens] = _isac_grad(sc, q0[sens], ks, js)
            const[sens] = ri0
        none = user < 0
        c[none], b[none], const[none] = 0.0, 0.0, 0.0
        center = np.zeros((N, 2))
        radius = np.full(N, 1e4)
        if sens.any():
            center[sens] = sc.target_xy[target[sens]] - q0[sens]
            radius[sens] = sc.sensing_radius[target[sens]] * (1 - 1e-9)
        self.q0.value = q0
        self.c.value, self.b.value = c, b
        self.center.value, self.radius.value = center, np.minimum(radius, 1e4)
        self.tradius.value = np.where(sens, trust, 1e4)
        member = np.zeros((L, K, N))
        frame = np.arange(N) // nl
        served = user >= 0
        member[frame[served], user[served], np.flatnonzero(served)] = 1.0
        self.member.value = member.reshape(L * K, N)
        self.const.value = const
        self.need.value = np.full(L * K, nl * sc.min_rate)
        try:
            self.problem.solve(solver="CLARABEL")
        except Exception:  # noqa: BLE001 - any solver failure ends the polish
            return None
        if self.problem.status not in ("optimal", "optimal_inaccurate") or self.d.value is None:
            return None
        q = q0 + np.array(self.d.value)
        q[0], q[-1] = sc.start_xy, sc.end_xy
        return _clip_speed(sc, q)


def _clip_speed(sc: Scenario, q: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Pull each step back to ``<= V_max dt`` by a tiny contraction toward the straight chord."""
    d = np.linalg.norm(np.diff(q, axis=0), axis=1)
    worst = d.max() / sc.step
    if worst <= 1.0:
        return q
    if worst > 1.0 + 1e-6:
        return None
    # blend with the constant-speed chord (feasible when |q_F - q_I| < (N-1) V dt)
    n = len(q)
    chord = sc.start_xy + (sc.end_xy - sc.start_xy) * (np.arange(n) / (n - 1))[:, None]
    for theta in (1e-6, 1e-5, 1e-4, 1e-3):
        qq = (1 - theta) * q + theta * chord
        if np.linalg.norm(np.diff(qq, axis=0), axis=1).max() <= sc.step:
            return qq
    return None


def _fixed_rate(sc: Scenario, q: NDArray[np.float64], user, target) -> float | None:
    """Average rate of ``q`` under a fixed schedule, None if it breaks sensing or QoS."""
    try:
        ev = evaluate_schedule(sc, q, user, target)
    except InfeasibleError:
        return None
    if np.any(ev.user_frame_rates < sc.min_rate * (1 - QOS_RTOL)):
        return None
    return ev.average_rate


def polish(sc: Scenario, q: ArrayLike, *, iterations: int = 40, tol: float = 1e-7,
           polisher: _Polisher | None = None):
    """Improve a feasible trajectory by sequential convex programming with exact re-scheduling.

    With the schedule fixed, every communication slot's ``R^C_k`` is replaced by a
    concave minorant (``R^C`` is convex in ``z = ||q - u_k||^2 + H^2`` and ``z`` is
    convex in ``q``: the tangent in ``z`` is a global lower bound), every sensing
    slot's true ``R^I_kj`` by its linearization with a proximal term in a trust
    region, inside the sensing disc; the QoS of every user and frame is imposed on
    the same models, the speed limit and the endpoints exactly. A step is kept if the
    true rate (same schedule) increases and QoS and sensing still hold; otherwise the
    trust region shrinks. When the steps stall the trajectory is re-scheduled
    exactly (:func:`ipsac.network.schedule.schedule`) and the loop goes on while
    that helps.

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (N, 2)
        A trajectory that admits a feasible schedule.
    iterations : int
        Most convex steps.
    tol : float
        A step that gains less than this (relative) counts as stalled.

    Returns
    -------
    q : ndarray, shape (N, 2)
        The best trajectory found (never worse than the input).
    sched : Schedule
        Its exact schedule.
    steps : int
        Accepted steps.
    """
    q = np.asarray(q, dtype=float)
    sched = schedule(sc, q)
    pol = _Polisher(sc) if polisher is None else polisher
    user, target = sched.user, sched.target
    rate = sched.average_rate
    tau = trust = 5.0
    accepted = 0
    for _ in range(iterations):
        cand = pol.step(q, user, target, tau, trust)
        r = None if cand is None else _fixed_rate(sc, cand, user, target)
        if r is not None and r > rate:
            gain = (r - rate) / rate
            q, rate = cand, r
            accepted += 1
            tau, trust = min(tau * 2, 20.0), min(trust * 2, 20.0)
            if gain >= tol:
                continue
        else:
            tau *= 0.3
            trust *= 0.3
            if trust >= 1e-3:
                continue
        # stalled: re-schedule exactly; go on only if that changes something
        new = schedule(sc, q)
        if new.average_rate <= rate * (1 + tol):
            break
        user, target, rate = new.user, new.target, new.average_rate
        tau = trust = 5.0
    final = schedule(sc, q)
    return q, final, accepted


# ----------------------------------------------------------------------- the scheme
#: Schemes whose trajectories serve as extra starts by default (those registered).
DEFAULT_STARTS = ("fly-hover-fly",)


def _frame_multipliers(sc: Scenario, nb: NetworkBound | None) -> NDArray[np.float64]:
    """Per-frame multipliers (L, K) from the bound's parts (zeros without a bound)."""
    L, K = sc.num_frames, sc.num_users
    lam = np.zeros((L, K))
    if nb is None:
        return lam
    by_kind = {p.kind: p.multipliers for p in nb.parts}
    for l in range(L):
        kind = "only" if L == 1 else ("first" if l == 0 else "last" if l == L - 1 else "middle")
        lam[l] = by_kind.get(kind, 0.0)
    return lam


def solve_optimal(sc: Scenario, *, spacing: float | None = None, bound_spacing: float | None = None,
                  starts: Sequence[str] | None = None, polish_iterations: int = 40,
                  polish_best: int = 1, certify: bool = True, tight_bound: bool = False) -> NetworkSolution:
    """Scheme ``optimal``: lattice DP, exact scheduling, polish, certificate (module docstring).

    Parameters
    ----------
    sc : Scenario
    spacing : float, optional
        Spacing of the search lattice [m]; default ``V_max dt / 2``.
    bound_spacing : float, optional
        Cell side of the bound's final lattice [m] (:func:`ipsac.network.bound.upper_bound`).
    starts : sequence of str, optional
        Other schemes whose trajectories are polished too (through
        :func:`ipsac.network.dispatch.solve`); default: those of
        :data:`DEFAULT_STARTS` that are registered. ``()`` for none.
    polish_iterations : int
        Most convex steps per polished start.
    polish_best : int
        How many of the best starts (by exactly scheduled rate) are polished.
    certify : bool
        Compute the bound and attach ``certificate = {"upper_bound", "gap"}``.
    tight_bound : bool
        Evaluate the bound on triangles (``upper_bound(..., triangles=True)``):
        tighter certificate, several times slower.

    Returns
    -------
    NetworkSolution
        ``info``: ``lattice_rate`` (the DP path, exactly scheduled), ``start_rates``
        (every start), ``polished_from`` (the start of the returned solution),
        ``polish_steps``, ``bound`` (the bound's summary), timings.

    Raises
    ------
    InfeasibleError
        If no start admits a feasible schedule.
    """
    from ..dispatch import SCHEMES, solve

    t0 = time.perf_counter()
    for name, value in (("polish_iterations", polish_iterations), ("polish_best", polish_best)):
        if not isinstance(value, int) or value < 0:
            raise ParameterError(f"{name}: must be an integer >= 0, got {value!r}")
    if sc.num_slots < 2:
        raise ParameterError("duration: the optimal scheme needs at least two slots (N >= 2)")
    h = sc.step / 2.0 if spacing is None else float(spacing)
    if not (0 < h <= sc.step):
        raise ParameterError(f"spacing: must be in (0, V_max dt = {sc.step:g}] m, got {spacing!r}")
    if starts is None:
        starts = tuple(s for s in DEFAULT_STARTS if s in SCHEMES)
    else:
        starts = tuple(starts)
        bad = [s for s in starts if s not in SCHEMES or s == "optimal"]
        if bad:
            raise ParameterError(f"starts: unknown scheme {bad[0]!r}; choose among "
                                 f"{', '.join(s for s in SCHEMES if s != 'optimal')}")
    info: dict[str, Any] = {"spacing": h}
    nb = None
    if certify:
        nb = upper_bound(sc, bound_spacing, triangles=tight_bound)
        info["bound"] = nb.to_dict()
    lam = _frame_multipliers(sc, nb)

    candidates: list[tuple[float, str, NDArray[np.float64]]] = []
    t1 = time.perf_counter()
    lattice_rate = None
    for attempt in range(5):
        try:
            q_lat, _ = lattice_trajectory(sc, h, lam)
        except InfeasibleError:
            break
        try:
            s = schedule(sc, q_lat)
        except InfeasibleError:
            lam = lam + 0.05 * 2**attempt       # QoS missed: price every user's rate more
            continue
        lattice_rate = s.average_rate
        candidates.append((s.average_rate, "lattice", q_lat))
        break
    info["lattice_seconds"] = time.perf_counter() - t1
    info["lattice_rate"] = lattice_rate
    start_rates = {"lattice": lattice_rate}
    for name in starts:
        try:
            other = solve(sc, name)
            s = schedule(sc, other.q)
        except InfeasibleError:
            start_rates[name] = None
            continue
        start_rates[name] = s.average_rate
        candidates.append((s.average_rate, name, np.array(other.q)))
    info["start_rates"] = start_rates
    if not candidates:
        raise InfeasibleError("optimal: neither the lattice nor any start scheme gives a feasible trajectory")
    candidates.sort(key=lambda c: -c[0])
    t2 = time.perf_counter()
    best = None
    pol = _Polisher(sc) if polish_iterations > 0 and polish_best > 0 else None
    for rate, name, q in candidates[:max(polish_best, 1)]:
        if pol is not None:
            qp, sp, steps = polish(sc, q, iterations=polish_iterations, polisher=pol)
        else:
            qp, sp, steps = q, schedule(sc, q), 0
        if best is None or sp.average_rate > best[1].average_rate:
            best = (qp, sp, name, steps)
    info["polish_seconds"] = time.perf_counter() - t2
    q, sched, name, steps = best
    info.update(polished_from=name, polish_steps=steps)
    certificate = None
    if nb is not None:
        r = sched.average_rate
        certificate = {"upper_bound": nb.value, "gap": (nb.value - r) / r}
    info["seconds"] = time.perf_counter() - t0
    return NetworkSolution.from_schedule(sc, "optimal", q, sched, info, certificate)
