"""`ehsvctl fit`: calibrate a compact valve law to a valve map or a time series."""

from __future__ import annotations

import json
from typing import Any

import click

from ..io import jsonable, output_dir, reserve
from ._common import force_option, main_group, max_time_option, out_option, progress_option

_NAMES = ("fit.json", "fit.png", "params.toml")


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
    required=True,
    type=click.Path(dir_okay=False),
    help="CSV: a valve map (xs, q, psr, p12) or a time series (t, com, load, psr, x; "
    "optionally xs, p12), SI units.",
)
@click.option("--law", default="C5", show_default=True, help="Compact valve law to fit.")
@click.option(
    "--params",
    "names",
    default="gpq,clk",
    show_default=True,
    help="Comma-separated parameters: law fields (xss, gpq, clk, ...) and, for time "
    "series, EHA fields (f_dynamic, c_visc, ...).",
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
    data_file: str,
    law: str,
    names: str,
    bounds: tuple[str, ...],
    eha_file: str | None,
    signals: str | None,
    out: str,
    progress: bool,
    force: bool,
) -> None:
    """Fit a law's parameters to data; write DIR/fit.json, DIR/fit.png, DIR/params.toml.

    fit.json holds params, ci (95 %), nrmse_before, nrmse_after, the
    correlation matrix, the Jacobian rank and any identifiability warnings;
    params.toml the fitted law as a [valve] table (and the [eha] table used).
    """
    import warnings

    from ..eha import EHAParams
    from ..twin import IdentifiabilityWarning, load_data
    from ..twin import fit as run_fit
    from ..valves import VALVE_MODELS

    if law not in VALVE_MODELS:
        raise ValueError(f"unknown valve model {law!r}; allowed: {', '.join(VALVE_MODELS)}")
    params = tuple(n.strip() for n in names.split(",") if n.strip())
    kw: dict[str, Any] = dict(bounds=_parse_bounds(bounds), progress=progress)
    if eha_file:
        kw["eha"] = EHAParams.from_toml(eha_file)
    if signals:
        kw["signals"] = tuple(s.strip() for s in signals.split(",") if s.strip())
    with reserve(out, _NAMES, force):  # OUT checked and held before the fit
        data = load_data(data_file)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IdentifiabilityWarning)  # printed below, once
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
