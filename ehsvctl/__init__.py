"""ehsvctl: servovalve laws, EHA test bench and loop design with CasADi and python-control."""

from typing import Any

from . import _startup  # noqa: F401  (first: a Ctrl-C during the CLI's start-up is one line)
from ._version import __version__  # the one source (pyproject reads it there)
from .characterise import Characterisation, characterise
from .maps import PressureFlowMap, pressure_flow_map
from .valves import VALVE_MODELS, valve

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
from .plugins import register_metric  # noqa: E402

# the twin's study plug-in (scenario, fault, twin factors; monitor metrics) is
# known to every study of a process that imports ehsvctl (cheap: no SciPy)
from .twin import study as _twin_study  # noqa: E402, F401

__all__ += ["run_bench", "BenchResult", "nrmse", "register_metric"]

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
_LAZY.update(dict.fromkeys(("Study", "StudySpec", "StudyResult"), "ehsvctl.study"))
# the digital twin in real time (issue 12): export, faults, health monitor
_LAZY["export"] = "ehsvctl.twin.export"
_LAZY["Fault"] = "ehsvctl.twin.faults"
_LAZY.update(dict.fromkeys(("monitor", "MonitorResult"), "ehsvctl.twin.monitor"))
# Digital-twin calibration (ehsvctl.twin; scipy.optimize on first use).
_LAZY.update(dict.fromkeys(("fit", "Calibration", "MapData", "SeriesData"), "ehsvctl.twin"))
__all__ += list(_LAZY)

from typing import TYPE_CHECKING  # noqa: E402

if TYPE_CHECKING:
    # the lazy names as type checkers see them (tests/test_types.py keeps this
    # list equal to _LAZY); at run time __getattr__ loads them on first use
    # (from the defining modules: mypy reads ehsvctl.linear.trim as the submodule)
    from .linear.analysis import LoopMetrics, loop_metrics  # noqa: F401
    from .linear.linearize import LinearizationWarning, linearize, loop_transfer  # noqa: F401
    from .linear.report import write_report  # noqa: F401
    from .linear.sinedwell import estimate_frequency_response  # noqa: F401
    from .linear.trim import OperatingPoint, stall_force, trim  # noqa: F401
    from .linear.tune import Envelope, TuneResult, tune_gain  # noqa: F401
    from .study import Study, StudyResult, StudySpec  # noqa: F401
    from .twin.data import MapData, SeriesData  # noqa: F401
    from .twin.export import export  # noqa: F401
    from .twin.faults import Fault  # noqa: F401
    from .twin.fit import Calibration, fit  # noqa: F401
    from .twin.monitor import MonitorResult, monitor  # noqa: F401
else:  # hidden from type checkers: with it, any name (a typo too) would be Any

    def __getattr__(name: str) -> Any:
        if name in _LAZY:
            import importlib

            return getattr(importlib.import_module(_LAZY[name]), name)
        raise AttributeError(f"module 'ehsvctl' has no attribute {name!r}")


def __dir__() -> list[str]:
    # the lazy names are public too (tab completion, dir()) before first use
    return sorted(set(globals()) | set(_LAZY))
