"""Categorical study factors: the scenario, the faults and the twin of a run.

A categorical factor is a ``[factors]`` key whose ``levels`` are names::

    [factors]
    scenario = { levels = ["seed", "validation"] }      # a family: all its members
    fault = { levels = ["none", "tm_gain:0.5@0.3", "leakage:10@0.3+friction:5@0.3"] }
    twin = { levels = ["linear", "C5", "C5LQ"] }

``scenario``
    the run's scenario (instead of ``[scenario]``): ``seed``, a member
    ``FAMILY[k]`` or a family name (``calibration``, ``validation``, or one
    added with :func:`ehsvctl.twin.scenarios.register_family`), which
    expands to its members in order.  The ``scenario.com/load/psr``
    multipliers apply to it.
``fault``
    faults switched on the plant within the run (:mod:`ehsvctl.twin.faults`):
    ``none`` (healthy), ``NAME:SEVERITY@ONSET`` (several joined by ``+``),
    or a bare fault ``NAME`` whose severity and onset are the numeric factors
    ``fault.severity`` and ``fault.onset`` (default 0 s): a severity sweep
    sampled like any factor.
``twin``
    the valve law of the monitor's twin (the monitor metrics,
    :mod:`.monitoring`).

Levels are stored expanded and canonical (``tm_gain:0.5@0.3``), so the case
table names each run's scenario and faults.  Every sampler takes them: a full
design crosses the levels, the others map a unit-cube coordinate u to level
``floor(u n)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..eha import Scenario
    from ..twin.faults import Fault


__all__ = ["CATEGORICAL", "FAULT_FACTORS", "NOMINAL", "check_levels", "check_factors"]

CATEGORICAL = ("scenario", "fault", "twin")
#: numeric factors of bare fault names
FAULT_FACTORS = ("fault.severity", "fault.onset")
#: the healthy level of the fault factor
NOMINAL = "none"
_MULTIPLIERS = ("scenario.com", "scenario.load", "scenario.psr")


def check_levels(name: str, d: Any, where: str) -> tuple[str, ...]:
    """The validated, expanded levels of categorical factor ``name``."""
    if not isinstance(d, Mapping):
        raise ValueError(f"{where} must be a table {{ levels = [...] }}")
    bad = sorted(set(d) - {"levels"})
    if bad:
        dotted = [b for b in bad if f"{name}.{b}" in (*FAULT_FACTORS, *_MULTIPLIERS)]
        hint = (
            f" (TOML reads {name}.{dotted[0]} = ... as a key of {name}: quote it, "
            f'"{name}.{dotted[0]}" = {{ ... }})'
            if dotted
            else ""
        )
        raise ValueError(
            f"{where}: unknown key(s) {', '.join(bad)}; a {name} factor has levels{hint}"
        )
    levels = d.get("levels")
    if not isinstance(levels, (list, tuple)) or not levels:
        raise ValueError(f"{where}.levels must be a non-empty list of names")
    if not all(isinstance(v, str) for v in levels):
        raise ValueError(f"{where}.levels = {list(levels)!r}: every level is a name (a string)")
    try:
        out = {"scenario": _scenarios, "fault": _faults, "twin": _twins}[name](levels)
    except ValueError as exc:
        raise ValueError(f"{where}.levels: {exc}") from None
    dup = sorted({v for v in out if out.count(v) > 1})
    if dup:
        raise ValueError(f"{where}.levels: {', '.join(dup)} listed twice")
    return tuple(out)


def _scenarios(levels) -> list[str]:
    from ..twin.scenarios import expand_names

    return list(expand_names(levels))


def _faults(levels) -> list[str]:
    from ..twin.faults import FAULTS, parse_faults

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
    from ..twin.faults import Fault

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
    from ..twin.scenarios import scenario_named

    if factor is not None:
        return [scenario_named(n) for n in factor.levels]
    return [seed_scenario() if table is None else Scenario.from_dict(table)]


def level_of(f, u: np.ndarray) -> np.ndarray:
    """Levels of categorical factor ``f`` at unit-cube coordinates ``u``."""
    n = len(f.levels)
    k = np.minimum(np.floor(np.asarray(u, dtype=float) * n).astype(int), n - 1)
    return np.array(f.levels, dtype=object)[k]


def row_faults(values: Mapping[str, Any]) -> tuple[Fault, ...]:
    """The faults of one run (``fault``, ``fault.severity``, ``fault.onset``)."""
    from ..twin.faults import Fault, parse_faults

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
    from ..twin.faults import FAULTS

    fault = next((f for f in getattr(spec, "factors", ()) if f.name == "fault"), None)
    units = {FAULTS[v].unit for v in (fault.levels if fault else ()) if v in FAULTS}
    return units.pop() if len(units) == 1 else "-"
