"""Calibration data: valve maps and measured time series (SI units).

Two kinds, told apart by their columns:

* a **valve map** (test points of the second stage): ``xs, q, psr, p12``
  [m, m^3/s, Pa, Pa], from any law (:meth:`MapData.from_law`) or a CSV;
* a **time series** of the actuator: ``t, com, load, psr, x`` [s, m, N, Pa,
  m], optionally ``xs`` and ``p12``, from a CSV or a simulation result.

CSV files are read by :func:`ehsvctl.eha.series_csv.read_series`, whose errors
name the file, the column and the line.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..eha import Scenario
from ..eha.series_csv import read_series

if TYPE_CHECKING:
    import pandas as pd

    from ..eha import SimResult
    from ..valves import ValveLaw

__all__ = ["MapData", "SeriesData", "load_data", "SERIES_SIGNALS"]

#: Measured signals a time series may carry, beside its inputs.
SERIES_SIGNALS = ("x", "xs", "p12")
_MAP_COLUMNS = ("xs", "q", "psr", "p12")


@dataclass(frozen=True)
class MapData:
    """Valve test points P12(x_S, Q_J, P_SR) (SI)."""

    xs: np.ndarray
    q: np.ndarray
    psr: np.ndarray
    p12: np.ndarray
    source: str = ""

    kind = "map"

    def __post_init__(self):
        arrays = [np.atleast_1d(np.asarray(getattr(self, c), dtype=float)) for c in _MAP_COLUMNS]
        try:
            arrays = list(np.broadcast_arrays(*arrays))
        except ValueError:
            raise ValueError("map data: xs, q, psr, p12 must have one length") from None
        for c, a in zip(_MAP_COLUMNS, arrays, strict=True):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"map data: column {c} has NaN or inf; allowed: finite SI values")
            object.__setattr__(self, c, np.ascontiguousarray(a.ravel()))
        if np.any(self.psr <= 0):
            raise ValueError("map data: column psr must be > 0 Pa")
        if self.xs.size < 3:
            raise ValueError(f"map data: {self.xs.size} point(s); a fit needs at least 3")

    def __len__(self):
        return self.xs.size

    @classmethod
    def from_law(
        cls,
        law: str | ValveLaw,
        xs: ArrayLike | None = None,
        q: ArrayLike | None = None,
        psr: ArrayLike = (20e6,),
        max_abs: float | None = None,
    ) -> MapData:
        """P12 of ``law`` (name or ValveLaw) on the grid ``xs`` x ``q`` x ``psr``.

        Defaults: the Figure-6 grid (x_S over +-0.3 mm, Q_J in 0, +-1, +-2,
        +-3 L/min).  ``max_abs`` [Pa] drops points whose abs(P12) exceeds it
        (e.g. the incompressible water hammer of a closed valve).
        """
        from ..maps import SEED_Q_FAMILY_LPM, SEED_XS_RANGE
        from ..valves import valve as make_valve

        law = make_valve(law) if isinstance(law, str) else law
        xs = np.linspace(-SEED_XS_RANGE, SEED_XS_RANGE, 241) if xs is None else xs
        q = np.array(SEED_Q_FAMILY_LPM) / 6e4 if q is None else q
        X, Q, P = (a.ravel() for a in np.meshgrid(xs, q, np.atleast_1d(psr), indexing="ij"))
        p12 = law.p12(X, Q, P)
        keep = np.ones_like(p12, dtype=bool) if max_abs is None else np.abs(p12) <= max_abs
        return cls(X[keep], Q[keep], P[keep], p12[keep], source=f"law {law.name}")

    @classmethod
    def load_flow(
        cls,
        law: str | ValveLaw,
        xs: ArrayLike | None = None,
        ratios: ArrayLike | None = None,
        psr: ArrayLike = (20e6,),
    ) -> MapData:
        """The load-flow characteristic of ``law``: Q_J at imposed x_S and P12.

        P12 = ratio * P_SR on the grid ``xs`` x ``ratios`` x ``psr``; defaults:
        x_S over +-x_SM (81 points) and P12 / P_SR over +-1.5 (61 points), so
        the map spans aiding, opposing and over-stall loads.  Needs a law
        with a flow form (HF, linear, A, C5, C5LQ).
        """
        from ..valves import X_SM
        from ..valves import valve as make_valve

        law = make_valve(law) if isinstance(law, str) else law
        if not law.has_flow_form:
            raise ValueError(f"valve law {law.name} has no flow form; use MapData.from_law")
        xs = np.linspace(-X_SM, X_SM, 81) if xs is None else xs
        ratios = np.linspace(-1.5, 1.5, 61) if ratios is None else ratios
        X, R, P = (a.ravel() for a in np.meshgrid(xs, ratios, np.atleast_1d(psr), indexing="ij"))
        return cls(X, law.flow(X, R * P, P), P, R * P, source=f"load-flow {law.name}")

    @classmethod
    def from_csv(cls, path: str | Path) -> MapData:
        d = read_series(path, required=_MAP_COLUMNS, shift_time=False)
        return cls(d["xs"], d["q"], d["psr"], d["p12"], source=str(path))

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({c: getattr(self, c) for c in _MAP_COLUMNS})


@dataclass(frozen=True)
class SeriesData:
    """A measured actuator time series: inputs and the measured signals (SI).

    ``signals`` maps ``"x"`` (required) and optionally ``"xs"``, ``"p12"`` to
    arrays on ``t``.  :attr:`scenario` replays the inputs (linear between
    samples, starting at rest at the first measured x).
    """

    t: np.ndarray
    com: np.ndarray
    load: np.ndarray
    psr: np.ndarray
    signals: dict = field(default_factory=dict)
    source: str = ""

    kind = "series"

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 3 or not np.all(np.diff(t) > 0) or t[0] != 0.0:
            raise ValueError("series data: t must start at 0 s and increase (>= 3 samples)")
        for c in ("com", "load", "psr"):
            a = np.broadcast_to(np.asarray(getattr(self, c), dtype=float), t.shape)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"series data: column {c} has NaN or inf")
            object.__setattr__(self, c, np.array(a))
        if "x" not in self.signals:
            raise ValueError("series data: the measured jack position x is required")
        sig = {}
        for name, a in self.signals.items():
            if name not in SERIES_SIGNALS:
                raise ValueError(
                    f"series data: unknown signal {name!r}; allowed: {', '.join(SERIES_SIGNALS)}"
                )
            a = np.asarray(a, dtype=float)
            if a.shape != t.shape or not np.all(np.isfinite(a)):
                raise ValueError(f"series data: column {name} must be finite, one value per t")
            sig[name] = a
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "signals", sig)

    def __len__(self):
        return self.t.size

    @property
    def scenario(self) -> Scenario:
        return Scenario.from_series(
            self.t, self.com, self.load, self.psr, x0=float(self.signals["x"][0])
        )

    @classmethod
    def from_csv(cls, path: str | Path) -> SeriesData:
        """``t, com, load, psr, x`` (and optionally ``xs``, ``p12``), SI."""
        d = read_series(path, required=("t", "com", "load", "psr", "x"), optional=("xs", "p12"))
        sig = {n: d[n] for n in SERIES_SIGNALS if n in d}
        return cls(d["t"], d["com"], d["load"], d["psr"], sig, source=str(path))

    @classmethod
    def from_result(
        cls, res: SimResult, signals: Sequence[str] = ("x",), noise: float = 0.0, seed: int = 0
    ) -> SeriesData:
        """Data from a :class:`~ehsvctl.SimResult` (e.g. HF), with optional noise.

        ``noise`` is the standard deviation of additive Gaussian noise as a
        fraction of each signal's full scale (max abs(y)), e.g. 0.01 for 1 %.
        """
        rng = np.random.default_rng(seed)
        sig = {}
        for n in signals:
            y = np.asarray(res[n], dtype=float)
            sig[n] = y + noise * np.max(np.abs(y)) * rng.standard_normal(y.shape)
        return cls(res.t, res["com"], res["load"], res["psr"], sig, source=f"model {res.model}")

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        cols = {"t": self.t, "com": self.com, "load": self.load, "psr": self.psr}
        cols.update(self.signals)
        return pd.DataFrame(cols)


def load_data(path: str | Path) -> MapData | SeriesData:
    """A CSV as series data (it has a ``t`` column) or map data (``xs, q, psr, p12``)."""
    from ..eha.series_csv import header_names

    names = header_names(path)
    if "t" in names:
        return SeriesData.from_csv(path)
    if "q" in names or "p12" in names:
        return MapData.from_csv(path)
    raise ValueError(
        f"{path}: neither a time series (t, com, load, psr, x) nor a valve map "
        f"(xs, q, psr, p12); columns found: {', '.join(names) or 'none'}"
    )
