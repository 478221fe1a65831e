"""Residual health monitor: a compact-law twin beside the (faulty) plant.

The twin (e.g. C5) runs closed loop on the plant's measured inputs (command,
load, system supply pressure) and is compared with what a real EHA measures:
the servo current ``i``, the position ``x_meas`` and, optionally, the load
pressure ``dP``.  A compact law is not the plant: C5 runs 2.2x slower than HF
at full opening against a 74 %-of-stall load (its linear flow-pressure drop,
seed section 7), as much as a 50 % torque-motor gain loss slows HF.  Raw
residuals therefore cannot tell a healthy HF from a faulty one; each residual
is compared, per operating regime, with the band the nominal plant showed on
calibration runs:

``flow``
    saturated motion (both currents at +-i_rated for ``steady`` s, both
    moving the way the current drives): the velocity ratio v_meas / v_twin,
    a function of the load ratio lambda = sign(i) dP / P_SR only (the valve is
    fully open), banded per lambda bin;
``hold``
    steady hold (both at rest for ``hold_time`` s): the current residual
    (i_meas - i_twin) / i_rated, banded per lambda bin;
``sensor``
    the position transducer's apparent speed |dx_meas/dt| against the
    largest the nominal plant reached (a jump no actuator can make).

The exceedance of a band (in 10 % of the ratio, 5 % of i_rated, or the
apparent-speed limit) must persist ``persistence`` s.  The flow and hold
channels are judged only while the measured supply lies in the range the
calibration runs visited (+-5 %): over-stall, the jack's recession speed
depends on P_SR itself, not on the load ratio alone, so a band calibrated at
12 MPa says nothing at 6 MPa.  Thresholds come from
leave-one-scenario-out calibration: each calibration scenario is scored
against the bands of the others, and the threshold is ``margin`` x the worst
such score, so a scenario like the calibration ones raises no alarm
(stated false-alarm rate: 0 of N left-out calibration runs, by construction;
measured on the validation family in ``docs/monitor.md``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..eha import EHA
from . import faults as flt

# the residual channels live in .residuals; re-exported for existing importers
from .residuals import (  # noqa: F401
    _SCALE,
    CHANNELS,
    LAMBDA_MAX,
    _bands,
    _held,
    _parts,
    _persist,
    _velocity,
    exceedance,
    features,
    scores,
)

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from ..eha import Scenario
    from .faults import Fault

__all__ = ["MonitorSettings", "Calibration", "MonitorResult", "calibrate", "monitor", "CHANNELS"]


@dataclass(frozen=True)
class MonitorSettings:
    """Monitor settings (SI); validated on construction."""

    dt: float = 1e-3  # sample period of the measurements [s]
    window: float = 0.01  # velocity estimate: position difference over this window [s]
    steady: float = 0.02  # saturated motion must have lasted this long [s]
    hold_time: float = 0.05  # a hold must have lasted this long [s]
    persistence: float = 0.01  # an exceedance must last this long [s]
    v_flow: float = 0.01  # flow channel: the twin moves faster than this [m/s]
    v_hold: float = 2e-3  # at rest: |v| below [m/s]
    sat: float = 0.95  # saturated current: |i| / i_rated above
    n_bins: int = 15  # load-ratio bins over [-LAMBDA_MAX, LAMBDA_MAX]
    min_samples: int = 50  # a bin needs this many calibration samples to be watched
    use_dp: bool = True  # load ratio from the measured dP (False: from the twin's)
    margin: float = 1.5  # threshold = margin x the worst leave-one-out score
    theta_min: float = 0.1  # smallest threshold (exceedance units)

    def __post_init__(self):
        positive = ("dt", "window", "steady", "hold_time", "persistence", "v_flow", "v_hold")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and 0 < v <= 1.0):
                raise ValueError(f"monitor setting {name}={v!r}; allowed range (0, 1]")
        if not 0.5 <= self.sat < 1.0:
            raise ValueError(f"monitor setting sat={self.sat!r}; allowed range [0.5, 1)")
        if not (isinstance(self.n_bins, int) and 2 <= self.n_bins <= 100):
            raise ValueError(f"monitor setting n_bins={self.n_bins!r}; allowed 2..100")
        if not (isinstance(self.min_samples, int) and self.min_samples >= 1):
            raise ValueError(f"monitor setting min_samples={self.min_samples!r}; allowed >= 1")
        if not (1.0 <= self.margin <= 10.0 and 0.0 < self.theta_min <= 10.0):
            raise ValueError("monitor settings margin in [1, 10], theta_min in (0, 10]")
        if self.window < self.dt or self.persistence < self.dt:
            raise ValueError("monitor settings window and persistence must be >= dt")

    @property
    def edges(self) -> np.ndarray:
        return np.linspace(-LAMBDA_MAX, LAMBDA_MAX, self.n_bins + 1)

    def samples(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.dt)))


@dataclass
class Calibration:
    """Bands and thresholds fitted on nominal runs (``fit`` sets the ``_`` attributes)."""

    plant: str
    twin: str
    settings: MonitorSettings
    bands_: dict = field(default_factory=dict)
    theta_: dict = field(default_factory=dict)
    loo_: dict = field(default_factory=dict)
    n_runs_: int = 0
    coverage_: dict = field(default_factory=dict)
    #: the measured supply range [Pa] the calibration runs visited; outside it
    #: (widened by SUPPLY_MARGIN) the flow and hold channels are not judged
    psr_range_: tuple[float, float] = (0.0, float("inf"))

    def to_dict(self) -> dict[str, Any]:
        return dict(
            plant=self.plant,
            twin=self.twin,
            n_runs=self.n_runs_,
            theta=self.theta_,
            loo_worst=self.loo_,
            bin_edges=self.settings.edges,
            bands={k: dict(lo=v[0], hi=v[1]) for k, v in self.bands_.items()},
            coverage=self.coverage_,
            psr_range=list(self.psr_range_),
            false_alarm_rate=f"0 of {self.n_runs_} left-out calibration runs (by construction)",
        )


def _pair(plant, twin, scenario, faults, s: MonitorSettings):
    meas = flt.simulate(plant, scenario, faults, dt=s.dt)
    tw = twin.simulate(scenario, dt=s.dt)  # the measured inputs: command, load, system P_SR
    return meas, tw


def _eha(model) -> EHA:
    return model if isinstance(model, EHA) else EHA(model)


_CACHE: dict = {}
#: Relative widening of the calibrated supply range within which the flow and hold
#: channels are judged: their bands are functions of the load ratio only at the
#: supplies calibrated (over-stall, the jack's recession speed depends on P_SR itself).
SUPPLY_MARGIN = 0.05


def _in_envelope(feat: dict, psr: np.ndarray, cal: Calibration) -> dict:
    """``feat`` with the flow and hold channels off where the measured supply lies
    outside the calibration's (widened by :data:`SUPPLY_MARGIN`)."""
    lo, hi = cal.psr_range_
    out = (psr < lo * (1 - SUPPLY_MARGIN)) | (psr > hi * (1 + SUPPLY_MARGIN))
    if not out.any():
        return feat
    feat = dict(feat)
    for ch in ("flow", "hold"):
        r, b = feat[ch]
        feat[ch] = (r, np.where(out, -1, b))
    return feat


def calibrate(
    plant="HF", twin="C5", scenarios=None, settings=None, *, progress: bool | None = False
) -> Calibration:
    """Fit bands and thresholds on nominal plant runs (default: the calibration family);
    ``progress`` shows a bar over the runs on stderr."""
    from .._progress import bar
    from .scenarios import calibration_scenarios

    plant, twin = _eha(plant), _eha(twin)
    if settings is not None and not isinstance(settings, MonitorSettings):
        raise TypeError(
            f"settings={settings!r} must be a MonitorSettings (or None: the defaults), "
            f"not {type(settings).__name__}"
        )
    s = settings or MonitorSettings()
    scenarios = list(scenarios) if scenarios is not None else calibration_scenarios()
    if len(scenarios) < 2:
        raise ValueError("calibration needs at least 2 scenarios (leave-one-out thresholds)")
    key = (plant.cache_key, twin.cache_key, s, tuple(scenarios))
    if key in _CACHE:
        return _CACHE[key]
    i_rated = plant.params.i_rated
    feats = []
    psr_lo, psr_hi = np.inf, 0.0
    for sc in bar(scenarios, "ehsvctl monitor: calibration", "run", progress):
        meas, tw = _pair(plant, twin, sc, (), s)
        feats.append(features(meas.signals, tw, i_rated, s))
        psr_lo = min(psr_lo, float(np.min(meas["psr_meas"])))
        psr_hi = max(psr_hi, float(np.max(meas["psr_meas"])))
    nb = s.n_bins
    cal = Calibration(plant.name, twin.name, s)
    cal.bands_ = _bands(feats, s)
    worst = dict.fromkeys(CHANNELS, 0.0)
    for k, f in enumerate(feats):
        others = _bands(feats[:k] + feats[k + 1 :], s)
        for ch, d in exceedance(f, others, s).items():
            worst[ch] = max(worst[ch], float(d.max()))
    cal.loo_ = worst
    cal.theta_ = {ch: max(s.theta_min, s.margin * w) for ch, w in worst.items()}
    cal.n_runs_ = len(scenarios)
    cal.psr_range_ = (psr_lo, psr_hi)
    cal.coverage_ = {
        ch: [int(sum(np.sum(f[ch][1] == j) for f in feats)) for j in range(nb)]
        for ch in ("flow", "hold")
    }
    _CACHE[key] = cal
    return cal


def _isolate(channel: str, r: float, band: tuple, load: float) -> tuple[str, ...]:
    """Candidate faults from the first alarmed channel and the sign of its deviation."""
    lo, hi = band
    if channel == "sensor":
        return ("sensor_bias",)  # a position jump no actuator can make
    if channel == "flow":
        # slower than any healthy plant at full opening: less flow capacity
        return ("tm_gain", "supply_loss") if r < lo else ()
    dev = r - lo if r < lo else r - hi
    if abs(load) < 0.1 or np.sign(dev) == -np.sign(load):
        return ("null_bias",)  # a hold current against, or without, the load
    return ("null_bias", "leakage", "tm_gain")  # more hold current with the load


@dataclass
class MonitorResult:
    """Outcome of :func:`monitor`: the alarm, when, which fault, and the residuals."""

    alarm: bool
    t_alarm: float | None
    isolated: str | None
    candidates: tuple[str, ...]
    channel: str | None
    faults: tuple
    t: np.ndarray
    residuals: dict  # channel -> (value, bin)
    score: dict  # channel -> persistent score (alarm above 1)
    calibration: Calibration
    plant_run: Any = None
    twin_run: Any = None
    #: ranked candidates with severities (:func:`ehsvctl.twin.identify.identify`),
    #: filled by ``monitor(..., identify=True)`` after an alarm
    identification: tuple = ()

    @property
    def identified(self) -> dict[str, Any] | None:
        """The best-ranked candidate with a severity: ``{name, severity, ci}`` (or None)."""
        for c in self.identification:
            if c.severity is not None:
                return dict(name=c.name, severity=c.severity, ci=list(c.ci))
        return None

    @property
    def delay(self) -> float | None:
        """Alarm time minus the first fault onset (None without an alarm or a fault)."""
        if self.t_alarm is None or not self.faults:
            return None
        return self.t_alarm - min(f.onset for f in self.faults)

    def to_dict(self) -> dict[str, Any]:
        return dict(
            alarm=self.alarm,
            t_alarm=self.t_alarm,
            isolated=self.isolated,
            candidates=list(self.candidates),
            channel=self.channel,
            delay=self.delay,
            faults=[str(f) for f in self.faults],
            plant=self.calibration.plant,
            twin=self.calibration.twin,
            threshold=self.calibration.theta_,
            max_score={k: float(v.max()) for k, v in self.score.items()},
            **(
                dict(identified=self.identified,
                     ranking=[c.to_dict() for c in self.identification])
                if self.identification else {}
            ),
        )  # fmt: skip

    def to_pandas(self) -> pd.DataFrame:
        """Samples: t, measured and twin signals, residuals and scores (SI)."""
        import pandas as pd

        cols = {"t": self.t}
        for k in ("com", "x_meas", "i", "p12", "psr_meas"):
            cols[k] = self.plant_run[k]
        for k in ("x", "i", "p12"):
            cols[f"twin_{k}"] = self.twin_run[k]
        for ch in CHANNELS:
            r, b = self.residuals[ch]
            cols[f"{ch}_residual"] = np.where(b >= 0, r, np.nan)
            cols[f"{ch}_score"] = self.score[ch]
        return pd.DataFrame(cols)

    def plot(self) -> Figure:
        """Residual figure (see :mod:`.monitor_report`)."""
        from .monitor_report import plot_monitor

        return plot_monitor(self)


def monitor(
    plant: str | EHA = "HF",
    twin: str | EHA = "C5",
    scenario: Scenario | None = None,
    faults: Sequence[str | Mapping[str, Any] | Fault] = (),
    calibration: Calibration | None = None,
    settings: MonitorSettings | None = None,
    identify: bool = False,
) -> MonitorResult:
    """Run the plant (with ``faults``) and the twin on ``scenario`` and watch the residuals.

    Parameters
    ----------
    plant, twin : str or EHA
        Valve-law names (any law for the plant; the twin too, HF included) or EHAs.
    scenario : Scenario, optional
        Default: the seed's.
    faults : sequence
        ``NAME:SEVERITY@ONSET`` strings, tables or :class:`~.faults.Fault`.
    calibration : Calibration, optional
        Default: :func:`calibrate` on the calibration family (cached per models).
    settings : MonitorSettings, optional
    identify : bool
        After an alarm, fit each candidate fault's severity with a 95 %
        interval and rank them (:func:`ehsvctl.twin.identify.identify`):
        ``identification``, ``identified``.

    Returns
    -------
    MonitorResult
        ``alarm``, ``t_alarm`` [s], ``isolated`` (a fault name, or None where the
        signature fits several: see ``candidates``), ``channel``, residuals.
    """
    from ..eha import seed_scenario

    plant, twin = _eha(plant), _eha(twin)
    scenario = scenario or seed_scenario()
    faults = flt.parse_faults(faults)
    flt.check_onsets(faults, scenario)
    cal = calibration or calibrate(plant, twin, settings=settings)
    meas, tw = _pair(plant, twin, scenario, faults, cal.settings)
    res = assess(meas, tw, cal, faults, plant.params.i_rated)
    if identify and res.alarm:
        from .identify import identify as run_identify

        res.identification = tuple(run_identify(res, twin))
    return res


def assess(meas, tw, cal: Calibration, faults=(), i_rated: float = 0.01) -> MonitorResult:
    """Score a plant run (``faults.simulate``) against its twin run with ``cal``."""
    faults = flt.parse_faults(faults)
    feat = features(meas.signals, tw, i_rated, cal.settings)
    feat = _in_envelope(feat, np.asarray(meas["psr_meas"], dtype=float), cal)
    exc = scores(feat, cal)
    hits = {ch: np.nonzero(exc[ch] > 1.0)[0] for ch in CHANNELS}
    first = [(int(h[0]), ch) for ch, h in hits.items() if len(h)]
    t_alarm: float | None = None
    channel: str | None = None
    cands: tuple[str, ...] = ()
    if first:
        k, channel = min(first)
        t_alarm = float(meas.t[k])
        load = float(meas["p12"][k] / meas["psr_meas"][k])
        band = cal.bands_[channel]
        j = max(int(feat[channel][1][k]), 0)
        cands = _isolate(channel, float(feat[channel][0][k]), (band[0][j], band[1][j]), load)
    return MonitorResult(
        alarm=t_alarm is not None,
        t_alarm=t_alarm,
        isolated=cands[0] if len(cands) == 1 else None,
        candidates=cands,
        channel=channel,
        faults=faults,
        t=meas.t,
        residuals=feat,
        score=exc,
        calibration=cal,
        plant_run=meas,
        twin_run=tw,
    )
