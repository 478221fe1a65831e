"""Figures of docs/eha.md: the seed scenario with C5 and HF, and the
compressible-chamber resonance.  Run: python docs/make_eha_figures.py"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import ehsvctl

OUT = Path(__file__).resolve().parent / "img"


def seed_run():
    sc = ehsvctl.seed_scenario()
    fig = ehsvctl.EHA("C5").simulate(sc).plot()
    ehsvctl.EHA("HF").simulate(sc).plot(axes=fig.axes)
    fig.axes[0].set_title("Seed scenario (section 7), default EHA: C5 vs HF")
    fig.savefig(OUT / "eha_seed_c5_hf.png", dpi=80, bbox_inches="tight")
    plt.close(fig)


def resonance():
    sc = ehsvctl.Scenario(
        com=[(0.0, 0.0)], load=[(0.0, 0.0), (0.01, 2000.0)], psr=[(0.0, 20e6)], t_end=0.12
    )
    kw = dict(f_static=0.0, f_dynamic=0.0, c_visc=0.0, kp=1e-6)
    fig, ax = plt.subplots(figsize=(7, 3))
    for comp, style in ((True, "-"), (False, "--")):
        res = ehsvctl.EHA("C5", compressible=comp, **kw).simulate(sc, dt=2e-5)
        ax.plot(
            1e3 * res.t,
            1e3 * res["v"],
            style,
            label="compressible" if comp else "incompressible (seed bench)",
        )
    p = ehsvctl.EHAParams()
    vol = 2 * p.v_dead + p.area * (p.x_max - p.x_min)
    f_h = np.sqrt(4 * p.beta * p.area**2 / (vol * p.mass)) / (2 * np.pi)
    ax.set_title(f"2 kN load step, valve at null: hydraulic mode, analytic {f_h:.0f} Hz")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("v [mm/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(OUT / "eha_resonance.png", dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    OUT.mkdir(exist_ok=True)
    seed_run()
    resonance()
