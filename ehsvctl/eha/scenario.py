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
:meth:`Scenario.from_csv`.  A file may leave out timelines (and ``t_end``):
they take the seed's, with a :class:`ScenarioWarning` saying so.
:meth:`Scenario.edit` makes the bench's common changes (supply level and drop,
load level and onset, command steps, end time) without writing timelines.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, cast

import numpy as np

from .._args import clip, no_bools, show
from .._params import read_table, toml_value, write_table
from .._typing import ArrayLike
from .._warn import warn
from ..errors import ScenarioWarning

# timelines and their validation live in .timeline; re-exported for existing importers
from .timeline import (  # noqa: F401
    _UNITS,
    INTERP,
    SIGNALS,
    Timeline,
    TimelineLike,
    _modes,
    _timeline,
)

__all__ = ["Scenario", "seed_scenario", "SIGNALS", "INTERP", "ScenarioWarning", "SEED_NAME"]

#: Name of the seed's section-7 sequence (figure titles, run records).
SEED_NAME = "seed section 7"
_COMMENTS = {
    "name": "label in figure titles and run records",
    "t_end": "[s] end of the run",
    "x0": "[m] initial jack position (at rest, valve at null)",
    "com": "[s, m] position command Com",
    "load": "[s, N] external load F_R (+ opposes motion toward +x)",
    "psr": "[s, Pa] supply-return pressure P_SR",
}
_HEADER = """EHA test-bench scenario, SI units. Each timeline is a list of [time, value]
pairs, first time 0: steps (a value holds until the next time), or a table
{interp = "linear", points = [...]} for a sampled series (straight lines).
A timeline (or t_end) left out takes the seed's (section 7), with a note."""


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
    name : str
        Label for figure titles and run records (not compared: two scenarios
        with equal inputs are equal).
    """

    com: TimelineLike
    load: TimelineLike
    psr: TimelineLike
    t_end: float
    x0: float = 0.0
    interp: str | Mapping[str, str] | Sequence[str] = ("step", "step", "step")
    name: str = field(default="", compare=False)

    def __post_init__(self):
        modes = _modes(self.interp)
        object.__setattr__(self, "interp", modes)
        for name, mode in zip(SIGNALS, modes, strict=True):
            object.__setattr__(self, name, _timeline(name, getattr(self, name), mode))
        no_bools("scenario t_end", self.t_end, "s")
        no_bools("scenario x0", self.x0, "m")
        try:
            t_end, x0 = float(self.t_end), float(self.x0)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(
                f"scenario t_end={show(self.t_end)} and x0={show(self.x0)} must be numbers "
                "(numeric, within the float range)"
            ) from None
        if not (math.isfinite(t_end) and t_end > 0):
            raise ValueError(f"scenario t_end={self.t_end!r} s; allowed range (0, inf) s")
        if not math.isfinite(x0):
            raise ValueError(f"scenario x0={self.x0!r} m is not finite")
        object.__setattr__(self, "t_end", t_end)
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "name", str(self.name))

    def __repr__(self):
        def line(n, mode):
            pts = getattr(self, n)
            if len(pts) > 6:
                return f"{n}={mode} series of {len(pts)} samples"
            return f"{n}={[list(p) for p in pts]}" + ("" if mode == "step" else f" ({mode})")

        parts = [line(n, m) for n, m in zip(SIGNALS, self.interp, strict=True)]
        label = f"{self.name!r}, " if self.name else ""
        return f"Scenario({label}t_end={self.t_end:g} s, x0={self.x0:g} m, {', '.join(parts)})"

    @property
    def label(self) -> str:
        """:attr:`name` for titles and records, cut to 120 characters with an
        ellipsis (a 200,000-character name does not fill a figure), or "custom
        scenario" when unnamed."""
        return clip(self.name, 120) if self.name else "custom scenario"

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
        lines: dict[str, Any] = {}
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
        sc = cls.from_series(d["t"], d["com"], d["load"], d["psr"], x0=x0, t_end=t_end)
        object.__setattr__(sc, "name", Path(path).name)  # a label only (not compared)
        return sc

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
        modes = cast(tuple[str, str, str], self.interp)  # normalised in __post_init__
        return idx, times, vals, modes[SIGNALS.index(name)], t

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
            self.name,
        )

    def edit(
        self,
        *,
        psr: float | None = None,
        psr_drop: float | None = None,
        drop_window: tuple[float, float] | None = None,
        load: float | None = None,
        load_onset: float | None = None,
        com: Sequence[tuple[float, float]] | None = None,
        t_end: float | None = None,
    ) -> Scenario:
        """Copy with the bench's common inputs changed (arguments left None stay).

        Supply level and drop [Pa, s], load level and onset [N, s], command
        steps [s, m], end time [s]; see :func:`ehsvctl.eha.scenario_edit.edit`.

        Examples
        --------
        >>> seed_scenario().edit(psr_drop=10e6).psr
        ((0.0, 20000000.0), (0.35, 10000000.0), (0.45, 20000000.0))
        """
        from .scenario_edit import edit

        return edit(
            self,
            **dict(
                psr=psr,
                psr_drop=psr_drop,
                drop_window=drop_window,
                load=load,
                load_onset=load_onset,
                com=com,
                t_end=t_end,
            ),
        )

    # -- TOML -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name} if self.name else {}
        d.update(t_end=self.t_end, x0=self.x0)
        for n, mode in zip(SIGNALS, self.interp, strict=True):
            points = [list(p) for p in getattr(self, n)]
            d[n] = points if mode == "step" else {"interp": mode, "points": points}
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> Scenario:
        """Build from a mapping; left-out timelines and ``t_end`` take the seed's
        (with a :class:`ScenarioWarning`), unknown keys raise ValueError."""
        allowed = {"name", "t_end", "x0", *SIGNALS}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(
                f"unknown scenario key(s) {', '.join(unknown)}{where}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
        data = dict(data)
        missing = [k for k in (*SIGNALS, "t_end") if k not in data]
        if missing:
            seed = seed_scenario()
            for k in missing:
                data[k] = getattr(seed, k)
            taken = "; ".join(
                f"t_end = {seed.t_end:g} s"
                if k == "t_end"
                else f"{k} = {toml_value(getattr(seed, k))} [s, {_UNITS[k]}]"
                for k in missing
            )
            warn(
                f"scenario{where} gives no {', '.join(missing)}: using the seed's ({taken})",
                ScenarioWarning,
            )
        kw: dict[str, Any] = {k: data[k] for k in ("t_end", "x0", "name") if k in data}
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
        """Load the ``[scenario]`` table of a TOML file (named after the file
        unless it has a ``name``)."""
        table = dict(read_table(path, "scenario"))
        table.setdefault("name", Path(path).name)
        return cls.from_dict(table, where=f" in {path}")

    def to_toml(
        self, path: str | Path | None = None, force: bool = False, *, header: str = _HEADER
    ) -> str:
        """Commented TOML text with a ``[scenario]`` table (units per key, under a
        ``header`` of comment lines); written atomically to ``path`` if given
        (an existing file is kept unless ``force``)."""
        return write_table(
            "scenario", self.to_dict(), path, force, comments=_COMMENTS, header=header
        )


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
        name=SEED_NAME,
    )
