"""Seed section 6 / Figure 6: the pressure-flow-spool position maps.

Every valve law is mapped with the seed's valve (x_SS = 0.1 mm,
G_PQ = 7.4e11 Pa s/m^3, C_Lk = 2e-13 m^3/s/Pa) at P_SR = 20 MPa, P12 against
x_S for Q_J in {0, +-1, +-2, +-3} L/min, and each panel is summarised by the
numbers the seed's discussion turns on: the zero-flow saturated level, the
closed-valve water hammer, and the fine-regulation behaviour.  The virtual
valve tests (``ehsvctl.characterise``) then give each law's equivalent
compact parameters.

    python studies/fig6_maps.py [--out DIR] [--fast]   (writes fig6_maps.png,
                                                        characterise_hf.png; studies/_cli.py)
"""

import matplotlib

matplotlib.use("Agg")

import numpy as np
from _cli import parse

import ehsvctl

PSR = 20e6
LPM = 1 / 6e4


def panel_summary(fmap):
    """The seed's panel-by-panel quantities, in display units."""
    xs, q = fmap.xs, fmap.q
    j0, jm = int(np.argmin(np.abs(xs))), len(xs) - 1
    i0 = int(np.argmin(np.abs(q)))
    iq = int(np.argmin(np.abs(q + 3 * LPM)))  # Q_J = -3 L/min
    rows = []
    for m in fmap.models:
        p = fmap.p12[m]
        jss = int(np.argmin(np.abs(xs - 0.5e-4)))  # fine regulation, x_S = x_SS/2
        rows.append(
            dict(
                model=m,
                p_sat_q0=p[i0, jm] / 1e6,  # blocked ports at x_S = 3 x_SS
                water_hammer=p[iq, j0] / 1e6,  # closed valve, forced 3 L/min
                fine_reg=p[iq, jss] / 1e6,  # x_S = x_SS/2, Q_J = -3 L/min
                max_abs=np.max(np.abs(p)) / 1e6,
            )
        )
    return rows


def characterisation_table(models):
    rows = []
    for m in models:
        r = ehsvctl.characterise(m, psr=PSR)
        rows.append(r)
        leak = "" if r.C_Lk_sr is None else f"  Q_leak/P_SR = {r.C_Lk_sr:.3g}"
        print(
            f"  {m:6s} x_SS = {r.x_SS * 1e3:.4f} mm  G_PQ = {r.G_PQ:.4g}  "
            f"C_Lk = {r.C_Lk:.4g}  G_P = {r.G_P:.4g}  G_Q = {r.G_Q:.4g} "
            f"K_Q = {r.K_Q:.4g}  K_P = {r.K_P:.4g}  K_PQ = {r.K_PQ:.4g}{leak}"
        )
    return rows


def main(argv=None):
    args = parse(__doc__, argv)
    out = args.out / "fig6_maps.png"
    models = ["C5", "HF"] if args.fast else list(ehsvctl.VALVE_MODELS)
    fmap = ehsvctl.pressure_flow_map(models, psr=PSR)
    fig = fmap.plot()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    print(
        "P12 [MPa]: p_sat_q0 = blocked ports at x_S = 0.3 mm; water_hammer = x_S = 0, "
        "Q_J = -3 L/min; fine_reg = x_S = 0.05 mm, Q_J = -3 L/min"
    )
    for r in panel_summary(fmap):
        print(
            "  {model:6s} p_sat_q0 {p_sat_q0:7.2f}  water_hammer {water_hammer:7.2f}  "
            "fine_reg {fine_reg:7.2f}  max|P12| {max_abs:7.2f}".format(**r)
        )
    print("Virtual valve tests (ehsvctl.characterise) at P_SR = 20 MPa:")
    rows = characterisation_table(models)
    f2 = rows[models.index("HF")].plot()
    f2.savefig(args.out / "characterise_hf.png", dpi=100)
    print(f"wrote {args.out / 'characterise_hf.png'}")


if __name__ == "__main__":
    main()
