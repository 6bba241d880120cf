"""Step 3 of the scheme ``optimal``: the continuous polish of a trajectory.

:func:`polish`: sequential convex programming on the trajectory with the schedule
fixed (tangent lower bounds of ``R^C_k`` in the squared distance, linearized ISAC
slots in a trust region, exact speed and endpoints), re-scheduling exactly when the
steps stall; described in :mod:`ipsac.network.schemes.optimal`, which re-exports it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import InfeasibleError
from ipsac.core.progress import report
from ipsac.network import model
from ipsac.network.scenario import Scenario
from ipsac.network.schedule import QOS_RTOL, evaluate_schedule, schedule


# ----------------------------------------------------------------------- polish
def _isac_grad(
    sc: Scenario,
    q: NDArray[np.float64],
    k: NDArray[np.int_],
    j: NDArray[np.int_],
    eps: float = 1e-4,
) -> NDArray[np.float64]:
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
        self.c = cp.Parameter(N, nonneg=True)  # curvature of each slot's model
        self.b = cp.Parameter((N, 2))  # gradient of each slot's model at q0
        self.center = cp.Parameter((N, 2))  # sensing disc centre minus q0
        self.radius = cp.Parameter(N, nonneg=True)
        self.tradius = cp.Parameter(N, nonneg=True)  # trust region |delta| <= t
        self.const = cp.Parameter(N)  # each slot's model value at q0
        nl = sc.slots_per_frame
        # serves[k][l, i] = 1 if slot l N_L + i serves user k: elementwise products keep the
        # parameter-to-data map small (a dense (L K, N) parameter matrix made each solve
        # spend most of its time in cvxpy's sparse products)
        self.serves = [cp.Parameter((L, nl), nonneg=True) for _ in range(K)]
        self.need = cp.Parameter(L)
        t = cp.Variable(N)  # epigraph of each slot's model
        d = self.d
        sq = cp.sum(cp.square(d), axis=1)
        q = self.q0 + d
        cons = [
            d[0] == 0,
            d[N - 1] == 0,
            cp.norm(q[1:] - q[:-1], 2, axis=1) <= sc.step,
            cp.norm(d - self.center, 2, axis=1) <= self.radius,
            cp.norm(d, 2, axis=1) <= self.tradius,
        ]
        cons += [
            t <= self.const + cp.sum(cp.multiply(self.b, d), axis=1) - cp.multiply(self.c, sq),
        ]
        t_frames = cp.reshape(t, (L, nl), order="C")
        cons += [cp.sum(cp.multiply(m, t_frames), axis=1) >= self.need for m in self.serves]
        self.problem = cp.Problem(cp.Maximize(cp.sum(t)), cons)

    def step(
        self,
        q0: NDArray[np.float64],
        user: NDArray[np.int_],
        target: NDArray[np.int_],
        tau: float,
        trust: float,
    ) -> NDArray[np.float64] | None:
        """One convex step from ``q0`` with the schedule fixed; None if the solver fails."""
        sc = self.sc
        N, L, nl = sc.num_slots, sc.num_frames, sc.slots_per_frame
        H2 = sc.altitude**2
        A = sc.gamma0 * sc.antennas * sc.max_power
        u = sc.user_xy[np.maximum(user, 0)]
        z0 = H2 + np.sum((q0 - u) ** 2, axis=1)
        r0 = np.log1p(A / z0) / math.log(2.0)
        slope = A / (math.log(2.0) * z0 * (z0 + A))  # -dR/dz > 0; R >= r0 - slope (z - z0)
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
        for k, m in enumerate(self.serves):
            m.value = (user == k).astype(float).reshape(L, nl)
        self.const.value = const
        self.need.value = np.full(L, nl * sc.min_rate)
        try:
            self.problem.solve(solver="CLARABEL")
        except Exception:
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


def polish(
    sc: Scenario,
    q: ArrayLike,
    *,
    iterations: int = 40,
    tol: float = 1e-7,
    polisher: _Polisher | None = None,
):
    """Improve a feasible trajectory by sequential convex programming with exact re-scheduling.

    Step 3 of :mod:`ipsac.network.schemes.optimal`: with the schedule fixed, concave
    minorants of (J-19) and linearized (J-20) in a trust region, QoS (J-12c), speed
    (J-12e) and endpoints (J-12f) exact. A step is kept if the true rate (same
    schedule) increases with QoS and sensing intact, else the trust region shrinks;
    when the steps stall the trajectory is re-scheduled exactly
    (:func:`ipsac.network.schedule.schedule`) and the loop goes on while that helps.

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
    best: NDArray[np.float64] = np.asarray(q, dtype=float)
    sched = schedule(sc, best)
    pol = _Polisher(sc) if polisher is None else polisher
    user, target = sched.user, sched.target
    rate = sched.average_rate
    tau = trust = 5.0
    accepted = 0
    for it in range(iterations):
        report("polish", iteration=it + 1, rate=rate)
        cand = pol.step(best, user, target, tau, trust)
        r = None if cand is None else _fixed_rate(sc, cand, user, target)
        if cand is not None and r is not None and r > rate:
            gain = (r - rate) / rate
            best, rate = cand, r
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
        new = schedule(sc, best)
        if new.average_rate <= rate * (1 + tol):
            break
        user, target, rate = new.user, new.target, new.average_rate
        tau = trust = 5.0
    final = schedule(sc, best)
    return best, final, accepted
