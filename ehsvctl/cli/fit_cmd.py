"""`ehsvctl fit`: calibrate a compact valve law to a valve map or a time series."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from ..io import jsonable, output_dir, reserve
from ._common import force_option, main_group, max_time_option, out_option, progress_option

_NAMES = ("fit.json", "fit.png", "params.toml")
#: Keys of a --config file's [fit] table (the options of the same names).
_CONFIG_KEYS = ("data", "law", "params", "bounds", "eha", "signals", "hold", "model")


def _names(value: Any, key: str) -> str:
    """A TOML list of names (or a comma-separated string) as the CLI's text."""
    if isinstance(value, str):
        return value
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return ",".join(value)
    raise ValueError(f'[fit] {key} = {value!r}: give a list of names, e.g. ["com", "load"]')


def _config(path: str) -> dict[str, Any]:
    """The [fit] table of a TOML file, as CLI option texts."""
    from .._params import read_table

    table = read_table(path, "fit")
    unknown = sorted(set(table) - set(_CONFIG_KEYS))
    if unknown:
        raise ValueError(
            f"{path}: unknown [fit] key(s) {', '.join(unknown)}; "
            f"allowed: {', '.join(_CONFIG_KEYS)}"
        )
    out: dict[str, Any] = {}
    for k in ("data", "law", "eha", "model"):
        if k in table:
            if not isinstance(table[k], str):
                raise ValueError(f"{path}: [fit] {k} = {table[k]!r} must be a string")
            out[k] = table[k]
    for k in ("data", "eha"):  # files relative to the config file
        if k in out:
            out[k] = str(Path(path).parent / out[k])
    for k in ("params", "signals", "hold"):
        if k in table:
            out[k] = _names(table[k], k)
    if "bounds" in table:
        b = table["bounds"]
        if not isinstance(b, dict):
            raise ValueError(f"{path}: [fit] bounds must be a table NAME = [LOWER, UPPER]")
        items = []
        for name, v in b.items():
            if not (isinstance(v, list) and len(v) == 2):
                raise ValueError(f"{path}: [fit] bounds.{name} = {v!r}; give [LOWER, UPPER] in SI")
            items.append(f"{name}={v[0]}:{v[1]}")
        out["bounds"] = tuple(items)
    return out


def _parse_bounds(items: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            if not (sep and sep2):
                raise ValueError
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(
                f"--bounds {item!r}: write NAME=LOWER:UPPER in SI, e.g. clk=0:1e-12"
            ) from None
    return out


@main_group.command("fit")
@click.option(
    "--data",
    "data_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="CSV: a valve map (xs, q, psr, p12) or a time series (t, com, load, psr, x; "
    "optionally xs, p12), SI units; a time given twice is a jump of the inputs.  "
    "Required (here or in --config).",
)
@click.option(
    "--config",
    "config_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="TOML with a [fit] table of these options (data, law, params, bounds = {NAME = "
    "[LO, HI]}, eha, signals, hold, model; files relative to the TOML); options given "
    "on the line win.",
)
@click.option("--law", default=None, help="Compact valve law to fit.  [default: C5]")
@click.option(
    "--params",
    "names",
    default=None,
    help="Comma-separated parameters: law fields (xss, gpq, clk, ...) and, for time "
    "series, EHA fields (f_dynamic, c_visc, ...).  [default: gpq,clk]",
)
@click.option(
    "--hold",
    default=None,
    help="Time series: inputs replayed by zero-order hold (of com,load,psr, or 'all'); "
    "the others are linear between samples (default: all linear).",
)
@click.option(
    "--model",
    default=None,
    help="Take this model's rows of a tidy multi-model CSV (a model column, as "
    "trajectories.csv or map.csv); required when the file holds several.",
)
@click.option(
    "--bounds",
    multiple=True,
    help="NAME=LOWER:UPPER in SI (repeatable); default: each parameter's range.",
)
@click.option(
    "--eha",
    "eha_file",
    default=None,
    type=click.Path(dir_okay=False),
    help="EHA parameter TOML for time-series data (default: built-in parameters).",
)
@click.option(
    "--signals", default=None, help="Series signals to fit (default: all of x, xs, p12 present)."
)
@out_option
@progress_option
@max_time_option
@force_option
def fit_cmd(
    data_file: str | None,
    config_file: str | None,
    law: str | None,
    names: str | None,
    hold: str | None,
    model: str | None,
    bounds: tuple[str, ...],
    eha_file: str | None,
    signals: str | None,
    out: str,
    progress: bool,
    force: bool,
) -> None:
    """Fit a law's parameters to data; write DIR/fit.json, DIR/fit.png, DIR/params.toml.

    fit.json holds params, ci (95 %), nrmse_before, nrmse_after, the
    correlation matrix, the Jacobian rank, the residual analysis and any data,
    identifiability or model-error warnings;
    params.toml the fitted law as a [valve] table (and the [eha] table used).
    """
    import warnings

    from ..eha import EHAParams
    from ..twin import IdentifiabilityWarning, ModelErrorWarning, load_data
    from ..twin import fit as run_fit
    from ..twin.fit import DataWarning
    from ..valves import VALVE_MODELS

    cfg = _config(config_file) if config_file else {}
    data_file = data_file or cfg.get("data")
    if not data_file:
        raise ValueError('no data: give --data FILE.csv (or data = "FILE.csv" in --config)')
    law = law or cfg.get("law", "C5")
    names = names or cfg.get("params", "gpq,clk")
    hold = hold if hold is not None else cfg.get("hold")
    model = model or cfg.get("model")
    bounds = bounds or cfg.get("bounds", ())
    eha_file = eha_file or cfg.get("eha")
    signals = signals or cfg.get("signals")
    if law not in VALVE_MODELS:
        raise ValueError(f"unknown valve model {law!r}; allowed: {', '.join(VALVE_MODELS)}")
    params = tuple(n.strip() for n in names.split(",") if n.strip())
    kw: dict[str, Any] = dict(bounds=_parse_bounds(bounds), progress=progress)
    if eha_file:
        kw["eha"] = EHAParams.from_toml(eha_file)
    if signals:
        kw["signals"] = tuple(s.strip() for s in signals.split(",") if s.strip())
    with reserve(out, _NAMES, force):  # OUT checked and held before the fit
        data = load_data(data_file, model=model, hold=hold)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IdentifiabilityWarning)  # printed below, once
            warnings.simplefilter("ignore", ModelErrorWarning)
            warnings.simplefilter("ignore", DataWarning)
            cal = run_fit(data, law, params, **kw)
        from .._mpl import pyplot_for_files

        plt = pyplot_for_files()

        with output_dir(out, _NAMES, force) as tmp:
            (tmp / "fit.json").write_text(json.dumps(jsonable(cal.to_dict()), indent=2) + "\n")
            (tmp / "params.toml").write_text(cal.params_toml())
            fig = cal.plot()
            fig.savefig(tmp / "fit.png", dpi=100)
            plt.close(fig)
    for n in params:
        lo, hi = cal.ci_[n]
        click.echo(f"{n} = {cal.params_[n]:.6g}  (95 % CI {lo:.6g} .. {hi:.6g})")
    for s in cal.nrmse_after_:
        click.echo(f"NRMSE {s}: {cal.nrmse_before_[s]:.3f} % -> {cal.nrmse_after_[s]:.3f} %")
    for w in cal.warnings_:
        click.echo(f"warning: {w}", err=True)
    click.echo(f"wrote {out}/fit.json, {out}/fit.png and {out}/params.toml")
