"""Operating points, exact linearisation, loop analysis, tuning and reports (issue 4).

The pipeline is ``trim`` (steady state, CasADi Newton) -> ``linearize``
(CasADi AD into a named ``control.StateSpace``) -> python-control analysis
(margins, bandwidth, root locus, steps) -> ``tune_gain`` over an operating
envelope -> ``write_report``.  ``estimate_frequency_response`` measures the
nonlinear response by sine dwell where linearisation is ill-defined.
"""

from .analysis import (
    LoopMetrics,
    closed_loop,
    crossing_gain_limits,
    dynamic_stiffness,
    fast_bandwidth,
    loop_metrics,
    step_metrics,
)
from .linearize import LinearizationWarning, linearize, loop_transfer
from .sinedwell import estimate_frequency_response, first_harmonic
from .trim import OperatingPoint, stall_force, trim

__all__ = [
    "OperatingPoint",
    "trim",
    "stall_force",
    "linearize",
    "loop_transfer",
    "LinearizationWarning",
    "LoopMetrics",
    "loop_metrics",
    "closed_loop",
    "fast_bandwidth",
    "crossing_gain_limits",
    "step_metrics",
    "dynamic_stiffness",
    "estimate_frequency_response",
    "first_harmonic",
]
