"""ehsvctl: servovalve laws, EHA test bench and loop design with CasADi and python-control."""
from .valves import VALVE_MODELS, valve
from .characterise import Characterisation, characterise
from .maps import PressureFlowMap, pressure_flow_map

__version__ = "0.1.0"
__all__ = ["VALVE_MODELS", "valve", "__version__"]
__all__ += ["characterise", "Characterisation", "pressure_flow_map", "PressureFlowMap"]

from .eha import EHA, EHAParams, Scenario, SimResult, SimulationError, seed_scenario  # noqa: E402
__all__ += ["EHA", "EHAParams", "Scenario", "SimResult", "SimulationError", "seed_scenario"]

from .bench import BenchResult, run_bench  # noqa: E402
from .metrics import nrmse  # noqa: E402
__all__ += ["run_bench", "BenchResult", "nrmse"]
