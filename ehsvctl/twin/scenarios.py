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

import dataclasses
import functools
import itertools
import re
from collections.abc import Callable, Iterable
from typing import Any

from ..eha.scenario import Scenario

__all__ = [
    "calibration_scenarios",
    "validation_scenarios",
    "family",
    "register_family",
    "family_names",
    "scenario_named",
    "expand_names",
]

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


def _factorial(name: str) -> list[Scenario]:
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


def _seed() -> list[Scenario]:
    from ..eha.scenario import seed_scenario

    return [seed_scenario()]


#: registered families: name -> function returning the member scenarios
FAMILIES: dict[str, Callable[[], list[Scenario]]] = {
    "seed": _seed,
    "calibration": lambda: _factorial("calibration"),
    "validation": lambda: _factorial("validation"),
}
_MEMBER = re.compile(r"^([A-Za-z_][\w-]*)\[(\d+)\]$")


def register_family(name: str, members: Callable[[], list[Scenario]]) -> None:
    """Register a scenario family for study factors and monitor calibration.

    ``members()`` returns the scenarios (deterministic: a study's rows name
    them as ``NAME[k]``).  Forked study workers inherit the registry; a Dask
    worker needs the registration in its own process.
    """
    if not (isinstance(name, str) and re.fullmatch(r"[A-Za-z_][\w-]*", name)):
        raise ValueError(f"scenario family name {name!r} must be an identifier")
    if name in FAMILIES:
        raise ValueError(f"scenario family {name!r} is already registered")
    if not callable(members):
        raise ValueError(f"scenario family {name!r}: members must be callable")
    FAMILIES[name] = members


def family_names() -> tuple[str, ...]:
    """The registered family names."""
    return tuple(FAMILIES)


def family(name: str) -> list[Scenario]:
    """The members of a registered family (``"seed"``, ``"calibration"``,
    ``"validation"``: see the module table), each named ``NAME[k]`` (the seed
    scenario: ``seed``)."""
    if name not in FAMILIES:
        raise ValueError(f"scenario family {name!r}; allowed: {', '.join(FAMILIES)}")
    return list(_members(name))


@functools.lru_cache(maxsize=32)
def _members(name: str) -> tuple[Scenario, ...]:
    members = list(FAMILIES[name]())
    if name == "seed":
        return (dataclasses.replace(members[0], name="seed"),)
    # the name is a label only (not compared): members equal the family's scenarios
    return tuple(dataclasses.replace(sc, name=f"{name}[{k}]") for k, sc in enumerate(members))


def _allowed() -> str:
    fams = ", ".join(n for n in FAMILIES if n != "seed")
    return f"allowed: seed, a family ({fams}) or a member FAMILY[k] (e.g. validation[3])"


def scenario_named(name: str) -> Scenario:
    """The scenario of a member name: ``seed`` or ``FAMILY[k]`` (0-based)."""
    m = _MEMBER.match(str(name))
    if name == "seed":
        return family("seed")[0]
    if not m or m.group(1) not in FAMILIES or m.group(1) == "seed":
        raise ValueError(f"unknown scenario {name!r}; {_allowed()}")
    members = family(m.group(1))
    k = int(m.group(2))
    if k >= len(members):
        raise ValueError(
            f"scenario {name!r}: family {m.group(1)} has {len(members)} members "
            f"(0..{len(members) - 1})"
        )
    return members[k]


def expand_names(names: Iterable[str]) -> tuple[str, ...]:
    """Member names of ``names``: a family name expands to all its members, in
    order; ``seed`` and ``FAMILY[k]`` stay.  Unknown or repeated names raise
    ValueError."""
    out: list[str] = []
    for n in names:
        if not isinstance(n, str):
            raise ValueError(f"scenario {n!r} is not a name; {_allowed()}")
        if n in FAMILIES:
            out += [sc.name for sc in family(n)]
        else:
            scenario_named(n)  # raises for an unknown name
            out.append(n)
    dup = sorted({n for n in out if out.count(n) > 1})
    if dup:
        raise ValueError(f"scenario(s) {', '.join(dup)} listed twice")
    return tuple(out)


def calibration_scenarios() -> list[Scenario]:
    """The 48 calibration scenarios (``calibration[0]`` ... ``calibration[47]``)."""
    return family("calibration")


def validation_scenarios() -> list[Scenario]:
    """The 18 validation scenarios (none used for calibration; ``validation[k]``)."""
    return family("validation")
