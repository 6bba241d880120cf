"""Penalty-SCA, step c: the SCA trajectory step, and the tour start.

:func:`step_terms` gathers the step's coefficients (tangents at the current point,
the variables it keeps, the QoS rows); :func:`trajectory_step` is one SCA step on the
trajectory with the association fixed, a second-order and exponential cone program
assembled in numpy and passed to Clarabel's own API at every call (its cvxpy
formulation, the reference, is
:func:`~ipsac.network.schemes.penalty_sca_cvxpy.cvxpy_trajectory_step`);
:func:`tour_trajectory` is the start over the targets used where fly-hover-fly is
infeasible. The algorithm and its choices are described in
:mod:`ipsac.network.schemes.penalty_sca`. Equation numbers (J-n) are the journal's
(Meng et al., IEEE TWC 2023).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, SolverError
from ipsac.network.scenario import Scenario
from ipsac.network.schemes.penalty_sca_qp import (
    _ACTIVE,
    _LN2,
    _SPEED_MARGIN,
    _check_status,
    clarabel_solve,
    clarabel_status,
)
from ipsac.network.trajectory import project_trajectory

__all__ = ["StepTerms", "step_terms", "tour_trajectory", "trajectory_step"]


# ------------------------------------------------------------------ trajectory step
@dataclass(frozen=True)
class StepTerms:
    """The coefficients of one SCA trajectory step, lengths in units of ``H``.

    ``zc`` variables at ``(pc_k, pc_n)`` (where ``gcoef < 0``), ``u`` at
    ``(ps_k, ps_j, ps_n)`` (the kept entries of ``e``), ``zr`` at ``(pr_j, pr_n)``;
    the objective is ``gcoef[pc] . zc + weights . log(u) + const.sum()``.
    """

    n: int
    nl: int
    frames: int
    cn: float  # gamma0 M P_max / H^2
    bn: NDArray[np.float64]  # (J,) Gamma d^a / (M P) = bn z^(a/2)
    a_exp: float
    un: NDArray[np.float64]  # (K, 2) users / H
    vn: NDArray[np.float64]  # (J, 2) targets / H
    zc0: NDArray[np.float64]  # (K, N)
    zr0: NDArray[np.float64]  # (J, N)
    gcoef: NDArray[np.float64]  # (K, N) coefficient of z_c
    const: NDArray[np.float64]  # (K, N)
    pc_k: NDArray[np.int_]
    pc_n: NDArray[np.int_]
    ps_k: NDArray[np.int_]
    ps_j: NDArray[np.int_]
    ps_n: NDArray[np.int_]
    pr_j: NDArray[np.int_]
    pr_n: NDArray[np.int_]
    idx_c: NDArray[np.int_]  # (K, N) index of z_c, -1 if none
    idx_r: NDArray[np.int_]  # (J, N) index of z_r, -1 if none
    weights: NDArray[np.float64]  # (n_s,) e / ln 2
    log_u0: NDArray[np.float64]  # (n_s,) log u at the current point
    value_kl0: NDArray[np.float64]  # (K L,) minorant's frame sums at the current point


def step_terms(sc: Scenario, q0, alpha, e, frames: int, active: float = _ACTIVE) -> StepTerms:
    """The tangents and index sets of step c at ``q0`` (N, 2) [m] with ``(alpha, e)`` fixed.

    Entries of ``e`` and of ``alpha - sum_j e`` at most ``active`` carry no term.
    """
    k_users, j_targets, n = e.shape
    nl = sc.slots_per_frame
    h = sc.altitude
    a_exp = sc.pathloss_exponent
    budget = sc.antennas * sc.max_power
    cn = sc.gamma0 * budget / h**2  # gamma0 M P_max in units of H^2
    bn = sc.thresholds * h**a_exp / budget  # Gamma d^a/(M P) = bn z^(a/2)
    qn0 = q0 / h
    un = sc.user_xy / h
    vn = sc.target_xy / h
    zc0 = 1.0 + np.sum((qn0[None] - un[:, None]) ** 2, axis=-1)  # (K, N)
    zr0 = 1.0 + np.sum((qn0[None] - vn[:, None]) ** 2, axis=-1)  # (J, N)

    e_used = np.where(e > active, e, 0.0)
    s = e_used.sum(axis=1)  # (K, N)
    comm = np.maximum(alpha - s, 0.0)
    comm = np.where(comm > active, comm, 0.0)
    slope = -cn / (_LN2 * zc0 * (zc0 + cn))  # d R^C / d z_c
    rc0 = np.log2(1.0 + cn / zc0)
    gcoef = comm * slope - s / (zc0 * _LN2)  # coefficient of z_c
    const = comm * (rc0 - slope * zc0) + s * (math.log2(cn) - np.log2(zc0) + 1.0 / _LN2)

    pc_k, pc_n = np.nonzero(gcoef < 0)  # z_c variables
    ps_k, ps_j, ps_n = np.nonzero(e_used)  # u variables
    sens = np.zeros((j_targets, n), dtype=bool)
    sens[ps_j, ps_n] = True
    sens &= (sc.thresholds > 0)[:, None]
    pr_j, pr_n = np.nonzero(sens)  # z_r variables
    idx_c = -np.ones((k_users, n), dtype=int)
    idx_c[pc_k, pc_n] = np.arange(pc_k.size)
    idx_r = -np.ones((j_targets, n), dtype=int)
    idx_r[pr_j, pr_n] = np.arange(pr_j.size)

    value_kl0 = np.zeros(k_users * frames)
    np.add.at(
        value_kl0,
        (np.arange(k_users)[:, None] * frames + np.arange(n)[None] // nl).ravel(),
        (const + gcoef * zc0).ravel(),
    )
    weights = e_used[ps_k, ps_j, ps_n] / _LN2
    # value at q0 of the log terms: u0 = z_c0 / cn + 1 - bn z_r0^(a/2)
    u0 = (
        zc0[ps_k, ps_n] / cn
        + 1.0
        - np.where(sc.thresholds[ps_j] > 0, bn[ps_j] * zr0[ps_j, ps_n] ** (0.5 * a_exp), 0.0)
    )
    log_u0 = np.log(np.maximum(u0, 1e-300))
    if ps_k.size:
        np.add.at(value_kl0, ps_k * frames + ps_n // nl, weights * log_u0)
    return StepTerms(n, nl, frames, cn, bn, a_exp, un, vn, zc0, zr0, gcoef, const, pc_k, pc_n,
                     ps_k, ps_j, ps_n, pr_j, pr_n, idx_c, idx_r, weights, log_u0, value_kl0)  # fmt: skip


class _Rows:
    """Rows of a conic program ``b - A x`` in cones, appended block by block."""

    def __init__(self) -> None:
        self.parts: list[tuple[NDArray, NDArray, NDArray]] = []
        self.b: list[NDArray[np.float64]] = []
        self.cones: list = []
        self.count = 0

    def add(self, size: int, entries, b, cones: list) -> None:
        """Append ``size`` rows in ``cones``: ``entries`` are (row in block, column, value)."""
        for r, col, val in entries:
            self.parts.append((self.count + np.asarray(r), np.asarray(col), np.asarray(val, float)))
        self.b.append(np.broadcast_to(np.asarray(b, dtype=float), (size,)))
        self.cones.extend(cones)
        self.count += size

    def matrix(self, columns: int):

        r, col, val = (np.concatenate(p) for p in zip(*self.parts))
        A = sp.csc_matrix((val, (r, col)), shape=(self.count, columns))
        return A, np.concatenate(self.b)


def _cones(sc: Scenario, t: StepTerms, endpoints: bool):
    """Clarabel's data ``(c, A, b, cones)`` of step c: ``min c'x`` s.t. ``b - A x`` in cones.

    Variables: ``q`` (N, 2) row-major, ``z_c``, ``u``, ``s <= log u`` (one per ``u``),
    ``z_r`` and, for ``a > 2``, ``p >= z_r^(a/2)`` (one per ``u`` that senses).
    """
    n, h, a_exp = t.n, sc.altitude, t.a_exp
    n_c, n_s, n_r = t.pc_k.size, t.ps_k.size, t.pr_j.size
    has_r = t.idx_r[t.ps_j, t.ps_n] >= 0
    which = np.flatnonzero(has_r)
    n_p = which.size if (n_r and a_exp > 2.0) else 0
    o_c = 2 * n
    o_u = o_c + n_c
    o_s = o_u + n_s
    o_r = o_s + n_s
    o_p = o_r + n_r
    rows = _Rows()
    if endpoints:  # (J-12f)
        ends = np.concatenate([sc.start_xy, sc.end_xy]) / h
        rows.add(
            4,
            [(np.arange(4), [0, 1, 2 * n - 2, 2 * n - 1], -np.ones(4))],
            -ends,
            [clarabel.ZeroConeT(4)],
        )
    if n_r:  # (J-27): z_r <= bn^(-2/a)
        rows.add(
            n_r,
            [(np.arange(n_r), o_r + np.arange(n_r), np.ones(n_r))],
            t.bn[t.pr_j] ** (-2.0 / a_exp),
            [clarabel.NonnegativeConeT(n_r)],
        )
    if n_s:  # u <= 1 + z_c / cn - bn z_r^(a/2)
        rows.add(
            n_s,
            _u_rows(t, which, o_c, o_u, o_r, o_p),
            _u_bound(t, which),
            [clarabel.NonnegativeConeT(n_s)],
        )
    if sc.min_rate > 0 and (n_c or n_s):
        _qos_rows(sc, t, rows, o_c, o_s)
    _cone_blocks(sc, t, rows, which, n_p, (o_r, o_s, o_u, o_p))
    c = np.zeros(o_p + n_p)
    c[o_c:o_u] = -t.gcoef[t.pc_k, t.pc_n]
    c[o_s:o_r] = -t.weights
    A, b = rows.matrix(c.size)
    return c, A, b, rows.cones


def _cone_blocks(sc: Scenario, t: StepTerms, rows: _Rows, which, n_p: int, offsets) -> None:
    """The cone rows of step c: speed (J-12e), distances, ``s <= log u``, ``z_r^(a/2) <= p``."""
    n, h, n_s = t.n, sc.altitude, t.ps_k.size
    o_r, o_s, o_u, o_p = offsets
    o_c = 2 * n
    if n > 1:  # (J-12e): ||q[i+1] - q[i]|| <= V_max dt (1 - margin)
        i = np.arange(n - 1)
        entries = [(3 * i + 1 + d, 2 * (i + 1) + d, -np.ones(n - 1)) for d in (0, 1)]
        entries += [(3 * i + 1 + d, 2 * i + d, np.ones(n - 1)) for d in (0, 1)]
        b = np.zeros((n - 1, 3))
        b[:, 0] = sc.step / h * (1.0 - _SPEED_MARGIN)
        rows.add(3 * (n - 1), entries, b.ravel(), [clarabel.SecondOrderConeT(3)] * (n - 1))
    _distance_rows(rows, t.pc_n, t.un[t.pc_k], o_c)
    _distance_rows(rows, t.pr_n, t.vn[t.pr_j], o_r)
    if n_s:  # (s, 1, u) in the exponential cone: s <= log u
        m = np.arange(n_s)
        entries = [(3 * m, o_s + m, -np.ones(n_s)), (3 * m + 2, o_u + m, -np.ones(n_s))]
        b = np.zeros((n_s, 3))
        b[:, 1] = 1.0
        rows.add(3 * n_s, entries, b.ravel(), [clarabel.ExponentialConeT()] * n_s)
    if n_p:
        m = np.arange(n_p)
        rsel = t.idx_r[t.ps_j[which], t.ps_n[which]]
        b = np.zeros((n_p, 3))
        if t.a_exp == 4.0:  # z_r^2 <= p as (p + 1, 2 z_r, p - 1) in a 3-D cone, as cvxpy does
            entries = [(3 * m, o_p + m, -np.ones(n_p)), (3 * m + 2, o_p + m, -np.ones(n_p))]
            entries.append((3 * m + 1, o_r + rsel, np.full(n_p, -2.0)))
            b[:, 0], b[:, 2] = 1.0, -1.0
            rows.add(3 * n_p, entries, b.ravel(), [clarabel.SecondOrderConeT(3)] * n_p)
        else:  # (p, 1, z_r) in the power cone of exponent 2/a: z_r^(a/2) <= p
            entries = [(3 * m, o_p + m, -np.ones(n_p)), (3 * m + 2, o_r + rsel, -np.ones(n_p))]
            b[:, 1] = 1.0
            rows.add(3 * n_p, entries, b.ravel(), [clarabel.PowerConeT(2.0 / t.a_exp)] * n_p)


def _u_rows(t: StepTerms, which, o_c, o_u, o_r, o_p):
    """Entries of ``u - z_c / cn + bn z_r^(a/2) <= 1`` (the ``z_r`` part as a tangent for a < 2)."""
    n_s = t.ps_k.size
    m = np.arange(n_s)
    entries = [(m, o_u + m, np.ones(n_s))]
    if t.pc_k.size:
        entries.append((m, o_c + t.idx_c[t.ps_k, t.ps_n], np.full(n_s, -1.0 / t.cn)))
    if t.pr_j.size:
        rsel = t.idx_r[t.ps_j[which], t.ps_n[which]]
        bw = t.bn[t.ps_j[which]]
        if t.a_exp == 2.0:
            entries.append((which, o_r + rsel, bw))
        elif t.a_exp > 2.0:
            entries.append((which, o_p + np.arange(which.size), bw))
        else:  # z^(a/2) concave: its tangent is a conservative (inner) replacement
            z0 = t.zr0[t.ps_j[which], t.ps_n[which]]
            entries.append((which, o_r + rsel, bw * 0.5 * t.a_exp * z0 ** (0.5 * t.a_exp - 1.0)))
    return entries


def _u_bound(t: StepTerms, which) -> NDArray[np.float64]:
    """Right-hand side of the ``u`` rows: 1, less the tangent's constant for a < 2."""
    b = np.ones(t.ps_k.size)
    if t.pr_j.size and t.a_exp < 2.0:
        p = 0.5 * t.a_exp
        z0 = t.zr0[t.ps_j[which], t.ps_n[which]]
        b[which] -= t.bn[t.ps_j[which]] * (z0**p - p * z0**p)
    return b


def _qos_rows(sc: Scenario, t: StepTerms, rows: _Rows, o_c: int, o_s: int) -> None:
    """(J-12c) centred at the current point, per slot: no frame sum below ``R_th`` (or lower)."""
    kl = sc.num_users * t.frames
    need = np.minimum(t.nl * sc.min_rate - t.value_kl0, 0.0)
    rhs = -need
    entries = []
    if t.pc_k.size:
        g = t.gcoef[t.pc_k, t.pc_n]
        row = t.pc_k * t.frames + t.pc_n // t.nl
        entries.append((row, o_c + np.arange(g.size), -g / t.nl))
        rhs = rhs - np.bincount(row, g * t.zc0[t.pc_k, t.pc_n], minlength=kl)
    if t.ps_k.size:
        row = t.ps_k * t.frames + t.ps_n // t.nl
        entries.append((row, o_s + np.arange(t.ps_k.size), -t.weights / t.nl))
        rhs = rhs - np.bincount(row, t.weights * t.log_u0, minlength=kl)
    rows.add(kl, entries, rhs / t.nl, [clarabel.NonnegativeConeT(kl)])


def _distance_rows(rows: _Rows, slot, point, offset: int) -> None:
    """``z >= ||q[slot] - point||^2 + 1`` as ``(z, 2 (q - point), z - 2)`` in 4-D cones."""
    m = slot.size
    if not m:
        return
    i = np.arange(m)
    entries = [(4 * i, offset + i, -np.ones(m)), (4 * i + 3, offset + i, -np.ones(m))]
    entries += [(4 * i + 1 + d, 2 * slot + d, np.full(m, -2.0)) for d in (0, 1)]
    b = np.zeros((m, 4))
    b[:, 1:3] = -2.0 * point
    b[:, 3] = -2.0
    rows.add(4 * m, entries, b.ravel(), [clarabel.SecondOrderConeT(4)] * m)


def trajectory_step(
    sc: Scenario,
    q0: NDArray[np.float64],
    alpha,
    e,
    frames: int,
    endpoints: bool,
    solver: str = "CLARABEL",
    active: float = _ACTIVE,
):
    """Step c: one SCA step on q from ``q0`` with ``(alpha, e)`` fixed, solved by Clarabel.

    Returns ``(q (N, 2), minorant value at q, minorant value at q0, seconds, accurate,
    status)``; the minorant is the (1/N) bound rate of the surrogate. A failed solve
    returns ``q0`` with minorant ``-inf`` and the solver's status (or error) in
    ``status``. ``solver`` is unused (the cvxpy route's argument).
    """
    t0 = time.perf_counter()
    t = step_terms(sc, q0, alpha, e, frames, active)
    n = t.n
    if not (t.pc_k.size or t.ps_k.size):
        return q0.copy(), 0.0, 0.0, time.perf_counter() - t0, True, "empty"
    value_old = float(t.value_kl0.sum()) / n
    c, A, b, cones = _cones(sc, t, endpoints)
    status = ""
    try:
        solution = clarabel_solve(sp.csc_matrix((c.size, c.size)), c, A, b, cones)
        status = clarabel_status(solution)
        accurate = _check_status(status, "trajectory")
    except (InfeasibleError, SolverError) as exc:
        # The current point is feasible by construction, so a failed or "infeasible"
        # solve is numerical: the step is not taken (the caller counts it).
        status = status or f"{type(exc).__name__}: {exc}"
        return q0.copy(), -np.inf, value_old, time.perf_counter() - t0, False, status
    x = np.asarray(solution.x)
    if not np.all(np.isfinite(x[: 2 * n])):
        return (
            q0.copy(),
            -np.inf,
            value_old,
            time.perf_counter() - t0,
            False,
            f"{status} (no value)",
        )
    # the solver meets the speed cone and the endpoints to its tolerance only: repair
    # both (moves of 1e-5 m too long were left where the pinned endpoints moved)
    q_new = project_trajectory(sc, x[: 2 * n].reshape(n, 2) * sc.altitude, endpoints=endpoints)
    value_new = (-float(solution.obj_val) + float(t.const.sum())) / n
    return q_new, value_new, value_old, time.perf_counter() - t0, accurate, status


def tour_trajectory(sc: Scenario) -> NDArray[np.float64]:
    """A start that passes over every target in turn, shape (N, 2) [m].

    The fallback of the default start where fly-hover-fly is infeasible (no position
    senses every target, e.g. a large ``Gamma`` at ``T_L = T``): from ``q_I`` at
    ``V_max`` to the targets sorted by x, back and forth over them
    (``v_1 ... v_J ... v_1 ...``), leaving at the last slot from which ``q_F`` is still
    reachable by slot N, straight to ``q_F`` at ``V_max``. Directly above a target it is
    sensible whenever any position is (``Gamma_j <= M P_max / H^a``); whether every
    frame passes over every target is left to the exact scheduling.
    """
    n, step = sc.num_slots, sc.step
    order = np.argsort(sc.target_xy[:, 0], kind="stable")
    v = sc.target_xy[order]
    back = v[::-1][1:-1] if len(v) > 2 else np.zeros((0, 2))
    cycle = np.vstack([v, back]) if len(v) > 1 else v
    d_cycle = float(np.sum(np.linalg.norm(np.diff(np.vstack([cycle, cycle[:1]]), axis=0), axis=1)))
    laps = 1 if d_cycle == 0 else int(math.ceil(n * step / d_cycle)) + 1
    way = np.vstack([sc.start_xy[None], np.tile(cycle, (laps, 1))])
    seg = np.linalg.norm(np.diff(way, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.minimum(step * np.arange(n) * (1.0 - 1e-9), arc[-1])
    x = np.interp(s, arc, way[:, 0])
    y = np.interp(s, arc, way[:, 1])
    g = np.stack([x, y], axis=1)
    left = n - 1 - np.arange(n)
    reach = np.linalg.norm(g - sc.end_xy, axis=1) <= step * left * (1.0 - 1e-9)
    leave = int(n - 1 - np.argmax(reach[::-1]))  # slot 0 always reaches (the scenario is valid)
    q = g.copy()
    rest = n - 1 - leave
    if rest > 0:
        a, b = g[leave], sc.end_xy
        d = float(np.hypot(*(b - a)))
        t = np.minimum(step * np.arange(1, rest + 1) * (1.0 - 1e-9), d)
        q[leave + 1 :] = a + (b - a) * (t / d)[:, None] if d > 0 else a
    q[0], q[-1] = sc.start_xy, sc.end_xy
    return q
