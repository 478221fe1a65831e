"""FMI 3.0 Model Exchange FMU of the EHA (CasADi DaeBuilder), checked with FMPy.

The FMU's equations are the EHA graph of :class:`ehsvctl.EHA` (scaled states,
the same ODE the simulator integrates): inputs ``com, load, psr``, outputs
``x, v, xs, p12, q, i``.  CasADi 3.8 writes the model description, C sources
and the FMI wrapper (``DaeBuilder.export_fmu``), compiles them against the
FMI 3 headers that FMPy ships (``compile_fmu``) and zips the archive
(``pack_fmu``).  Two things are added to CasADi's ``modelDescription.xml``
before it is packed, because FMPy's ``validate_fmu`` rejects the FMU without
them:

* ``<UnitDefinitions>``: CasADi writes ``unit="m"`` attributes but no unit
  definitions (FMI 3.0 section 2.4.3 requires each unit used to be defined);
  the definitions are derived from the SI unit strings here.
* ``variableNamingConvention="flat"`` instead of ``"structured"``: CasADi adds
  one helper variable per binding equation named ``__assign__der(x)__``, which
  the structured grammar does not allow; flat names may be any string.

``check_fmu`` runs ``fmpy.validate_fmu`` and simulates the FMU with FMPy's
CVODE on a scenario (step inputs as repeated time points, which FMPy turns
into events) against ehsvctl's own trajectory.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

import casadi as ca
import numpy as np

from ..metrics import nrmse
from . import ccode
from ._signals import INPUTS, STATE_UNITS
from ._signals import OUTPUTS as _OUT

__all__ = ["build_fmu", "check_fmu", "fmi_headers", "unit_xml", "OUTPUTS"]

OUTPUTS = tuple(_OUT)
# SI base-unit exponents (kg, m, s, A, rad) of the symbols used in ehsvctl's units
_BASE = {
    "kg": (1, 0, 0, 0, 0),
    "m": (0, 1, 0, 0, 0),
    "s": (0, 0, 1, 0, 0),
    "A": (0, 0, 0, 1, 0),
    "rad": (0, 0, 0, 0, 1),
    "N": (1, 1, -2, 0, 0),
    "Pa": (1, -1, -2, 0, 0),
    "1": (0, 0, 0, 0, 0),
    "-": (0, 0, 0, 0, 0),
}
_BASE_NAMES = ("kg", "m", "s", "A", "rad")


def _fmpy():
    try:
        import fmpy
    except ImportError:
        raise ValueError(
            "FMU export and checks need FMPy (its FMI 3 headers, validate_fmu and "
            "simulate_fmu): pip install 'ehsvctl[fmu]'"
        ) from None
    return fmpy


def fmi_headers() -> str:
    """Directory of the FMI 3 headers shipped with FMPy (``fmpy/c-code``)."""
    d = Path(_fmpy().__file__).parent / "c-code"
    if not (d / "fmi3Functions.h").exists():
        raise ValueError(f"FMPy's FMI 3 headers are missing in {d}; reinstall fmpy")
    return str(d)


def unit_exponents(unit: str) -> tuple[int, ...]:
    """SI base exponents of a unit string such as ``"m^3/s/Pa"`` or ``"N s/m"``."""
    total = np.zeros(len(_BASE_NAMES), dtype=int)
    for k, part in enumerate(unit.split("/")):
        sign = 1 if k == 0 else -1
        for tok in part.replace("*", " ").split():
            sym, _, exp = tok.partition("^")
            if sym not in _BASE:
                raise ValueError(f"unit {unit!r}: unknown symbol {sym!r}")
            total += sign * int(exp or 1) * np.array(_BASE[sym])
    return tuple(int(v) for v in total)


def unit_xml(units) -> str:
    """``<UnitDefinitions>`` for the given unit strings (FMI 3.0)."""
    rows = []
    for u in sorted(set(units)):
        exps = unit_exponents(u)
        attrs = " ".join(f'{n}="{e}"' for n, e in zip(_BASE_NAMES, exps, strict=True) if e)
        rows.append(f'        <Unit name="{u}"><BaseUnit {attrs}/></Unit>')
    return "    <UnitDefinitions>\n" + "\n".join(rows) + "\n    </UnitDefinitions>\n"


def _dimensionless(unit: str) -> bool:
    return unit in ("", "1", "-")


def _builder(point, scenario) -> tuple[ca.DaeBuilder, list[str]]:
    """The DaeBuilder of a parametric point, and the units it uses."""
    m = point.dae("closed")
    F = ca.Function(
        "eha_dyn", [m.x, m.u, m.p], [m.ode, ca.vertcat(*[m.outputs[k] for k in OUTPUTS])]
    )
    d = ca.DaeBuilder(f"eha_{point.name}")
    units = []

    def add(name, causality, unit, doc, variability=None, **kw):
        opts = dict(description=doc, **kw)
        if not _dimensionless(unit):
            opts["unit"] = unit
            units.append(unit)
        if variability:
            return d.add(name, causality, variability, opts)
        return d.add(name, causality, opts)

    u0 = scenario.inputs_at(0.0)
    us = [add(n, "input", unit, doc, start=float(u0[n])) for n, (unit, doc) in INPUTS.items()]
    ps = []
    for r in ccode.parameter_rows(point):
        doc = f"{r['doc']}; allowed {ccode.range_text(r)}"
        kw = {}
        if not r["lo_open"] and np.isfinite(r["lo"]):
            kw["min"] = r["lo"]
        if not r["hi_open"] and np.isfinite(r["hi"]):
            kw["max"] = r["hi"]
        # tunable (CasADi category p): "fixed" parameters become compiled-in constants
        ps.append(add(r["name"], "parameter", r["unit"], doc, "tunable", start=r["value"], **kw))
    x0, _ = point.initial_state(scenario.x0, float(u0["load"]), float(u0["psr"]))
    xs = []
    for n, s in zip(m.state_names, point.x_scale(), strict=True):
        desc = f"scaled state: {n} [{STATE_UNITS[n]}] / {s:.6g} (at the default parameters)"
        xs.append(d.add(f"{n}_scaled", dict(description=desc)))
    ode, y = F(ca.vertcat(*xs), ca.vertcat(*us), ca.vertcat(*ps))
    for k, xv in enumerate(xs):
        d.eq(d.der(xv), ode[k])
    for k, n in enumerate(OUTPUTS):
        unit, doc = _OUT[n]
        d.eq(add(n, "output", unit, doc), y[k])
    for k, n in enumerate(m.state_names):
        d.set_start(f"{n}_scaled", float(x0[k]))
        d.set_initial(f"{n}_scaled", "exact")
    d.set_start_time(0.0)
    d.set_stop_time(float(scenario.t_end))
    d.set_tolerance(1e-6)
    return d, units


def _patch_description(path: Path, units) -> None:
    text = path.read_text()
    text = text.replace('variableNamingConvention="structured"', 'variableNamingConvention="flat"')
    text, n = re.subn(r"(<ModelExchange[^>]*/>\n)", lambda mo: mo.group(1) + unit_xml(units), text)
    if n != 1:
        raise RuntimeError("internal error: no <ModelExchange/> element in modelDescription.xml")
    path.write_text(text)


def build_fmu(eha, path, scenario) -> dict:
    """Write the FMU of ``eha`` to ``path``; returns a record for export.json.

    States start at rest at ``scenario.x0`` with the scenario's inputs at t = 0;
    the default experiment is the scenario's duration.
    """
    if eha.implicit:
        raise ValueError(
            f"FMU export needs an explicit valve law; {eha.name} (incompressible) is a DAE; "
            "use linear, A, C1, C2, C3 or C5"
        )
    include = fmi_headers()
    path = Path(path).resolve()
    d, units = _builder(ccode.parametric_point(eha), scenario)
    with contextlib.chdir(path.parent):  # CasADi writes every file to the cwd
        files = d.export_fmu({"no_warning": True})
        _patch_description(Path("modelDescription.xml"), units)
        try:
            files = d.compile_fmu(files, {"include_dirs": [include]})
        except RuntimeError as exc:
            raise ValueError(
                f"compiling the FMU failed (a C compiler is needed): {str(exc).splitlines()[-1]}"
            ) from None
        packed = Path(d.pack_fmu(files, {"path": path.name})).resolve()
    if packed != path:
        os.replace(packed, path)
    return dict(
        fmu=path.name,
        fmi_version="3.0",
        fmi_type="ModelExchange",
        model_identifier=d.name(),
        validate_fmu=validate(path),
    )


def validate(path) -> list[str]:
    """FMPy's ``validate_fmu`` messages (first line of each); empty when valid."""
    from fmpy.validation import validate_fmu

    _fmpy()
    return [msg.strip().splitlines()[0] for msg in validate_fmu(str(path))]


def fmu_input(scenario) -> np.ndarray:
    """FMPy input table of a scenario: each switch time twice (left, right value)."""
    from .replay import scenario_rows

    dtype = [("time", float), ("com", float), ("load", float), ("psr", float)]
    return np.array(scenario_rows(scenario), dtype=dtype)


def simulate_fmu(path, scenario, output_interval=1e-3, rtol=1e-6, start_values=None):
    """FMPy (CVODE) simulation of the FMU over ``scenario``: structured array
    (time and the outputs; both sides of each input event are recorded).

    FMPy's fixed-step ``"Euler"`` solver is not offered: it stops on CasADi
    3.8's FMUs (their ``fmi3GetEventIndicators`` returns ``fmi3Fatal`` for a
    model without event indicators), and explicit Euler is unstable on this
    model above ~0.1 ms anyway.
    """
    fmpy = _fmpy()
    return fmpy.simulate_fmu(
        str(path),
        stop_time=float(scenario.t_end),
        output_interval=output_interval,
        input=fmu_input(scenario),
        output=list(OUTPUTS),
        relative_tolerance=rtol,
        solver="CVode",
        validate=False,
        start_values=dict(start_values or {}),
    )


def check_fmu(path, eha, scenario, output_interval=1e-3, start_values=None) -> dict:
    """``validate_fmu`` messages and NRMSE [%] of FMPy's run (parameters set from
    ``start_values``, by name) against ``eha.simulate``."""
    msgs = validate(path)
    res = simulate_fmu(path, scenario, output_interval, start_values=start_values)
    ref = eha.simulate(scenario, dt=output_interval)
    t = res["time"]
    # FMPy records both sides of each input event; keep the right limits
    keep = np.concatenate([t[1:] > t[:-1], [True]])
    t, rows = t[keep], res[keep]
    if len(t) != len(ref.t) or not np.allclose(t, ref.t, atol=1e-9):
        raise RuntimeError("internal error: FMPy's output grid differs from ehsvctl's")
    scores = {f"{k}_nrmse_pct": nrmse(rows[k], ref[k]) for k in ("x", "v", "xs", "p12")}
    return dict(validate_fmu=msgs, **scores)
