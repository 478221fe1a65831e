"""A scenario as the table that replays it with linear interpolation (the C
harness's ``scenario.csv`` and FMPy's input): moved from :mod:`.export`,
which re-exports it, so the FMU module reads it without importing the export."""

from __future__ import annotations

import numpy as np

__all__ = ["scenario_rows", "scenario_csv"]


def scenario_rows(scenario) -> list[tuple[float, float, float, float]]:
    """(t, com, load, psr) rows that replay ``scenario`` with linear interpolation:
    every switch time twice (left, then right value), every sample of a linear
    signal once, and the ends."""
    jumps = set(scenario.switch_times)
    times = sorted({0.0, *jumps, *scenario.knots, scenario.t_end})
    rows = []
    for t in times:
        if t in jumps:
            rows.append(_row(t, scenario.inputs_at(np.nextafter(t, -np.inf))))
        rows.append(_row(t, scenario.inputs_at(t)))
    return rows


def scenario_csv(scenario) -> str:
    """The scenario as CSV ``t,com,load,psr`` (SI): a step is a time given twice."""
    lines = ["t,com,load,psr"] + [",".join(repr(v) for v in r) for r in scenario_rows(scenario)]
    return "\n".join(lines) + "\n"


def _row(t, ins) -> tuple[float, float, float, float]:
    return (float(t), float(ins["com"]), float(ins["load"]), float(ins["psr"]))
