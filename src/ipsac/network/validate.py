"""Independent validation of a network solution against problem (J-12).

:func:`validate_network` trusts nothing a scheme computed. From the scenario, the
reported positions, schedule and precoders alone it rebuilds the channels from the
steering vectors, ``h_k = sqrt(beta0) / d_k a(q, u_k)``, checks every constraint
of (J-12) and recomputes each slot's rate as ``log2(1 + |h_k^H w|^2 / sigma^2)``.
It shares no code with the schemes beyond :func:`ipsac.network.model.steering_vector`
and the scenario (in particular not Proposition 1, the rate formulas or the
scheduler). The result is a :class:`ipsac.core.checks.ValidationReport`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ipsac.core.checks import Check, ValidationReport
from ipsac.core.errors import ParameterError
from ipsac.network.model import steering_vector
from ipsac.network.scenario import Scenario
from ipsac.network.solution import NetworkSolution

__all__ = ["validate_network", "RTOL"]

#: Relative tolerance of the constraint checks and of the rate comparison.
RTOL = 1e-9


def _check(name: str, ok: bool, detail: str, worst: float | None = None) -> Check:
    return Check(
        name, bool(ok), detail, None if worst is None or not math.isfinite(worst) else float(worst)
    )


def validate_network(sol: NetworkSolution) -> ValidationReport:
    """Check a network solution against every constraint of (J-12) and recompute its rate.

    Checks (names in the report; their details count frames, slots, users and targets
    from 1, as the journal does, while the arrays are indexed from 0):

    - ``schedule``: user indices in ``[-1, K)``, target indices in ``[-1, J)``
      (TDMA (J-7) and one target per slot (J-2) hold by the one-index-per-slot form);
    - ``start/end``: ``q[1] = q_I``, ``q[N] = q_F`` (J-12f);
    - ``speed``: ``||q[n] - q[n-1]|| <= V_max dt`` (J-12e);
    - ``sensing once per frame``: every target in exactly one slot of every frame (J-1);
    - ``sensing gain``: ``|a(q, v_j)^H w|^2 / d_j^a >= Gamma_j`` in every sensing slot (J-12a);
    - ``power``: ``||w||^2 <= P_max`` (J-12d);
    - ``slot rates``: each reported rate equals ``log2(1 + |h_k^H w|^2 / sigma^2)`` for the
      served user (0 if none) to ``RTOL`` relative;
    - ``QoS``: the recomputed ``(1/N_L) sum_{n in l} alpha_k R_k >= R_th`` (J-12c);
    - ``average rate``: the reported average equals the recomputed one;
    - ``certificate`` (if present): its upper bound is not below the recomputed rate.

    Returns
    -------
    ValidationReport
        ``recomputed_rate`` is the time-average sum rate from the channels [bit/s/Hz].

    Raises
    ------
    ParameterError
        ``sol`` is not a :class:`NetworkSolution` (a letter's solution goes to
        :func:`ipsac.validate`; JSON to :meth:`NetworkSolution.from_json` first).
    """
    if not isinstance(sol, NetworkSolution):
        raise ParameterError(
            f"solution: expected an ipsac.network.NetworkSolution, got {type(sol).__name__} "
            "(read JSON with NetworkSolution.from_json; a letter's Solution goes to "
            "ipsac.validate)"
        )
    sc = sol.scenario
    q = np.asarray(sol.q, dtype=float)
    user = np.asarray(sol.user)
    target = np.asarray(sol.target)
    w = np.asarray(sol.precoder, dtype=complex)
    reported = np.asarray(sol.rate, dtype=float)
    reported_avg = float(np.mean(reported))
    shape = _schedule_check(sc, q, user, target, w, reported)
    if not shape.ok:
        return ValidationReport(False, (shape,), reported_avg, math.nan, RTOL)
    rate = _recomputed_rates(sc, q, user, w)
    per_user = _user_frame_rates(sc, user, rate)
    recomputed = float(np.mean(rate))
    checks = [
        shape,
        *_trajectory_checks(sc, q),
        _sensing_once(sc, target),
        _sensing_gain(sc, q, target, w),
        _power(sc, w),
        _slot_rates(reported, rate),
        _qos(sc, per_user),
        _average_rate(reported_avg, recomputed),
    ]
    if sol.certificate is not None:
        checks.append(_certificate(sol.certificate, recomputed))
    return ValidationReport(
        all(c.ok for c in checks),
        tuple(checks),
        reported_avg,
        recomputed,
        RTOL,
        {"user_frame_rates": per_user.tolist()},
    )


def _schedule_check(
    sc: Scenario, q: NDArray, user: NDArray, target: NDArray, w: NDArray, reported: NDArray
) -> Check:
    """``schedule``: one user index in ``[-1, K)`` and one target index in ``[-1, J)``
    per slot, finite positions, precoders and rates."""
    k, j = sc.num_users, sc.num_targets
    finite = bool(
        np.all(np.isfinite(q)) and np.all(np.isfinite(w)) and np.all(np.isfinite(reported))
    )
    idx_ok = bool(user.min() >= -1 and user.max() < k and target.min() >= -1 and target.max() < j)
    return _check(
        "schedule",
        finite and idx_ok,
        f"one user index in [-1, {k - 1}] and one target index in [-1, {j - 1}] per slot, finite values"
        if finite and idx_ok
        else "indices out of range or non-finite positions/precoders/rates",
    )


def _trajectory_checks(sc: Scenario, q: NDArray) -> list[Check]:
    """``start/end`` (J-12f) and ``speed`` (J-12e)."""
    scale = max(1.0, float(np.max(np.abs(q))))
    end_err = max(
        float(np.max(np.abs(q[0] - sc.start_xy))), float(np.max(np.abs(q[-1] - sc.end_xy)))
    )
    ends = _check(
        "start/end",
        end_err <= RTOL * scale,
        f"q[1] = q_I and q[N] = q_F (largest deviation {end_err:.3g} m)",
        end_err,
    )
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1) if sc.num_slots > 1 else np.zeros(0)
    worst_step = float(steps.max()) if steps.size else 0.0
    speed = _check(
        "speed",
        worst_step <= sc.step * (1 + RTOL) + RTOL * scale,
        f"largest move {worst_step:.9g} m per slot, limit V_max dt = {sc.step:.9g} m",
        sc.step - worst_step,
    )
    return [ends, speed]


def _sensing_once(sc: Scenario, target: NDArray) -> Check:
    """``sensing once per frame`` (J-1)."""
    nl = sc.slots_per_frame
    counts = np.zeros((sc.num_frames, sc.num_targets), dtype=int)
    sensing = np.flatnonzero(target >= 0)
    np.add.at(counts, (sensing // nl, target[sensing]), 1)
    once = bool(np.all(counts == 1))
    bad = np.argwhere(counts != 1)
    return _check(
        "sensing once per frame",
        once,
        "every target sensed in exactly one slot of every frame"
        if once
        else f"frame {int(bad[0][0]) + 1} senses target {int(bad[0][1]) + 1} "
        f"{int(counts[tuple(bad[0])])} times",
    )


def _sensing_gain(sc: Scenario, q: NDArray, target: NDArray, w: NDArray) -> Check:
    """``sensing gain`` (J-12a) from the steering vectors: ``|a(q, v_j)^H w|^2 / d_j^a >= Gamma_j``."""
    sensing = np.flatnonzero(target >= 0)
    if not sensing.size:
        return _check("sensing gain", True, "no sensing slots")
    v = sc.target_xy[target[sensing]]
    a_r = steering_vector(sc, q[sensing], v)
    gain = np.abs(np.sum(np.conj(a_r) * w[sensing], axis=-1)) ** 2
    d2 = sc.altitude**2 + np.sum((q[sensing] - v) ** 2, axis=-1)
    need = sc.thresholds[target[sensing]]
    margin = gain / d2 ** (0.5 * sc.pathloss_exponent) - need
    ok = bool(np.all(margin >= -RTOL * np.maximum(need, 1e-300)))
    worst = int(np.argmin(margin / np.maximum(need, 1e-300)))
    return _check(
        "sensing gain",
        ok,
        f"{sensing.size} sensing slots; tightest: slot {int(sensing[worst]) + 1}, gain/d^a "
        f"{margin[worst] + need[worst]:.6g} vs Gamma {need[worst]:.6g}",
        float(margin[worst]),
    )


def _power(sc: Scenario, w: NDArray) -> Check:
    """``power`` (J-12d): ``||w||^2 <= P_max``."""
    power = np.sum(np.abs(w) ** 2, axis=-1)
    return _check(
        "power",
        bool(np.all(power <= sc.max_power * (1 + RTOL))),
        f"largest ||w||^2 = {float(power.max()):.9g} W, P_max = {sc.max_power:.9g} W",
        sc.max_power - float(power.max()),
    )


def _recomputed_rates(sc: Scenario, q: NDArray, user: NDArray, w: NDArray) -> NDArray:
    """Each slot's rate ``log2(1 + |h_k^H w|^2 / sigma^2)`` from the user channels, shape (N,)."""
    served = user >= 0
    rate = np.zeros(sc.num_slots)
    if np.any(served):
        u = sc.user_xy[user[served]]
        d2u = sc.altitude**2 + np.sum((q[served] - u) ** 2, axis=-1)
        h = (math.sqrt(sc.beta0) / np.sqrt(d2u))[:, None] * steering_vector(sc, q[served], u)
        snr = np.abs(np.sum(np.conj(h) * w[served], axis=-1)) ** 2 / sc.noise_power
        rate[served] = np.log2(1.0 + snr)
    return rate


def _slot_rates(reported: NDArray, rate: NDArray) -> Check:
    """``slot rates``: each reported rate equals the recomputed one to ``RTOL``."""
    err = np.abs(reported - rate) / np.maximum(np.abs(rate), 1.0)
    worst = int(np.argmax(err))
    return _check(
        "slot rates",
        bool(err[worst] <= RTOL),
        f"largest relative error {float(err[worst]):.3g} (slot {worst + 1}: reported "
        f"{reported[worst]:.12g}, recomputed {rate[worst]:.12g})",
        float(err[worst]),
    )


def _user_frame_rates(sc: Scenario, user: NDArray, rate: NDArray) -> NDArray:
    """``(1/N_L) sum_{n in l} alpha_k R_k``, shape (L, K) [bit/s/Hz]."""
    served = user >= 0
    per_user = np.zeros((sc.num_frames, sc.num_users))
    np.add.at(per_user, (np.flatnonzero(served) // sc.slots_per_frame, user[served]), rate[served])
    per_user /= sc.slots_per_frame
    return per_user


def _qos(sc: Scenario, per_user: NDArray) -> Check:
    """``QoS`` (J-12c) on the recomputed user frame rates."""
    low = float(per_user.min())
    lf, lk = np.unravel_index(int(np.argmin(per_user)), per_user.shape)
    return _check(
        "QoS",
        low >= sc.min_rate * (1 - RTOL),
        f"lowest user frame rate {low:.9g} (frame {lf + 1}, user {lk + 1}) "
        f"vs min_rate {sc.min_rate:.9g}",
        low - sc.min_rate,
    )


def _average_rate(reported_avg: float, recomputed: float) -> Check:
    """``average rate``: the reported average equals the recomputed one."""
    rel = abs(reported_avg - recomputed) / max(abs(recomputed), 1.0)
    return _check(
        "average rate",
        rel <= RTOL,
        f"reported {reported_avg:.12g} vs recomputed {recomputed:.12g} bit/s/Hz",
        rel,
    )


def _certificate(certificate: Mapping[str, Any], recomputed: float) -> Check:
    """``certificate``: its upper bound is not below the recomputed rate."""
    ub = float(certificate.get("upper_bound", math.nan))
    ok = math.isfinite(ub) and ub >= recomputed * (1 - RTOL) - RTOL
    return _check(
        "certificate",
        ok,
        f"upper bound {ub:.12g} vs recomputed rate {recomputed:.12g}",
        ub - recomputed if math.isfinite(ub) else None,
    )
