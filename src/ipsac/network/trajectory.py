"""Feasibility repair of a trajectory: the speed limit (J-12e) and the endpoints (J-12f).

Every scheme's trajectory goes through :func:`project_trajectory` before it is
scheduled, so no scheme hands the validator a move that a convex solver left a few
micrometres too long, or an endpoint it met only to its tolerance.

The repair pins ``q[1] = q_I`` (and ``q[N] = q_F``), then walks forward: slot ``n``
goes to the point nearest the given ``q[n]`` of the intersection of two discs, the
disc of radius ``L`` about the repaired ``q[n-1]`` (the speed limit) and the disc of
radius ``(N - n) L`` about ``q_F`` (the end stays reachable in the moves left). With
``L`` at most ``V_max dt`` and ``||q_F - q_I|| <= (N - 1) L``, the two discs always
meet (the invariant ``||q[n-1] - q_F|| <= (N - n + 1) L`` carries over by the triangle
inequality), so every move of the result is at most ``L`` and the last one lands on
``q_F``: ``validate_network`` accepts it (its tolerance is ``1e-9`` relative; the
repair leaves ``L = V_max dt (1 - 1e-12)`` for rounding). A trajectory that already
meets both constraints is returned unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ipsac.core.errors import ParameterError, SolverError
from ipsac.network import validate
from ipsac.network.scenario import Scenario

__all__ = ["project_trajectory", "is_feasible_trajectory", "ensure_valid", "SPEED_MARGIN"]

#: Relative margin below ``V_max dt`` of the moves the repair makes.
SPEED_MARGIN = 1e-12


def is_feasible_trajectory(sc: Scenario, q: ArrayLike, *, endpoints: bool = True) -> bool:
    """Whether every move of ``q`` is at most ``V_max dt`` (and, with ``endpoints``,
    ``q[1] = q_I`` and ``q[N] = q_F`` exactly).

    Parameters
    ----------
    sc : Scenario
    q : array_like, shape (N, 2)
        Positions [m], any ``N >= 1``.
    endpoints : bool
        Also require the exact endpoints (J-12f).
    """
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)):
        return False
    if endpoints and not (np.array_equal(q[0], sc.start_xy) and np.array_equal(q[-1], sc.end_xy)):
        return False
    moves = np.hypot(*np.diff(q, axis=0).T) if q.shape[0] > 1 else np.zeros(0)
    return bool(moves.size == 0 or moves.max() <= sc.step)


def project_trajectory(
    sc: Scenario, q: ArrayLike, *, endpoints: bool = True
) -> NDArray[np.float64]:
    """Repair ``q`` onto the speed limit (J-12e) and, with ``endpoints``, (J-12f).

    Parameters
    ----------
    sc : Scenario
        Gives ``V_max dt`` (``sc.step``), ``q_I`` and ``q_F``.
    q : array_like, shape (N, 2)
        Positions per slot [m]; ``N`` need not be ``sc.num_slots`` (a frame alone).
    endpoints : bool
        Pin ``q[1] = q_I`` and ``q[N] = q_F`` (default); False keeps ``q[1]`` and
        only limits the moves.

    Returns
    -------
    ndarray, shape (N, 2)
        ``q`` itself (a copy) if it is already feasible; otherwise the repair of the
        module docstring, whose moves are at most ``V_max dt (1 - 1e-12)`` (or
        ``||q_F - q_I|| / (N - 1)`` where that is larger, which the scenario bounds).

    Raises
    ------
    ParameterError
        ``q`` is not a finite array of shape (N, 2).
    SolverError
        The endpoints are farther apart than ``N - 1`` moves allow (cannot happen
        for a trajectory of ``sc.num_slots`` slots of a valid scenario).
    """
    q = np.array(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 1 or not np.all(np.isfinite(q)):
        raise ParameterError(f"q: got an array of shape {q.shape}; must be finite, shape (N, 2)")
    n = q.shape[0]
    if endpoints:
        q[0] = sc.start_xy
        q[-1] = sc.end_xy
    if is_feasible_trajectory(sc, q, endpoints=False):
        return q
    end = q[-1].copy() if endpoints else None
    limit = sc.step * (1.0 - SPEED_MARGIN)
    if endpoints and n > 1:
        span = math.dist(q[0], q[-1])  # q[-1] is q_F here
        if span > (n - 1) * sc.step * (1.0 + 1e-9) + 1e-9:
            raise SolverError(
                f"trajectory: q_F is {span:.9g} m from q_I, more than {n - 1} moves of "
                f"V_max dt = {sc.step:.9g} m"
            )
        limit = max(limit, span / (n - 1))
    out = _forward_pass(q, limit, end)
    if not is_feasible_trajectory(sc, out, endpoints=endpoints) and not _within_validator(
        sc, out, endpoints
    ):
        raise SolverError(
            "trajectory: the repair left a move above V_max dt (rounding beyond 1e-9)"
        )
    return out


def _forward_pass(
    q: NDArray[np.float64], limit: float, end: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """The forward walk of the module docstring.

    Sequential by nature (slot ``n`` depends on the repaired slot ``n - 1``); only
    the slots from the first that breaks a constraint are visited, and a stretch that
    needs nothing is skipped up to the next slot that does.
    """
    n = q.shape[0]
    out = q.copy()
    moves = np.hypot(*np.diff(q, axis=0).T)
    bad = np.concatenate([[False], moves > limit])
    if end is not None:
        left = (n - 1 - np.arange(n)) * limit
        bad |= np.hypot(*(q - end).T) > left
    bad[0] = False  # q[1] is pinned (or kept)
    todo = np.flatnonzero(bad)
    i = 0
    while i < todo.size:
        m = int(todo[i])
        while m < n:
            radius = (n - 1 - m) * limit if end is not None else math.inf
            p = _nearest_in_discs(q[m], out[m - 1], limit, end, radius)
            changed = p[0] != q[m][0] or p[1] != q[m][1]
            out[m] = p
            if not changed and (m + 1 >= n or not bad[m + 1]):
                break
            m += 1
        i = int(np.searchsorted(todo, m + 1))
    if end is not None:
        out[-1] = end
    return out


def _nearest_in_discs(x, c1, r1: float, c2, r2: float) -> NDArray[np.float64]:
    """Point nearest ``x`` of ``disc(c1, r1) & disc(c2, r2)`` (``c2 = None``: the first only).

    If the projection onto one disc lies in the other it is the answer; otherwise
    both constraints are active and the answer is the nearer corner (the two
    circles' intersection points). Discs that meet in one point only (within
    rounding) give the point of ``[c1, c2]`` at ``r1`` from ``c1``.
    """
    p1 = _onto_disc(x, c1, r1)
    if c2 is None or math.dist(p1, c2) <= r2:
        return p1
    p2 = _onto_disc(x, c2, r2)
    if math.dist(p2, c1) <= r1:
        return p2
    d = math.dist(c1, c2)
    u = (np.asarray(c2) - c1) / d if d > 0 else np.array([1.0, 0.0])
    if d >= r1 + r2 or d <= abs(r1 - r2):
        return np.asarray(c1) + u * min(r1, max(d - r2, 0.0))
    a = (d * d + r1 * r1 - r2 * r2) / (2.0 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    base = np.asarray(c1) + a * u
    perp = np.array([-u[1], u[0]])
    corners = (base + h * perp, base - h * perp)
    return min(corners, key=lambda c: math.dist(c, x))


def _onto_disc(x, c, r: float) -> NDArray[np.float64]:
    dx, dy = x[0] - c[0], x[1] - c[1]
    dist = math.hypot(dx, dy)
    if dist <= r:
        return np.array([x[0], x[1]], dtype=float)
    s = r / dist
    return np.array([c[0] + dx * s, c[1] + dy * s])


def _within_validator(sc: Scenario, q: NDArray[np.float64], endpoints: bool) -> bool:
    """The tolerances of :func:`ipsac.network.validate.validate_network` (1e-9 relative)."""
    scale = max(1.0, float(np.max(np.abs(q))))
    moves = np.hypot(*np.diff(q, axis=0).T) if q.shape[0] > 1 else np.zeros(1)
    ok = float(moves.max()) <= sc.step * (1 + 1e-9) + 1e-9 * scale
    if endpoints:
        err = max(
            float(np.max(np.abs(q[0] - sc.start_xy))), float(np.max(np.abs(q[-1] - sc.end_xy)))
        )
        ok = ok and err <= 1e-9 * scale
    return ok


def ensure_valid(sol):
    """Return ``sol`` if :func:`~ipsac.network.validate.validate_network` accepts it.

    Raises
    ------
    SolverError
        Naming the scheme and every failed check with its detail: a scheme never
        returns a solution its validator rejects.
    """
    report = validate.validate_network(sol)
    if not report.ok:
        failed = "; ".join(f"{c.name}: {c.detail}" for c in report.failed)
        raise SolverError(f"{sol.scheme}: the solution fails validation ({failed})")
    return sol
