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
    friction_option,
    gm_option,
    models_opt,
    params_option,
    pm_option,
)


@main_group.command("report")
@out_option
@params_option
@gm_option
@pm_option
@models_opt
@friction_option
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
    force: bool,
    allow_invalid: bool,
) -> None:
    """Tune the loop and write DIR/report.html, DIR/report.md, DIR/margins.json.

    Figures (also shipped as PNGs in DIR): Bode of the binding loop with
    margins, root locus with the tuned gain, margin maps over the envelope,
    small-step responses linear versus nonlinear.
    """
    from ..io import reserve
    from ..linear.config import load_config
    from ..linear.report import REPORT_FILES, write_report
    from ..linear.tune import check_specs

    with reserve(out, REPORT_FILES, force):  # checked and locked before the work
        params, envelope, tune = load_config(params_file)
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
        )
    click.echo(
        f"wrote {out}/report.html, report.md, margins.json "
        f"(kp = {res.gain:.4g} A/m, {len(res.points)} operating points)"
    )
    report_invalid(res.invalid, allow_invalid, f" (written to {out}, flagged in margins.json)")
