"""The result of the network certificate: one bound per kind of frame, and the whole.

:class:`NetworkCertificate` is what :func:`ipsac.network.certificate.certify.certify`
returns: the bound on the average sum rate of (J-12), the frame-by-frame bound of
step 1 (:class:`FrameBound` per kind of frame), the chained bound of step 10 and, with
step 11, the refined chain. Derivation: ``docs/theory/network-certificate.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FrameBound", "NetworkCertificate"]


@dataclass(frozen=True)
class FrameBound:
    """Bound on one kind of frame: free, from the start, to the end, or both.

    Attributes
    ----------
    kind : str
        ``"first"`` (starts at ``q_I``), ``"last"`` (ends at ``q_F``), ``"middle"``
        (free), ``"only"`` (L = 1: both).
    weight : int
        How many frames it bounds.
    value : float
        Bound on the frame's average rate [bit/s/Hz]. On faces with one chain over
        all frames (step 10, ``L <= 2 chain_frames``), the coarse lattice's bound:
        the chain bounds them on faces.
    multipliers : ndarray, shape (K,)
    dual_values : tuple of float
        Bounds at the successive multipliers of the dual method (each one valid).
    uses_outside : bool
        Whether the maximizing relaxed path (dual lattice) left the box.
    path : ndarray, shape (N_L, 2)
        Centres [m] of the maximizing relaxed cells on the dual lattice (NaN outside).
    """

    kind: str
    weight: int
    value: float
    multipliers: NDArray[np.float64]
    dual_values: tuple[float, ...]
    uses_outside: bool
    path: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True)
class NetworkCertificate:
    """Upper bound on the average sum rate of (J-12), with what produced it.

    ``frames_value = sum(part.weight * part.value) / L``: frame 1 starts at ``q_I``,
    frame L ends at ``q_F``, frames in between are free (step 1 of
    ``docs/theory/network-certificate.md``); ``value`` is the smaller of that and ``chain_value`` (step 10).

    Attributes
    ----------
    value : float
        The bound [bit/s/Hz]: no feasible solution of (J-12) has a larger average sum rate.
    parts : tuple of FrameBound
    spacing : float
        Cell side of the final lattice [m].
    shape : tuple of int
        Cells of the final lattice.
    triangles : bool
        Whether the final lattice was evaluated on triangles.
    method : str
        The final evaluation, one of
        :data:`~ipsac.network.certificate.certify.METHODS`; for ``"faces"``, ``spacing``
        is the lines' spacing and ``shape`` that of its cells.
    dual_spacing : float
        Cell side of the lattice on which the multipliers were chosen [m].
    seconds : float
        Wall time [s].
    frames_value : float
        ``sum(part.weight * part.value) / L``, the frame-by-frame bound (step 1;
        ``inf`` when not computed).
    chain_value : float
        The bound with the first and last frames chained to their neighbours (step
        10; ``inf`` when not computed). ``value`` is the smaller of the two.
    chain_angle : float
        When one chain covers all frames: the rotation [rad] of the faces that gave
        ``chain_value`` (NaN otherwise).
    chain_multipliers : ndarray, shape (L, K), optional
        The multipliers that gave ``chain_value`` (one row per frame).
    directions : int
        Families of lines of the faces.
    margin : float, optional
        The box's margin as given to :func:`~ipsac.network.certificate.certify.certify` (None: the default).
    refined : dict, optional
        Step 11 (:func:`~ipsac.network.certificate.refine_chain.refine_bound`): ``factor``, ``spacing``, ``faces``, ``floor``,
        ``value`` (the refined chain), ``kept`` (fraction of states kept), ``seconds``.
    """

    value: float
    parts: tuple[FrameBound, ...]
    spacing: float
    shape: tuple[int, int]
    dual_spacing: float
    seconds: float
    triangles: bool = False
    method: str = "cells"
    frames_value: float = math.nan
    chain_value: float = math.inf
    chain_angle: float = math.nan
    chain_multipliers: NDArray[np.float64] | None = field(default=None, repr=False)
    directions: int = 4
    margin: float | None = None
    refined: dict[str, Any] | None = None

    @property
    def uses_outside(self) -> bool:
        """Whether any maximizing relaxed path left the lattice's box."""
        return any(p.uses_outside for p in self.parts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "upper_bound": self.value,
            "spacing": self.spacing,
            "cells": list(self.shape),
            "triangles": self.triangles,
            "method": self.method,
            "dual_spacing": self.dual_spacing if math.isfinite(self.dual_spacing) else None,
            "seconds": self.seconds,
            "frames_value": self.frames_value if math.isfinite(self.frames_value) else None,
            "chain_value": None if math.isinf(self.chain_value) else self.chain_value,
            "refined": self.refined,
            "parts": [
                {
                    "kind": p.kind,
                    "weight": p.weight,
                    "value": p.value,
                    "multipliers": p.multipliers.tolist(),
                    "dual_iterations": len(p.dual_values),
                    "uses_outside": p.uses_outside,
                }
                for p in self.parts
            ],
        }
