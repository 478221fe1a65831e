"""Scenarios: piecewise-constant timelines of Com, F_R and P_SR.

A timeline is a tuple of ``(t, value)`` pairs; the value holds from ``t``
until the next time (right-continuous steps).  TOML format::

    [scenario]
    t_end = 1.2
    x0 = 0.0                                  # initial jack position [m]
    com = [[0.0, 0.02], [0.3, 0.03], [0.75, 0.02]]      # m
    load = [[0.0, 0.0], [0.2, 10400.0]]                 # N, + opposes +x
    psr = [[0.0, 20e6], [0.35, 12e6], [0.45, 20e6]]     # Pa
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._params import read_table, write_table

__all__ = ["Scenario", "seed_scenario"]

Timeline = tuple[tuple[float, float], ...]
_SIGNALS = ("com", "load", "psr")
_UNITS = {"com": "m", "load": "N", "psr": "Pa"}


def _timeline(name: str, data: Any) -> Timeline:
    """Validate one timeline: pairs, first time 0, times increasing, finite."""
    try:
        pairs = tuple((float(t), float(val)) for t, val in data)
    except (TypeError, ValueError):
        raise ValueError(
            f"scenario {name} must be a list of [time_s, value_{_UNITS[name]}] "
            f"pairs of numbers, got {data!r}"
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
    times = [t for t, _ in pairs]
    if any(b <= a for a, b in itertools.pairwise(times)):
        raise ValueError(f"scenario {name} times {times} are not strictly increasing")
    if name == "psr" and any(val <= 0 for _, val in pairs):
        raise ValueError(
            f"scenario psr values {[v for _, v in pairs]} must be > 0 Pa; "
            "allowed range (0, inf) Pa"
        )
    return pairs


@dataclass(frozen=True)
class Scenario:
    """Piecewise-constant inputs of the EHA test bench (SI units).

    Parameters
    ----------
    com, load, psr : sequence of (t, value)
        Position command [m], external load F_R [N] (positive opposes motion
        toward +x) and supply-return pressure P_SR [Pa].
    t_end : float
        End of the simulation [s].
    x0 : float
        Initial jack position [m] (at rest, valve at null).
    """

    com: Timeline
    load: Timeline
    psr: Timeline
    t_end: float
    x0: float = 0.0

    def __post_init__(self):
        for name in _SIGNALS:
            object.__setattr__(self, name, _timeline(name, getattr(self, name)))
        try:
            t_end, x0 = float(self.t_end), float(self.x0)
        except (TypeError, ValueError):
            raise ValueError(
                f"scenario t_end={self.t_end!r} and x0={self.x0!r} must be numbers"
            ) from None
        if not (math.isfinite(t_end) and t_end > 0):
            raise ValueError(f"scenario t_end={self.t_end!r} s; allowed range (0, inf) s")
        if not math.isfinite(x0):
            raise ValueError(f"scenario x0={self.x0!r} m is not finite")
        object.__setattr__(self, "t_end", t_end)
        object.__setattr__(self, "x0", x0)

    # -- evaluation ----------------------------------------------------------------
    def value(self, name: str, t):
        """Value of timeline ``name`` at time(s) ``t`` (right-continuous)."""
        if name not in _SIGNALS:
            raise ValueError(f"unknown scenario signal {name!r}; allowed: {', '.join(_SIGNALS)}")
        line = getattr(self, name)
        times = np.array([a for a, _ in line])
        vals = np.array([b for _, b in line])
        idx = np.searchsorted(times, np.asarray(t, dtype=float), side="right") - 1
        return vals[np.clip(idx, 0, len(vals) - 1)]

    def inputs_at(self, t) -> dict[str, np.ndarray]:
        """``{"com", "load", "psr"}`` at time(s) ``t``."""
        return {n: self.value(n, t) for n in _SIGNALS}

    @property
    def switch_times(self) -> tuple[float, ...]:
        """Sorted times in (0, t_end) where any input steps."""
        ts = {t for n in _SIGNALS for t, _ in getattr(self, n) if 0.0 < t < self.t_end}
        return tuple(sorted(ts))

    def scaled(self, com: float = 1.0, load: float = 1.0, psr: float = 1.0) -> Scenario:
        """Copy with every value of each timeline multiplied by a factor."""

        def sc(line, k):
            return tuple((t, k * val) for t, val in line)

        return Scenario(
            sc(self.com, com), sc(self.load, load), sc(self.psr, psr), self.t_end, self.x0
        )

    # -- TOML -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = {"t_end": self.t_end, "x0": self.x0}
        d.update({n: [list(p) for p in getattr(self, n)] for n in _SIGNALS})
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> Scenario:
        allowed = {"t_end", "x0", *_SIGNALS}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(
                f"unknown scenario key(s) {', '.join(unknown)}{where}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
        missing = [k for k in ("t_end", *_SIGNALS) if k not in data]
        if missing:
            raise ValueError(f"scenario{where} lacks {', '.join(missing)}")
        return cls(**dict(data))

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Load the ``[scenario]`` table of a TOML file."""
        return cls.from_dict(read_table(path, "scenario"), where=f" in {path}")

    def to_toml(self, path: str | Path | None = None, force: bool = False) -> str:
        """TOML text with a ``[scenario]`` table; written atomically to ``path``
        if given (an existing file is kept unless ``force``)."""
        return write_table("scenario", self.to_dict(), path, force)


def seed_scenario() -> Scenario:
    """The seed's section-7 test sequence (Com, F_R, P_SR; 1.2 s).

    Com 0 -> 0.02 m at 0 s, -> 0.03 m at 0.3 s, -> 0.02 m at 0.75 s; F_R = 0
    until 0.2 s then 10.4 kN (opposing the second run, aiding the third);
    P_SR = 20 MPa, 12 MPa from 0.35 s to 0.45 s, then 20 MPa.
    """
    return Scenario(
        com=((0.0, 0.02), (0.3, 0.03), (0.75, 0.02)),
        load=((0.0, 0.0), (0.2, 10400.0)),
        psr=((0.0, 20e6), (0.35, 12e6), (0.45, 20e6)),
        t_end=1.2,
        x0=0.0,
    )
