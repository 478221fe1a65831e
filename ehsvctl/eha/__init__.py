"""The EHA test bench: components, CasADi model, scenario, simulator, results."""

from .model import EHA, EHADae
from .params import EHAParams
from .results import COLUMNS, SimResult
from .scenario import Scenario, seed_scenario
from .simulate import SimulationError, clear_cache, simulate

__all__ = [
    "EHA",
    "EHADae",
    "EHAParams",
    "SimResult",
    "COLUMNS",
    "Scenario",
    "seed_scenario",
    "SimulationError",
    "simulate",
    "clear_cache",
]
