"""The network model of the journal extension: K users, J targets, a planar array.

K. Meng, Q. Wu, S. Ma, W. Chen, K. Wang, J. Li, "Throughput Maximization for
UAV-Enabled Integrated Periodic Sensing and Communication", IEEE Trans. Wireless
Commun. 22(1), 2023, with its 2025 correction. The model, its conventions and the
decisions taken where the journal is silent are described in ``docs/network.md``.

Import direction: scenario -> model -> schedule -> solution -> validate -> schemes,
bound -> dispatch -> cli. Nothing here is imported by the letter's modules; both
models share :mod:`ipsac.beamforming` and :mod:`ipsac.errors`.
"""

from . import model
from .scenario import Scenario

__all__ = [
    "Scenario",
    "model",
]
