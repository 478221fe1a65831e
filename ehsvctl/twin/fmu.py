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

CasADi's FMI wrapper (``<model>_wrap.c``) is patched before it is compiled
(:func:`patch_wrapper`): its Get/Set functions index an offset table with the
value reference unchecked, so the ``time`` reference 4294967295 that the FMI
reference importer ``fmusim`` reads at its first sample (or any undeclared
reference) read out of bounds and crashed.  The patched functions return
``fmi3Error`` for an undeclared reference or a too short value array, serve
``time`` from ``fmi3SetTime`` (FMI 3.0: for Model Exchange the independent
variable's value is the last one set by ``fmi3SetTime``; it cannot be set);
Get/Set of the types the model has no variable of (Int32, Boolean, ...) return
``fmi3Error`` instead of ``fmi3Fatal``, and ``fmi3GetEventIndicators`` returns
``fmi3OK`` for a model without event indicators instead of ``fmi3Fatal``.

``check_fmu`` runs ``fmpy.validate_fmu``, simulates the FMU with FMPy's
CVODE on a scenario (step inputs as repeated time points, which FMPy turns
into events) and, with a C compiler, with the project's reference-style
importer (:mod:`.fmi_importer`), each against ehsvctl's own trajectory.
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
from ._fmi import _fmpy, fmi_headers  # fmi_headers: public here too
from ._signals import INPUTS, STATE_UNITS
from ._signals import OUTPUTS as _OUT

__all__ = ["build_fmu", "check_fmu", "fmi_headers", "unit_xml", "patch_wrapper", "OUTPUTS"]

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
_SIGNALS = ("x", "v", "xs", "p12")  # the checked outputs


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


# the unchecked lookups of CasADi 3.8's wrapper, and what each function does with
# a reference: Get serves time, everything else refuses undeclared references
_LOOKUP = re.compile(r"\n( +)vr = (valueReferences|knowns|unknowns)\[i\];\n"
                     r"( +// Get offset, size of variable\n +var_off = var_offset\[vr\];\n"
                     r" +var_sz = var_offset\[vr \+ 1\] - var_off;\n)")  # fmt: skip
_GUARDED = {
    "fmi3SetFloat64(": (1, True),
    "fmi3GetFloat64(": (1, True),
    "fmi3GetDirectionalDerivative(": (3, False),
    "fmi3GetAdjointDerivative(": (3, False),
}
_NO_EVENTS = "  // No zero crossings\n  return fmi3Fatal;\n"
# Get/Set of a type the model has no variable of: every reference is undeclared
_NO_TYPE = "  // Type not implemented\n  return fmi3Fatal;\n"


def _description_vrs(xml_text: str) -> tuple[list[int], int]:
    """Declared value references of a modelDescription, and the time reference."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml_text)
    declared, time_vr = [], None
    for v in root.find("ModelVariables") or []:
        vr = int(v.attrib["valueReference"])
        if v.attrib.get("causality") == "independent":
            time_vr = vr
        else:
            declared.append(vr)
    if time_vr is None:
        raise RuntimeError("internal error: no independent variable in modelDescription.xml")
    return declared, time_vr


def patch_wrapper(wrap_c: Path, description: Path) -> None:
    """Bounds-check value references in CasADi's FMI wrapper source (see the module doc)."""
    declared, time_vr = _description_vrs(description.read_text())
    text = wrap_c.read_text()
    m = re.search(r"#define N_VAR (\d+)\n", text)
    if m is None:
        raise RuntimeError(f"internal error: no N_VAR in {wrap_c.name} (CasADi changed?)")
    n_var = int(m.group(1))
    if any(not 0 <= vr < n_var for vr in declared) or time_vr < n_var:
        raise RuntimeError(f"internal error: value references of {wrap_c.name} out of its table")
    flags = ", ".join("1" if k in set(declared) else "0" for k in range(n_var))
    helpers = (
        "/* ehsvctl: value references are checked (see ehsvctl.twin.fmu.patch_wrapper) */\n"
        f"static const unsigned char ehsvctl_declared[N_VAR] = {{{flags}}};\n"
        f"#define EHSVCTL_TIME_VR {time_vr}u\n"
        "#define EHSVCTL_BAD_VR(vr) ((vr) >= N_VAR || !ehsvctl_declared[(vr)])\n"
    )
    text = text[: m.end()] + helpers + text[m.end() :]
    for sig, (count, sized) in _GUARDED.items():
        start = text.index(sig)
        end = text.index("\n}\n", start)
        body = text[start:end]

        def guard(mo, sig=sig, sized=sized):
            ind, arr = mo.group(1), mo.group(2)
            pre = f"\n{ind}vr = {arr}[i];\n"
            if sig.startswith("fmi3GetFloat64"):
                pre += (f"{ind}if (vr == EHSVCTL_TIME_VR) {{\n{ind}  if (val_ind >= nValues) "
                        f"return fmi3Error;\n{ind}  values[val_ind++] = m->t;\n{ind}  continue;\n"
                        f"{ind}}}\n")  # fmt: skip
            pre += f"{ind}if (EHSVCTL_BAD_VR(vr)) return fmi3Error;\n" + mo.group(3)
            if sized:
                pre += f"{ind}if (val_ind + var_sz > nValues) return fmi3Error;\n"
            return pre

        body, n = _LOOKUP.subn(guard, body)
        if n != count:
            raise RuntimeError(
                f"internal error: {sig[:-1]} of {wrap_c.name} has {n} value-reference "
                f"lookups, expected {count} (CasADi changed?)"
            )
        text = text[:start] + body + text[end:]
    if text.count(_NO_EVENTS) != 1:
        raise RuntimeError(f"internal error: fmi3GetEventIndicators of {wrap_c.name} changed")
    text = text.replace(_NO_EVENTS, "  return nEventIndicators == 0 ? fmi3OK : fmi3Error;\n")
    if text.count(_NO_TYPE) < 20:  # Get and Set of the 12 other types, String, Binary...
        raise RuntimeError(f"internal error: the typed Get/Set functions of {wrap_c.name} changed")
    text = text.replace(_NO_TYPE, "  return nValueReferences == 0 ? fmi3OK : fmi3Error;\n")
    wrap_c.write_text(text)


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
        wrappers = [f for f in files if str(f).endswith("_wrap.c")]
        if len(wrappers) != 1:
            raise RuntimeError(f"internal error: CasADi wrote {len(wrappers)} FMI wrappers")
        patch_wrapper(Path(wrappers[0]), Path("modelDescription.xml"))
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

    FMPy's fixed-step ``"Euler"`` solver is not offered: explicit Euler is
    unstable on this stiff model (it diverges at a 20 us step).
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


def check_fmu(path, eha, scenario, output_interval=1e-3, start_values=None, tol=None) -> dict:
    """Check an FMU against ``eha.simulate``: ``validate_fmu`` messages, NRMSE [%]
    of FMPy's run (parameters set from ``start_values``, by name) and, with a C
    compiler, of the reference-style C importer's run with its probes of every
    declared and some undeclared value references (:mod:`.fmi_importer`).

    ``passed`` is False, with the reasons in ``failed``, if validation reports
    anything, a probe misbehaves or a score exceeds ``tol`` (NRMSE % per signal;
    default ``export.CHECK_TOL["fmu"]``).  FMPy's scores are judged only for a
    scenario of steps (``fmpy_judged``): FMPy holds the inputs between its output
    points, so a linear input carries a sample-and-hold error there (0.86 % in v at
    1 ms on a ramp scenario) that is FMPy's, not the FMU's.
    """
    from . import fmi_importer
    from .export_checks import CHECK_TOL, judge
    from .harness import c_compiler

    tol = dict(CHECK_TOL["fmu"] if tol is None else tol)
    msgs = validate(path)
    res = simulate_fmu(path, scenario, output_interval, start_values=start_values)
    ref = eha.simulate(scenario, dt=output_interval)
    t = res["time"]
    # FMPy records both sides of each input event; keep the right limits
    keep = np.concatenate([t[1:] > t[:-1], [True]])
    t, rows = t[keep], res[keep]
    if len(t) != len(ref.t) or not np.allclose(t, ref.t, atol=1e-9):
        raise RuntimeError("internal error: FMPy's output grid differs from ehsvctl's")
    scores = {f"{k}_nrmse_pct": nrmse(rows[k], ref[k]) for k in _SIGNALS}
    # FMPy holds the inputs between its output points: exact for steps (set at
    # events), a sample-and-hold error for linear inputs, so only steps are judged
    fmpy_judged = all(m == "step" for m in scenario.interp)
    failed = [f"validate_fmu: {m}" for m in msgs]
    failed += [f"FMPy {b}" for b in judge(scores, tol)] if fmpy_judged else []
    rec = dict(validate_fmu=msgs, **scores, fmpy_judged=fmpy_judged)
    if c_compiler() is None:
        rec["importer"] = "skipped: no C compiler"
    else:
        try:
            df, probes = fmi_importer.run_importer(
                path, scenario, output_interval, params=start_values
            )
        except RuntimeError as exc:
            failed.append(f"C importer: {exc}")
        else:
            if len(df) != len(ref.t) or not np.allclose(df["t"], ref.t, atol=1e-9):
                raise RuntimeError("internal error: the importer's grid differs from ehsvctl's")
            imp = {f"{k}_nrmse_pct": nrmse(df[k].to_numpy(), ref[k]) for k in _SIGNALS}
            rec["importer"] = dict(imp, h=fmi_importer.H_RK4, probes=probes)
            failed += [f"C importer {b}" for b in judge(imp, tol) + probe_failures(probes)]
    both = isinstance(rec["importer"], dict)
    if not (both or fmpy_judged):
        failed.append("nothing judged the FMU: linear inputs need the C importer (a C compiler)")
    legs = ["FMPy CVODE"] * fmpy_judged + ["C importer RK4"] * both
    against = " and ".join(legs or ["nothing"]) + " against ehsvctl"
    return dict(rec, against=against, tolerances=tol, failed=failed, passed=not failed)


def probe_failures(p: dict) -> list[str]:
    """What the importer's probes found wrong (empty: every declared variable read,
    ``time`` served as 0 at the start, every bad reference refused with fmi3Error)."""
    bad = []
    if not (p["get_each_ok"] and p["get_all_ok"]):
        bad.append("a declared variable could not be read")
    if not p["time_ok"] or p["time_at_start"] != 0.0 or p["time_mismatch"]:
        bad.append("time is not served as set by fmi3SetTime")
    from ._fmi import FMI_ERROR

    if any(s != FMI_ERROR for s in [*p["bad_get"], *p["bad_set"], p["set_time"], p["short_get"]]):
        bad.append("an undeclared value reference or a short array was not refused")
    return bad
