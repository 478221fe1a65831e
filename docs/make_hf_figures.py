"""Figure and consistency numbers of docs/hf.md.

    python docs/make_hf_figures.py [OUT.png]     (default docs/img/hf_map.png)

Prints the measured consistency of HF's default geometry with the compact
laws' defaults (JSON) and draws three panels: the HF map P12(x_S) for several
Q_J, the blocked-port curve and the no-load flow, both against C5.
"""

import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

import ehsvctl
from ehsvctl.valves import X_SM

PSR, XSS, GPQ, CLK = 20e6, 1e-4, 7.4e11, 2e-13
MM, MPA, LPM = 1e3, 1e-6, 60000.0


def numbers(hf):
    """The consistency table of docs/hf.md (SI)."""
    g_q = PSR / XSS / GPQ
    jac = np.asarray(hf.jacobian_function(0.0, 0.0, PSR)).ravel()
    out = {
        "null_pressure_gain_Pa_per_m": float(jac[0]),
        "null_pressure_gain_over_PSR_xSS": float(jac[0] * XSS / PSR),
        "null_dP12_dQ_Pa_s_per_m3": float(jac[1]),
        "p12_blocked_over_PSR": {
            f"{k:g} x_SS": float(hf.p12(k * XSS, 0.0, PSR) / PSR)
            for k in (0.5, 1.0, 1.2, 1.5, 2.0, 5.0)
        },
        "no_load_flow_at_xSM_m3_s": float(hf.flow(X_SM, 0.0, PSR)),
        "rated_flow_GQ_xSM_m3_s": g_q * X_SM,
        "no_load_flow_at_xSS/2_over_GQ_x": float(hf.flow(0.5 * XSS, 0.0, PSR) / (g_q * 0.5 * XSS)),
        "null_leakage_m3_s": float(hf.supply_flow(0.0, 0.0, PSR)),
        "C_Lk_PSR_m3_s": CLK * PSR,
        "gain_over_PSR_xSS_vs_psr": {
            f"{p / 1e6:g} MPa": float(
                np.asarray(hf.jacobian_function(0.0, 0.0, p)).ravel()[0] * XSS / p
            )
            for p in (2e6, 12e6, 20e6, 35e6)
        },
        "water_hammer_p12_MPa": {
            f"{k:g} x rated": float(hf.p12(0.0, k * g_q * X_SM, PSR) * MPA)
            for k in (0.1, 1.0, 5.0)
        },
    }
    rng = np.random.default_rng(0)
    n = 200_000
    xs = rng.uniform(-X_SM, X_SM, n)
    q = rng.uniform(-5, 5, n) * g_q * X_SM
    p = rng.uniform(ehsvctl.valves.P_VAP, 35e6, n)
    t0 = time.perf_counter()
    hf.p12(xs, q, p)
    out["seconds_p12_200k_closed_form"] = time.perf_counter() - t0
    f = hf.function.map(n)
    t0 = time.perf_counter()
    f(xs[None], q[None], p[None])
    out["seconds_p12_200k_casadi_newton"] = time.perf_counter() - t0
    return out


def figure(hf, c5):
    xs = np.linspace(-X_SM, X_SM, 801)
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.8))
    for q_lpm in (-8, -4, -2, 0, 2, 4, 8):
        ax[0].plot(xs * MM, hf.p12(xs, q_lpm / LPM, PSR) * MPA, lw=1, label=f"{q_lpm:+d}")
    ax[0].set(xlabel="x_S [mm]", ylabel="P12 [MPa]", ylim=(-60, 60), title="HF map, P_SR = 20 MPa")
    ax[0].legend(title="Q_J [L/min]", fontsize=7, title_fontsize=7, ncol=2)
    xb = np.linspace(-3 * XSS, 3 * XSS, 401)
    ax[1].plot(xb * MM, hf.p12(xb, 0.0, PSR) * MPA, "k", label="HF")
    ax[1].plot(xb * MM, c5.p12(xb, 0.0, PSR) * MPA, "b--", label="C5")
    ax[1].set(xlabel="x_S [mm]", ylabel="P12 [MPa]", title="blocked ports (Q_J = 0)")
    xn = np.linspace(-X_SM, X_SM, 201)
    ax[2].plot(xn * MM, hf.flow(xn, 0.0, PSR) * LPM, "k", label="HF")
    ax[2].plot(xn * MM, c5.flow(xn, 0.0, PSR) * LPM, "b--", label="C5")
    ax[2].set(xlabel="x_S [mm]", ylabel="Q_J [L/min]", title="no load (P12 = 0)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[1].legend(fontsize=8)
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    return fig


def main(out=None):
    out = Path(out or Path(__file__).resolve().parent / "img/hf_map.png")
    hf, c5 = ehsvctl.valve("HF"), ehsvctl.valve("C5")
    print(json.dumps(numbers(hf), indent=1))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(".tmp-" + out.name)
    figure(hf, c5).savefig(tmp, dpi=100)
    tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
