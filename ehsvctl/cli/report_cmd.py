"""`ehsvctl report`: linearised stability report (HTML, Markdown, JSON, PNG)."""

from __future__ import annotations

import click

from ._common import (
    allow_invalid_option,
    force_option,
    main_group,
    max_time_option,
    out_option,
    provenance,
    report_invalid,
)
from .tune_cmd import (
    _envelope,
    _specs,
    design_options,
    friction_option,
    gm_option,
    models_opt,
    p_only_option,
    params_option,
    pm_option,
    progress_option,
    rigid_option,
)


@main_group.command("report")
@out_option
@params_option
@gm_option
@pm_option
@models_opt
@friction_option
@rigid_option
@p_only_option
@click.option(
    "--no-tune",
    "fixed",
    is_flag=True,
    default=False,
    help="Report the controller of --params (kp, k_pf, w_pf) as it is instead of tuning it.",
)
@progress_option
@force_option
@allow_invalid_option
@max_time_option
def report_cmd(
    out: str,
    params_file: str | None,
    gm: float | None,
    pm: float | None,
    models: str | None,
    friction: str,
    rigid: bool,
    p_only: bool,
    fixed: bool,
    progress: bool | None,
    force: bool,
    allow_invalid: bool,
) -> None:
    """Design the controller and write DIR/report.html, DIR/report.md, DIR/margins.json.

    On the compressible plant unless --rigid; the tuned controller beside the
    P-only one.  Figures (also PNGs in DIR): Bode of the binding loop with the
    hydraulic resonance, root locus, margin map over jack position x bulk
    modulus, nonlinear verification (small and large steps, seed scenario).
    """
    from ..io import reserve
    from ..linear.config import load_config
    from ..linear.report import REPORT_FILES, write_report
    from ..linear.tune import check_specs

    with reserve(out, REPORT_FILES, force):  # checked and locked before the work
        params, envelope, tune, valve_params = load_config(params_file)
        gm, pm = check_specs(*_specs(gm, pm, tune))
        _, res = write_report(
            out,
            params,
            params_file=params_file,
            gm=gm,
            pm=pm,
            envelope=_envelope(envelope, models),
            friction=friction,
            force=force,
            invocation=provenance(dict(params=params_file)),
            valve_params=valve_params,
            fixed=fixed,
            progress=progress,
            **design_options(rigid, p_only, tune),
        )
    c = res.controller
    pf = f", k_pf = {c['k_pf']:.4g} A/Pa, w_pf = {c['w_pf']:.4g} rad/s" if c["k_pf"] else ""
    click.echo(
        f"wrote {out}/report.html, report.md, margins.json ({res.plant} plant, "
        f"kp = {res.gain:.4g} A/m{pf}, {len(res.points)} operating points)"
    )
    report_invalid(res.invalid, allow_invalid, f" (written to {out}, flagged in margins.json)")
