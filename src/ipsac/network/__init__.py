"""The network model of the journal extension: K users, J targets, a planar array.

K. Meng, Q. Wu, S. Ma, W. Chen, K. Wang, J. Li, "Throughput Maximization for
UAV-Enabled Integrated Periodic Sensing and Communication", IEEE Trans. Wireless
Commun. 22(1), 2023, with its 2025 correction. The model, its conventions and the
decisions taken where the journal is silent are described in ``docs/theory/network.md``.

Import direction: scenario -> model -> schedule -> solution -> validate -> trajectory
-> schemes -> certificate -> dispatch -> figures, plotting. The network and the letter
are peers that import nothing of each other; both stand on :mod:`ipsac.core`
(Proposition 1 in :mod:`ipsac.core.beamforming`).

>>> from ipsac.network import Scenario, solve
>>> sol = solve(Scenario(), "straight-flight")   # doctest: +SKIP
"""

from ipsac.network import model
from ipsac.network.dispatch import SCHEMES, scheme_options, solve
from ipsac.network.evaluate import evaluate
from ipsac.network.scenario import BOUNDS, Scenario
from ipsac.network.schedule import Schedule, evaluate_schedule, schedule
from ipsac.network.solution import NetworkSolution
from ipsac.network.validate import validate_network

__all__ = [
    "Scenario",
    "BOUNDS",
    "model",
    "Schedule",
    "schedule",
    "evaluate_schedule",
    "NetworkSolution",
    "SCHEMES",
    "solve",
    "scheme_options",
    "validate_network",
    "evaluate",
]
