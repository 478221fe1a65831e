"""Scenario timelines: the signals, how a timeline is read, and its validation.

A timeline is a tuple of ``(t, value)`` pairs, first time 0, read as
``"step"`` (right-continuous steps, times strictly increasing) or
``"linear"`` (straight lines; a time given twice is a jump).
:func:`_timeline` checks one timeline, :func:`_modes` normalises the
``interp`` argument; :class:`~ehsvctl.eha.scenario.Scenario` (which
re-exports these names) holds three of them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._args import no_bools, show

__all__ = ["SIGNALS", "INTERP", "Timeline", "TimelineLike"]

Timeline = tuple[tuple[float, float], ...]
#: What the constructor takes for a timeline (stored as a Timeline).
TimelineLike = Sequence[Sequence[float]]
SIGNALS = ("com", "load", "psr")
#: How a timeline is read between its samples.
INTERP = ("step", "linear")
_UNITS = {"com": "m", "load": "N", "psr": "Pa"}


def _timeline(name: str, data: Any, mode: str) -> Timeline:
    """Validate one timeline: pairs, first time 0, finite, times in order."""
    no_bools(f"scenario {name}", data, f"s, {_UNITS[name]}")
    try:
        pairs = tuple((float(t), float(val)) for t, val in data)
    except OverflowError:
        raise ValueError(f"scenario {name} holds a number beyond the float range") from None
    except (TypeError, ValueError):
        raise ValueError(
            f"scenario {name} must be a list of [time_s, value_{_UNITS[name]}] "
            f"pairs of numbers, got {show(data)}"
        ) from None
    if not pairs:
        raise ValueError(f"scenario {name} is empty; give at least [[0.0, value]]")
    for t, val in pairs:
        if not (math.isfinite(t) and math.isfinite(val)):
            raise ValueError(
                f"scenario {name} has a non-finite entry ({t!r}, {val!r}); allowed: finite numbers"
            )
    if pairs[0][0] != 0.0:
        raise ValueError(
            f"scenario {name} starts at t={pairs[0][0]:g} s; the first entry must be at t = 0"
        )
    times = np.array([t for t, _ in pairs])
    dt = np.diff(times)
    if mode == "step" and np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        raise ValueError(
            f"scenario {name} times are not strictly increasing at entry {k} "
            f"(t = {times[k]:g} s after {times[k - 1]:g} s)"
        )
    if mode == "linear":
        if np.any(dt < 0):
            k = int(np.argmax(dt < 0)) + 1
            raise ValueError(
                f"scenario {name} times decrease at entry {k} "
                f"(t = {times[k]:g} s after {times[k - 1]:g} s)"
            )
        if np.any((dt[1:] == 0) & (dt[:-1] == 0)):
            k = int(np.argmax((dt[1:] == 0) & (dt[:-1] == 0))) + 2
            raise ValueError(
                f"scenario {name} gives t = {times[k]:g} s three times (entry {k}); "
                "a jump is one time given twice"
            )
    if name == "psr" and any(val <= 0 for _, val in pairs):
        bad = min(val for _, val in pairs)
        raise ValueError(
            f"scenario psr value {bad:g} Pa must be > 0 Pa; allowed range (0, inf) Pa"
        )
    return pairs


def _modes(interp) -> tuple[str, str, str]:
    """``interp`` as one mode per signal: a mode name, a mapping or a 3-tuple."""
    if isinstance(interp, str):
        interp = dict.fromkeys(SIGNALS, interp)
    elif isinstance(interp, Mapping):
        unknown = sorted(set(interp) - set(SIGNALS))
        if unknown:
            raise ValueError(
                f"scenario interp names unknown signal(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(SIGNALS)}"
            )
        interp = {n: interp.get(n, "step") for n in SIGNALS}
    else:
        interp = dict(zip(SIGNALS, tuple(interp), strict=True))
    for n, m in interp.items():
        if m not in INTERP:
            raise ValueError(f"scenario {n} interp={m!r}; allowed: {', '.join(INTERP)}")
    return tuple(interp[n] for n in SIGNALS)
