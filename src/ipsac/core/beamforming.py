"""Proposition 1 in model-free form: the optimal single-beam ISAC precoder.

Both models (the letter's ULA on a line, the network's planar array over a plane)
solve the same precoder problem in every sensing slot::

    max |h_c^H w|^2   s.t.  |a_r^H w|^2 / d_r^a >= Gamma,   ||w||^2 <= P_max,

with ``h_c = g e_c`` (``e_c`` the unit steering direction toward the user) and
``a_r = sqrt(M) e_r``. In terms of two numbers only,

- the correlation ``rho = |e_c^H e_r|`` in ``[0, 1]`` and
- the power fraction ``u = Gamma d_r^a / (M P_max)`` that the sensing constraint
  needs along ``e_r`` (sensing is feasible iff ``u <= 1``),

the optimum is (Proposition 1 of the letter; (J-14)/(J-15) of the journal)::

    |e_c^H w*|^2 / P_max = 1                                          if rho^2 >= u  (MRT)
                         = (rho sqrt(u) + sqrt(1 - rho^2) sqrt(1 - u))^2   otherwise,

and the optimal SNR is the MRT SNR times this *gain factor*. The precoder lies in
``span(e_c, e_r)`` with the ``e_r`` component phase-aligned to ``e_r^H e_c``.

This module is the one implementation of that closed form; ``ipsac.letter.model`` (the
letter) and ``ipsac.network.model`` (the journal) compute ``rho``, ``u`` and the
steering directions for their geometry and call it. It imports nothing from either.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "FEASIBLE_RTOL",
    "sensing_feasible",
    "gain_factor",
    "optimal_direction",
    "optimal_precoder",
]

#: Power fractions ``u`` that exceed 1 by less than this count as on the feasibility
#: boundary (``u = 1``) rather than infeasible: it absorbs the rounding of a boundary
#: position computed from a closed form.
FEASIBLE_RTOL = 1e-12


def sensing_feasible(u: ArrayLike) -> NDArray[np.bool_]:
    """Mask ``u <= 1`` (to :data:`FEASIBLE_RTOL`): some precoder meets the sensing constraint.

    Parameters
    ----------
    u : array_like, shape (...)
        Power fraction ``Gamma d_r^a / (M P_max)``.
    """
    return np.asarray(u, dtype=float) <= 1.0 + FEASIBLE_RTOL


def gain_factor(rho: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
    """Optimal ``|e_c^H w*|^2 / P_max`` of Proposition 1; NaN where ``u > 1``.

    Parameters
    ----------
    rho : array_like, shape (...)
        Correlation ``|e_c^H e_r|`` in ``[0, 1]``.
    u : array_like, broadcastable with ``rho``
        Power fraction ``Gamma d_r^a / (M P_max)`` (>= 0).

    Returns
    -------
    ndarray, shape broadcast(rho, u)
        In ``[0, 1]``: 1 where MRT already meets the sensing constraint
        (``rho^2 >= u``), ``(rho sqrt(u) + sqrt(1-rho^2) sqrt(1-u))^2`` otherwise,
        **NaN where sensing is infeasible** (``u > 1``).
    """
    rho = np.asarray(rho, dtype=float)
    u = np.asarray(u, dtype=float)
    feasible = sensing_feasible(u)
    uc = np.clip(u, 0.0, 1.0)
    rc = np.clip(rho, 0.0, 1.0)
    constrained = np.sqrt(uc) * rc + np.sqrt(1.0 - rc**2) * np.sqrt(1.0 - uc)
    factor = np.where(rc**2 >= uc, 1.0, constrained**2)
    return np.where(feasible, factor, np.nan)


def optimal_direction(e_c: ArrayLike, e_r: ArrayLike, u: ArrayLike) -> NDArray[np.complex128]:
    """Unit-power optimal precoder ``w* / sqrt(P_max)`` of Proposition 1.

    With ``e_r' = e_r exp(j arg(e_r^H e_c))`` (so that ``e_c^H e_r' = rho`` is real
    and non-negative) and ``e_perp = (e_c - rho e_r') / sqrt(1 - rho^2)``:

    - MRT ``e_c`` if it already meets the sensing constraint (``rho^2 >= u``);
    - otherwise ``sqrt(u) e_r' + sqrt(1 - u) e_perp``, which meets the constraint
      with equality, has unit norm and attains :func:`gain_factor`.

    Parameters
    ----------
    e_c, e_r : array_like, shape (..., M), complex
        Unit steering directions toward the user and the target.
    u : array_like, shape (...)
        Power fraction; values above 1 are clipped to 1 (the caller checks
        feasibility).

    Returns
    -------
    ndarray, shape (..., M), complex, unit norm
    """
    e_c = np.asarray(e_c, dtype=complex)
    e_r = np.asarray(e_r, dtype=complex)
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    inner = np.sum(np.conj(e_r) * e_c, axis=-1)  # e_r^H e_c
    rho = np.minimum(np.abs(inner), 1.0)
    phase = np.where(rho > 0, inner / np.where(rho > 0, rho, 1.0), 1.0)
    e_r_aligned = e_r * phase[..., None]
    one_minus = np.maximum(1.0 - rho**2, 0.0)
    u, one_minus, rho = np.broadcast_arrays(u, one_minus, rho)
    # sqrt((1 - u)/(1 - rho^2)) <= 1 on the constrained branch (u > rho^2).
    ratio = np.sqrt(np.divide(1.0 - u, one_minus, out=np.zeros(u.shape), where=one_minus > 0))
    ratio = np.minimum(ratio, 1.0)
    coef_r = np.sqrt(u) - rho * ratio
    constrained = coef_r[..., None] * e_r_aligned + ratio[..., None] * e_c
    mrt = rho**2 >= u
    return np.where(mrt[..., None], e_c, constrained)


def optimal_precoder(
    e_c: ArrayLike, e_r: ArrayLike, u: ArrayLike, max_power: float
) -> NDArray[np.complex128]:
    """Optimal precoder ``w* = sqrt(P_max) optimal_direction(e_c, e_r, u)``, shape (..., M)."""
    return math.sqrt(max_power) * optimal_direction(e_c, e_r, u)
