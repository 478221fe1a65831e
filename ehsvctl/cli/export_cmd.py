"""`ehsvctl export`: the EHA as C code with a fixed-step step function, or as an FMU."""

from __future__ import annotations

import json

import click

from ._common import force_option, main_group, out_option, progress_option


@main_group.command("export")
@click.option("--law", default="C5", show_default=True, help="Explicit valve law to export.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["c", "fmu"]),
    default="c",
    show_default=True,
    help="c: CasADi C code, fixed-step step, documented header, harness; "
    "fmu: FMI 3.0 Model Exchange FMU.",
)
@out_option
@click.option(
    "--params",
    "params_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="TOML with [eha] and/or [valve] parameters (default: built-in).",
)
@click.option(
    "--scenario",
    "scenario_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="Scenario TOML written as scenario.csv and checked (default: seed section 7).",
)
@click.option(
    "--h", "h", default=2e-3, show_default=True, type=float, help="Documented C step [s]."
)
@click.option(
    "--method",
    type=click.Choice(["sdirk2", "euler"]),
    default="sdirk2",
    show_default=True,
    help="Fixed-step method of the C step function.",
)
@click.option("--build", is_flag=True, help="C: compile the harness with the system compiler.")
@click.option(
    "--check",
    is_flag=True,
    help="C: build and replay scenario.csv; FMU: FMPy validate_fmu and simulation, and "
    "the reference-style C importer; scored against ehsvctl's own trajectory "
    "(export.json 'check'); beyond the tolerances of docs/export.md: exit 2.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the export record as JSON.")
@force_option
@progress_option
def export_cmd(
    law: str,
    fmt: str,
    out: str,
    params_file: str | None,
    scenario_file: str | None,
    h: float,
    method: str,
    build: bool,
    check: bool,
    as_json: bool,
    force: bool,
    progress: bool | None,
) -> None:
    """Export the EHA with an explicit valve law for real-time use.

    C: eha_model.c/.h (CasADi), eha.h/eha.c (documented API), harness.c,
    Makefile, scenario.csv, export.json.  FMU: eha_<LAW>.fmu, scenario.csv,
    export.json.  See docs/export.md.
    """
    from ..twin.export import export

    res = export(
        law=law,
        format=fmt,
        out=out,
        params=params_file,
        scenario=scenario_file,
        h=h,
        method=method,
        build=build,
        check=check,
        force=force,
        progress=progress,
    )
    info = res.info
    if as_json:
        click.echo(json.dumps({k: info[k] for k in info if k != "scenario"}, indent=2))
        return
    click.echo(f"wrote {', '.join(res.files)} to {res.out}")
    if fmt == "c":
        acc = info["accuracy"]
        click.echo(
            f"step {method} h = {h:g} s: x NRMSE {acc['x_nrmse_pct']:.4f} % against CVODES "
            f"(rtol 1e-9), max stage residual {acc['max_resid']:.3g}"
        )
    else:
        msgs = info["validate_fmu"]
        click.echo("validate_fmu: " + ("passed" if not msgs else "; ".join(msgs)))
    if "check" in info:
        c = info["check"]
        scored = [("", c)]
        if isinstance(c.get("importer"), dict):
            scored.append(("C importer ", c["importer"]))
        for what, rec in scored:
            click.echo(
                f"check {what}against ehsvctl: NRMSE % "
                + ", ".join(f"{k} {rec[k + '_nrmse_pct']:.2g}" for k in ("x", "v", "xs", "p12"))
                + " (within the tolerances, docs/export.md)"
            )
