"""Categorical study factors: levels of names, contributed by plug-ins.

A categorical factor is a ``[factors]`` key whose ``levels`` are names; a
plug-in (:class:`ehsvctl.plugins.StudyPlugin`) owns it and expands and checks
its levels.  The digital twin's plug-in (:mod:`ehsvctl.twin.study`) adds
``scenario``, ``fault`` and ``twin``::

    [factors]
    scenario = { levels = ["seed", "validation"] }
    fault = { levels = ["none", "tm_gain:0.5@0.3"] }
    twin = { levels = ["linear", "C5"] }

Levels are stored expanded and canonical, so the case table names each run's
level.  Every sampler takes them: a full design crosses the levels, the
others map a unit-cube coordinate u to level ``floor(u n)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..plugins import categorical_names, owner, plugin_factor_names

__all__ = ["categorical_names", "check_levels", "level_of"]

#: the scenario multipliers (numeric factors; a typo'd dotted key is hinted)
_MULTIPLIERS = ("scenario.com", "scenario.load", "scenario.psr")


def check_levels(name: str, d: Any, where: str) -> tuple[str, ...]:
    """The validated, expanded levels of categorical factor ``name``."""
    if not isinstance(d, Mapping):
        raise ValueError(f"{where} must be a table {{ levels = [...] }}")
    bad = sorted(set(d) - {"levels"})
    if bad:
        dotted = [b for b in bad if f"{name}.{b}" in (*plugin_factor_names(), *_MULTIPLIERS)]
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
    plugin = owner(name)
    if plugin is None:
        raise ValueError(
            f"{where}: no categorical factor {name!r}; known: {', '.join(categorical_names())}"
        )
    try:
        out = list(plugin.categorical()[name](levels))
    except ValueError as exc:
        raise ValueError(f"{where}.levels: {exc}") from None
    dup = sorted({v for v in out if out.count(v) > 1})
    if dup:
        raise ValueError(f"{where}.levels: {', '.join(dup)} listed twice")
    return tuple(out)


def level_of(f, u: np.ndarray) -> np.ndarray:
    """Levels of categorical factor ``f`` at unit-cube coordinates ``u``."""
    n = len(f.levels)
    k = np.minimum(np.floor(np.asarray(u, dtype=float) * n).astype(int), n - 1)
    return np.array(f.levels, dtype=object)[k]
