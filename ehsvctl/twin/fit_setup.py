"""What a fit fits: the least-squares problem of a :class:`~ehsvctl.twin.fit.Calibration`.

From the estimator's settings and the data: the law and the EHA, the fitted
parameters' start values, bounds and metadata (from their dataclass fields),
the checked data (with the estimator's ``hold``), the model that
:mod:`ehsvctl.twin._models` differentiates, the measured signals it is compared
with and their ranges, and the rows' order for the residual analysis.  Every
bad setting is refused here, before the first model evaluation.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..eha import EHA, EHAParams
from ..valves import ValveLaw
from ..valves import valve as make_valve
from .checks import check_map, check_series, smeared_steps
from .data import MapData, SeriesData

if TYPE_CHECKING:
    from .fit import Calibration

__all__ = ["Problem", "setup", "residual_order", "param_field"]


def param_field(params, name) -> dataclasses.Field | None:
    """The dataclass field ``name`` of ``params`` (None if it has none)."""
    for f in dataclasses.fields(params):
        if f.name == name:
            return f
    return None


def _bounds(meta, name, user):
    lo, hi = meta["lo"], meta["hi"]
    if user is not None:
        ulo, uhi = (float(v) for v in user)
        if not (lo <= ulo < uhi <= hi):
            raise ValueError(
                f"bounds for {name} = ({ulo:g}, {uhi:g}) must lie inside its range "
                f"[{lo:g}, {hi:g}] {meta['unit']} with lower < upper"
            )
        lo, hi = ulo, uhi
    # an open end of the documented range is kept out of reach
    eps = 1e-9 * max(abs(lo), abs(hi), 1e-300) if math.isfinite(hi) else 1e-12
    lo = lo + eps if meta["lo_open"] else lo
    hi = hi - eps if meta["hi_open"] else hi
    return lo, hi


@dataclasses.dataclass(frozen=True)
class Problem:
    """A checked least-squares problem (see :func:`setup`)."""

    law: ValveLaw
    eha: EHAParams
    start: np.ndarray  #: start values of the fitted parameters, inside their bounds
    bounds: list[tuple[float, float]]
    metas: list  #: the parameters' field metadata (unit, documented range)
    data: MapData | SeriesData  #: with the estimator's ``hold``
    model: Any  #: MapModel or SeriesModel: ``model(p) -> (outputs, jacobians)``
    measured: dict[str, np.ndarray]  #: per fitted signal, the residual rows
    spans: dict[str, float]  #: each measured signal's range (> 0)
    data_warnings: list[str]


def setup(cal: Calibration, data: MapData | SeriesData) -> Problem:
    """The problem ``cal.fit(data)`` solves; ValueError for a bad setting or data."""
    law, eha_p, start, lohi, metas = _parameters(cal, data)
    data_warn: list[str] = []
    if isinstance(data, SeriesData):
        if cal.hold is not None:
            data = dataclasses.replace(data, hold=cal.hold)
        data_warn = check_series(data, EHA(law, params=eha_p))
        tau = min(eha_p.tau_tm, 1.0 / eha_p.wn_sv)
        data_warn += smeared_steps(data, tau, " (tau_tm, 1/wn_sv)")
    elif isinstance(data, MapData):
        check_map(data, law)
    model, meas = _model(cal, law, eha_p, data)
    spans = {}
    for s, y in meas.items():
        span = float(np.ptp(y))
        if not span > 0:
            raise ValueError(f"signal {s} is constant in the data; nothing to fit")
        spans[s] = span
    return Problem(law, eha_p, start, lohi, metas, data, model, meas, spans, data_warn)


def _parameters(cal, data):
    law = make_valve(cal.law) if isinstance(cal.law, str) else cal.law
    if not isinstance(law, ValveLaw):
        raise ValueError(f"law must be a valve-law name or a ValveLaw, got {law!r}")
    if not law.explicit:
        raise ValueError(
            f"valve law {law.name} is implicit (the physics reference); fit a compact law"
        )
    if not cal.params or len(set(cal.params)) != len(cal.params):
        raise ValueError(f"params={list(cal.params)}: give one or more distinct names")
    eha_p = cal.eha or EHAParams()
    start, metas = [], []
    for n in cal.params:
        f = param_field(law.params, n)
        owner = law.params
        if f is None and isinstance(data, SeriesData):
            f, owner = param_field(eha_p, n), eha_p
        if f is None or "unit" not in f.metadata:
            where = "the valve law" if isinstance(data, MapData) else "the law or the EHA"
            raise ValueError(
                f"unknown fit parameter {n!r} for {where} ({law.name}); allowed: "
                + ", ".join(x.name for x in dataclasses.fields(law.params))
                + ("" if isinstance(data, MapData) else " and EHAParams fields")
            )
        start.append(float(getattr(owner, n)))
        metas.append(f.metadata)
    unknown = sorted(set(cal.bounds) - set(cal.params))
    if unknown:
        raise ValueError(f"bounds given for {', '.join(unknown)}, which are not fitted")
    lohi = [_bounds(m, n, cal.bounds.get(n)) for n, m in zip(cal.params, metas, strict=True)]
    start = [min(max(s, lo), hi) for s, (lo, hi) in zip(start, lohi, strict=True)]
    return law, eha_p, np.array(start), lohi, metas


def _model(cal, law, eha_p, data) -> tuple[Any, dict]:
    from ._models import MapModel, SeriesModel

    if isinstance(data, MapData):
        model = MapModel(law, cal.params, data, cal.space)
        return model, {model.signal: data.p12 if cal.space == "p12" else data.q}
    if not isinstance(data, SeriesData):
        raise ValueError(f"data must be MapData or SeriesData, got {type(data).__name__}")
    sig = tuple(cal.signals or data.signals)
    bad = [s for s in sig if s not in data.signals]
    if bad:
        raise ValueError(f"signals {', '.join(bad)} not in the data ({', '.join(data.signals)})")
    if cal.onset is not None and not 0.0 <= float(cal.onset) < float(data.t[-1]):
        raise ValueError(f"onset={cal.onset!r} s; allowed range [0, {data.t[-1]:g}) s")
    series = SeriesModel(EHA(law, params=eha_p), cal.params, data, sig, onset=cal.onset)
    keep = _kept(cal, data)
    return series, {s: data.measured[s][keep] for s in sig}


def _kept(cal, data) -> np.ndarray:
    """Observations that are residuals (all, or those from ``onset`` on)."""
    t = data.t_obs
    return t >= float(cal.onset) - 1e-12 if cal.onset is not None else np.ones(t.size, bool)


def residual_order(cal: Calibration, data: MapData | SeriesData) -> tuple[np.ndarray, dict]:
    """Rows in time order (a series) or curve order (a map: P_SR, the given Q_J
    or P12, x_S), and the inputs in that order (for the residual analysis)."""
    if isinstance(data, SeriesData):
        keep = np.flatnonzero(data.obs)[_kept(cal, data)]
        return np.arange(keep.size), {n: getattr(data, n)[keep] for n in ("com", "load", "psr")}
    given = "q" if cal.space == "p12" else "p12"
    order = np.lexsort((data.xs, getattr(data, given), data.psr))
    return order, {n: getattr(data, n)[order] for n in ("xs", given, "psr")}
