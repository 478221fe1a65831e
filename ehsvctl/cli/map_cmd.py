"""`ehsvctl map`: seed Figure 6 pressure-flow-spool position maps."""

from __future__ import annotations

import click

from ..io import NO_UNIT, output_dir, reserve, write_csv
from ._common import force_option, main_group, models_option, out_option, parse_models, plural

_NAMES = ("map.csv", "map.csv-metadata.json", "map.png")


@main_group.command("map")
@out_option
@models_option
@click.option(
    "--psr",
    type=float,
    default=20e6,
    show_default=True,
    help="Supply-return pressure P_SR [Pa], e.g. 20e6.",
)
@click.option(
    "--xss", type=float, default=None, help="x_SS [m] for the compact laws (default 1e-4, seed)."
)
@click.option(
    "--gpq",
    type=float,
    default=None,
    help="G_PQ [Pa s/m^3] for the compact laws (default 7.4e11, seed).",
)
@click.option(
    "--clk",
    type=float,
    default=None,
    help="C_Lk [m^3/s/Pa] for the compact laws (default 2e-13, seed).",
)
@force_option
def map_cmd(
    out: str,
    models: str | None,
    psr: float,
    xss: float | None,
    gpq: float | None,
    clk: float | None,
    force: bool,
) -> None:
    """Write DIR/map.csv (model,xs,q,psr,p12 in SI; units beside it) and DIR/map.png.

    One panel per model: P12 [MPa] against x_S [mm] for Q_J in
    {0, +-1, +-2, +-3} L/min over +-0.3 mm, common scales (seed Figure 6).
    """
    from ..maps import pressure_flow_map

    names = parse_models(models)
    with reserve(out, _NAMES, force):  # fail before computing anything
        overrides = {k: v for k, v in dict(xss=xss, gpq=gpq, clk=clk).items() if v is not None}
        result = pressure_flow_map(names, psr=psr, **overrides)
        from .._mpl import pyplot_for_files

        plt = pyplot_for_files()

        with output_dir(out, _NAMES, force) as tmp:
            units = dict(model=NO_UNIT, xs="m", q="m^3/s", psr="Pa", p12="Pa")
            write_csv(result.to_pandas(), tmp / "map.csv", units)
            fig = result.plot()
            fig.savefig(tmp / "map.png", dpi=100)
            plt.close(fig)
    click.echo(f"wrote {out}/map.csv and {out}/map.png ({plural(len(names), 'model')})")
