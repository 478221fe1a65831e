"""ehsvctl: servovalve laws, EHA test bench and loop design with CasADi and python-control."""

from typing import Any

from . import _startup  # noqa: F401  (first: a Ctrl-C during the CLI's start-up is one line)
from .characterise import Characterisation, characterise
from .maps import PressureFlowMap, pressure_flow_map
from .valves import VALVE_MODELS, valve

__version__ = "0.1.0"
__all__ = ["VALVE_MODELS", "valve", "__version__"]
__all__ += ["characterise", "Characterisation", "pressure_flow_map", "PressureFlowMap"]

from .eha import (  # noqa: E402
    EHA,
    EHAParams,
    EHAPoint,
    ParametricEHA,
    Scenario,
    ScenarioWarning,
    SimResult,
    SimulationError,
    seed_scenario,
)

__all__ += ["EHA", "EHAParams", "Scenario", "SimResult", "SimulationError", "seed_scenario"]
__all__ += ["ParametricEHA", "EHAPoint", "ScenarioWarning"]

from .bench import BenchResult, run_bench  # noqa: E402
from .metrics import nrmse  # noqa: E402

__all__ += ["run_bench", "BenchResult", "nrmse"]

# Loop design (issue 4) pulls in python-control (~1 s to import), so it is
# loaded on first use rather than with every CLI call.
_LAZY = dict.fromkeys(
    (
        "trim",
        "OperatingPoint",
        "linearize",
        "loop_transfer",
        "LinearizationWarning",
        "estimate_frequency_response",
        "loop_metrics",
        "LoopMetrics",
        "stall_force",
    ),
    "ehsvctl.linear",
)
_LAZY.update(dict.fromkeys(("tune_gain", "Envelope", "TuneResult"), "ehsvctl.linear.tune"))
_LAZY["write_report"] = "ehsvctl.linear.report"
# Studies pull in pandas/pyarrow/SALib on use only.
_LAZY.update(
    dict.fromkeys(("Study", "StudySpec", "StudyResult", "register_metric"), "ehsvctl.study")
)
# the digital twin in real time (issue 12): export, faults, health monitor
_LAZY["export"] = "ehsvctl.twin.export"
_LAZY["Fault"] = "ehsvctl.twin.faults"
_LAZY.update(dict.fromkeys(("monitor", "MonitorResult"), "ehsvctl.twin.monitor"))
# Digital-twin calibration (ehsvctl.twin; scipy.optimize on first use).
_LAZY.update(dict.fromkeys(("fit", "Calibration", "MapData", "SeriesData"), "ehsvctl.twin"))
__all__ += list(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ehsvctl' has no attribute {name!r}")


def __dir__() -> list[str]:
    # the lazy names are public too (tab completion, dir()) before first use
    return sorted(set(globals()) | set(_LAZY))
