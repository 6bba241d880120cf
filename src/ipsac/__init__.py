"""ipsac: UAV trajectory and beamforming for integrated periodic sensing and communication.

Reference implementation of K. Meng, Q. Wu, S. Ma, W. Chen and T. Q. S. Quek,
"UAV Trajectory and Beamforming Optimization for Integrated Periodic Sensing and
Communication", IEEE Wireless Communications Letters, 2022.
"""

from ipsac._version import __version__
from ipsac.core.errors import ClusterError, InfeasibleError, IpsacError, ParameterError, SolverError
from ipsac.core.evaluation import Evaluation, Violation
from ipsac.letter.certificate.certify import Certificate
from ipsac.letter.dispatch import SCHEMES, solve
from ipsac.letter.evaluate import evaluate
from ipsac.letter.model import (
    beam_pattern_gain,
    communication_rate,
    communication_snr,
    correlation,
    mrt_precoder,
    optimal_precoder,
    require_sensing_feasible,
    sensing_channel,
    sensing_feasible,
    sensing_rate,
    sensing_snr,
    steering_vector,
    user_channel,
)
from ipsac.letter.params import SystemParams
from ipsac.letter.sdr import SdrResult, sdr_precoder
from ipsac.letter.solution import SensingInterval, Solution
from ipsac.letter.validate import Check, ValidationReport, validate
from ipsac.sweep import SweepResult, sweep

__all__ = [
    "__version__",
    "IpsacError",
    "ParameterError",
    "InfeasibleError",
    "SolverError",
    "ClusterError",
    "SystemParams",
    "steering_vector",
    "user_channel",
    "sensing_channel",
    "correlation",
    "communication_snr",
    "communication_rate",
    "sensing_feasible",
    "sensing_snr",
    "sensing_rate",
    "beam_pattern_gain",
    "optimal_precoder",
    "require_sensing_feasible",
    "mrt_precoder",
    "sdr_precoder",
    "SdrResult",
    "SCHEMES",
    "solve",
    "Solution",
    "SensingInterval",
    "Certificate",
    "validate",
    "ValidationReport",
    "Check",
    "evaluate",
    "Evaluation",
    "Violation",
    "sweep",
    "SweepResult",
]
