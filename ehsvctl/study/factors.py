"""Study factors and operating points as data, each validated from its TOML table.

A numeric :class:`Factor` is uniform (linear or log scale), truncated normal,
or a list/count of full-factorial levels; a categorical one (a plug-in's,
such as the twin's ``scenario``, ``fault``, ``twin``) has levels of names
(:mod:`.categorical`).
:class:`OperatingPointSpec` is one ``[[operating_points]]`` row.  Every error
names the key and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..plugins import categorical_names

__all__ = ["Factor", "OperatingPointSpec", "DISTS", "SCALES"]

DISTS = ("uniform", "normal")
SCALES = ("linear", "log")


def _num(where: str, value, *, positive=False, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where} = {value!r} is not a number")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{where} = {value!r} must be finite")
    if positive and v <= 0:
        raise ValueError(f"{where} = {value!r} must be > 0")
    if integer and v != int(v):
        raise ValueError(f"{where} = {value!r} must be an integer")
    return v


@dataclass(frozen=True)
class Factor:
    """One sampled parameter (SI).

    ``range`` bounds a uniform (``scale="linear"``) or log-uniform
    (``scale="log"``) factor, and truncates a normal one; ``levels`` lists the
    values of a full-factorial design (or an integer count spread over the
    range on its scale).  A categorical factor (a plug-in's: ``scenario``,
    ``fault``, ``twin``) has ``levels`` of names only.
    """

    name: str
    lo: float | None = None
    hi: float | None = None
    scale: str = "linear"
    dist: str = "uniform"
    mean: float | None = None
    std: float | None = None
    levels: tuple[float, ...] | tuple[str, ...] | int | None = None

    @property
    def categorical(self) -> bool:
        """Levels are names (a scenario, a fault, a twin), not numbers."""
        return self.name in categorical_names()

    @property
    def names(self) -> tuple[str, ...]:
        """The levels of a categorical factor (empty for a numeric one)."""
        if not (self.categorical and isinstance(self.levels, tuple)):
            return ()
        return tuple(str(v) for v in self.levels)

    @classmethod
    def from_dict(cls, name: str, d: Any) -> Factor:
        where = f"[factors] {name}"
        if name in categorical_names():
            from .categorical import check_levels

            return cls(name, levels=check_levels(name, d, where))
        if not isinstance(d, Mapping):
            raise ValueError(f"{where} must be a table such as {{ range = [lo, hi] }}")
        allowed = {"range", "scale", "dist", "mean", "std", "levels"}
        bad = sorted(set(d) - allowed)
        if bad:
            raise ValueError(
                f"{where}: unknown key(s) {', '.join(bad)}; allowed: {', '.join(sorted(allowed))}"
            )
        dist = d.get("dist", "uniform")
        if dist not in DISTS:
            raise ValueError(f"{where}.dist = {dist!r}; allowed: {', '.join(DISTS)}")
        scale = d.get("scale", "linear")
        if scale not in SCALES:
            raise ValueError(f"{where}.scale = {scale!r}; allowed: {', '.join(SCALES)}")
        lo = hi = None
        if "range" in d:
            r = d["range"]
            if not (isinstance(r, (list, tuple)) and len(r) == 2):
                raise ValueError(f"{where}.range = {r!r} must be [lo, hi]")
            lo, hi = (_num(f"{where}.range", v) for v in r)
            if not lo < hi:
                raise ValueError(f"{where}.range = [{lo:g}, {hi:g}]: lo must be < hi")
            if scale == "log" and lo <= 0:
                raise ValueError(
                    f"{where}.range = [{lo:g}, {hi:g}] with scale = 'log': lo must be > 0"
                )
        mean = std = None
        if dist == "normal":
            if scale == "log":
                raise ValueError(f"{where}: scale = 'log' applies to uniform factors only")
            if "mean" not in d or "std" not in d:
                raise ValueError(f"{where}: dist = 'normal' needs mean and std")
            mean = _num(f"{where}.mean", d["mean"])
            std = _num(f"{where}.std", d["std"], positive=True)
        else:
            if "mean" in d or "std" in d:
                raise ValueError(f"{where}: mean/std need dist = 'normal'")
        levels = d.get("levels")
        if levels is not None:
            if isinstance(levels, (list, tuple)):
                if not levels:
                    raise ValueError(f"{where}.levels is empty")
                if any(isinstance(v, str) for v in levels):
                    raise ValueError(
                        f"{where}.levels = {list(levels)!r}: numbers for a parameter; names "
                        f"are levels of the categorical factors {', '.join(categorical_names())}"
                    )
                levels = tuple(_num(f"{where}.levels", v) for v in levels)
            else:
                n = _num(f"{where}.levels", levels, positive=True, integer=True)
                if lo is None:
                    raise ValueError(f"{where}.levels = {levels!r} (a count) needs a range")
                if n < 2:
                    raise ValueError(f"{where}.levels = {levels!r}: a count must be >= 2")
                levels = int(n)
        if lo is None and dist == "uniform" and not isinstance(levels, tuple):
            raise ValueError(f"{where} needs range = [lo, hi] (or dist = 'normal', or levels)")
        return cls(name, lo, hi, scale, dist, mean, std, levels)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {}
        if self.lo is not None:
            d["range"] = [self.lo, self.hi]
        if self.scale != "linear":
            d["scale"] = self.scale
        if self.dist != "uniform":
            d.update(dist=self.dist, mean=self.mean, std=self.std)
        if self.levels is not None:
            d["levels"] = list(self.levels) if isinstance(self.levels, tuple) else self.levels
        return d


@dataclass(frozen=True)
class OperatingPointSpec:
    """Where the linear metrics are taken: trim inputs (SI)."""

    com: float = 0.0
    load: float = 0.0
    psr: float = 20e6
    v: float = 0.0

    @classmethod
    def from_dict(cls, k: int, d: Any) -> OperatingPointSpec:
        where = f"[[operating_points]] #{k + 1}"
        if not isinstance(d, Mapping):
            raise ValueError(f"{where} must be a table of com, load, psr, v")
        bad = sorted(set(d) - {"com", "load", "psr", "v"})
        if bad:
            raise ValueError(
                f"{where}: unknown key(s) {', '.join(bad)}; allowed: com, load, psr, v"
            )
        vals = {n: _num(f"{where}.{n}", x) for n, x in d.items()}
        if vals.get("psr", 20e6) <= 0:
            raise ValueError(f"{where}.psr must be > 0 Pa")
        return cls(**vals)
