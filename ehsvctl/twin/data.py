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
        return MapData.from_csv(path, model=model)
    raise ValueError(
        f"{path}: neither a time series (t, com, load, psr, x) nor a valve map "
        f"(xs, q, psr, p12); columns found: {', '.join(names) or 'none'}"
    )


def smeared_steps(data: SeriesData, tau: float, label: str = "") -> list[str]:
    """Warnings for linear inputs that step within one sampling interval comparable
    with the fastest dynamics ``tau`` [s]: their replay as a ramp biases a fit.

    A step is a change of at least 10 % of the signal's range over one interval,
    over 4x the changes of the intervals beside it; the interval is comparable
    when it exceeds ``tau / 10`` (the ramp moves the step's centre by h / 2).
    """
    out = []
    t = data.t
    h = np.diff(t)
    for n in INPUTS:
        if n in data.held:
            continue
        v = getattr(data, n)
        span = float(np.ptp(v))
        if span <= 0 or v.size < 3:
            continue
        dv = np.abs(np.diff(v))
        side = np.maximum(np.append(dv[1:], 0.0), np.insert(dv[:-1], 0, 0.0))
        step = (h > 0) & (dv >= 0.1 * span) & (dv > 4.0 * side) & (h > 0.1 * tau)
        if np.any(step):
            k = np.flatnonzero(step)
            out.append(
                f"input {n} steps by up to {dv[k].max():.3g} {_UNIT[n]} within one sampling "
                f"interval ({k.size} time(s), first over t = {t[k[0]]:.6g}-{t[k[0] + 1]:.6g} s, "
                f"interval {h[k].max() * 1e3:.3g} ms) and is replayed as a ramp over it, "
                f"comparable with the fastest dynamics{label} ({tau * 1e3:.3g} ms): the ramp "
                f"biases the fit. If {n} was held between samples, use hold=[{n!r}] "
                f"(--hold {n}), or give the step's time twice in the file (a jump)"
            )
    return out


_UNIT = {"com": "m", "load": "N", "psr": "Pa"}


#: Median sampling interval [s] from which a series' ``t`` is taken to be in ms: an
#: actuator sampled this slowly says nothing about its dynamics (a few ms).
DT_TYPO = 0.1
#: Peak |F_R| below this fraction of the stall force A P_SR is flagged (a load in kN?).
LOAD_TYPO = 0.005


def _where(data) -> str:
    return data.source or f"{data.kind} data"


def check_series(data: SeriesData, eha) -> list[str]:
    """The envelope of :func:`ehsvctl.simulate` and unit typos, on fit data.

    Raises ValueError (naming the value, the limit and the likely unit
    mistake) for: ``t`` sampled every 0.1 s or slower (ms?); the inputs outside
    the simulator's envelope (:func:`ehsvctl.plausibility.check_scenario`:
    supply, load up to 2.5 stall forces, command and start in the stroke);
    a measured ``x`` beyond the stroke, ``xs`` beyond 1.5 x_SM or |P12| beyond
    2.5 P_SR (mm? kPa?).  Returns flags for what is merely suspect: a load
    peaking below 0.5 % of the stall force (kN?).
    """
    from .. import plausibility

    where, p = _where(data), eha.params
    h = float(np.median(np.diff(data.t_obs)))
    if h >= DT_TYPO:
        raise ValueError(
            f"{where}: t is sampled every {h:g} s (median), far slower than the actuator's "
            "dynamics (ms): it looks like ms; give t in s"
        )
    stroke = (p.x_min, p.x_max)
    try:
        plausibility.check_scenario(eha, data.scenario)
    except ValueError as exc:
        hint = ""
        com = np.abs(np.append(data.com, data.signals["x"][0]))
        if "stroke" in str(exc) and np.all(com / 1000 <= max(map(abs, stroke))):
            hint = " (in mm? give positions in m)"
        raise ValueError(f"{where}: {exc}{hint}") from None
    margin = 0.02 * (p.x_max - p.x_min)  # the end-stop contact, with room to spare
    x = data.signals["x"]
    if x.min() < p.x_min - margin or x.max() > p.x_max + margin:
        k = int(np.argmax(np.maximum(p.x_min - x, x - p.x_max)))
        raise ValueError(
            f"{where}: measured x = {x[k]:g} m at t = {data.t[k]:g} s leaves the stroke "
            f"[{p.x_min:g}, {p.x_max:g}] m (in mm? give m; or pass the actuator's stroke "
            "in the EHA parameters)"
        )
    if "xs" in data.signals and np.max(np.abs(data.signals["xs"])) > 1.5 * p.x_sm:
        top = float(np.max(np.abs(data.signals["xs"])))
        raise ValueError(
            f"{where}: measured xs reaches {top:g} m, beyond 1.5 x the spool's travel "
            f"x_SM = {p.x_sm:g} m (in mm? give m)"
        )
    psr_max = float(np.max(data.psr))
    if "p12" in data.signals:
        top = float(np.max(np.abs(data.signals["p12"])))
        if top > plausibility.LOAD_STALL_MULTIPLE * psr_max:
            raise ValueError(
                f"{where}: measured |P12| reaches {top:g} Pa, beyond "
                f"{plausibility.LOAD_STALL_MULTIPLE:g} x P_SR = {psr_max:g} Pa (the burst "
                "pressure): give P12 and P_SR in the same unit, Pa"
            )
        if 0 < top < 1e-4 * psr_max:
            raise ValueError(
                f"{where}: measured |P12| peaks at {top:g} Pa, below 1e-4 x P_SR = "
                f"{psr_max:g} Pa: it looks like MPa or bar; give P12 in Pa"
            )
    out = []
    stall = p.area * psr_max
    top = float(np.max(np.abs(data.load)))
    if 0 < top < LOAD_TYPO * stall:
        out.append(
            f"load peaks at {top:g} N, below {LOAD_TYPO:.1%} of the stall force A P_SR = "
            f"{stall:g} N: if it is in kN, give it in N (x 1000)"
        )
    return out


def check_map(data: MapData, law) -> None:
    """Map data in the law's envelope (supply) and without unit typos (P12 in MPa,
    flows in L/min), as ValueError with a hint."""
    from .. import plausibility

    where = _where(data)
    try:
        plausibility.check_psr(data.psr, law, "map psr")
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    top = float(np.max(np.abs(data.p12)))
    if 0 < top < 1e-4 * float(np.max(data.psr)):
        raise ValueError(
            f"{where}: |P12| peaks at {top:g} Pa, below 1e-4 x P_SR: it looks like MPa or "
            "bar; give P12 in Pa"
        )
    if np.max(np.abs(data.q)) > 0.01:
        raise ValueError(
            f"{where}: |q| reaches {np.max(np.abs(data.q)):g} m^3/s (600 L/min is 0.01): it "
            "looks like L/min; give flows in m^3/s (1 L/min = 1/60000 m^3/s)"
        )
