"""Scenarios: timelines of Com, F_R and P_SR, as steps or sampled series.

Each signal is a tuple of ``(t, value)`` pairs read one of two ways:

``"step"`` (default)
    the value holds from ``t`` until the next time (right-continuous steps);
    times strictly increasing.
``"linear"``
    samples joined by straight lines (a measured series); a time given twice
    is a jump from the first value to the second; the last value holds.

The simulator restarts its integrator at every discontinuity (a step, a jump)
and puts every sample time of a linear signal on its integration grid, where
the input on each interval is exactly ``a + b t``.  TOML format::

    [scenario]
    t_end = 1.2
    x0 = 0.0                                  # initial jack position [m]
    com = [[0.0, 0.02], [0.3, 0.03], [0.75, 0.02]]      # m, steps
    load = [[0.0, 0.0], [0.2, 10400.0]]                 # N, + opposes +x
    psr = {interp = "linear", points = [[0.0, 20e6], [0.3, 20e6], [0.4, 12e6]]}  # Pa

A CSV of measured inputs (``t, com, load, psr`` in SI) loads with
:meth:`Scenario.from_csv`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .._params import read_table, write_table
from .._typing import ArrayLike

__all__ = ["Scenario", "seed_scenario", "SIGNALS", "INTERP"]

Timeline = tuple[tuple[float, float], ...]
SIGNALS = ("com", "load", "psr")
#: How a timeline is read between its samples.
INTERP = ("step", "linear")
_UNITS = {"com": "m", "load": "N", "psr": "Pa"}


def _timeline(name: str, data: Any, mode: str) -> Timeline:
    """Validate one timeline: pairs, first time 0, finite, times in order."""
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


@dataclass(frozen=True)
class Scenario:
    """Inputs of the EHA test bench (SI units): steps or sampled series.

    Parameters
    ----------
    com, load, psr : sequence of (t, value)
        Position command [m], external load F_R [N] (positive opposes motion
        toward +x) and supply-return pressure P_SR [Pa].
    t_end : float
        End of the simulation [s].
    x0 : float
        Initial jack position [m] (at rest, valve at null).
    interp : str, mapping or 3-tuple
        ``"step"`` (default) or ``"linear"`` for all signals, or per signal,
        e.g. ``{"psr": "linear"}`` (the others stay steps).
    """

    com: Timeline
    load: Timeline
    psr: Timeline
    t_end: float
    x0: float = 0.0
    interp: tuple[str, str, str] = ("step", "step", "step")

    def __post_init__(self):
        modes = _modes(self.interp)
        object.__setattr__(self, "interp", modes)
        for name, mode in zip(SIGNALS, modes, strict=True):
            object.__setattr__(self, name, _timeline(name, getattr(self, name), mode))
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

    @classmethod
    def from_series(
        cls,
        t: ArrayLike,
        com: ArrayLike,
        load: ArrayLike,
        psr: ArrayLike,
        x0: float = 0.0,
        t_end: float | None = None,
    ) -> Scenario:
        """Sampled series on one time base, linear between samples.

        ``t`` [s] must start at 0 and increase; ``t_end`` defaults to its last
        sample.
        """
        t = np.asarray(t, dtype=float)
        lines = {}
        for name, val in (("com", com), ("load", load), ("psr", psr)):
            val = np.broadcast_to(np.asarray(val, dtype=float), t.shape)
            lines[name] = tuple(zip(t.tolist(), val.tolist(), strict=True))
        t_end = float(t[-1]) if t_end is None else t_end
        return cls(**lines, t_end=t_end, x0=x0, interp=_modes("linear"))

    @classmethod
    def from_csv(
        cls, path: str | Path, x0: float | None = None, t_end: float | None = None
    ) -> Scenario:
        """Measured inputs from a CSV with columns ``t, com, load, psr`` (SI).

        Other columns (e.g. a measured ``x``) are ignored.  Times are shifted
        so that the first row is t = 0.  ``x0`` defaults to the first ``x``
        if the file has that column, else to the first ``com`` (at rest on
        the command).  Bad files raise ValueError naming the column and line.
        """
        from .series_csv import read_series

        d = read_series(path, required=("t", *SIGNALS), optional=("x",))
        if x0 is None:
            x0 = float(d["x"][0]) if "x" in d else float(d["com"][0])
        return cls.from_series(d["t"], d["com"], d["load"], d["psr"], x0=x0, t_end=t_end)

    # -- evaluation ----------------------------------------------------------------
    @cached_property
    def _arrays(self) -> dict:
        return {
            n: (np.array([a for a, _ in line]), np.array([b for _, b in line]))
            for n, line in zip(SIGNALS, (self.com, self.load, self.psr), strict=True)
        }

    def _check_name(self, name):
        if name not in SIGNALS:
            raise ValueError(f"unknown scenario signal {name!r}; allowed: {', '.join(SIGNALS)}")

    def _piece(self, name, t):
        """Index of the last sample at or before ``t`` (right limit), arrays, mode."""
        self._check_name(name)
        times, vals = self._arrays[name]
        t = np.asarray(t, dtype=float)
        idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(vals) - 1)
        return idx, times, vals, self.interp[SIGNALS.index(name)], t

    def value(self, name: str, t: ArrayLike) -> Any:
        """Value of timeline ``name`` at time(s) ``t`` (right-continuous)."""
        idx, times, vals, mode, t = self._piece(name, t)
        if mode == "step" or len(vals) == 1:
            return vals[idx]
        return vals[idx] + self.slope(name, t) * (t - times[idx])

    def slope(self, name: str, t: ArrayLike) -> Any:
        """Time derivative of timeline ``name`` at ``t`` (right limit; 0 for steps)."""
        idx, times, vals, mode, t = self._piece(name, t)
        if mode == "step" or len(vals) == 1:
            return np.zeros_like(vals[idx], dtype=float)
        nxt = np.minimum(idx + 1, len(vals) - 1)
        span = times[nxt] - times[idx]
        safe = np.where(span > 0, span, 1.0)
        return np.where(span > 0, (vals[nxt] - vals[idx]) / safe, 0.0)

    def inputs_at(self, t: ArrayLike) -> dict[str, np.ndarray]:
        """``{"com", "load", "psr"}`` at time(s) ``t``."""
        return {n: self.value(n, t) for n in SIGNALS}

    @property
    def switch_times(self) -> tuple[float, ...]:
        """Sorted times in (0, t_end) where an input jumps (steps and repeated times)."""
        ts = set()
        for name, mode in zip(SIGNALS, self.interp, strict=True):
            times = self._arrays[name][0]
            if mode == "step":
                ts.update(times.tolist())
            else:
                ts.update(times[1:][np.diff(times) == 0].tolist())
        return tuple(sorted(t for t in ts if 0.0 < t < self.t_end))

    @property
    def knots(self) -> tuple[float, ...]:
        """Sorted sample times in (0, t_end) of the linear signals (slope changes)."""
        ts = set()
        for name, mode in zip(SIGNALS, self.interp, strict=True):
            if mode == "linear":
                ts.update(self._arrays[name][0].tolist())
        return tuple(sorted(t for t in ts if 0.0 < t < self.t_end))

    def scaled(self, com: float = 1.0, load: float = 1.0, psr: float = 1.0) -> Scenario:
        """Copy with every value of each timeline multiplied by a factor."""

        def sc(line, k):
            return tuple((t, k * val) for t, val in line)

        return Scenario(
            sc(self.com, com),
            sc(self.load, load),
            sc(self.psr, psr),
            self.t_end,
            self.x0,
            self.interp,
        )

    # -- TOML -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"t_end": self.t_end, "x0": self.x0}
        for n, mode in zip(SIGNALS, self.interp, strict=True):
            points = [list(p) for p in getattr(self, n)]
            d[n] = points if mode == "step" else {"interp": mode, "points": points}
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> Scenario:
        allowed = {"t_end", "x0", *SIGNALS}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(
                f"unknown scenario key(s) {', '.join(unknown)}{where}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
        missing = [k for k in ("t_end", *SIGNALS) if k not in data]
        if missing:
            raise ValueError(f"scenario{where} lacks {', '.join(missing)}")
        kw = {k: data[k] for k in ("t_end", "x0") if k in data}
        modes = {}
        for n in SIGNALS:
            line = data[n]
            if isinstance(line, Mapping):
                bad = sorted(set(line) - {"interp", "points"})
                if bad or "points" not in line:
                    raise ValueError(
                        f"scenario {n}{where} table must have keys points (and interp); "
                        f"got {', '.join(sorted(line)) or 'none'}"
                    )
                modes[n], line = line.get("interp", "step"), line["points"]
            kw[n] = line
        return cls(**kw, interp=_modes(modes))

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
