"""The twin's categorical study factors: scenario, fault and twin levels, and
each run's faults (moved from ``ehsvctl.study.categorical``; the plug-in that
registers them: :mod:`.study`).

``scenario`` levels are ``seed``, ``FAMILY[k]`` or a family name (expanded to
its members); ``fault`` levels ``none``, ``NAME:SEVERITY@ONSET`` (``+``-joined)
or a bare ``NAME`` with the numeric factors ``fault.severity`` and
``fault.onset``; ``twin`` levels valve-law names.  Levels are stored expanded
and canonical (``tm_gain:0.5@0.3``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..eha import Scenario
    from .faults import Fault

__all__ = [
    "FAULT_FACTORS",
    "NOMINAL",
    "check_factors",
    "scenarios",
    "row_faults",
    "first_onset",
    "severity_unit",
]

#: numeric factors of bare fault names
FAULT_FACTORS = ("fault.severity", "fault.onset")
#: the healthy level of the fault factor
NOMINAL = "none"


def _scenarios(levels) -> list[str]:
    from .scenarios import expand_names

    return list(expand_names(levels))


def _faults(levels) -> list[str]:
    from .faults import FAULTS, parse_faults

    out = []
    for text in levels:
        text = text.strip()
        if text == NOMINAL:
            out.append(NOMINAL)
        elif ":" not in text and "@" not in text:  # a bare name: fault.severity
            if text not in FAULTS:
                raise ValueError(f"unknown fault {text!r}; allowed: {', '.join(FAULTS)}")
            out.append(text)
        else:
            out.append("+".join(str(f) for f in parse_faults(text.split("+"))))
    return out


def _twins(levels) -> list[str]:
    from ..valves import VALVE_MODELS

    bad = [v for v in levels if v not in VALVE_MODELS]
    if bad:
        raise ValueError(f"unknown law(s) {', '.join(bad)}; allowed: {', '.join(VALVE_MODELS)}")
    return list(levels)


def check_factors(factors: Sequence, scenario: Mapping | None) -> None:
    """Rules across factors: fault.* with bare fault names, onsets within every
    scenario, no ``[scenario]`` table beside a scenario factor."""
    from .faults import Fault

    by = {f.name: f for f in factors}
    if "scenario" in by and scenario is not None:
        raise ValueError(
            "[factors] scenario and a [scenario] table: give the scenarios as levels only"
        )
    fault = by.get("fault")
    bare = [v for v in (fault.levels if fault else ()) if v != NOMINAL and ":" not in v]
    for name in FAULT_FACTORS:
        if name in by and not bare:
            raise ValueError(
                f"[factors] {name} applies to bare fault names in [factors] fault levels "
                '(e.g. levels = ["tm_gain"]); a level NAME:SEVERITY@ONSET carries its own'
            )
    if bare and "fault.severity" not in by:
        raise ValueError(
            f"[factors] fault levels {', '.join(bare)} need a [factors] fault.severity "
            "(or give NAME:SEVERITY@ONSET levels)"
        )
    t_end = min(sc.t_end for sc in scenarios(by.get("scenario"), scenario))
    sev = by.get("fault.severity")
    for name in bare:
        for v in _bounds(sev):
            try:
                Fault(name, v)
            except ValueError as exc:
                raise ValueError(f"[factors] fault.severity for {name}: {exc}") from None
    onset = by.get("fault.onset")
    for v in _bounds(onset):
        if not 0.0 <= v < t_end:
            raise ValueError(
                f"[factors] fault.onset reaches {v:g} s; allowed range [0, {t_end:g}) s "
                "(the shortest scenario)"
            )
    for level in fault.levels if fault else ():
        for spec in level.split("+") if ":" in level else ():
            at = float(spec.rsplit("@", 1)[1])
            if not at < t_end:
                raise ValueError(
                    f"[factors] fault.levels: {spec} onset {at:g} s is outside the "
                    f"scenario; allowed range [0, {t_end:g}) s"
                )


def _bounds(f) -> list[float]:
    """The extreme values a numeric factor can take (none for an unbounded normal)."""
    if f is None:
        return []
    if isinstance(f.levels, tuple):
        return [min(f.levels), max(f.levels)]
    if f.lo is not None:
        return [f.lo, f.hi]
    return []


def scenarios(factor, table: Mapping | None) -> list[Scenario]:
    """Every scenario a study can run (before multipliers)."""
    from ..eha import Scenario, seed_scenario
    from .scenarios import scenario_named

    if factor is not None:
        return [scenario_named(n) for n in factor.levels]
    return [seed_scenario() if table is None else Scenario.from_dict(table)]


def row_faults(values: Mapping[str, Any]) -> tuple[Fault, ...]:
    """The faults of one run (``fault``, ``fault.severity``, ``fault.onset``)."""
    from .faults import Fault, parse_faults

    level = values.get("fault", NOMINAL)
    if level == NOMINAL:
        return ()
    if ":" in level:
        return parse_faults(level.split("+"))
    onset = float(values.get("fault.onset", 0.0))
    return (Fault(level, float(values["fault.severity"]), onset),)


def first_onset(values: Mapping[str, Any]) -> float:
    """The run's first fault onset [s] (inf for a healthy run)."""
    return min((f.onset for f in row_faults(values)), default=math.inf)


def severity_unit(spec) -> str:
    """Unit of ``fault.severity``: that of its bare faults ("-" if they differ)."""
    from .faults import FAULTS

    fault = next((f for f in getattr(spec, "factors", ()) if f.name == "fault"), None)
    units = {FAULTS[v].unit for v in (fault.levels if fault else ()) if v in FAULTS}
    return units.pop() if len(units) == 1 else "-"
