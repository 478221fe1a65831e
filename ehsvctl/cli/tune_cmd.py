"""`ehsvctl tune`: servo controller (kp, pressure feedback) under GM/PM specs over an envelope."""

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
    from ..linear.tune import Envelope, TuneResult


def _specs(gm: float | None, pm: float | None, tune: dict[str, Any]) -> tuple[float, float]:
    """The specs: options win over [tune]; a [tune] value out of range names its table."""
    from ..linear.tune import check_specs

    from_toml = (
        tune.get("gm", 6.0) if gm is None else 6.0,
        tune.get("pm", 45.0) if pm is None else 45.0,
    )
    try:
        check_specs(*from_toml)
    except ValueError as exc:
        raise ValueError(f"[tune] {exc}") from None
    return (from_toml[0] if gm is None else gm, from_toml[1] if pm is None else pm)


def _envelope(envelope: Envelope | None, models: str | None) -> Envelope:
    from ..linear.tune import Envelope

    env = envelope or Envelope()
    if models:
        import dataclasses

        env = dataclasses.replace(env, models=parse_models(models))
    return env


def design_options(rigid: bool, p_only: bool, tune: dict[str, Any]) -> dict[str, Any]:
    """tune_gain keywords from the CLI flags and the [tune] table (flags win)."""
    plant = "rigid" if rigid or tune.get("compressible", True) is False else "compressible"
    pf = not p_only and tune.get("pressure_feedback", True)
    out: dict[str, Any] = dict(plant=plant, pressure_feedback=bool(pf))
    if "corner_range" in tune:
        out["corner_range"] = tuple(tune["corner_range"])
    if "hf_presets" in tune:
        out["hf_presets"] = tuple(tune["hf_presets"])
    return out


params_option = click.option(
    "--params",
    "params_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="TOML file: [eha] parameters, optional [envelope], [tune], [valve.<law>].",
)
# the ranges of linear.tune.check_specs, in the CLI's voice (the option is named)
gm_option = click.option(
    "--gm",
    type=click.FloatRange(0.0, 60.0, max_open=True),
    default=None,
    help="Minimum gain margin [dB] (default 6).",
)
pm_option = click.option(
    "--pm",
    type=click.FloatRange(0.0, 90.0, max_open=True),
    default=None,
    help="Minimum phase margin [deg] (default 45; a type-1 loop never reaches 90).",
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
rigid_option = click.option(
    "--rigid",
    is_flag=True,
    default=False,
    help="Design on the rigid-oil (incompressible) plant instead of the compressible one.",
)
p_only_option = click.option(
    "--p-only",
    is_flag=True,
    default=False,
    help="Proportional control only (no pressure feedback).",
)
progress_option = click.option(
    "--progress/--no-progress",
    default=None,
    help="Progress bar on stderr (default: when stderr is a terminal).",
)


def _fmt(v: float | None, spec: str = ".4g") -> str:
    return "-" if v is None else format(v, spec)


#: rows the summary prints (those closest to a spec); --table prints all
SHORT_ROWS = 10

#: units of the envelope table's columns (`tune --csv`; SI, "-" for labels)
TABLE_UNITS = dict(
    model="-", preset="-", x="m", com="m", err="m", psr="Pa", load="N", v="m/s",
    load_fraction="1", beta="Pa", beta_fraction="1", gm_db="dB", pm_deg="deg",
    wcg="rad/s", wcp="rad/s", bandwidth="rad/s", stable="-", gm_u_db="dB", pm_u_deg="deg",
    gm_p_db="dB", pm_p_deg="deg", disk_margin="1", disk_gm_db="dB", disk_pm_deg="deg",
    wh="rad/s", zeta_h="1", kv="1/s", kv_bound="1/s", flags="-", kp_max="A/m", limit_by="-",
)  # fmt: skip


def _slack(r: dict, gm: float, pm: float) -> float:
    """The smallest margin over the specs at a row (dB or deg; inf/None: no limit)."""
    keys = [("gm_db", gm), ("pm_deg", pm), ("gm_u_db", gm), ("pm_u_deg", pm)]
    keys += [("gm_p_db", gm), ("pm_p_deg", pm)]
    vals = [r[k] - spec for k, spec in keys if r.get(k) is not None]
    return min(vals) if vals else float("inf")


def table_frame(res: TuneResult) -> Any:
    """Every envelope row (SI), in the columns of :data:`TABLE_UNITS`."""
    df = res.to_pandas()
    return df[[c for c in TABLE_UNITS if c in df.columns]]


def write_table(res: TuneResult, path: str, force: bool) -> None:
    """``--csv``: plain CSV and its CSVW units sidecar (``-``: CSV on stdout)."""
    df = table_frame(res)
    if path == "-":
        click.echo(df.to_csv(index=False, float_format="%.9g"), nl=False)
        return
    from ..io import save_csv

    save_csv(path, df, {c: TABLE_UNITS[c] for c in df.columns}, force=force, float_format="%.9g")


def echo_summary(res: TuneResult, table: bool = False) -> None:
    """The text report of a TuneResult: summary, then the rows closest to a spec
    (every row with ``table``)."""
    c, p = res.controller, res.p_only
    plant = f"{res.plant} plant" + (
        " (chamber volumes by position, bulk modulus)"
        if res.plant == "compressible"
        else " (incompressible oil)"
    )
    click.echo(
        f"plant: {plant}; {len(res.points)} envelope points; "
        f"GM >= {res.gm_spec:g} dB, PM >= {res.pm_spec:g} deg at every break point"
    )
    pf = f", k_pf = {c['k_pf']:.4g} A/Pa, w_pf = {c['w_pf']:.4g} rad/s" if c["k_pf"] else ""
    click.echo(f"tuned controller: kp = {c['kp']:.4g} A/m{pf} (kp0 = {res.kp0:.4g} A/m)")
    worst = min(r["bandwidth"] for r in res.points)
    pw = p["worst_bandwidth"]
    click.echo(
        f"P only: kp = {p['controller']['kp']:.4g} A/m, worst-case bandwidth "
        f"{pw:.4g} rad/s; tuned: {worst:.4g} rad/s ({worst / pw:.3g}x)"
    )
    b = res.binding
    preset = f" ({b['preset']})" if b.get("preset") else ""
    click.echo(
        f"binding point: {b['model']}{preset} P_SR={b['psr'] / 1e6:g} MPa F_R={b['load']:.0f} N "
        f"v={b['v'] * 1e3:.3g} mm/s x_J={b['x'] * 1e3:.3g} mm (command {b['com'] * 1e3:.4g} mm) "
        f"beta={b['beta'] / 1e9:.3g} GPa ({b['limit_by']}): "
        f"GM {b['gm_db']:.2f} dB, PM {b['pm_deg']:.2f} deg, "
        f"input GM {b['gm_u_db']:.2f} dB, PM {b['pm_u_deg']:.2f} deg, "
        + (
            f"pressure loop GM {b['gm_p_db']:.2f} dB, PM {b['pm_p_deg']:.2f} deg, "
            if c["k_pf"]
            else ""
        )
        + f"disk margin {b['disk_margin']:.3g}"
    )
    if res.plant == "compressible":
        click.echo(
            f"hydraulic mode there: w_h = {b['wh']:.4g} rad/s ({b['wh'] / 6.2832:.3g} Hz), "
            f"zeta_h = {b['zeta_h']:.3g}; K_v = {b['kv']:.3g} 1/s against "
            f"2 zeta_h w_h = {b['kv_bound']:.3g} 1/s"
        )
    df = res.to_pandas()
    n = len(df)
    if not table and n > SHORT_ROWS:
        slack = [_slack(r, res.gm_spec, res.pm_spec) for r in res.points]
        keep = sorted(range(n), key=lambda j: slack[j])[:SHORT_ROWS]
        df = df.iloc[sorted(keep)]
        what = (
            f"the {SHORT_ROWS} of {n} envelope points closest to a spec (--table prints "
            "every point, --csv FILE writes them)"
        )
    else:
        what = "every envelope point"
    df["v"] = df["v"] * 1e3
    df["com"] = df["com"] * 1e3
    df["x"] = df["x"] * 1e3
    df["psr"] = df["psr"] / 1e6
    cols = [
        "model",
        "x",
        "com",
        "psr",
        "load",
        "v",
        "beta_fraction",
        "gm_db",
        "pm_deg",
        "gm_u_db",
        "pm_u_deg",
        "disk_margin",
        "bandwidth",
        "wh",
        "zeta_h",
        "kv",
        "kp_max",
        "limit_by",
    ]
    head = {
        "x": "x_J[mm]",
        "com": "com[mm]",
        "psr": "P_SR[MPa]",
        "load": "F_R[N]",
        "v": "v[mm/s]",
        "beta_fraction": "beta/nom",
        "bandwidth": "bw[rad/s]",
        "wh": "w_h[rad/s]",
    }
    if any(r.get("preset") for r in res.points):
        cols.insert(1, "preset")
    for why in res.at_bounds:
        click.echo(f"search bound reached: {why}")
    click.echo(
        f"{what}, tuned controller, {res.plant} plant (x_J the jack position, "
        "com the command holding it):"
    )
    click.echo(df[cols].rename(columns=head).to_string(index=False, float_format=_fmt))
    for label, ver in (("tuned", res.verification), ("P only", p.get("verification", {}))):
        for model, v in ver.items():
            s = v["seed"]
            if "error" in s:
                click.echo(f"{label} {model}: seed scenario failed: {s['error']}")
                continue
            steps = ", ".join(
                f"{n.replace('_', ' ')} overshoot {v[n]['overshoot_pct']:.3g} %"
                + (" decays" if v[n]["decay"]["decays"] else " DOES NOT DECAY")
                for n in ("small_step", "large_step")
                if "error" not in v[n]
            )
            click.echo(
                f"{label} {model} ({res.plant}): seed tracking NRMSE "
                f"{s['tracking_nrmse']:.3g} %, first-step overshoot "
                f"{s['overshoot_pct']:.3g} %; {steps}"
            )


def save_params(res: TuneResult, path: str, force: bool = False) -> None:
    """Write the tuned actuator as a complete [eha] TOML (never over an existing file):
    the controller, and the plant it was designed on (``compressible``, nominal ``beta``)."""
    res.params.to_toml(path, force=force)


@main_group.command("tune")
@params_option
@gm_option
@pm_option
@models_opt
@friction_option
@rigid_option
@p_only_option
@click.option(
    "--no-verify",
    is_flag=True,
    default=False,
    help="Skip the nonlinear verification (seed scenario, small and large steps).",
)
@click.option("--json", "as_json", is_flag=True, default=False, help="Print JSON.")
@click.option(
    "--save",
    "save_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="Write the tuned actuator as a complete [eha] TOML (for bench/report --params).",
)
@click.option(
    "--csv",
    "csv_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="Write every envelope row (SI) to this CSV file, its units in the CSVW "
    "sidecar FILE-metadata.json ('-': the CSV on stdout).",
)
@click.option(
    "--table",
    is_flag=True,
    default=False,
    help=f"Print every envelope row (default: the {SHORT_ROWS} closest to a spec).",
)
@click.option(
    "--force", is_flag=True, default=False, help="Replace an existing --save or --csv file."
)
@progress_option
@allow_invalid_option
@max_time_option
def tune_cmd(
    params_file: str | None,
    gm: float | None,
    pm: float | None,
    models: str | None,
    friction: str,
    rigid: bool,
    p_only: bool,
    no_verify: bool,
    as_json: bool,
    save_file: str | None,
    csv_file: str | None,
    table: bool,
    force: bool,
    progress: bool | None,
    allow_invalid: bool,
) -> None:
    """Tune the servo controller: kp and the pressure feedback (k_pf, w_pf).

    Maximises the worst-case closed-loop bandwidth over the envelope with
    GM/PM held at every point, on the compressible plant unless --rigid.
    Prints the controller, the P-only design beside it, the binding point
    with its hydraulic mode, margins at every point and the nonlinear
    verification (seed scenario, small and large steps and their decay).
    """
    from pathlib import Path

    from ..formats import sidecar_of
    from ..io import check_outputs
    from ..linear.config import load_config
    from ..linear.tune import check_specs, tune_gain

    if as_json and csv_file == "-":
        raise click.UsageError("--json and --csv - both write to stdout; give --csv a file")
    for f in (save_file, csv_file):  # refused before the work, not after it
        if f is not None and f != "-" and not force:
            names = (Path(f).name, sidecar_of(f).name) if f == csv_file else (Path(f).name,)
            check_outputs(Path(f).parent or ".", names, False)
    params, envelope, tune, valve_params = load_config(params_file)
    gm, pm = check_specs(*_specs(gm, pm, tune))
    res = tune_gain(
        params,
        envelope=_envelope(envelope, models),
        gm=gm,
        pm=pm,
        friction=friction,
        verify=not no_verify,
        valve_params=valve_params,
        progress=progress,
        **design_options(rigid, p_only, tune),
    )
    if save_file is not None:
        save_params(res, save_file, force)
    if csv_file is not None:
        write_table(res, csv_file, force)
    if as_json:
        run = provenance(dict(params=params_file))
        click.echo(
            json.dumps(dict(res.to_dict(), params_file=params_file, invocation=run), indent=2)
        )
    elif csv_file != "-":  # stdout carries the table alone
        echo_summary(res, table)
        if csv_file is not None:
            click.echo(f"wrote {csv_file} ({len(res.points)} envelope rows)")
        if save_file is not None:
            click.echo(
                f"wrote {save_file} ([eha] with kp, k_pf, w_pf; compressible = "
                f"{str(res.params.compressible).lower()}, beta = {res.params.beta:.4g} Pa)"
            )
    report_invalid(res.invalid, allow_invalid)
