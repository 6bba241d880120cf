"""Independent validation of a network solution against problem (J-12).

:func:`validate_network` trusts nothing a scheme computed. From the scenario, the
reported positions, schedule and precoders alone it rebuilds the channels from the
steering vectors, ``h_k = sqrt(beta0) / d_k a(q, u_k)``, checks every constraint
of (J-12) and recomputes each slot's rate as ``log2(1 + |h_k^H w|^2 / sigma^2)``.
It shares no code with the schemes beyond :func:`ipsac.network.model.steering_vector`
and the scenario (in particular not Proposition 1, the rate formulas or the
scheduler). The result is the letter's :class:`ipsac.letter.validate.ValidationReport`.
"""

from __future__ import annotations

import math

import numpy as np

from ipsac.core.checks import Check, ValidationReport
from ipsac.core.errors import ParameterError
from ipsac.network.model import steering_vector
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
    n, k, j, m = sc.num_slots, sc.num_users, sc.num_targets, sc.antennas
    q = np.asarray(sol.q, dtype=float)
    user = np.asarray(sol.user)
    target = np.asarray(sol.target)
    w = np.asarray(sol.precoder, dtype=complex)
    reported = np.asarray(sol.rate, dtype=float)
    checks: list[Check] = []
    reported_avg = float(np.mean(reported))

    finite = bool(
        np.all(np.isfinite(q)) and np.all(np.isfinite(w)) and np.all(np.isfinite(reported))
    )
    idx_ok = bool(user.min() >= -1 and user.max() < k and target.min() >= -1 and target.max() < j)
    checks.append(
        _check(
            "schedule",
            finite and idx_ok,
            f"one user index in [-1, {k - 1}] and one target index in [-1, {j - 1}] per slot, finite values"
            if finite and idx_ok
            else "indices out of range or non-finite positions/precoders/rates",
        )
    )
    if not (finite and idx_ok):
        return ValidationReport(False, tuple(checks), reported_avg, math.nan, RTOL)

    scale = max(1.0, float(np.max(np.abs(q))))
    end_err = max(
        float(np.max(np.abs(q[0] - sc.start_xy))), float(np.max(np.abs(q[-1] - sc.end_xy)))
    )
    checks.append(
        _check(
            "start/end",
            end_err <= RTOL * scale,
            f"q[1] = q_I and q[N] = q_F (largest deviation {end_err:.3g} m)",
            end_err,
        )
    )

    steps = np.linalg.norm(np.diff(q, axis=0), axis=1) if n > 1 else np.zeros(0)
    worst_step = float(steps.max()) if steps.size else 0.0
    checks.append(
        _check(
            "speed",
            worst_step <= sc.step * (1 + RTOL) + RTOL * scale,
            f"largest move {worst_step:.9g} m per slot, limit V_max dt = {sc.step:.9g} m",
            sc.step - worst_step,
        )
    )

    nl, frames = sc.slots_per_frame, sc.num_frames
    counts = np.zeros((frames, j), dtype=int)
    sensing = np.flatnonzero(target >= 0)
    np.add.at(counts, (sensing // nl, target[sensing]), 1)
    once = bool(np.all(counts == 1))
    bad = np.argwhere(counts != 1)
    checks.append(
        _check(
            "sensing once per frame",
            once,
            "every target sensed in exactly one slot of every frame"
            if once
            else f"frame {int(bad[0][0]) + 1} senses target {int(bad[0][1]) + 1} "
            f"{int(counts[tuple(bad[0])])} times",
        )
    )

    # Sensing gain from the steering vectors: |a(q, v_j)^H w|^2 / d_j^a >= Gamma_j.
    if sensing.size:
        v = sc.target_xy[target[sensing]]
        a_r = steering_vector(sc, q[sensing], v)
        gain = np.abs(np.sum(np.conj(a_r) * w[sensing], axis=-1)) ** 2
        d2 = sc.altitude**2 + np.sum((q[sensing] - v) ** 2, axis=-1)
        need = sc.thresholds[target[sensing]]
        margin = gain / d2 ** (0.5 * sc.pathloss_exponent) - need
        ok = bool(np.all(margin >= -RTOL * np.maximum(need, 1e-300)))
        worst = int(np.argmin(margin / np.maximum(need, 1e-300)))
        checks.append(
            _check(
                "sensing gain",
                ok,
                f"{sensing.size} sensing slots; tightest: slot {int(sensing[worst]) + 1}, gain/d^a "
                f"{margin[worst] + need[worst]:.6g} vs Gamma {need[worst]:.6g}",
                float(margin[worst]),
            )
        )
    else:
        checks.append(_check("sensing gain", True, "no sensing slots"))

    power = np.sum(np.abs(w) ** 2, axis=-1)
    checks.append(
        _check(
            "power",
            bool(np.all(power <= sc.max_power * (1 + RTOL))),
            f"largest ||w||^2 = {float(power.max()):.9g} W, P_max = {sc.max_power:.9g} W",
            sc.max_power - float(power.max()),
        )
    )

    # Rates from the user channels.
    served = user >= 0
    rate = np.zeros(n)
    if np.any(served):
        u = sc.user_xy[user[served]]
        d2u = sc.altitude**2 + np.sum((q[served] - u) ** 2, axis=-1)
        h = (math.sqrt(sc.beta0) / np.sqrt(d2u))[:, None] * steering_vector(sc, q[served], u)
        snr = np.abs(np.sum(np.conj(h) * w[served], axis=-1)) ** 2 / sc.noise_power
        rate[served] = np.log2(1.0 + snr)
    err = np.abs(reported - rate) / np.maximum(np.abs(rate), 1.0)
    worst = int(np.argmax(err))
    checks.append(
        _check(
            "slot rates",
            bool(err[worst] <= RTOL),
            f"largest relative error {float(err[worst]):.3g} (slot {worst + 1}: reported "
            f"{reported[worst]:.12g}, recomputed {rate[worst]:.12g})",
            float(err[worst]),
        )
    )

    per_user = np.zeros((frames, k))
    np.add.at(per_user, (np.flatnonzero(served) // nl, user[served]), rate[served])
    per_user /= nl
    low = float(per_user.min())
    lf, lk = np.unravel_index(int(np.argmin(per_user)), per_user.shape)
    checks.append(
        _check(
            "QoS",
            low >= sc.min_rate * (1 - RTOL),
            f"lowest user frame rate {low:.9g} (frame {lf + 1}, user {lk + 1}) "
            f"vs min_rate {sc.min_rate:.9g}",
            low - sc.min_rate,
        )
    )

    recomputed = float(np.mean(rate))
    rel = abs(reported_avg - recomputed) / max(abs(recomputed), 1.0)
    checks.append(
        _check(
            "average rate",
            rel <= RTOL,
            f"reported {reported_avg:.12g} vs recomputed {recomputed:.12g} bit/s/Hz",
            rel,
        )
    )

    if sol.certificate is not None:
        ub = float(sol.certificate.get("upper_bound", math.nan))
        ok = math.isfinite(ub) and ub >= recomputed * (1 - RTOL) - RTOL
        checks.append(
            _check(
                "certificate",
                ok,
                f"upper bound {ub:.12g} vs recomputed rate {recomputed:.12g}",
                ub - recomputed if math.isfinite(ub) else None,
            )
        )

    return ValidationReport(
        all(c.ok for c in checks),
        tuple(checks),
        reported_avg,
        recomputed,
        RTOL,
        {"user_frame_rates": per_user.tolist()},
    )
