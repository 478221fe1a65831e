"""The digital twin: calibration to data and held-out evaluation scenarios;
in real time, fixed-step export (C, FMU), faults and health monitoring."""

from .data import MapData, SeriesData, load_data
from .fit import Calibration, IdentifiabilityWarning, ModelErrorWarning, fit
from .heldout import FAMILY_MASSES, Case, heldout_family, run_family

__all__ = ["Calibration", "fit", "IdentifiabilityWarning", "MapData", "SeriesData", "load_data"]
__all__ += ["ModelErrorWarning"]
__all__ += ["Case", "heldout_family", "run_family", "FAMILY_MASSES"]
