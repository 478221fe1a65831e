"""Servo controller: proportional position loop plus dynamic pressure feedback.

The servo-amplifier current is

    i = sat(kp (Com - x_J) - k_pf P12_hp, i_rated),   P12_hp = HP(s) P12,
    HP(s) = s / (s + w_pf)

``P12_hp`` is the load pressure high-passed by a first-order filter with corner
``w_pf``: it is P12 - P12_lp with the filter state P12_lp' = w_pf (P12 - P12_lp).
Subtracting it from the current is the textbook cure of a lightly damped
hydraulic mode (Merritt, *Hydraulic Control Systems*, dynamic pressure
feedback): above the corner it acts like a valve leakage K_q k_sv k_pf that
damps the oil spring, while at steady state it is zero, so the static
stiffness of the position loop is untouched.

The filter state exists only when the gain can be non-zero (``k_pf != 0``, or a
symbol in a parametric model): with ``k_pf = 0`` the EHA graph is exactly the
proportional one, state for state, so the seed bench is unchanged.  Every
function takes the EHA parameters ``p`` (floats or CasADi symbols) and works on
numbers and CasADi expressions alike.
"""

from __future__ import annotations

from ..valves import _ops as op
from .components import smooth_sat

__all__ = [
    "has_pressure_feedback",
    "state_names",
    "state_scales",
    "servo_current",
    "filter_rates",
    "rest_states",
    "FILTER_STATE",
]

#: name of the pressure-feedback filter state (low-passed P12 [Pa])
FILTER_STATE = "p12_lp"
_P_SCALE = 1e7  # Pa, as the chamber-pressure states


def has_pressure_feedback(p) -> bool:
    """True if the pressure-feedback filter is part of the graph (k_pf != 0 or symbolic)."""
    k = p.k_pf
    return bool(op.is_symbolic(k) or k != 0.0)


def state_names(p) -> tuple[str, ...]:
    """Controller states appended to the EHA's (empty without pressure feedback)."""
    return (FILTER_STATE,) if has_pressure_feedback(p) else ()


def state_scales(p) -> list:
    """Scales of :func:`state_names` (physical = scale * scaled)."""
    return [_P_SCALE] if has_pressure_feedback(p) else []


def servo_current(err, p12, states: dict, p):
    """Servo-amplifier current [A] from the position error [m] and P12 [Pa].

    ``states`` maps state names to physical values (needs ``p12_lp`` when the
    pressure feedback is on).  The saturation corner is ``sat_width i_rated``.
    """
    u = p.kp * err
    if has_pressure_feedback(p):
        u = u - p.k_pf * (p12 - states[FILTER_STATE])
    return smooth_sat(u, p.i_rated, p.sat_width * p.i_rated)


def filter_rates(p12, states: dict, p) -> list:
    """Time derivatives of :func:`state_names` (physical units)."""
    if not has_pressure_feedback(p):
        return []
    return [p.w_pf * (p12 - states[FILTER_STATE])]


def rest_states(p12_0: float, p) -> list:
    """Physical controller states at rest with load pressure ``p12_0`` (filter settled)."""
    return [p12_0] if has_pressure_feedback(p) else []
