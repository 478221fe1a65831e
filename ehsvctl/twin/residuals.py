"""Residual channels of the health monitor: features, bands, exceedances, scores.

Per run, :func:`features` turns the measured and twin signals into the three
channels (``flow``: velocity ratio in saturated motion; ``hold``: current
residual at rest; ``sensor``: apparent position speed), each binned by the
load ratio; :func:`_bands` joins calibration runs into per-bin bands,
:func:`exceedance` measures a run against bands (what the thresholds are
fitted on) and :func:`scores` against a fitted calibration (an alarm is a
score above 1).  The monitor itself (calibration, isolation, results) is
:mod:`ehsvctl.twin.monitor`, which re-exports these names.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

if TYPE_CHECKING:
    from .monitor import MonitorSettings

__all__ = ["CHANNELS", "LAMBDA_MAX", "features", "exceedance", "scores"]

CHANNELS = ("flow", "hold", "sensor")
#: load ratios binned: |dP| / P_SR up to 1.5 (over-stall in a supply drop)
LAMBDA_MAX = 1.5
_SCALE = {"flow": 0.1, "hold": 0.05}


def _held(flag: np.ndarray, n: int) -> np.ndarray:
    """True where ``flag`` has been true for the last ``n`` samples."""
    out = np.zeros(len(flag), dtype=bool)
    if len(flag) >= n:
        out[n - 1 :] = sliding_window_view(flag, n).all(axis=1)
    return out


def _velocity(x: np.ndarray, n: int, dt: float) -> np.ndarray:
    v = np.zeros_like(x)
    v[n:] = (x[n:] - x[:-n]) / (n * dt)
    return v


def features(meas: dict, twin, i_rated: float, s: MonitorSettings) -> dict:
    """Residual channels of one run: name -> (value, bin index or -1 where inactive)."""
    n = s.samples(s.window)
    vm, vt = _velocity(meas["x_meas"], n, s.dt), _velocity(twin["x"], n, s.dt)
    im, it = meas["i"], twin["i"]
    dp = meas["p12"] if s.use_dp else twin["p12"]
    load = dp / meas["psr_meas"]
    sat = (np.abs(im) > s.sat * i_rated) & (np.abs(it) > s.sat * i_rated)
    sign = np.sign(it)
    # both at full opening the same way, the twin moving (the plant may not be)
    driven = sat & (np.sign(im) == sign) & (np.abs(vt) > s.v_flow)
    flow_on = _held(driven, s.samples(s.steady))
    hold_on = _held((np.abs(vm) < s.v_hold) & (np.abs(vt) < s.v_hold), s.samples(s.hold_time))
    edges = s.edges

    def bins(lam, on):
        b = np.clip(np.searchsorted(edges, lam) - 1, 0, len(edges) - 2)
        return np.where(on & (np.abs(lam) <= LAMBDA_MAX), b, -1)

    ratio = np.divide(vm, vt, out=np.zeros_like(vm), where=flow_on)
    app = np.zeros_like(vm)
    app[1:] = np.abs(np.diff(meas["x_meas"])) / s.dt
    return dict(
        flow=(ratio, bins(sign * load, flow_on)),
        hold=((im - it) / i_rated, bins(load, hold_on)),
        sensor=(app, np.zeros(len(app), dtype=int)),
    )


def _bands(feats: list[dict], s: MonitorSettings) -> dict:
    """Per channel: (lo, hi) per bin over the runs, each bin's band joined with its
    neighbours' (the load ratio moves within a run); nan where a bin has fewer
    than ``min_samples`` samples (not watched)."""
    out = {}
    for ch in CHANNELS:
        k = 1 if ch == "sensor" else s.n_bins
        lo, hi, n = np.full(k, np.nan), np.full(k, np.nan), np.zeros(k, dtype=int)
        for f in feats:
            r, b = f[ch]
            for j in np.unique(b[b >= 0]):
                v = r[b == j]
                lo[j] = np.nanmin([lo[j], v.min()])
                hi[j] = np.nanmax([hi[j], v.max()])
                n[j] += len(v)
        if ch != "sensor":
            near = [slice(max(j - 1, 0), j + 2) for j in range(k)]
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-nan neighbourhoods
                lo = np.array([np.nanmin(lo[w]) for w in near])
                hi = np.array([np.nanmax(hi[w]) for w in near])
            few = n < s.min_samples
            lo[few], hi[few] = np.nan, np.nan
        out[ch] = (lo, hi)
    return out


def _persist(d: np.ndarray, m: int) -> np.ndarray:
    p = np.zeros_like(d)
    if len(d) >= m:
        p[m - 1 :] = sliding_window_view(d, m).min(axis=1)
    return p


def _parts(ch, r, b, bands):
    """Band centre, half width and exceedance unit per sample; ``known`` mask."""
    lo, hi = bands[ch]
    bb = np.where(b >= 0, b, 0)
    known = (b >= 0) & np.isfinite(lo[bb])
    lo, hi = np.where(known, lo[bb], 0.0), np.where(known, hi[bb], 1.0)
    if ch == "sensor":  # in units of the largest nominal apparent speed
        return 0.0 * r, hi, hi, known
    if ch == "flow":  # in 10 % of the nominal ratio
        unit = np.maximum(_SCALE[ch] * np.abs(0.5 * (lo + hi)), 0.02)
    else:  # hold: in 5 % of i_rated
        unit = np.full(len(r), _SCALE[ch])
    return 0.5 * (lo + hi), 0.5 * (hi - lo), unit, known


def exceedance(feat: dict, bands: dict, s: MonitorSettings) -> dict:
    """Persistent exceedance of each channel's band, in the channel's unit (0 inside
    the band or where the channel is inactive): what the thresholds are fitted on."""
    out = {}
    for ch in CHANNELS:
        r, b = feat[ch]
        c, hw, unit, known = _parts(ch, r, b, bands)
        d = np.where(known, np.maximum(np.abs(r - c) - hw, 0.0) / unit, 0.0)
        out[ch] = _persist(d, 1 if ch == "sensor" else s.samples(s.persistence))
    return out


def scores(feat: dict, cal) -> dict:
    """Persistent score of each channel: distance from the band centre over the
    acceptance half width (half band + threshold x unit); an alarm is a score > 1,
    and scaling the acceptance region by kappa is a score > kappa (the ROC)."""
    s = cal.settings
    out = {}
    for ch in CHANNELS:
        r, b = feat[ch]
        c, hw, unit, known = _parts(ch, r, b, cal.bands_)
        if ch == "sensor":
            a = np.where(known, r / (hw * (1.0 + cal.theta_[ch])), 0.0)
        else:
            a = np.where(known, np.abs(r - c) / (hw + cal.theta_[ch] * unit), 0.0)
        out[ch] = _persist(a, 1 if ch == "sensor" else s.samples(s.persistence))
    return out
