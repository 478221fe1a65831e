"""The EHA test bench: components, CasADi model, scenario, simulator, results."""

from .model import EHA, EHADae
from .parametric import EHAPoint, ParametricEHA
from .params import EHAParams
from .results import COLUMNS, SimResult
from .scenario import Scenario, ScenarioWarning, seed_scenario
from .simulate import SimulationError, clear_cache, simulate

__all__ = [
    "EHA",
    "EHADae",
    "EHAParams",
    "ParametricEHA",
    "EHAPoint",
    "SimResult",
    "COLUMNS",
    "Scenario",
    "ScenarioWarning",
    "seed_scenario",
    "SimulationError",
    "simulate",
    "clear_cache",
]
