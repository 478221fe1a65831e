"""HF's lap: the default 0.1 mm overlap against a near-zero-lap flight-control valve.

The default HF valve is overlapped by x_SS = 0.1 mm (20 % of the spool stroke), the
geometry that makes the seed's compact-law parameters (x_SS = 0.1 mm) physical.
Flight-control servovalves are lapped close to zero.  This study characterises the
``near-zero-lap`` preset (``HFParams.preset``), then re-runs the seed bench with it
as the reference, first against the compact laws at the seed's parameters and then
against compact laws re-identified on that valve (``ehsvctl.characterise``), and
prints the seed findings' numbers for each (criteria of tests/test_findings.py).
``--loop`` then tunes the servo controller (``ehsvctl.tune_gain``, compressible
plant) with each HF geometry in the envelope and prints what changes.

    python studies/hf_lap.py [--out DIR] [--fast] [--loop]   (writes hf_lap.csv; studies/_cli.py)
"""

import warnings

import pandas as pd
from _cli import parse, parser, plain
from fig9_nrmse import FAST_MODELS, finding_metrics

import ehsvctl
from ehsvctl.io import write_csv
from ehsvctl.valves.hf_params import HFParams


def characterisation_table():
    rows = {}
    for name, kw in (
        ("default (0.1 mm lap)", {}),
        ("near-zero-lap", HFParams.preset("near-zero-lap")),
    ):
        ch = ehsvctl.characterise(ehsvctl.valve("HF", **kw))
        rows[name] = dict(
            x_SS_um=ch.x_SS * 1e6,
            K_P=ch.K_P,
            K_Q=ch.K_Q,
            G_Q=ch.G_Q,
            q_leak_lpm=ch.q_leak * 6e4,
            C_Lk=ch.C_Lk,
            G_PQ=ch.G_PQ,
        )
    return rows


def bench_cases():
    pre = HFParams.preset("near-zero-lap")
    ch = ehsvctl.characterise(ehsvctl.valve("HF", **pre))
    ident = dict(xss=ch.x_SS, gpq=ch.G_PQ, clk=ch.C_Lk)
    yield "default HF, seed compact laws", {}
    yield "near-zero-lap HF, seed compact laws", dict(hf_params=pre)
    yield (
        "near-zero-lap HF, compact laws identified on it",
        dict(hf_params=pre, valve_params=ident),
    )


def loop_design():
    """Default tune with the default and the near-zero-lap HF: designs and where they bind."""
    for name, vp in (
        ("default HF", {}),
        ("near-zero-lap HF", {"HF": HFParams.preset("near-zero-lap")}),
    ):
        r = ehsvctl.tune_gain(valve_params=vp)
        df = r.to_pandas()
        worst = plain(df.groupby("model")["bandwidth"].min().round(2).to_dict())
        hold = plain(df[(df.v == 0) & (df.model == "HF")]["kv"].round(1).unique().tolist())
        print(
            f"\n{name}: tuned {plain(r.controller)}, binding {r.binding['model']} "
            f"{r.binding['limit_by']}; P only kp {r.p_only['controller']['kp']:.4g} A/m, "
            f"worst bandwidth P only {r.p_only['worst_bandwidth']:.3g}, tuned per law {worst}; "
            f"HF K_v at hold points {hold} 1/s"
        )
        for m, v in r.verification.items():
            print(
                f"  {m}: seed NRMSE {v['seed']['tracking_nrmse']:.3g} %, small-step final error "
                f"{v['small_step']['final_error'] * 1e6:.3g} um, settling "
                f"{v['small_step']['settling_time']}"
            )


def main(argv=None):
    ap = parser(__doc__)
    ap.add_argument("--loop", action="store_true", help="also tune the controller with each HF")
    args = parse(__doc__, argv, ap)
    warnings.simplefilter("ignore")
    for name, row in characterisation_table().items():
        print(name, {k: float(f"{v:.4g}") for k, v in row.items()})
    tables = []
    for label, kw in bench_cases():
        b = ehsvctl.run_bench(progress=False, models=FAST_MODELS if args.fast else None, **kw)
        print(f"\n{label}: NRMSE % against HF")
        print(b.nrmse_wide().round(2).to_string())
        for k, v in finding_metrics(b).items():
            print(f"  {k}: {plain(v)}")
        tables.append(b.nrmse.assign(case=label))
    out = args.out / "hf_lap.csv"
    units = dict(model="-", signal="-", nrmse_pct="%", case="-")
    write_csv(pd.concat(tables, ignore_index=True), out, units, float_format="%.6g")
    print(f"wrote {out}")
    if args.loop:
        loop_design()


if __name__ == "__main__":
    main()
