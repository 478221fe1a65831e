"""Calibration data: valve maps and measured time series (SI units).

Two kinds, told apart by their columns:

* a **valve map** (test points of the second stage): ``xs, q, psr, p12``
  [m, m^3/s, Pa, Pa], from any law (:meth:`MapData.from_law`) or a CSV;
* a **time series** of the actuator: ``t, com, load, psr, x`` [s, m, N, Pa,
  m], optionally ``xs`` and ``p12``, from a CSV or a simulation result.

A series' inputs are reconstructed between samples per signal, as they were
measured: ``"linear"`` (the default: an analogue signal sampled) or
``"hold"`` (zero-order hold: a digital command, a stepped load); a time stamp
given twice is a jump from the first row's inputs to the second's (the second
row's measured signals are the observation there, the right limit).

CSV files are read by :func:`ehsvctl.eha.series_csv.read_series`, whose errors
name the file, the column and the line.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from ..eha import Scenario
from ..eha.series_csv import read_series

if TYPE_CHECKING:
    import pandas as pd

    from ..eha import SimResult
    from ..valves import ValveLaw

__all__ = ["MapData", "SeriesData", "load_data", "SERIES_SIGNALS", "INPUTS", "parse_hold"]

#: Measured signals a time series may carry, beside its inputs.
SERIES_SIGNALS = ("x", "xs", "p12")
#: A series' inputs (each reconstructed by ``"linear"`` or ``"hold"``).
INPUTS = ("com", "load", "psr")


def parse_hold(hold: Any) -> tuple[str, ...]:
    """The inputs to hold: None/empty (none), ``"all"``, ``"com,load"`` or a sequence."""
    if hold is None:
        return ()
    if isinstance(hold, str):
        hold = INPUTS if hold.strip() == "all" else [h for h in hold.split(",") if h.strip()]
    try:
        names = tuple(str(h).strip() for h in hold)
    except TypeError:
        raise TypeError(f"hold must be a list of input names, got {hold!r}") from None
    bad = [h for h in names if h not in INPUTS]
    if bad:
        raise ValueError(
            f"hold names unknown input(s) {', '.join(bad)}; allowed: {', '.join(INPUTS)} or 'all'"
        )
    return tuple(n for n in INPUTS if n in names)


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
    def from_csv(cls, path: str | Path, model: str | None = None) -> MapData:
        """``xs, q, psr, p12`` (SI); ``model`` picks one model of a tidy file."""
        d = read_series(path, required=_MAP_COLUMNS, shift_time=False, model=model)
        return cls(d["xs"], d["q"], d["psr"], d["p12"], source=str(path))

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({c: getattr(self, c) for c in _MAP_COLUMNS})


@dataclass(frozen=True)
class SeriesData:
    """A measured actuator time series: inputs and the measured signals (SI).

    ``signals`` maps ``"x"`` (required) and optionally ``"xs"``, ``"p12"`` to
    arrays on ``t``.  :attr:`scenario` replays the inputs, starting at rest at
    the first measured x: the inputs named in ``hold`` by zero-order hold, the
    others linear between samples.  ``t`` may give a time twice (a jump of the
    inputs); :attr:`obs` marks the rows that are observations (the last row of
    each time).
    """

    t: np.ndarray
    com: np.ndarray
    load: np.ndarray
    psr: np.ndarray
    signals: dict = field(default_factory=dict)
    source: str = ""
    hold: Sequence[str] | str | None = ()

    kind = "series"

    def __post_init__(self):
        object.__setattr__(self, "hold", parse_hold(self.hold))
        t = np.asarray(self.t, dtype=float)
        dt = np.diff(t) if t.ndim == 1 else np.zeros(0)
        if t.ndim != 1 or t.size < 3 or np.any(dt < 0) or t[0] != 0.0:
            raise ValueError("series data: t must start at 0 s and increase (>= 3 samples)")
        if np.any((dt[1:] == 0) & (dt[:-1] == 0)):
            k = int(np.argmax((dt[1:] == 0) & (dt[:-1] == 0))) + 2
            raise ValueError(
                f"series data: t = {t[k]:g} s is given three times (row {k}); "
                "a jump is one time given twice"
            )
        if np.unique(t).size < 3:
            raise ValueError("series data: t must hold at least 3 distinct times")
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
        return int(np.count_nonzero(self.obs))

    @property
    def obs(self) -> np.ndarray:
        """Rows that are observations: every row but the first of a repeated time."""
        return np.append(np.diff(self.t) > 0, True)

    @property
    def t_obs(self) -> np.ndarray:
        """The observation times (distinct)."""
        return self.t[self.obs]

    @property
    def measured(self) -> dict[str, np.ndarray]:
        """The measured signals at :attr:`t_obs`."""
        keep = self.obs
        return {n: a[keep] for n, a in self.signals.items()}

    @property
    def held(self) -> tuple[str, ...]:
        """The inputs replayed by zero-order hold (``hold``, normalised)."""
        return cast(tuple[str, ...], self.hold)

    @property
    def interp(self) -> dict[str, str]:
        """``{"com", "load", "psr"} -> "hold" or "linear"``."""
        return {n: "hold" if n in self.held else "linear" for n in INPUTS}

    @property
    def scenario(self) -> Scenario:
        t, last = self.t, self.obs
        lines: dict[str, tuple] = {}
        for n in INPUTS:
            v = getattr(self, n)
            if n in self.held:
                # zero-order hold: a step where the value changes (the later row of
                # a repeated time wins; unchanged samples add no restarts)
                tt, vv = t[last], v[last]
                ch = np.concatenate([[True], np.diff(vv) != 0])
                lines[n] = tuple(zip(tt[ch].tolist(), vv[ch].tolist(), strict=True))
            else:
                lines[n] = tuple(zip(t.tolist(), v.tolist(), strict=True))
        modes = {n: "step" if n in self.held else "linear" for n in INPUTS}
        x0 = float(self.signals["x"][0])
        return Scenario(lines["com"], lines["load"], lines["psr"], float(t[-1]), x0, modes)

    @classmethod
    def from_csv(
        cls, path: str | Path, hold: Sequence[str] | str | None = (), model: str | None = None
    ) -> SeriesData:
        """``t, com, load, psr, x`` (and optionally ``xs``, ``p12``), SI.

        ``hold``: the inputs to replay by zero-order hold.  ``model``: the
        rows of one model of a tidy multi-model file (a ``model`` column, as
        ehsvctl's ``trajectories.csv``).
        """
        d = read_series(
            path, required=("t", "com", "load", "psr", "x"), optional=("xs", "p12"), model=model
        )
        sig = {n: d[n] for n in SERIES_SIGNALS if n in d}
        return cls(d["t"], d["com"], d["load"], d["psr"], sig, source=str(path), hold=hold)

    @classmethod
    def from_result(
        cls,
        res: SimResult,
        signals: Sequence[str] = ("x",),
        noise: float = 0.0,
        seed: int = 0,
        hold: Sequence[str] | str | None = (),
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
        return cls(
            res.t,
            res["com"],
            res["load"],
            res["psr"],
            sig,
            source=f"model {res.model}",
            hold=hold,
        )

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        cols = {"t": self.t, "com": self.com, "load": self.load, "psr": self.psr}
        cols.update(self.signals)
        return pd.DataFrame(cols)


def load_data(
    path: str | Path, model: str | None = None, hold: Sequence[str] | str | None = ()
) -> MapData | SeriesData:
    """A CSV as series data (it has a ``t`` column) or map data (``xs, q, psr, p12``).

    ``model`` picks one model's rows of a tidy multi-model file (needed when
    it holds several); ``hold`` the series inputs replayed by zero-order hold.
    """
    from ..eha.series_csv import header_names

    names = header_names(path)
    if "t" in names:
        return SeriesData.from_csv(path, hold=hold, model=model)
    if "q" in names or "p12" in names:
        if parse_hold(hold):
            raise ValueError(f"{path} is a valve map: hold= (--hold) applies to time series only")
        return MapData.from_csv(path, model=model)
    raise ValueError(
        f"{path}: neither a time series (t, com, load, psr, x) nor a valve map "
        f"(xs, q, psr, p12); columns found: {', '.join(names) or 'none'}"
    )
