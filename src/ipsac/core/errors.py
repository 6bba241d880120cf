"""Exceptions raised by ipsac.

Every error ipsac raises on purpose derives from :class:`IpsacError`, so a
caller (and the CLI) can tell a bad input or an infeasible scenario from a bug.
"""

from __future__ import annotations

__all__ = [
    "IpsacError",
    "ParameterError",
    "InfeasibleError",
    "SolverError",
    "ClusterError",
    "PlausibilityWarning",
]


class IpsacError(Exception):
    """Base class of the errors ipsac raises on purpose."""


class ParameterError(IpsacError, ValueError):
    """A scenario parameter or an option is invalid.

    The message names the field, the value given and what is allowed.
    """


class InfeasibleError(IpsacError, ValueError):
    """The requested scenario or position admits no solution.

    Raised, for example, when the sensing constraint (P1a) cannot be met at a
    requested UAV position, or when the start position is too far from the
    target for the first frame's sensing to be reached.
    """


class SolverError(IpsacError, RuntimeError):
    """A numerical solver (cvxpy, scipy) failed or returned an unusable status."""


class ClusterError(IpsacError, RuntimeError):
    """The Dask cluster running a sweep failed it: the scheduler was lost, no worker
    was left for longer than the stated timeout, or workers kept dying on a task.

    The message says what happened and how many tasks had finished.
    """


class PlausibilityWarning(UserWarning):
    """A parameter is valid but implausible, likely a mistake of units or sign.

    The message names the field, the value and the likely mistake (e.g. an altitude
    of 0.04 m: km given for m?). The computation goes on with the value as given.
    """
