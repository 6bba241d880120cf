"""Step 11 of the network certificate on its chain: finer faces where they matter.

The chain of all ``L`` frames (step 10) again on faces ``factor`` times smaller, pruned
by the coarse faces at ``theta`` (:mod:`ipsac.network.certificate.refine`): on the
result of :func:`~ipsac.network.certificate.certify.certify`
(:func:`refine_bound`), or in two parts, the one that does not need ``theta`` run
beside the search for a feasible rate (:func:`prepare_refinement`,
:meth:`PreparedRefinement.run`, :func:`attach_refinement`). Derivation:
``docs/theory/network-certificate.md``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ipsac.core.errors import ParameterError
from ipsac.network.certificate.face_dp import face_bound
from ipsac.network.certificate.faces import face_lattice, face_rewards
from ipsac.network.certificate.refine import RefinedBound, ReversedPass, refined_face_bound
from ipsac.network.certificate.result import NetworkCertificate
from ipsac.network.scenario import Scenario

__all__ = ["PreparedRefinement", "prepare_refinement", "attach_refinement", "refine_bound"]


@dataclass
class PreparedRefinement:
    """What step 11 can do before ``theta`` is known (:func:`prepare_refinement`).

    Attributes
    ----------
    reversed : ReversedPass
        The reversed coarse DP (consumed by :meth:`run`): its faces, factor and
        multipliers are the refinement's.
    zero : tuple of float, optional
        The whole chain's values at ``lambda = 0`` on each rotated copy.
    margin : float, optional
        The box's margin as given (None: the default).
    seconds : float
        Wall time of the chains at ``lambda = 0`` [s] (the reversed pass has its own).
    """

    reversed: ReversedPass
    zero: tuple[float, ...] | None = None
    margin: float | None = None
    seconds: float = 0.0

    @property
    def factor(self) -> int:
        """The finer faces' spacing is the coarse one's over ``factor``."""
        return self.reversed.factor

    @property
    def angle(self) -> float:
        """Rotation [rad] of the faces refined."""
        return self.reversed.coarse.base.angle

    @property
    def multipliers(self) -> NDArray[np.float64]:
        """The chain's multipliers, shape (L, K)."""
        return self.reversed.multipliers

    def run(self, floor: float, workers: int = 1) -> RefinedBound:
        """The rest of step 11 at ``theta = floor`` (once: the reversed pass is consumed)."""
        rp = self.reversed
        return refined_face_bound(
            rp.scenario,
            rp.coarse,
            rp.factor,
            rp.multipliers,
            float(floor),
            workers=workers,
            prepared=rp,
        )

    def bound(self, got: RefinedBound) -> NetworkCertificate:
        """The bound of these chains alone: the smallest of the chains at ``lambda = 0`` and ``got``.

        No frame-by-frame bound (``parts`` empty) and no other multipliers: where
        step 11 pays, its chain is far below every coarse one (:func:`~ipsac.network.certificate.certify.certify` and
        :func:`attach_refinement` give those too).
        """
        if self.zero is None:
            raise ParameterError("bound: needs the chains at lambda = 0 (from prepare_refinement)")
        lat = self.reversed.coarse
        nb = NetworkCertificate(
            value=float(min(self.zero)),
            parts=(),
            spacing=lat.spacing,
            shape=lat.base.shape,
            dual_spacing=math.nan,
            seconds=self.seconds,
            method="faces",
            frames_value=math.inf,
            chain_value=float(min(self.zero)),
            chain_angle=self.angle,
            chain_multipliers=self.multipliers,
            directions=lat.normals.shape[0],
            margin=self.margin,
        )
        return attach_refinement(nb, self, got)


def _check_factor(factor) -> None:
    if not (isinstance(factor, int) and factor >= 2):
        raise ParameterError(f"factor: must be an integer >= 2, got {factor!r}")


def prepare_refinement(
    sc: Scenario,
    factor: int = 2,
    *,
    spacing: float | None = None,
    directions: int = 4,
    margin: float | None = None,
    rotations: int = 2,
) -> PreparedRefinement:
    """Step 11 up to ``theta``, at ``lambda = 0``: for running it beside the search for a feasible rate.

    Evaluates the chain of all ``L`` frames from ``q_I`` to ``q_F`` (step 10) at
    ``lambda = 0`` on each rotated copy of the faces, as
    :func:`~ipsac.network.certificate.certify.certify` lays them, and runs the reversed
    coarse DP of step 11 on the copy with the smallest value. Any multipliers give a
    bound; on faces the relaxed paths tend to meet the QoS at 0.

    Parameters
    ----------
    sc : Scenario
        With ``L >= 2`` frames.
    factor : int
        The finer faces' spacing is the coarse one's over ``factor``.
    spacing, directions, margin, rotations
        As in :func:`~ipsac.network.certificate.certify.certify` (faces).

    Returns
    -------
    PreparedRefinement
        Its :meth:`~PreparedRefinement.run` gives the refined chain at a ``theta``;
        :func:`attach_refinement` joins that to :func:`~ipsac.network.certificate.certify.certify`'s result.
    """
    _check_factor(factor)
    if not isinstance(rotations, int) or rotations < 1:
        raise ParameterError(f"rotations: must be an integer >= 1, got {rotations!r}")
    L = sc.num_frames
    if L < 2:
        raise ParameterError("refine: needs a chain of at least two frames (L >= 2)")
    t0 = time.perf_counter()
    none = np.zeros((L, sc.num_users))
    faces = [
        face_lattice(sc, spacing, directions, margin, angle=k * math.pi / (directions * rotations))
        for k in range(rotations)
    ]
    rewards = [face_rewards(sc, f) for f in faces]
    zero = tuple(
        face_bound(sc, f, none, start=sc.start_xy, end=sc.end_xy, rewards=r, frames=L)
        for f, r in zip(faces, rewards)
    )
    k = int(np.argmin(zero))
    seconds = time.perf_counter() - t0
    rp = ReversedPass(
        sc, faces[k], factor, none, start=sc.start_xy, end=sc.end_xy, frames=L, rewards=rewards[k]
    )
    return PreparedRefinement(reversed=rp, zero=zero, margin=margin, seconds=seconds)


def attach_refinement(
    nb: NetworkCertificate, prepared: PreparedRefinement, got: RefinedBound
) -> NetworkCertificate:
    """``nb`` with the refined chain ``got`` (of ``prepared``): ``value = min(nb.value, got.value)``."""
    refined = {
        "factor": prepared.factor,
        "spacing": got.spacing,
        "angle": prepared.angle,
        "multipliers": np.asarray(prepared.multipliers).tolist(),
        "faces": got.faces,
        "floor": got.floor,
        "value": got.value,
        "kept": got.kept,
        "seconds": got.seconds,
    }
    return replace(
        nb, value=float(min(nb.value, got.value)), refined=refined, seconds=nb.seconds + got.seconds
    )


def refine_bound(
    sc: Scenario, nb: NetworkCertificate, floor: float, factor: int = 2, workers: int = 1
) -> NetworkCertificate:
    """Step 11: the chain of ``nb`` again on faces ``factor`` times smaller, pruned by its own faces.

    Parameters
    ----------
    sc : Scenario
        The scenario ``nb`` bounds.
    nb : NetworkCertificate
        From :func:`~ipsac.network.certificate.certify.certify` on faces with one chain over all frames (``L <= 2
        chain_frames``), at the default line spacing ``V_max dt`` or coarser.
    floor : float
        ``theta`` of step 11 [bit/s/Hz]: any value gives a bound (never below it);
        the average rate of a feasible solution loses nothing and prunes the most.
    factor : int
        The finer faces' spacing is ``nb.spacing / factor``.

    Returns
    -------
    NetworkCertificate
        ``nb`` with ``value = min(nb.value, refined chain)`` and ``refined`` filled in.
    """
    if nb.chain_multipliers is None or nb.method != "faces":
        raise ParameterError(
            "refine: needs a bound on faces with one chain over all frames "
            "(certify(..., method='faces') with L <= 2 chain_frames)"
        )
    _check_factor(factor)
    lat = face_lattice(sc, nb.spacing, nb.directions, nb.margin, angle=nb.chain_angle)
    rp = ReversedPass(
        sc,
        lat,
        factor,
        nb.chain_multipliers,
        start=sc.start_xy,
        end=sc.end_xy,
        frames=sc.num_frames,
    )
    prepared = PreparedRefinement(reversed=rp)
    return attach_refinement(nb, prepared, prepared.run(float(floor), workers))
