"""Study metrics: named numbers of one run, each with a definition in SI.

Trajectory metrics are functions of the :class:`~ehsvctl.eha.results.SimResult`
(samples on the output grid, ``dt`` apart); users add their own with
:func:`register_metric`.  Design metrics also see the design point (an EHA);
linear metrics are taken at the study's operating points
(``[[operating_points]]``, default one hold point: mid-stroke, no load,
20 MPa) and report the worst (smallest) value over them.

=============  ======  =====================================================
name           unit    definition
=============  ======  =====================================================
x_max          m       max x_J
x_min          m       min x_J
v_max          m/s     max |v|
p12_max        Pa      max |P12|
track_nrmse    %       100 RMS(x_J - Com) / (max - min of Com and x0)
overshoot      m       max over command steps of the travel past the new
                       command, in the step's direction, before the next step
settling_time  s       max over command steps of the time after the step
                       until |x_J - x_end| stays within 2 % of the step (x_end:
                       x_J at the end of that step's interval)
back_travel    m       max over supply drops (P_SR below its initial value)
                       of the travel in the load's direction from x_J at the
                       drop start (0 if the jack holds)
stall_margin   N       min over t of stall force at P_SR(t) (A P12 at full
                       spool travel, less friction) minus |F_R(t)|
gm_db          dB      gain margin of the loop x_J/err
pm_deg         deg     phase margin
bandwidth      rad/s   -3 dB bandwidth of x_J/Com (linearised closed loop)
wh             rad/s   hydraulic natural frequency sqrt(beta A^2 (1/V1 +
                       1/V2) / m) at the point's x_J (compressible plant)
=============  ======  =====================================================

Overshoot and settling time need a stepped command (NaN for interpolated
commands), back_travel a supply drop (NaN without one), wh a compressible
plant (NaN otherwise).

The registry itself (:class:`Metric`, :data:`METRICS`, :func:`register_metric`)
lives in the core, :mod:`ehsvctl.plugins`, and is re-exported here: plug-ins
add metrics of their own stage's kind there, such as the twin's monitor
metrics (``alarm``, ``t_alarm``, ``delay``, ``channel``, ``isolated``,
``candidates``, ``score_before``, ``score_after``: :mod:`ehsvctl.twin.study`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..plugins import BUILTIN, METRICS, Metric, register_metric

__all__ = ["Metric", "METRICS", "BUILTIN", "register_metric", "check_metrics", "evaluate"]

#: settling band, fraction of the step seen by the jack
SETTLE_BAND = 0.02


def check_metrics(names, where: str = "metrics") -> None:
    odd = [n for n in names if not isinstance(n, str)]
    if odd:
        raise ValueError(f"{where}: {odd[0]!r} is not a metric name; give names (strings)")
    bad = [n for n in names if n not in METRICS]
    if bad:
        raise ValueError(
            f"{where}: unknown metric(s) {', '.join(map(str, bad))}; allowed: {', '.join(METRICS)}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: a metric is listed twice")


# -- trajectory metrics ---------------------------------------------------------------
def _steps(res):
    """(start index, end index exclusive, command) of each stepped-command interval."""
    sc = res.scenario
    if sc is None or getattr(sc, "interp", ("step",))[0] != "step":
        return None
    t = res.t
    starts = [ts for ts, _ in sc.com if ts < t[-1]]
    idx = [int(np.searchsorted(t, ts - 1e-12)) for ts in starts] + [len(t)]
    return [(a, b, float(res["com"][a])) for a, b in zip(idx[:-1], idx[1:], strict=True) if b > a]


def track_nrmse(res) -> float:
    com = res["com"]
    x0 = res.scenario.x0 if res.scenario is not None else float(res["x"][0])
    span = max(float(com.max()), x0) - min(float(com.min()), x0)
    if not span > 0:
        return math.nan
    return float(100.0 * np.sqrt(np.mean((res["x"] - com) ** 2)) / span)


def overshoot(res) -> float:
    steps = _steps(res)
    if steps is None:
        return math.nan
    x = res["x"]
    worst = 0.0
    for a, b, c in steps:
        s = math.copysign(1.0, c - x[a]) if c != x[a] else 0.0
        worst = max(worst, float(np.max(s * (x[a:b] - c))))
    return worst


def settling_time(res) -> float:
    steps = _steps(res)
    if steps is None:
        return math.nan
    x, t = res["x"], res.t
    worst = 0.0
    for a, b, c in steps:
        seg = x[a:b]
        outside = np.flatnonzero(np.abs(seg - seg[-1]) > SETTLE_BAND * abs(c - x[a]))
        if outside.size:  # the last sample is inside by construction
            worst = max(worst, float(t[a + outside[-1] + 1] - t[a]))
    return worst


def back_travel(res) -> float:
    psr, x, load = res["psr"], res["x"], res["load"]
    low = psr < psr[0] * (1 - 1e-9)
    if not low.any():
        return math.nan
    edges = np.flatnonzero(np.diff(np.concatenate([[0], low.astype(int), [0]])))
    worst = 0.0
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        f = load[a]
        s = -math.copysign(1.0, f) if f != 0 else -math.copysign(1.0, res["com"][a] - x[a])
        worst = max(worst, float(np.max(s * (x[a:b] - x[a]))))
    return worst


def stall_margin(eha, res) -> float:
    from ..linear.trim import stall_force

    psr, load = res["psr"], res["load"]
    levels = np.unique(psr)
    fmin, fmax = np.array([stall_force(eha, float(p)) for p in levels]).T
    k = np.searchsorted(levels, psr)
    head = np.where(load >= 0, fmax[k] - load, load - fmin[k])
    return float(head.min())


def _linear(name):
    return Metric(name, None, *_LINEAR[name], kind="linear", sense="max")


_LINEAR = {
    "gm_db": ("dB", "gain margin of x_J/err, worst over the operating points"),
    "pm_deg": ("deg", "phase margin of x_J/err, worst over the operating points"),
    "bandwidth": ("rad/s", "-3 dB bandwidth of x_J/Com, worst over the operating points"),
    "wh": ("rad/s", "hydraulic natural frequency, lowest over the operating points"),
}

# registered before this module (plug-ins, users) are listed after the built-ins
_BEFORE = {n: METRICS.pop(n) for n in list(METRICS)}
for _m in (
    Metric("x_max", lambda r: float(np.max(r["x"])), "m", "max x_J"),
    Metric("x_min", lambda r: float(np.min(r["x"])), "m", "min x_J"),
    Metric("v_max", lambda r: float(np.max(np.abs(r["v"]))), "m/s", "max |v|"),
    Metric("p12_max", lambda r: float(np.max(np.abs(r["p12"]))), "Pa", "max |P12|"),
    Metric("track_nrmse", track_nrmse, "%", "100 RMS(x_J - Com) / command excursion"),
    Metric("overshoot", overshoot, "m", "travel past the new command after a step"),
    Metric("settling_time", settling_time, "s", "time to stay within 2 % of the step"),
    Metric("back_travel", back_travel, "m", "travel in the load's direction in supply drops"),
    Metric("stall_margin", stall_margin, "N", "stall force - |F_R|", "design", "max"),
    *(_linear(n) for n in _LINEAR),
):
    METRICS[_m.name] = _m
    BUILTIN.add(_m.name)
METRICS.update(_BEFORE)


# -- linear metrics ----------------------------------------------------------------------
def hydraulic_frequency(eha, x: float, p1: float | None = None, p2: float | None = None) -> float:
    """sqrt(A^2 (beta_1/V1 + beta_2/V2) / m) [rad/s] at jack position ``x`` (NaN if
    rigid): the oil spring of both chambers, each at its effective bulk modulus
    (liquid with entrained air, :func:`ehsvctl.eha.components.bulk_modulus`) at
    its absolute pressure ``p1``/``p2`` (default: the liquid's ``beta``)."""
    from ..eha.components import bulk_modulus

    p = eha.params
    if not p.compressible:
        return math.nan
    v1, v2 = p.chamber_volumes(x)
    b1 = p.beta if p1 is None else float(bulk_modulus(p1, p))
    b2 = p.beta if p2 is None else float(bulk_modulus(p2, p))
    return math.sqrt(p.area**2 * (b1 / v1 + b2 / v2) / p.mass)


def linear_metrics(eha, points) -> dict[str, float]:
    """gm_db, pm_deg, bandwidth, wh: worst over the operating points."""
    import warnings

    from ..linear import loop_metrics, loop_transfer, trim

    out = dict(gm_db=math.inf, pm_deg=math.inf, bandwidth=math.inf, wh=math.inf)
    for op_spec in points:
        op = trim(eha, com=op_spec.com, load=op_spec.load, psr=op_spec.psr, v=op_spec.v)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # stick points are linearised viscous, as tune does
            m = loop_metrics(loop_transfer(eha, op))
        out["gm_db"] = min(out["gm_db"], m.gm_db)
        out["pm_deg"] = min(out["pm_deg"], m.pm_deg)
        out["bandwidth"] = min(out["bandwidth"], m.bandwidth)
        chambers = (op["p1"], op["p2"]) if eha.params.compressible else (None, None)
        out["wh"] = min(out["wh"], hydraulic_frequency(eha, op["x"], *chambers))
    if not eha.params.compressible:
        out["wh"] = math.nan
    return out


_CAST = {"float": float, "bool": bool, "str": str}


def evaluate(
    names, eha, res, points, stages: Mapping[str, Callable[[], Any]] | None = None
) -> dict[str, Any]:
    """Every metric in ``names`` for one run (exceptions propagate, named);
    ``stages[kind]()`` gives the input of a plug-in's metrics of that kind
    (the twin's ``"monitor"``: the run's monitor result; called once, if needed)."""
    out: dict[str, Any] = {}
    lin = None
    given: dict[str, Any] = {}
    for n in names:
        m = METRICS[n]
        cast = _CAST[m.dtype]
        try:
            if m.kind == "linear":
                if lin is None:
                    lin = linear_metrics(eha, points)
                out[n] = lin[n]
            elif m.kind == "design":
                out[n] = cast(m.fn(eha, res))
            elif m.kind == "sim":
                out[n] = cast(m.fn(res))
            else:
                if m.kind not in given:
                    if not stages or m.kind not in stages:
                        raise ValueError(f"a {m.kind} metric needs the study's {m.kind}")
                    given[m.kind] = stages[m.kind]()
                out[n] = cast(m.fn(given[m.kind]))
        except Exception as exc:
            raise MetricError(f"metric {n}: {' '.join(str(exc).split())}") from exc
    return out


class MetricError(RuntimeError):
    """A metric could not be computed (the run is recorded as failed)."""
