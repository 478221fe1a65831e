"""Monitor metrics in studies: a compact-law twin watching each run's plant
(moved from ``ehsvctl.study.monitoring``; registered by :mod:`.study`).

With a metric below in ``[study] metrics``, every run simulates its plant (the
study's valve law at the design point) with the run's faults switched at
their onsets (the ``fault`` factor, :mod:`.study`), runs the twin (the
``twin`` factor, else ``[monitor] twin``) on the plant's measured inputs, and
scores the residuals with :func:`ehsvctl.twin.monitor.assess`.  Bands and
thresholds are calibrated once per (plant law, twin), on nominal runs of the
``[monitor] calibration`` scenarios at the study's nominal design (the
monitor knows the healthy nominal actuator; a design factor is then a
plant that differs from it)::

    [monitor]
    twin = "C5"                     # without a twin factor
    calibration = ["calibration"]   # scenario names or families (default)
    margin = 1.5                    # any MonitorSettings field but dt ([study] dt)

=============  ====  ==========================================================
name           unit  definition
=============  ====  ==========================================================
alarm          -     an alarm was raised (a channel's score above 1)
t_alarm        s     time of the first alarm (NaN: none)
delay          s     t_alarm minus the first fault onset (NaN without an alarm or
                     a fault; negative: an alarm before the onset)
channel        -     the first channel to alarm: flow, hold or sensor ("": none)
isolated       -     the fault the alarm's signature names alone ("": none or several)
candidates     -     the faults that fit the signature, space-separated
score_before   1     largest persistent score over the channels before the first
                     onset (the whole run without a fault); alarm: > 1
score_after    1     the same from the first onset on (0 without a fault)
=============  ====  ==========================================================

Scaling every channel's acceptance region by kappa alarms a run where a
score exceeds kappa: the two scores give each run's outcome at every kappa
(ROC curves, :mod:`.detection`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .monitor import Calibration, MonitorResult, MonitorSettings

__all__ = ["MONITOR_METRICS", "MonitorSpec", "MonitorStage"]


def _onset(res) -> float:
    return min((f.onset for f in res.faults), default=math.inf)


def _peak(res, before: bool) -> float:
    ratio = np.max(list(res.score.values()), axis=0)
    part = ratio[res.t < _onset(res)] if before else ratio[res.t >= _onset(res)]
    return float(part.max()) if part.size else 0.0


def _none(v):
    return math.nan if v is None else float(v)


#: name -> (fn(MonitorResult), unit, definition, dtype)
MONITOR_METRICS: dict[str, tuple[Any, str, str, str]] = {
    "alarm": (lambda r: bool(r.alarm), "-", "an alarm was raised", "bool"),
    "t_alarm": (lambda r: _none(r.t_alarm), "s", "time of the first alarm", "float"),
    "delay": (lambda r: _none(r.delay), "s", "first alarm minus first fault onset", "float"),
    "channel": (lambda r: r.channel or "", "-", "first channel to alarm", "str"),
    "isolated": (lambda r: r.isolated or "", "-", "the fault isolated alone", "str"),
    "candidates": (lambda r: " ".join(r.candidates), "-", "faults fitting the alarm", "str"),
    "score_before": (lambda r: _peak(r, True), "1", "peak score before the onset", "float"),
    "score_after": (lambda r: _peak(r, False), "1", "peak score from the onset on", "float"),
}


def _settings_fields() -> tuple[str, ...]:
    from .monitor import MonitorSettings

    return tuple(f.name for f in fields(MonitorSettings) if f.name != "dt")


@dataclass(frozen=True)
class MonitorSpec:
    """The ``[monitor]`` table: default twin, calibration scenarios, settings."""

    twin: str | None = None  # None: the twin factor's, or C5
    calibration: tuple[str, ...] = ("calibration",)
    settings: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def from_dict(cls, d: Any, dt: float) -> MonitorSpec:
        from ..valves import VALVE_MODELS
        from .scenarios import expand_names

        if d is None:
            d = {}
        if not isinstance(d, Mapping):
            raise ValueError("[monitor] must be a table (twin, calibration, monitor settings)")
        allowed = ("twin", "calibration", *_settings_fields())
        bad = sorted(set(d) - set(allowed))
        if bad:
            hint = " ([study] dt sets the sample period)" if "dt" in bad else ""
            raise ValueError(
                f"[monitor]: unknown key(s) {', '.join(bad)}{hint}; allowed: {', '.join(allowed)}"
            )
        twin = d.get("twin")
        if twin is not None and twin not in VALVE_MODELS:
            raise ValueError(f"[monitor] twin = {twin!r}; allowed: {', '.join(VALVE_MODELS)}")
        cal = d.get("calibration", ["calibration"])
        if isinstance(cal, str):
            cal = [cal]
        if not isinstance(cal, (list, tuple)) or not cal:
            raise ValueError("[monitor] calibration must be a list of scenario or family names")
        try:
            names = expand_names(cal)
        except ValueError as exc:
            raise ValueError(f"[monitor] calibration: {exc}") from None
        if len(names) < 2:
            raise ValueError(
                f"[monitor] calibration = {list(cal)}: at least 2 scenarios (the thresholds "
                "are fitted leaving one out)"
            )
        settings = tuple(sorted((k, d[k]) for k in d if k not in ("twin", "calibration")))
        spec = cls(twin, tuple(cal), settings)
        try:
            spec.monitor_settings(dt)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"[monitor]: {exc}") from None
        return spec

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {} if self.twin is None else dict(twin=self.twin)
        return dict(d, calibration=list(self.calibration), **dict(self.settings))

    def scenario_names(self) -> tuple[str, ...]:
        """The calibration scenarios, families expanded (``calibration[0]``, ...)."""
        from .scenarios import expand_names

        return expand_names(self.calibration)

    def monitor_settings(self, dt: float) -> MonitorSettings:
        from .monitor import MonitorSettings

        return MonitorSettings(dt=dt, **dict(self.settings))


def monitored(names) -> bool:
    """Whether a list of metrics needs the monitor (a twin beside the plant)."""
    from ..plugins import METRICS

    return any(METRICS[n].kind == "monitor" for n in names if n in METRICS)


def monitor_of(data, metrics, factors, dt) -> MonitorSpec | None:
    """The monitor of a study with monitor metrics (None without them)."""
    table = data.get("monitor")
    names = {f.name for f in factors}
    if not monitored(metrics):
        if table is not None or "twin" in names:
            what = "[monitor]" if table is not None else "[factors] twin"
            raise ValueError(
                f"{what} needs a monitor metric in [study] metrics ({', '.join(MONITOR_METRICS)})"
            )
        return None
    if table is not None and "twin" in table and "twin" in names:
        raise ValueError("[monitor] twin and a [factors] twin: give the twin in one place")
    return MonitorSpec.from_dict(table, dt)


class MonitorStage:
    """A worker's calibrations and twin runs for the monitor metrics of one study."""

    #: twin runs kept (one per twin and scenario; a scenario factor reuses them)
    KEEP = 512

    def __init__(self, spec):
        from .scenarios import scenario_named

        self.spec = spec
        mon = spec.table("monitor") or MonitorSpec()
        self.default_twin = mon.twin or "C5"
        self.settings = mon.monitor_settings(spec.dt)
        self.scenarios = [scenario_named(n) for n in mon.scenario_names()]
        self._cal: dict = {}
        self._twin: OrderedDict = OrderedDict()

    def twin_of(self, values: Mapping) -> str:
        return str(values.get("twin", self.default_twin))

    def calibration(self, plant, twin: str) -> Calibration:
        """Bands and thresholds for the nominal ``plant`` (an EHA) and ``twin``."""
        from .monitor import calibrate

        key = (plant.cache_key, twin)
        if key not in self._cal:
            self._cal[key] = calibrate(plant, twin, self.scenarios, self.settings)
        return self._cal[key]

    def twin_run(self, twin: str, scenario):
        """The twin on the scenario's (the plant's measured) inputs, as the monitor runs it."""
        from ..eha import EHA

        key = (twin, scenario)
        hit = self._twin.get(key)
        if hit is None:
            hit = EHA(twin).simulate(scenario, dt=self.settings.dt)
            self._twin[key] = hit
            if len(self._twin) > self.KEEP:
                self._twin.popitem(last=False)
        else:
            self._twin.move_to_end(key)
        return hit

    def assess(self, plant, point, values, scenario, run, faults) -> MonitorResult:
        """Score one plant run (``faults.simulate`` of ``point``) with its twin."""
        from .monitor import assess

        twin = self.twin_of(values)
        cal = self.calibration(plant, twin)
        return assess(run, self.twin_run(twin, scenario), cal, faults, point.params.i_rated)
