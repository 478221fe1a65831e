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
from pathlib import Path

import numpy as np

from .._params import load_toml
from .._progress import stages
from ..eha import EHA, EHAParams, Scenario, seed_scenario
from ..io import jsonable, output_dir, reserve, versions
from ..metrics import nrmse
from . import ccode
from . import fixed_step as fs
from .export_checks import CHECK_TOL, judge, tolerances  # re-exported: public here too
from .harness import build_harness, run_harness
from .replay import scenario_csv, scenario_rows  # moved there; public here too

__all__ = [
    "export",
    "ExportResult",
    "H_DOC",
    "FORMATS",
    "load_params_file",
    "scenario_csv",
    "scenario_rows",
    "CHECK_TOL",
    "ExportCheckFailed",
    "judge",
]

#: documented step of the C export [s] (accuracy measured at export time)
H_DOC = 2e-3
FORMATS = ("c", "fmu")


class ExportCheckFailed(ValueError):
    """``export(check=True)``: the exported model misses ehsvctl's trajectory by
    more than the tolerances (:data:`CHECK_TOL`).  The files are written (their
    ``export.json`` records the failed check); ``result`` is the
    :class:`ExportResult`."""

    def __init__(self, message: str, result: ExportResult):
        super().__init__(message)
        self.result = result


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
    out: str | Path | None = None,
    params: EHAParams | str | Path | None = None,
    valve_params: dict | None = None,
    scenario: Scenario | str | Path | None = None,
    h: float = H_DOC,
    method: str = "sdirk2",
    n_newton: int = 2,
    build: bool = False,
    check: bool = False,
    force: bool = False,
    progress: bool | None = False,
    tol: dict | None = None,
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
        same way, plus the project's reference-style C importer when a C
        compiler is present.  The scores, the tolerances and ``passed`` go to
        ``export.json`` under ``"check"``; beyond the tolerances
        :class:`ExportCheckFailed` (a ValueError) is raised after the files
        are written.
    progress : bool
        Show the steps (accuracy runs, code, compilation, check) on stderr.
    force : bool
        Replace existing files.
    tol : dict, optional
        Check tolerances (NRMSE %, by signal ``x, v, xs, p12``) replacing
        those of :data:`CHECK_TOL`.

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
        from .faults import unused_faults

        path, scenario = scenario, Scenario.from_toml(scenario)
        unused_faults(path, "ehsvctl export")
    scenario = scenario or seed_scenario()
    if not (np.isfinite(h) and 0 < h <= 0.1):
        raise ValueError(f"step h={h!r} s; allowed range (0, 0.1] s")
    tol = tolerances(format, tol)
    fs.step_function(eha, method, n_newton)  # validates law, method, n_newton early
    names: tuple[str, ...]
    if format == "c":
        names = (*ccode.C_FILES, "scenario.csv", "export.json")
        names += ("harness",) if (build or check) else ()
    else:
        names = (f"eha_{eha.name}.fmu", "scenario.csv", "export.json")
    if format == "fmu":
        from . import fmu

        fmu.fmi_headers()  # FMPy present, before any work
    with reserve(out, names, force):  # OUT checked and held before any work
        steps = stages(_steps(format, build, check), f"ehsvctl export: {format}", progress)
        info = _write(
            eha, format, out, names, scenario, h, method, n_newton, build, check, force, steps,
            tol,
        )  # fmt: skip
    res = ExportResult(Path(out), names, info)
    if check and not info["check"]["passed"]:
        c = info["check"]
        why = c.get("error") or ", ".join(c["failed"])
        raise ExportCheckFailed(
            f"export check failed: {why} ({c['against']}; tolerances in docs/export.md); "
            f"files kept in {out}, see export.json 'check'",
            res,
        )
    return res


def _steps(format, build, check) -> list[str]:
    """The export's steps, for the progress bar."""
    if format == "c":
        return ["accuracy", "C code", *(["compile"] if build or check else []),
                *(["check run"] if check else [])]  # fmt: skip
    return ["accuracy", "FMU", *(["check run"] if check else [])]


def _write(
    eha, format, out, names, scenario, h, method, n_newton, build, check, force, steps, tol
):
    next(steps)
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
            next(steps)
            ccode.write_c(tmp, ccode.parametric_point(eha), method, n_newton, h, acc)
            (tmp / "scenario.csv").write_text(scenario_csv(scenario))
            if build or check:
                next(steps)
                exe = build_harness(tmp)
            if check:
                next(steps)
                info["check"] = _check_c(exe, tmp / "scenario.csv", eha, scenario, h, tol)
            _finish(tmp, info, names)
    else:
        from . import fmu

        fmu_name = names[0]
        with output_dir(out, names, force=force) as tmp:
            next(steps)
            info.update(fmu.build_fmu(eha, tmp / fmu_name, scenario))
            (tmp / "scenario.csv").write_text(scenario_csv(scenario))
            if check:
                next(steps)
                info["check"] = fmu.check_fmu(tmp / fmu_name, eha, scenario, tol=tol)
            _finish(tmp, info, names)
    next(steps, None)  # closes the bar
    return info


def _check_c(exe, csv, eha, scenario, h, tol) -> dict:
    """The C check record: scores, tolerances, ``passed`` (and ``failed``/``error``)."""
    rec: dict = dict(against=f"C harness at h = {h:g} s against ehsvctl", tolerances=tol)
    try:
        df, summary = run_harness(exe, csv, h, scenario.x0)
    except RuntimeError as exc:  # a step went non-finite: the export fails its check
        return dict(rec, passed=False, error=str(exc))
    rec.update(_compare(df, eha, scenario, h), harness=summary)
    rec["failed"] = judge(rec, tol)
    rec["passed"] = not rec["failed"]
    return rec


def _compare(df, eha, scenario, h) -> dict:
    """NRMSE [%] of a harness trajectory against ``eha.simulate`` on the same grid."""
    ref = eha.simulate(scenario, dt=h)
    if len(df) != len(ref.t) or not np.allclose(df["t"], ref.t, atol=1e-9):
        raise RuntimeError("internal error: the harness grid differs from ehsvctl's")
    return {f"{k}_nrmse_pct": nrmse(df[k].to_numpy(), ref[k]) for k in ("x", "v", "xs", "p12")}


def _finish(tmp, info, names):
    info["files"] = list(names)
    (tmp / "export.json").write_text(json.dumps(jsonable(info), indent=2) + "\n")
