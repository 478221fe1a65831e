"""Faults on the plant: named, with a severity and an onset, for any valve law (HF too).

A fault is ``NAME:SEVERITY@ONSET`` (CLI, e.g. ``tm_gain:0.5@0.3``), a
:class:`Fault`, or a ``[[fault]]`` table of a scenario TOML::

    [[fault]]
    name = "tm_gain"
    severity = 0.5       # see FAULTS for each fault's meaning, unit and range
    onset = 0.3          # s, within [0, t_end)

========================  =================================================================
name                      effect from the onset on (severity: unit, range)
========================  =================================================================
``leakage``               internal leakage growth, x k (1, [1, 30]): compact laws C_Lk x k;
                          HF its radial clearance c, raised until its null leakage at
                          20 MPa (laminar land flow plus orifice flow, not c^3 alone) is k
                          times the healthy one (solved numerically)
``friction``              jack dry-friction growth (seal wear, contamination): F_s and F_d
                          x k (1, [1, 50])
``tm_gain``               torque-motor gain loss (magnet ageing, coil shorted turns): the
                          gain factor falls to g (1, (0, 1])
``null_bias``             first-stage null bias (nozzle erosion, contamination): an
                          equivalent current b i_rated at the first stage (1, [-1, 1])
``supply_loss``           supply pressure loss at the actuator (clogged inlet filter): the
                          valve's P_SR x (1 - s); the system-pressure transducer upstream
                          still reads the nominal value (1, [0, 0.9])
``sensor_bias``           position-transducer bias: the controller and the monitor see
                          x_J + b (m, [-0.01, 0.01])
========================  =================================================================

Parameter faults are switched within one run by the parametric model: the
plant is a point of a :class:`~ehsvctl.eha.parametric.ParametricEHA` whose
fault parameters are free, the scenario gets a switch time at each onset, and
each segment carries its own parameter vector (``simulate(...,
segment_params=...)``).  The healthy run is bit-identical to a plain EHA.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..eha.parametric import ParametricEHA
from ..eha.scenario import SIGNALS, Scenario

__all__ = ["FAULTS", "Fault", "parse_faults", "faults_from_toml", "inject", "simulate"]


@dataclass(frozen=True)
class FaultKind:
    """What a named fault does and its allowed severity."""

    doc: str
    unit: str
    lo: float
    hi: float
    lo_open: bool = False

    def range_text(self) -> str:
        unit = "" if self.unit == "1" else f" {self.unit}"
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{unit}"


FAULTS: dict[str, FaultKind] = {
    "leakage": FaultKind("internal leakage growth, null leakage x k", "1", 1.0, 30.0),
    "friction": FaultKind("jack dry-friction growth, F_s and F_d x k", "1", 1.0, 50.0),
    "tm_gain": FaultKind("torque-motor gain loss, gain factor falls to g", "1", 0.0, 1.0, True),
    "null_bias": FaultKind("first-stage null bias, fraction of rated current", "1", -1.0, 1.0),
    "supply_loss": FaultKind("supply pressure loss at the actuator, fraction lost", "1", 0.0, 0.9),
    "sensor_bias": FaultKind("position-sensor bias", "m", -0.01, 0.01),
}
_SPEC = re.compile(r"^\s*([A-Za-z_]+)\s*:\s*([^@]+?)\s*@\s*(.+?)\s*$")


@dataclass(frozen=True)
class Fault:
    """One fault: ``name`` (a key of :data:`FAULTS`), ``severity``, ``onset`` [s]."""

    name: str
    severity: float
    onset: float = 0.0

    def __post_init__(self):
        if self.name not in FAULTS:
            raise ValueError(f"unknown fault {self.name!r}; allowed: {', '.join(FAULTS)}")
        kind = FAULTS[self.name]
        try:
            sev, onset = float(self.severity), float(self.onset)
        except (TypeError, ValueError):
            raise ValueError(
                f"fault {self.name}: severity {self.severity!r} and onset {self.onset!r} "
                "must be numbers"
            ) from None
        low = sev <= kind.lo if kind.lo_open else sev < kind.lo
        if not math.isfinite(sev) or low or sev > kind.hi:
            raise ValueError(
                f"fault {self.name} severity={self.severity!r} is out of range; allowed "
                f"range {kind.range_text()} ({kind.doc})"
            )
        if not (math.isfinite(onset) and onset >= 0.0):
            raise ValueError(f"fault {self.name} onset={self.onset!r} s; allowed: >= 0 s")
        object.__setattr__(self, "severity", sev)
        object.__setattr__(self, "onset", onset)

    @classmethod
    def parse(cls, text: str) -> Fault:
        """``NAME:SEVERITY@ONSET``, e.g. ``tm_gain:0.5@0.3``."""
        m = _SPEC.match(str(text))
        if not m:
            raise ValueError(
                f"fault {text!r} is not NAME:SEVERITY@ONSET (e.g. tm_gain:0.5@0.3); "
                f"names: {', '.join(FAULTS)}"
            )
        name, sev, onset = m.groups()
        try:
            return cls(name, float(sev), float(onset))
        except ValueError as exc:
            if "could not convert" in str(exc):
                raise ValueError(
                    f"fault {text!r}: severity and onset must be numbers (NAME:SEVERITY@ONSET)"
                ) from None
            raise

    def __str__(self):
        return f"{self.name}:{self.severity:g}@{self.onset:g}"

    def to_dict(self) -> dict[str, Any]:
        return dict(name=self.name, severity=self.severity, onset=self.onset)


def parse_faults(items: Iterable | None) -> tuple[Fault, ...]:
    """Faults from strings ``NAME:SEVERITY@ONSET``, mappings or :class:`Fault`."""
    out = []
    for it in items or ():
        if isinstance(it, Fault):
            out.append(it)
        elif isinstance(it, str):
            out.append(Fault.parse(it))
        elif isinstance(it, dict):
            unknown = sorted(set(it) - {"name", "severity", "onset"})
            if unknown or "name" not in it or "severity" not in it:
                raise ValueError(
                    f"fault table {it!r}: keys name, severity, onset (unknown: "
                    f"{', '.join(unknown) or 'none'})"
                )
            out.append(Fault(str(it["name"]), it["severity"], it.get("onset", 0.0)))
        else:
            raise ValueError(f"fault {it!r}: give NAME:SEVERITY@ONSET, a table or a Fault")
    return tuple(out)


def faults_from_toml(path) -> tuple[Fault, ...]:
    """The ``[[fault]]`` tables of a TOML file (none: empty)."""
    from .._params import load_toml

    data = load_toml(path).get("fault", [])
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list):
        raise ValueError(f"{path}: 'fault' must be [[fault]] tables")
    return parse_faults(data)


def unused_faults(path, command: str) -> None:
    """For a command that does not inject faults: the ``[[fault]]`` tables of the
    scenario file ``path`` are checked (an unknown name is refused, naming it) and,
    if there are any, a note says they are not applied."""
    from .._warn import warn
    from ..eha import ScenarioWarning

    faults = faults_from_toml(path)
    if faults:
        warn(
            f"{command} does not apply the [[fault]] tables of {path} "
            f"({', '.join(map(str, faults))}); ehsvctl monitor does",
            ScenarioWarning,
        )


def check_onsets(faults, scenario) -> None:
    """Every onset inside the scenario, [0, t_end)."""
    for f in faults:
        if not f.onset < scenario.t_end:
            raise ValueError(
                f"fault {f} onset {f.onset:g} s is outside the scenario; allowed range "
                f"[0, {scenario.t_end:g}) s"
            )


# -- the plant -----------------------------------------------------------------------------
def fault_parameters(eha) -> list[str]:
    """Free parameters of the plant model that carry the parameter faults."""
    leak = "clk" if eha.valve.explicit else "c"
    return [leak, "f_static", "f_dynamic", "tm_gain", "i_null", "x_bias"]


_MODELS: dict = {}


def plant_model(eha) -> ParametricEHA:
    """The parametric plant of ``eha`` (fault parameters free), built once per EHA."""
    key = eha.cache_key
    if key not in _MODELS:
        _MODELS[key] = ParametricEHA(eha, fault_parameters(eha))
    return _MODELS[key]


def _hf_clearance(eha, k: float) -> float:
    """HF radial clearance whose null leakage at 20 MPa is k times the nominal one."""
    from scipy.optimize import brentq

    law = type(eha.valve)
    base = eha.valve.params

    def leak(c):
        return float(law(base.replace(c=c)).supply_flow(0.0, 0.0, 20e6))

    q0 = leak(base.c)
    hi = 5e-5
    if leak(hi) < k * q0:
        raise ValueError(
            f"fault leakage severity {k:g}: HF reaches only {leak(hi) / q0:.3g} x its null "
            f"leakage at the largest clearance {hi:g} m"
        )
    return float(brentq(lambda c: leak(c) - k * q0, base.c, hi, xtol=1e-12))


def _faulty_values(eha, nominal: dict, faults) -> dict:
    vals = dict(nominal)
    p = eha.params
    for f in faults:
        s = f.severity
        if f.name == "leakage":
            if eha.valve.explicit:
                vals["clk"] = nominal["clk"] * s
            else:
                vals["c"] = _hf_clearance(eha, s)
        elif f.name == "friction":
            vals["f_static"] = nominal["f_static"] * s
            vals["f_dynamic"] = nominal["f_dynamic"] * s
        elif f.name == "tm_gain":
            vals["tm_gain"] = nominal["tm_gain"] * s
        elif f.name == "null_bias":
            vals["i_null"] = nominal["i_null"] + s * p.i_rated
        elif f.name == "sensor_bias":
            vals["x_bias"] = nominal["x_bias"] + s
    return vals


def _with_switch(line, mode, t, factor=1.0):
    """Timeline with a switch at ``t`` and values from ``t`` on scaled by ``factor``."""
    times = np.array([a for a, _ in line])
    vals = np.array([b for _, b in line])
    if mode == "step":
        before = [(a, b) for a, b in line if a < t]
        at = vals[np.searchsorted(times, t, side="right") - 1]
        after = [(a, factor * b) for a, b in line if a > t]
        return (*before, (t, factor * at), *after)
    at_t = [b for a, b in line if a == t]  # an existing sample or jump at t
    left = at_t[0] if at_t else float(np.interp(t, times, vals))
    right = at_t[-1] if at_t else left
    before = [(a, b) for a, b in line if a < t]
    after = [(a, factor * b) for a, b in line if a > t]
    head = [(t, left)] if t > 0 else []
    return (*before, *head, (t, factor * right), *after)


@dataclass(frozen=True)
class Injection:
    """A faulty plant run, ready for ``simulate``."""

    point: Any  # EHAPoint
    scenario: Scenario  # the plant's (switches at the onsets, supply loss applied)
    segment_params: np.ndarray
    faults: tuple[Fault, ...]

    def sensor_bias(self, t) -> np.ndarray:
        """Position-sensor bias [m] at time(s) ``t``."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for f in self.faults:
            if f.name == "sensor_bias":
                out = out + np.where(t >= f.onset - 1e-12, f.severity, 0.0)
        return out


def _model_of(eha) -> tuple[ParametricEHA, dict]:
    """The parametric model that switches the faults, and the healthy values.

    A point of a :class:`ParametricEHA` whose free parameters include the fault
    parameters (a study's design point) keeps its model and its values;
    any other EHA gets :func:`plant_model` at its nominal values.
    """
    from ..eha.parametric import EHAPoint

    if isinstance(eha, EHAPoint):
        pm = eha.model
        missing = [n for n in fault_parameters(eha) if n not in pm.free]
        if missing:
            raise ValueError(
                f"fault injection on a design point needs {', '.join(missing)} free in "
                f"its model (free: {', '.join(pm.free) or 'none'})"
            )
        return pm, dict(zip(pm.free, eha.p_values.tolist(), strict=True))
    pm = plant_model(eha)
    return pm, pm.nominal_values()


def inject(eha, scenario, faults) -> Injection:
    """The plant of ``eha`` over ``scenario`` with ``faults`` (see :func:`simulate`);
    ``eha`` may be a design point whose model frees :func:`fault_parameters`."""
    faults = parse_faults(faults)
    check_onsets(faults, scenario)
    pm, nominal = _model_of(eha)
    lines = {n: getattr(scenario, n) for n in SIGNALS}
    modes = dict(zip(SIGNALS, scenario.interp, strict=True))
    for f in sorted(faults, key=lambda f: f.onset):
        if f.name == "supply_loss":  # the valve's supply drops from the onset on
            lines["psr"] = _with_switch(lines["psr"], modes["psr"], f.onset, 1.0 - f.severity)
        elif f.onset > 0.0:  # a switch time at the onset: a segment with its own parameters
            lines["com"] = _with_switch(lines["com"], modes["com"], f.onset)
    plant_sc = Scenario(**lines, t_end=scenario.t_end, x0=scenario.x0, interp=scenario.interp)
    starts = [0.0, *[t for t in plant_sc.switch_times if t < plant_sc.t_end]]
    rows = []
    for a in starts:
        active = [f for f in faults if f.onset <= a + 1e-12]
        vals = _faulty_values(eha, nominal, active)
        rows.append([vals[n] for n in pm.free])
    return Injection(pm.at(nominal), plant_sc, np.array(rows, dtype=float), faults)


def simulate(eha, scenario, faults=(), dt: float = 1e-3, **options):
    """Simulate the plant ``eha`` over ``scenario`` with ``faults``.

    Returns
    -------
    SimResult
        The plant's signals (``psr`` is the supply the valve sees) plus
        ``x_meas`` (the position transducer: x_J plus any sensor bias) and
        ``psr_meas`` (the system-pressure transducer upstream).
    """
    inj = inject(eha, scenario, faults)
    res = inj.point.simulate(inj.scenario, dt=dt, segment_params=inj.segment_params, **options)
    res.signals["x_meas"] = res["x"] + inj.sensor_bias(res.t)
    res.signals["psr_meas"] = np.asarray(scenario.value("psr", res.t), dtype=float)
    return res
