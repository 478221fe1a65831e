"""Figures of the stability report (matplotlib, python-control plots).

Axes are labelled in display units (mm, MPa, Hz where stated); data stay SI.
"""

from __future__ import annotations

import control as ct
import numpy as np

__all__ = ["plot_loop_bode", "plot_root_locus", "plot_margin_map", "plot_steps", "step_comparison"]


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover - backend already fixed
            pass
    import matplotlib.pyplot as plt

    return plt


def plot_loop_bode(L, title="Loop transfer L = x_J / err"):
    """Bode plot of L with gain/phase margins marked (``display_margins``)."""
    plt = _plt()
    plt.figure(figsize=(7, 5.5))
    w = np.logspace(0, 4, 600)
    cplt = ct.bode_plot(ct.frequency_response(L, w), display_margins=True, title=title, dB=True)
    # python-control's subtitle quotes the absolute gain margin; state it in dB
    gm, pm, _, wcg, wcp, _ = ct.stability_margins(L)
    gm_text = f"{20 * np.log10(gm):.2f} dB at {wcg:.1f} rad/s" if np.isfinite(gm) else "inf"
    cplt.axes[0, 0].set_title(
        f"GM = {gm_text}, PM = {pm:.2f} deg at {wcp:.1f} rad/s", fontsize="small"
    )
    fig = cplt.figure
    fig.set_size_inches(7, 5.5)
    return fig


def plot_root_locus(L0, kp0, gain, title=None):
    """Root locus of the position loop vs the servo gain, tuned gain marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 5))
    k = np.logspace(-2, np.log10(50.0), 400)
    rl = ct.root_locus_map(L0, k)
    loci = rl.loci
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, "-", lw=1.2, color=f"C{j % 10}")
    pol = ct.ss(L0).poles()
    ax.plot(pol.real, pol.imag, "x", color="k", label="open-loop poles")
    pcl = ct.feedback((gain / kp0) * L0, 1).poles()
    ax.plot(
        pcl.real,
        pcl.imag,
        "o",
        mfc="none",
        mec="r",
        ms=9,
        label=f"closed loop at kp = {gain:.3g} A/m",
    )
    p0 = ct.feedback(L0, 1).poles()
    ax.plot(
        p0.real,
        p0.imag,
        "s",
        mfc="none",
        mec="0.4",
        ms=7,
        label=f"closed loop at kp0 = {kp0:.3g} A/m",
    )
    span = max(np.abs(pcl).max(), np.abs(p0).max()) * 1.5
    ax.set_xlim(-span, 0.25 * span)
    ax.set_ylim(-span, span)
    ax.axvline(0, color="0.6", lw=0.8)
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.set_title(title or "Root locus vs servo-amplifier gain (multiplier 0.01..50 of kp0)")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_margin_map(result):
    """GM and PM over the envelope at the tuned gain, one line per (model, P_SR, speed)."""
    plt = _plt()
    df = result.to_pandas()
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for (model, psr, sf), g in df.groupby(["model", "psr", "speed_fraction"]):
        g = g.sort_values("load_fraction")
        lab = f"{model} {psr / 1e6:g} MPa " + ("hold" if sf == 0 else f"v = {sf:g} v_max")
        style = "-o" if sf == 0 else "--s"
        axes[0].plot(g["load_fraction"], g["gm_db"], style, label=lab)
        axes[1].plot(g["load_fraction"], g["pm_deg"], style, label=lab)
        axes[2].plot(g["load_fraction"], g["bandwidth"] / (2 * np.pi), style, label=lab)
    axes[0].axhline(result.gm_spec, color="r", lw=1, ls=":", label="spec")
    axes[1].axhline(result.pm_spec, color="r", lw=1, ls=":", label="spec")
    for ax, lab in zip(axes, ("GM [dB]", "PM [deg]", "closed-loop bandwidth [Hz]"), strict=True):
        ax.set_xlabel("load / stall force [-]")
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Margins over the envelope at kp = {result.gain:.3g} A/m")
    fig.tight_layout()
    return fig


def step_comparison(eha, sys_cl, h, psr=20e6, t_step=0.01, t_end=0.15, dt=2e-4):
    """Linear vs nonlinear response to a small command step of height ``h`` [m].

    From rest at x_J = 0 with no load (an exact equilibrium of the nonlinear
    model).  Returns ``(t, x_linear, x_nonlinear)``.
    """
    from ..eha import Scenario

    sc = Scenario(
        com=((0.0, 0.0), (t_step, h)), load=((0.0, 0.0),), psr=((0.0, psr),), t_end=t_end, x0=0.0
    )
    r = eha.simulate(sc, dt=dt, rtol=1e-8, atol=1e-10)
    df = r.to_pandas()
    t = df["t"].to_numpy()
    G = sys_cl[sys_cl.output_labels.index("x"), sys_cl.input_labels.index("com")]
    tl = t[t >= t_step] - t_step
    yl = np.zeros_like(t)
    yl[t >= t_step] = h * ct.step_response(G, tl).outputs
    return t, yl, df["x"].to_numpy()


def plot_steps(curves, title="Small command step: linear vs nonlinear"):
    """``curves``: list of (label, t, x_linear, x_nonlinear)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (lab, t, yl, yn) in enumerate(curves):
        ax.plot(t * 1e3, yn * 1e3, "-", color=f"C{k}", label=f"{lab} nonlinear")
        ax.plot(t * 1e3, yl * 1e3, "--", color=f"C{k}", label=f"{lab} linear")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("x_J [mm]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
