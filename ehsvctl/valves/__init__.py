"""Servovalve second-stage laws P12 = f(x_S, Q_J, P_SR)."""

from .base import P_VAP, X_SM, SemiEmpiricalParams, ValveLaw
from .registry import FLOW_FORM_MODELS, SEED_MODELS, VALVE_MODELS, check_models, law_class, valve

__all__ = [
    "VALVE_MODELS",
    "SEED_MODELS",
    "FLOW_FORM_MODELS",
    "valve",
    "law_class",
    "check_models",
    "ValveLaw",
    "SemiEmpiricalParams",
    "P_VAP",
    "X_SM",
]
