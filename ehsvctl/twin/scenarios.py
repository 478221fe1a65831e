"""Scenario families for calibrating and evaluating the health monitor.

Both families are step scenarios over the seed's envelope (1.2 s, +-30 mm
commands, loads up to the stall load, supply drops), built as a full
factorial of command steps x loads x supply profiles.  They share no
scenario and none is the seed's: the monitor is calibrated on one family
and reported on the other (and on the seed scenario).  The calibration
family spans the envelope the validation runs stay in (loads up to 92 % of
the stall load either way, saturating and small steps): a monitor calibrated
on nominal runs knows nothing beyond what they visited.

================  ===================================  ==================================
                  calibration (48)                     validation (18)
================  ===================================  ==================================
command           a -> b at 0.35 s, back at 0.8 s;     a -> b at 0.4 s, back at 0.8 s;
(a, b) [mm]       (5, 15), (20, -20), (-10, 25), (0, 4) (10, 20), (-15, 10), (30, 0)
load from 0.2 s   +13, +9, +4.5, 0, -5, -12 kN          +11, +7, -8 kN
supply            20 MPa; or 12 MPa for 0.1 s at 0.5 s 20 MPa; or 14 MPa for 80 ms at 0.6 s
================  ===================================  ==================================
"""

from __future__ import annotations

import itertools
from typing import Any

from ..eha.scenario import Scenario

__all__ = ["calibration_scenarios", "validation_scenarios", "family"]

_FAMILIES: dict[str, dict[str, Any]] = {
    "calibration": dict(
        steps=((0.005, 0.015), (0.02, -0.02), (-0.01, 0.025), (0.0, 0.004)),
        loads=(13000.0, 9000.0, 4500.0, 0.0, -5000.0, -12000.0),
        drops=(None, (0.5, 0.1, 12e6)),
        t_step=0.35,
    ),
    "validation": dict(
        steps=((0.01, 0.02), (-0.015, 0.01), (0.03, 0.0)),
        loads=(11000.0, 7000.0, -8000.0),
        drops=(None, (0.6, 0.08, 14e6)),
        t_step=0.4,
    ),
}


def family(name: str) -> list[Scenario]:
    """The ``"calibration"`` or ``"validation"`` family (see the module table)."""
    if name not in _FAMILIES:
        raise ValueError(f"scenario family {name!r}; allowed: {', '.join(_FAMILIES)}")
    f = _FAMILIES[name]
    out = []
    for (a, b), load, drop in itertools.product(f["steps"], f["loads"], f["drops"]):
        psr: tuple = ((0.0, 20e6),)
        if drop is not None:
            t0, dur, p = drop
            psr = ((0.0, 20e6), (t0, p), (round(t0 + dur, 9), 20e6))
        out.append(
            Scenario(
                com=((0.0, a), (f["t_step"], b), (0.8, a)),
                load=((0.0, 0.0), (0.2, load)),
                psr=psr,
                t_end=1.2,
            )
        )
    return out


def calibration_scenarios() -> list[Scenario]:
    """The 48 calibration scenarios."""
    return family("calibration")


def validation_scenarios() -> list[Scenario]:
    """The 18 validation scenarios (none used for calibration)."""
    return family("validation")
