"""`ehsvctl tune`: position-loop gain under GM/PM specs over an envelope."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import click

from ._common import (
    allow_invalid_option,
    main_group,
    max_time_option,
    parse_models,
    provenance,
    report_invalid,
)

if TYPE_CHECKING:
    from ..linear.tune import Envelope


def _specs(gm: float | None, pm: float | None, tune: dict[str, Any]) -> tuple[float, float]:
    return (
        gm if gm is not None else tune.get("gm", 6.0),
        pm if pm is not None else tune.get("pm", 45.0),
    )


def _envelope(envelope: Envelope | None, models: str | None) -> Envelope:
    from ..linear.tune import Envelope

    env = envelope or Envelope()
    if models:
        import dataclasses

        env = dataclasses.replace(env, models=parse_models(models))
    return env


params_option = click.option(
    "--params",
    "params_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="TOML file: [eha] parameters, optional [envelope], [tune].",
)
gm_option = click.option(
    "--gm", type=float, default=None, help="Minimum gain margin [dB] (default 6)."
)
pm_option = click.option(
    "--pm", type=float, default=None, help="Minimum phase margin [deg] (default 45)."
)
models_opt = click.option(
    "--models", default=None, help="Comma-separated valve laws of the envelope (default C5,HF)."
)
friction_option = click.option(
    "--friction",
    type=click.Choice(["viscous", "regularised"]),
    default="viscous",
    show_default=True,
    help="Dry friction at hold points: viscous part only, or the exact regularised (stick) slope.",
)


@main_group.command("tune")
@params_option
@gm_option
@pm_option
@models_opt
@friction_option
@click.option(
    "--no-verify",
    is_flag=True,
    default=False,
    help="Skip the nonlinear seed-scenario verification.",
)
@click.option("--json", "as_json", is_flag=True, default=False, help="Print JSON.")
@allow_invalid_option
@max_time_option
def tune_cmd(
    params_file: str | None,
    gm: float | None,
    pm: float | None,
    models: str | None,
    friction: str,
    no_verify: bool,
    as_json: bool,
    allow_invalid: bool,
) -> None:
    """Pick the servo gain kp [A/m] maximising bandwidth with GM/PM held everywhere.

    Prints the gain, the binding operating point, margins at every point and
    the tracking NRMSE/overshoot of the seed scenario at the tuned gain.
    """
    from ..linear.config import load_config
    from ..linear.tune import check_specs, tune_gain

    params, envelope, tune = load_config(params_file)
    gm, pm = check_specs(*_specs(gm, pm, tune))
    res = tune_gain(
        params,
        envelope=_envelope(envelope, models),
        gm=gm,
        pm=pm,
        friction=friction,
        verify=not no_verify,
    )
    if as_json:
        run = provenance(dict(params=params_file))
        click.echo(
            json.dumps(dict(res.to_dict(), params_file=params_file, invocation=run), indent=2)
        )
        report_invalid(res.invalid, allow_invalid)
        return
    b = res.binding
    click.echo(
        f"tuned kp = {res.gain:.4g} A/m (kp0 = {res.kp0:.4g} A/m; "
        f"GM >= {gm:g} dB, PM >= {pm:g} deg)"
    )
    click.echo(
        f"binding point: {b['model']} P_SR={b['psr'] / 1e6:g} MPa "
        f"F_R={b['load']:.0f} N v={b['v']:.3g} m/s ({b['limit_by']}): "
        f"GM {b['gm_db']:.2f} dB, PM {b['pm_deg']:.2f} deg"
    )
    df = res.to_pandas()
    cols = [
        "model",
        "psr",
        "load",
        "v",
        "gm_db",
        "pm_deg",
        "wcg",
        "wcp",
        "bandwidth",
        "kp_max",
        "limit_by",
    ]
    click.echo(df[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for model, v in res.verification.items():
        if "error" in v:
            click.echo(f"seed scenario {model}: simulation failed: {v['error']}")
            continue
        click.echo(
            f"seed scenario {model}: tracking NRMSE {v['tracking_nrmse']:.3g} %, "
            f"first-step overshoot {v['overshoot_pct']:.3g} %"
        )
    report_invalid(res.invalid, allow_invalid)
