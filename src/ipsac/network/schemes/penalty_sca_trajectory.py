"""Penalty-SCA, step c: the SCA trajectory step, and the tour start.

:func:`_trajectory_step` is one SCA step on the trajectory with the association fixed
(a second-order cone program rebuilt at every call); :func:`tour_trajectory` is the
start over the targets used where fly-hover-fly is infeasible. The algorithm and its
choices are described in :mod:`ipsac.network.schemes.penalty_sca`. Equation numbers
(J-n) are the journal's (Meng et al., IEEE TWC 2023).
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import InfeasibleError, SolverError
from ipsac.network.scenario import Scenario
from ipsac.network.schemes.penalty_sca_qp import _ACTIVE, _LN2, _SPEED_MARGIN, _check_status
from ipsac.network.trajectory import project_trajectory

__all__ = ["tour_trajectory"]


# ------------------------------------------------------------------ trajectory step
def _distance_cone(diff, z):
    """``z >= ||diff||^2 + 1`` row-wise, as one 4-D second-order cone per row.

    ``||d||^2 <= w`` with ``w = z - 1`` is ``||(2 d, w - 1)|| <= w + 1``.
    """
    import cvxpy as cp

    w = z - 1.0
    stacked = cp.hstack([2.0 * diff, cp.reshape(w - 1.0, (diff.shape[0], 1), order="C")])
    return cp.SOC(w + 1.0, stacked, axis=1)


def _trajectory_step(
    sc: Scenario,
    q0: NDArray[np.float64],
    alpha,
    e,
    frames: int,
    endpoints: bool,
    solver: str,
    active: float = _ACTIVE,
):
    """Step c: one SCA step on q from ``q0`` with ``(alpha, e)`` fixed.

    Returns ``(q (N, 2), minorant value at q, minorant value at q0, seconds, accurate,
    status)``; the minorant is the (1/N) bound rate of the surrogate. A failed solve
    returns ``q0`` with minorant ``-inf`` and the solver's status (or error) in ``status``.
    """
    import cvxpy as cp
    import scipy.sparse as sp

    t0 = time.perf_counter()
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
    n_c, n_s, n_r = pc_k.size, ps_k.size, pr_j.size
    idx_c = -np.ones((k_users, n), dtype=int)
    idx_c[pc_k, pc_n] = np.arange(n_c)
    idx_r = -np.ones((j_targets, n), dtype=int)
    idx_r[pr_j, pr_n] = np.arange(n_r)

    q = cp.Variable((n, 2))
    cons = []
    if n > 1:
        cons.append(cp.norm(q[1:] - q[:-1], 2, axis=1) <= sc.step / h * (1.0 - _SPEED_MARGIN))
    if endpoints:
        cons += [q[0] == sc.start_xy / h, q[n - 1] == sc.end_xy / h]
    terms = []
    qos_rows: list[Any] = []
    frame_kl_c = pc_k * frames + pc_n // nl
    value_kl0 = np.zeros(k_users * frames)
    np.add.at(
        value_kl0,
        (np.arange(k_users)[:, None] * frames + np.arange(n)[None] // nl).ravel(),
        (const + gcoef * zc0).ravel(),
    )
    if n_c:
        zc = cp.Variable(n_c)
        cons.append(_distance_cone(q[pc_n] - un[pc_k], zc))
        terms.append(gcoef[pc_k, pc_n] @ zc)
        qos_rows.append(
            sp.csr_array(
                (gcoef[pc_k, pc_n], (frame_kl_c, np.arange(n_c))), shape=(k_users * frames, n_c)
            )
            @ (zc - zc0[pc_k, pc_n])
        )
    if n_s:
        un_var = cp.Variable(n_s)
        rhs = 1.0 + (zc[idx_c[ps_k, ps_n]] / cn if n_c else 0.0)
        if n_r:
            zr = cp.Variable(n_r)
            cons.append(_distance_cone(q[pr_n] - vn[pr_j], zr))
            cons.append(zr <= bn[pr_j] ** (-2.0 / a_exp))  # (J-27)
            has_r = idx_r[ps_j, ps_n] >= 0
            which = np.flatnonzero(has_r)
            rsel = idx_r[ps_j[which], ps_n[which]]
            zr_s = zr[rsel]
            if a_exp >= 2.0:
                power = zr_s if a_exp == 2.0 else cp.power(zr_s, 0.5 * a_exp)
            else:  # z^(a/2) concave: its tangent is a conservative (inner) replacement
                z0 = zr0[ps_j[which], ps_n[which]]
                power = z0 ** (0.5 * a_exp) + 0.5 * a_exp * z0 ** (0.5 * a_exp - 1.0) * (zr_s - z0)
            sel = sp.csr_array(
                (np.ones(which.size), (which, np.arange(which.size))), shape=(n_s, which.size)
            )
            cons.append(un_var <= rhs - sel @ cp.multiply(bn[ps_j[which]], power))
        else:
            cons.append(un_var <= rhs)
        weights = e_used[ps_k, ps_j, ps_n] / _LN2
        logs = cp.log(un_var)
        terms.append(weights @ logs)
        # value at q0 of the log terms: u0 = z_c0 / cn + 1 - bn z_r0^(a/2)
        u0 = (
            zc0[ps_k, ps_n] / cn
            + 1.0
            - np.where(sc.thresholds[ps_j] > 0, bn[ps_j] * zr0[ps_j, ps_n] ** (0.5 * a_exp), 0.0)
        )
        log_u0 = np.log(np.maximum(u0, 1e-300))
        np.add.at(value_kl0, ps_k * frames + ps_n // nl, weights * log_u0)
        qos_rows.append(
            sp.csr_array(
                (weights, (ps_k * frames + ps_n // nl, np.arange(n_s))),
                shape=(k_users * frames, n_s),
            )
            @ (logs - log_u0)
        )
    if sc.min_rate > 0 and qos_rows:
        # centered at q0: the change of each user's frame sum may not push it below
        # R_th (or below its current value where that is already lower)
        need = np.minimum(nl * sc.min_rate - value_kl0, 0.0)
        cons.append(sum(qos_rows) / nl >= need / nl)  # per-slot scale: Clarabel needs it
    if not terms:
        return q0.copy(), 0.0, 0.0, time.perf_counter() - t0, True, "empty"
    prob = cp.Problem(cp.Maximize(sum(terms)), cons)
    value_old = float(value_kl0.sum()) / n
    try:
        with warnings.catch_warnings():  # "may be inaccurate": counted by the caller
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
        accurate = _check_status(prob, "trajectory")
    except (cp.error.SolverError, InfeasibleError, SolverError) as exc:
        # The current point is feasible by construction, so a failed or "infeasible"
        # solve is numerical: the step is not taken (the caller counts it).
        status = prob.status or f"{type(exc).__name__}: {exc}"
        return q0.copy(), -np.inf, value_old, time.perf_counter() - t0, False, str(status)
    if q.value is None or prob.value is None or not np.all(np.isfinite(q.value)):
        return (
            q0.copy(),
            -np.inf,
            value_old,
            time.perf_counter() - t0,
            False,
            f"{prob.status} (no value)",
        )
    # the solver meets the speed cone and the endpoints to its tolerance only: repair
    # both (moves of 1e-5 m too long were left where the pinned endpoints moved)
    q_new = project_trajectory(sc, np.asarray(q.value) * h, endpoints=endpoints)
    value_new = (float(prob.value) + float(const.sum())) / n
    return q_new, value_new, value_old, time.perf_counter() - t0, accurate, str(prob.status)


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
