"""`ehsvctl monitor`: a compact-law twin watching a (faulty) plant's residuals."""

from __future__ import annotations

import json

import click

from ._common import force_option, main_group, max_time_option, progress_option


@main_group.command("monitor")
@click.option("--plant", default="HF", show_default=True, help="Valve law of the plant.")
@click.option("--twin", default="C5", show_default=True, help="Valve law of the twin.")
@click.option(
    "--scenario",
    "scenario_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="Scenario TOML (default: seed section 7); its [[fault]] tables are injected too.",
)
@click.option(
    "--fault",
    "fault_specs",
    multiple=True,
    help="NAME:SEVERITY@ONSET, repeatable (e.g. tm_gain:0.5@0.3); names: leakage, "
    "friction, tm_gain, null_bias, supply_loss, sensor_bias (docs/monitor.md).",
)
@click.option(
    "--dp/--no-dp",
    "use_dp",
    default=True,
    show_default=True,
    help="Use the measured load pressure dP for the load ratio (else the twin's).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option(
    "--identify",
    is_flag=True,
    help="After an alarm, fit the candidate faults' severities (95 % intervals) and rank "
    "them; JSON: identified {name, severity, ci} and ranking.",
)
@click.option(
    "--out",
    "out",
    default=None,
    type=click.Path(file_okay=False),
    help="Write monitor.json, residuals.csv, residuals.png, report.md here.",
)
@force_option
@progress_option
@max_time_option
def monitor_cmd(
    plant: str,
    twin: str,
    scenario_file: str | None,
    fault_specs: tuple[str, ...],
    use_dp: bool,
    as_json: bool,
    identify: bool,
    out: str | None,
    force: bool,
    progress: bool | None,
) -> None:
    """Inject faults into the PLANT and watch it with the TWIN's residuals.

    The twin runs on the plant's measured inputs (command, load, system supply
    pressure); its flow, hold-current and sensor residuals are compared with
    bands calibrated on nominal runs of the calibration scenario family
    (docs/monitor.md).  Prints the alarm, its time, the channel and the
    isolated fault (or the candidates).
    """
    from ..eha import Scenario
    from ..io import reserve
    from ..twin import faults as flt
    from ..twin.monitor import MonitorResult, MonitorSettings, calibrate, monitor
    from ..twin.monitor_report import OUTPUT_NAMES, save_monitor

    scenario = Scenario.from_toml(scenario_file) if scenario_file else None
    faults = flt.parse_faults(fault_specs)
    if scenario_file:
        faults = flt.faults_from_toml(scenario_file) + faults

    def run() -> MonitorResult:
        cal = calibrate(plant, twin, settings=MonitorSettings(use_dp=use_dp), progress=progress)
        return monitor(plant, twin, scenario, faults, calibration=cal, identify=identify)

    if out is not None:
        with reserve(out, OUTPUT_NAMES, force):
            res = run()
            save_monitor(res, out, force=force)
    else:
        res = run()
    d = res.to_dict()
    if as_json:
        click.echo(json.dumps({k: d[k] for k in d if k != "threshold"}))
        return
    if res.alarm:
        what = res.isolated or (" or ".join(res.candidates) if res.candidates else "not isolated")
        click.echo(
            f"ALARM at t = {res.t_alarm:.3f} s on the {res.channel} residual"
            + (f" ({res.delay:.3f} s after the onset)" if res.delay is not None else "")
            + f": {what}"
        )
    else:
        click.echo("no alarm")
    for c in res.identification:
        if c.severity is None:
            click.echo(f"  {c.name}: no severity ({c.note})")
        else:
            lo, hi = c.ci
            click.echo(f"  {c.name}: severity {c.severity:.4g} (95 % CI {lo:.4g} .. {hi:.4g})")
    if out is not None:
        click.echo(f"report in {out}")
