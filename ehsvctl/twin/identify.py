"""Fault identification after an alarm: each candidate's severity with an interval, ranked.

For each candidate fault the twin's fault parameter is fitted
(:class:`ehsvctl.twin.fit.Calibration` with ``onset``) to the plant's
measured position and load pressure from an estimated onset on, the twin
healthy before it: ``tm_gain`` (the gain factor g), ``null_bias`` (i_null /
i_rated), ``leakage`` (C_Lk / C_Lk,0, compact twins).  ``sensor_bias`` is
the step of x_meas - x_twin at the alarm (its interval from the spread
either side); ``supply_loss`` (an input, not a parameter) and ``friction``
(F_s and F_d grow together, F_d <= F_s: not one parameter) are ranked
without a severity.

The onset is not known to a monitor.  It is estimated as the start of the
alarmed channel's active stretch that holds the alarm, less the channel's
activation delay (saturation ``steady`` and velocity ``window``; a hold's
``hold_time``); since a channel may wake long after the fault, the fit is
also tried from 0 and from the last three input switches before that
estimate, and the onset whose fit leaves the smallest residual over the
whole record (the healthy twin before it) is kept.

Intervals.  The fit's own 95 % interval (Gauss-Newton, or HAC when the
residuals are not white) is widened when model error dominates the
residuals (:mod:`ehsvctl.twin.uncertainty`), as it does for a compact twin
of HF: by the **model-error bound**, the largest shift of the parameter that
a model error of the residual's norm could cause along the parameter's
sensitivity, ``||r|| sqrt((J^T J)^-1)``.  A null bias's interval also spans
+- the calibration's hold-current band half width (where the run held): the
nominal plant's hold current strays that far from the twin's, so a bias of
that size is indistinguishable from the twin's mismatch.  The candidates are
ranked by that
whole-record residual sum of squares (each signal over its range; lowest
first).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["identify", "Identified", "IDENTIFIABLE"]

#: Fault -> (twin parameter, severity from the fitted value and the healthy one).
IDENTIFIABLE = {
    "tm_gain": "tm_gain",
    "null_bias": "i_null",
    "leakage": "clk",
}


_NOT_FITTED = {
    "supply_loss": "acts on an input (the valve's supply), not a twin parameter",
    "friction": "F_s and F_d grow together (F_d <= F_s): not one twin parameter",
}


@dataclass(frozen=True)
class Identified:
    """One candidate: ``severity`` (the fault's own unit), its 95 % ``ci``, the fit's
    ``rss`` (ranking), and ``note`` (how the interval was made, or why none)."""

    name: str
    severity: float | None
    ci: tuple[float, float] | None
    rss: float
    onset: float
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dict(name=self.name, severity=self.severity,
                    ci=None if self.ci is None else list(self.ci),
                    rss=self.rss if math.isfinite(self.rss) else None,
                    onset=self.onset, note=self.note)  # fmt: skip


def _onset(res) -> float:
    """Estimated onset: the start of the alarmed channel's active stretch that
    holds the alarm, less the channel's activation delay."""
    s = res.calibration.settings
    k = int(np.searchsorted(res.t, res.t_alarm))
    on = res.residuals[res.channel][1][: k + 1] >= 0
    off = np.flatnonzero(~on)
    start = int(off[-1]) + 1 if off.size else 0
    lag = dict(flow=s.steady + s.window, hold=s.hold_time, sensor=0.0).get(res.channel, 0.0)
    t0 = float(res.t[start]) - lag
    return min(max(0.0, t0), float(res.t_alarm))


def _sensor(res, onset) -> Identified:
    d = res.plant_run["x_meas"] - res.twin_run["x"]
    k = int(np.searchsorted(res.t, res.t_alarm))
    n = max(5, int(round(0.02 / res.calibration.settings.dt)))
    before, after = d[max(0, k - n - 1) : k - 1], d[k : k + n]
    sev = float(np.median(after) - np.median(before))
    # the twin-plant drift over the window is part of the interval
    spread = float(np.ptp(before) + np.ptp(after)) + 1e-9
    rss = 0.0 if res.channel == "sensor" else math.inf  # a jump only the sensor channel sees
    note = "step of x_meas - x_twin at the alarm, +- the spread either side"
    return Identified(
        "sensor_bias", sev, (sev - spread, sev + spread), rss, float(res.t_alarm), note
    )


def _onsets(res, est: float) -> list[float]:
    """Onsets tried: 0, the measured inputs' steps before the estimate (the last
    three: a fault shows where the regime changes) and the estimate itself."""
    run, t = res.plant_run, res.t
    moved = np.zeros(t.size - 1, dtype=bool)
    for n in ("com", "load", "psr_meas"):
        moved |= np.abs(np.diff(run[n])) > 1e-3 * max(float(np.ptp(run[n])), 1e-300)
    sw = [float(t[k + 1]) for k in np.flatnonzero(moved) if t[k + 1] < est - 1e-9]
    return sorted({0.0, *sw[-3:], est})


def _fit_one(name, res, twin, onset) -> Identified:
    from .data import SeriesData
    from .fit import Calibration

    run = res.plant_run
    par = IDENTIFIABLE[name]
    law = twin.valve
    if name == "leakage" and not law.explicit:
        return Identified(name, None, None, math.inf, onset, "implicit twin: no C_Lk")
    sig = {"x": run["x_meas"], "p12": run["p12"]}
    healthy = {"x": res.twin_run["x"], "p12": res.twin_run["p12"]}
    data = SeriesData(run.t, run["com"], run["load"], run["psr_meas"], sig,
                      source="plant run", hold="all")  # fmt: skip
    span = {s: float(np.ptp(v)) for s, v in sig.items()}
    best: tuple[float, float, Any] | None = None
    for t0 in _onsets(res, onset):
        cal = Calibration(law, [par], eha=twin.params, onset=t0, max_nfev=30)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cal.fit(data)
        # the whole record's residual: the healthy twin before the onset, the fit after
        pre = run.t < t0 - 1e-12
        rss = sum(float(np.sum(((healthy[s][pre] - sig[s][pre]) / span[s]) ** 2))
                  + float(np.sum((cal.residuals_[s] / span[s]) ** 2)) for s in sig)  # fmt: skip
        if best is None or rss < best[0]:
            best = (rss, t0, cal)
    assert best is not None  # _onsets gives at least 0
    rss, t0, cal = best
    v, (lo, hi) = cal.params_[par], cal.ci_[par]
    note = f"fit of {par} from t = {t0:.3f} s ({cal.residual_analysis_['covariance']})"
    if cal.residual_analysis_["model_error"]:
        # ||r|| sqrt((J^T J)^-1) = the Gauss-Newton s.e. x sqrt(n - k) (s^2 = RSS / (n - k))
        k = len(cal.sd_gauss_newton_)
        bound = cal.sd_gauss_newton_[par] * math.sqrt(max(cal.n_obs_ - k, 1))
        lo, hi = min(lo, v - bound), max(hi, v + bound)
        note += "; model error dominates: widened by the model-error bound"
    to_sev = _severity(name, _nominal(name, twin), twin)
    a, b = sorted((to_sev(lo), to_sev(hi)))
    if name == "null_bias":
        hw = _hold_mismatch(res, t0)
        if hw > 0:
            a, b = min(a, to_sev(v) - hw), max(b, to_sev(v) + hw)
            note += f"; +- the calibrated hold-current mismatch {hw:.3g} i_rated"
    return Identified(name, to_sev(v), (a, b), rss, t0, note)


def _hold_mismatch(res, t0: float) -> float:
    """Half width [i_rated] of the calibration's hold-current band in the bins this run
    held in after ``t0`` (all watched bins if none): how far the nominal plant's hold
    current strays from the twin's, which a null bias of that size cannot exceed."""
    lo, hi = res.calibration.bands_["hold"]
    b = res.residuals["hold"][1]
    bins = np.unique(b[(b >= 0) & (res.t >= t0)])
    bins = bins[np.isfinite(lo[bins])] if bins.size else bins
    if not bins.size:
        bins = np.flatnonzero(np.isfinite(lo))
    return float(np.max(0.5 * (hi[bins] - lo[bins]))) if bins.size else 0.0


def _nominal(name, twin) -> float:
    p = twin.params
    return dict(tm_gain=p.tm_gain, null_bias=p.i_null, friction=p.f_dynamic,
                leakage=getattr(twin.valve.params, "clk", 1.0))[name]  # fmt: skip


def _severity(name, nominal, twin):
    if name == "null_bias":
        return lambda v: float((v - nominal) / twin.params.i_rated)
    if name == "tm_gain":
        return lambda v: float(v / nominal)
    return lambda v: float(v / nominal) if nominal else float(v)


def identify(res, twin, candidates=None) -> list[Identified]:
    """Candidates of a monitor result ``res`` (alarmed), best first.

    ``twin`` is the monitor's twin (EHA); ``candidates`` default to the
    isolation's (``res.candidates``), else every identifiable fault.
    """
    if not res.alarm:
        raise ValueError("nothing to identify: the monitor raised no alarm")
    names = tuple(candidates or res.candidates or (*IDENTIFIABLE, "sensor_bias"))
    from .faults import FAULTS

    bad = [n for n in names if n not in FAULTS]
    if bad:
        raise ValueError(f"unknown fault(s) {', '.join(bad)}; allowed: {', '.join(FAULTS)}")
    onset = _onset(res)
    out = []
    for name in names:
        if name == "sensor_bias":
            out.append(_sensor(res, onset))
        elif name in IDENTIFIABLE:
            out.append(_fit_one(name, res, twin, onset))
        else:
            why = _NOT_FITTED.get(name, "not a twin parameter")
            out.append(Identified(name, None, None, math.inf, onset, why))
    return sorted(out, key=lambda c: c.rss)
