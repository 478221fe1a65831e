"""Real-time export of the EHA: CasADi-generated C with a fixed-step step, or an FMU.

``export(law, format="c", out=DIR)`` writes, all or nothing:

======================  ==========================================================
``eha_model.c/.h``      CasADi-generated functions ``eha_step`` (the fixed step of
                        :mod:`.fixed_step`), ``eha_out``, ``eha_ode``, ``eha_jac``
                        and ``eha_init``
``eha.h``, ``eha.c``    the documented API (inputs, outputs, states, parameters,
                        units, the step and its measured accuracy)
``harness.c``           replays a scenario CSV, prints the trajectory as CSV
``Makefile``            ``make`` builds ``harness`` with the system C compiler
``scenario.csv``        the exported scenario (t, com, load, psr; SI)
``export.json``         law, parameters, method, step, accuracy, versions
======================  ==========================================================

``format="fmu"`` writes ``eha_<law>.fmu`` (FMI 3.0 Model Exchange, see
:mod:`.fmu`), ``scenario.csv`` and ``export.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from .._params import load_toml
from ..eha import EHA, EHAParams, seed_scenario
from ..io import check_outputs, jsonable, output_dir, versions
from ..metrics import nrmse
from . import fixed_step as fs
from ._signals import INPUTS, STATE_UNITS
from ._signals import OUTPUTS as SIGNAL_OUT
from .harness import build_harness, run_harness

__all__ = [
    "export",
    "ExportResult",
    "H_DOC",
    "FORMATS",
    "load_params_file",
    "scenario_csv",
]

#: documented step of the C export [s] (accuracy measured at export time)
H_DOC = 2e-3
FORMATS = ("c", "fmu")
OUTPUTS = tuple(SIGNAL_OUT)
_C_FILES = ("eha_model.c", "eha_model.h", "eha.h", "eha.c", "harness.c", "Makefile")


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export` wrote: directory, file names and the record."""

    out: Path
    files: tuple[str, ...]
    info: dict

    def __repr__(self):
        return f"ExportResult({str(self.out)!r}, files={list(self.files)})"


def load_params_file(path) -> tuple[EHAParams, dict]:
    """EHA parameters and valve-law overrides from a TOML file.

    The file holds an ``[eha]`` table and/or a ``[valve]`` table of the
    law's parameters; a file without either is read as bare EHA parameters
    (the format of ``ehsvctl params --save``).
    """
    data = load_toml(path)
    if "eha" not in data and "valve" not in data:
        return EHAParams.from_dict(data, where=f" in {path}"), {}
    unknown = sorted(set(data) - {"eha", "valve"})
    if unknown:
        raise ValueError(f"{path}: unknown table(s) {', '.join(unknown)}; allowed: eha, valve")
    for key in ("eha", "valve"):
        if key in data and not isinstance(data[key], dict):
            raise ValueError(f"{path}: [{key}] must be a table of key = value pairs")
    return EHAParams.from_dict(data.get("eha", {}), where=f" in {path}"), dict(
        data.get("valve", {})
    )


def scenario_csv(scenario) -> str:
    """The scenario as CSV ``t,com,load,psr`` (SI): a step is a time given twice."""
    times = sorted({0.0, *scenario.switch_times, scenario.t_end})
    lines = ["t,com,load,psr"]
    for k, t in enumerate(times):
        after = scenario.inputs_at(t)
        if 0 < k < len(times) - 1:
            before = scenario.inputs_at(np.nextafter(t, -np.inf))
            lines.append(_row(t, before))
        lines.append(_row(t, after))
    return "\n".join(lines) + "\n"


def _row(t, ins) -> str:
    return ",".join([repr(float(t))] + [repr(float(ins[k])) for k in ("com", "load", "psr")])


# -- C --------------------------------------------------------------------------------------
def _functions(eha, method, n_newton) -> list[ca.Function]:
    m = eha.dae("closed")
    x, u = m.x, m.u
    x0, load0, psr0 = (ca.SX.sym(n) for n in ("x0", "load0", "psr0"))
    init = _initial_state_expr(eha, x0, load0, psr0)
    y = ca.vertcat(*[m.outputs[k] for k in OUTPUTS])
    return [
        fs.step_function(eha, method, n_newton, name="eha_step"),
        ca.Function("eha_out", [x, u], [y], ["x", "u"], ["y"]),
        ca.Function("eha_ode", [x, u], [m.ode], ["x", "u"], ["xdot"]),
        ca.Function("eha_jac", [x, u], [ca.jacobian(m.ode, x)], ["x", "u"], ["J"]),
        ca.Function("eha_init", [x0, load0, psr0], [init], ["x0", "load0", "psr0"], ["x"]),
    ]


def _initial_state_expr(eha, x0, load0, psr0):
    """Symbolic ``EHA.initial_state`` for explicit laws (rest at x0, valve at null)."""
    p = eha.params
    phys = [0.0, 0.0, 0.0, x0, 0.0, x0]
    if p.compressible:
        phys.append(ca.fmin(ca.fmax(load0 / p.area, -psr0), psr0))
    return ca.vertcat(*phys) / ca.DM(eha.x_scale())


def _rows(vec, table):
    return [f" *   {vec}[{k}] {n:<5} [{u}]  {d}" for k, (n, (u, d)) in enumerate(table.items())]


def _header(eha, fns, method, n_newton, h, accuracy) -> str:
    m = eha.dae("closed")
    sz_w = max(f.sz_w() for f in fns)
    sz_iw = max(f.sz_iw() for f in fns)
    scale = ", ".join(f"{s:.17g}" for s in eha.x_scale())
    rows_in = _rows("u", INPUTS)
    rows_out = _rows("y", SIGNAL_OUT)
    rows_x = [
        f" *   x[{k}] {n:<7} physical [{STATE_UNITS[n]}] = {s:.6g} * x[{k}]"
        for k, (n, s) in enumerate(zip(m.state_names, eha.x_scale(), strict=True))
    ]
    rows_p = [
        f" *   {r['name']:<16} = {getattr(eha.params, r['name']):<12.6g} {r['unit']:<9} {r['doc']}"
        for r in EHAParams.describe()
    ]
    rows_p += [
        f" *   valve.{r['name']:<10} = {getattr(eha.valve.params, r['name']):<12.6g} "
        f"{r['unit']:<9} {r['doc']}"
        for r in type(eha.valve.params).describe()
    ]
    names = ", ".join(f'"{n}"' for n in OUTPUTS)
    order = fs.METHODS[method]
    return f"""/* eha.h: ehsvctl EHA real-time model, valve law {eha.name}
 * (generated by ehsvctl {versions()["ehsvctl"]} with CasADi {versions()["casadi"]}; SI units)
 *
 * The closed-loop position-controlled EHA of docs/eha.md: servo-amplifier
 * i = sat(kp (com - x), i_rated), third-order EHSV, valve law {eha.name}, jack with
 * friction, end-stops and backlash{", compressible chambers" if eha.params.compressible else ""}.
 *
 * Inputs u[EHA_NU], held constant over each step:
{chr(10).join(rows_in)}
 * Outputs y[EHA_NY] (eha_outputs):
{chr(10).join(rows_out)}
 * States x[EHA_NX], scaled to O(1) (physical = EHA_X_SCALE[k] * x[k]):
{chr(10).join(rows_x)}
 * Parameters, compiled in (re-export with `ehsvctl export --params FILE` to change):
{chr(10).join(rows_p)}
 *
 * Step (eha_step_fixed): {method}, order {order}, L-stable, {n_newton} Newton iterations per
 * implicit stage on the exact Jacobian (no loop, no branch, no allocation: constant cost).
 * `resid` returns the max-norm of the last stage residual (scaled states); it is large
 * only in the one or two steps where the spool lands on its end-stop.
 * Documented step EHA_H_DOC = {h:g} s: on the exported scenario, x NRMSE
 * {accuracy["x_nrmse_pct"]:.4g} % of the x range against ehsvctl's adaptive CVODES run
 * (rtol 1e-9), max stage residual {accuracy["max_resid"]:.3g}.
 *
 * Build: cc -O2 -o harness harness.c eha.c eha_model.c -lm   (or: make)
 */
#ifndef EHSVCTL_EHA_H
#define EHSVCTL_EHA_H

#ifdef __cplusplus
extern "C" {{
#endif

#define EHA_NX {len(m.state_names)}
#define EHA_NU 3
#define EHA_NY {len(OUTPUTS)}
#define EHA_H_DOC {h!r}
#define EHA_SZ_W {max(sz_w, 1)}
#define EHA_SZ_IW {max(sz_iw, 1)}

static const double EHA_X_SCALE[EHA_NX] = {{{scale}}};
static const char* const EHA_OUTPUT_NAMES[EHA_NY] = {{{names}}};

/* Work memory of one model instance (no allocation in the calls). */
typedef struct {{
  double w[EHA_SZ_W];
  long long int iw[EHA_SZ_IW];
}} eha_work;

/* Scaled state at rest at jack position x0 [m], valve at null, load0 [N], psr0 [Pa] > 0.
 * Returns 0, or -1 for psr0 <= 0. */
int eha_initial_state(double x[EHA_NX], double x0, double load0, double psr0, eha_work* wk);

/* Advance x by one step h [s] with inputs u held. Returns 0, -2 if the new state is not
 * finite (x is then left unchanged); *resid (may be NULL) as described above. */
int eha_step_fixed(double x[EHA_NX], const double u[EHA_NU], double h, eha_work* wk,
                   double* resid);

/* Outputs y at state x and inputs u. */
int eha_outputs(const double x[EHA_NX], const double u[EHA_NU], eha_work* wk,
                double y[EHA_NY]);

/* d x / dt (scaled states), for users' own integrators; eha_jac in eha_model.h gives
 * its Jacobian. */
int eha_derivatives(const double x[EHA_NX], const double u[EHA_NU], eha_work* wk,
                    double xdot[EHA_NX]);

#ifdef __cplusplus
}}
#endif
#endif
"""


_MAKEFILE = """# Build the EHA harness with the system C compiler: make [CC=gcc] [CFLAGS=-O2]
CC ?= cc
CFLAGS ?= -O2
harness: harness.c eha.c eha_model.c eha.h eha_model.h
\t$(CC) $(CFLAGS) -o harness harness.c eha.c eha_model.c -lm
clean:
\trm -f harness
"""


def _write_c(tmp: Path, eha, fns, method, n_newton, h, accuracy):
    cg = ca.CodeGenerator("eha_model.c", {"with_header": True})
    for f in fns:
        cg.add(f)
    cg.generate(str(tmp) + "/")
    # the work struct holds casadi_int as long long (CasADi's default)
    if "long long int" not in (tmp / "eha_model.h").read_text():
        raise RuntimeError("internal error: CasADi's casadi_int is not long long int")
    (tmp / "eha.h").write_text(_header(eha, fns, method, n_newton, h, accuracy))
    src = resources.files("ehsvctl.twin") / "csrc"
    for name in ("eha.c", "harness.c"):
        (tmp / name).write_text((src / name).read_text())
    (tmp / "Makefile").write_text(_MAKEFILE)


def accuracy(eha, scenario, h, method="sdirk2", n_newton=2, reference=None) -> dict:
    """x NRMSE [%] of the fixed-step run against a tight adaptive run, and the
    max stage residual (CasADi evaluation of the exported step)."""
    ref = reference or eha.simulate(scenario, dt=1e-4, rtol=1e-9, atol=1e-11)
    run = fs.simulate_fixed(eha, scenario, h, method, n_newton)
    out = {"h": h, "max_resid": run.max_resid}
    for k in ("x", "v", "p12"):
        out[f"{k}_nrmse_pct"] = nrmse(run[k], np.interp(run.t, ref.t, ref[k]))
    return out


# -- the entry point --------------------------------------------------------------------------
def export(
    law: str = "C5",
    format: str = "c",
    out=None,
    params=None,
    valve_params: dict | None = None,
    scenario=None,
    h: float = H_DOC,
    method: str = "sdirk2",
    n_newton: int = 2,
    build: bool = False,
    check: bool = False,
    force: bool = False,
) -> ExportResult:
    """Export the EHA with valve law ``law`` for real-time use.

    Parameters
    ----------
    law : str
        Any explicit valve law (``linear, A, C1, C2, C3, C5``; C1-C3 only
        incompressible).
    format : {"c", "fmu"}
    out : path
        Output directory (files replaced only with ``force``).
    params : EHAParams or path, optional
        EHA parameters, or a TOML file (:func:`load_params_file`).
    valve_params : dict, optional
        Valve-law parameter overrides.
    scenario : Scenario or path, optional
        The scenario written as ``scenario.csv`` and used for the accuracy
        record (default: the seed's).
    h : float
        Documented fixed step of the C export [s].
    method, n_newton
        The fixed-step method (:mod:`.fixed_step`).
    build : bool
        C: compile ``harness`` with the system compiler (ValueError if none).
    check : bool
        C: build, replay ``scenario.csv`` and score it against
        ``eha.simulate``; FMU: ``validate_fmu`` and an FMPy run scored the
        same way.  The scores go to ``export.json`` under ``"check"``.
    force : bool
        Replace existing files.

    Returns
    -------
    ExportResult
    """
    from ..eha import Scenario

    if format not in FORMATS:
        raise ValueError(f"format={format!r}; allowed: {', '.join(FORMATS)}")
    if out is None:
        raise ValueError("export needs an output directory (out=...)")
    if isinstance(params, (str, Path)):
        params, file_valve = load_params_file(params)
        valve_params = {**file_valve, **(valve_params or {})}
    eha = EHA(law, params=params, valve_params=valve_params)
    if isinstance(scenario, (str, Path)):
        scenario = Scenario.from_toml(scenario)
    scenario = scenario or seed_scenario()
    if not (np.isfinite(h) and 0 < h <= 0.1):
        raise ValueError(f"step h={h!r} s; allowed range (0, 0.1] s")
    fs.step_function(eha, method, n_newton)  # validates law, method, n_newton early
    names: tuple[str, ...]
    if format == "c":
        names = (*_C_FILES, "scenario.csv", "export.json")
        names += ("harness",) if (build or check) else ()
    else:
        names = (f"eha_{eha.name}.fmu", "scenario.csv", "export.json")
    check_outputs(out, names, force)  # before any work
    acc = accuracy(eha, scenario, h, method, n_newton)
    info = dict(
        law=eha.name,
        format=format,
        eha_params=jsonable(eha.params),
        valve_params=jsonable(eha.valve.params),
        scenario=jsonable(scenario),
        versions=versions(),
    )
    if format == "c":
        info.update(method=method, n_newton=n_newton, h=h, accuracy=acc)
        with output_dir(out, names, force=force) as tmp:
            _write_c(tmp, eha, _functions(eha, method, n_newton), method, n_newton, h, acc)
            (tmp / "scenario.csv").write_text(scenario_csv(scenario))
            if build or check:
                exe = build_harness(tmp)
            if check:
                df, summary = run_harness(exe, tmp / "scenario.csv", h, scenario.x0)
                info["check"] = dict(_compare(df, eha, scenario, h), harness=summary)
            _finish(tmp, info, names)
    else:
        from . import fmu

        fmu.fmi_headers()  # FMPy present, before any work
        fmu_name = names[0]
        with output_dir(out, names, force=force) as tmp:
            info.update(fmu.build_fmu(eha, tmp / fmu_name, scenario))
            (tmp / "scenario.csv").write_text(scenario_csv(scenario))
            if check:
                info["check"] = fmu.check_fmu(tmp / fmu_name, eha, scenario)
            _finish(tmp, info, names)
    return ExportResult(Path(out), names, info)


def _compare(df, eha, scenario, h) -> dict:
    """NRMSE [%] of a harness trajectory against ``eha.simulate`` on the same grid."""
    ref = eha.simulate(scenario, dt=h)
    if len(df) != len(ref.t) or not np.allclose(df["t"], ref.t, atol=1e-9):
        raise RuntimeError("internal error: the harness grid differs from ehsvctl's")
    return {f"{k}_nrmse_pct": nrmse(df[k].to_numpy(), ref[k]) for k in ("x", "v", "xs", "p12")}


def _finish(tmp, info, names):
    info["files"] = list(names)
    (tmp / "export.json").write_text(json.dumps(jsonable(info), indent=2) + "\n")
