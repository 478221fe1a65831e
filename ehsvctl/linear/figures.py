"""Figures of the stability report (matplotlib, python-control).

Axes are labelled in display units (mm, MPa, GPa; frequencies in rad/s, the
unit of every table, with Hz in brackets where it helps); data stay SI.
"""

from __future__ import annotations

import control as ct
import numpy as np

__all__ = [
    "plot_loop_bode",
    "plot_root_locus",
    "plot_margin_map",
    "plot_steps",
    "step_comparison",
]


def _plt():
    import matplotlib.pyplot as plt  # the user's backend (files: pyplot_for_files)

    return plt


def _response(L, w):
    from .analysis import modal_response

    return modal_response(L)(1j * w)


def plot_loop_bode(loops, wh=None, title="Loop transfer at the binding point", omega=None):
    """Bode of one or more SISO loops, margins of each marked.

    ``loops``: list of (label, control.LTI); ``wh`` marks the hydraulic mode.
    """
    from .analysis import loop_metrics

    plt = _plt()
    w = np.logspace(0, 4, 1500) if omega is None else np.asarray(omega, float)
    fig, (am, ap) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    for k, (lab, L) in enumerate(loops):
        h = _response(L, w)
        ph = np.degrees(np.unwrap(np.angle(h)))
        ph -= 360.0 * np.round((ph[0] + 90.0) / 360.0)
        m = loop_metrics(L)
        gm_txt = f"GM {m.gm_db:.1f} dB at {m.wcg:.0f} rad/s"
        lab = f"{lab}: {gm_txt}, PM {m.pm_deg:.1f} deg at {m.wcp:.0f} rad/s"
        am.semilogx(w, 20 * np.log10(np.abs(h)), color=f"C{k}", label=lab)
        ap.semilogx(w, ph, color=f"C{k}")
        if np.isfinite(m.wcg):
            am.plot([m.wcg, m.wcg], [-m.gm_db, 0.0], color=f"C{k}", lw=2.5, alpha=0.6)
        if np.isfinite(m.wcp):
            ap.plot([m.wcp, m.wcp], [-180.0, -180.0 + m.pm_deg], color=f"C{k}", lw=2.5, alpha=0.6)
    am.axhline(0.0, color="0.4", lw=0.8)
    ap.axhline(-180.0, color="0.4", lw=0.8)
    if wh is not None and np.isfinite(wh):
        for a in (am, ap):
            a.axvline(wh, color="r", ls=":", lw=1.0)
        am.annotate(
            f"hydraulic mode {wh:.0f} rad/s ({wh / 2 / np.pi:.0f} Hz)",
            (wh, am.get_ylim()[1]),
            xytext=(4, -12),
            textcoords="offset points",
            color="r",
            fontsize=8,
        )
    am.set_ylabel("|L| [dB]")
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [rad/s]")
    ap.set_ylim(max(ap.get_ylim()[0], -450.0), ap.get_ylim()[1])
    am.legend(fontsize=7, loc="lower left")
    am.set_title(title, fontsize=10)
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def plot_root_locus(L_unit, kp0, gain, title=None, wh=None):
    """Root locus of the position loop k L_unit vs kp, tuned and kp0 poles marked.

    The axes frame the dominant poles (the closed-loop poles at the tuned
    gain below 3 times the larger of w_h and the crossover region), not the
    fast spool and torque-motor poles.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 5.5))
    k = np.concatenate([np.logspace(np.log10(gain) - 2.5, np.log10(gain) + 1.0, 500), [gain]])
    rl = ct.root_locus_map(L_unit, np.sort(k))
    loci = rl.loci
    for j in range(loci.shape[1]):
        ax.plot(loci[:, j].real, loci[:, j].imag, "-", lw=1.1, color=f"C{j % 10}")
    pol = ct.ss(L_unit).poles()
    pcl = ct.feedback(gain * L_unit, 1).poles()
    p0 = ct.feedback(kp0 * L_unit, 1).poles()
    mag = np.sort(np.abs(pcl[np.abs(pcl) > 1e-6]))
    ref = max(wh if wh is not None and np.isfinite(wh) else 0.0, mag[: min(4, mag.size)].max())
    span = 1.6 * ref
    ax.plot(pol.real, pol.imag, "x", color="k", label="open-loop poles")
    ax.plot(pcl.real, pcl.imag, "o", mfc="none", mec="r", ms=9, label=f"tuned kp = {gain:.3g} A/m")
    ax.plot(p0.real, p0.imag, "s", mfc="none", mec="0.4", ms=7, label=f"kp0 = {kp0:.3g} A/m")
    ax.set_xlim(-span, 0.3 * span)
    ax.set_ylim(-span, span)
    ax.axvline(0, color="0.6", lw=0.8)
    far = int(np.count_nonzero(np.abs(pcl) > span))
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.set_title(
        f"{title or 'Root locus vs kp (other gains fixed)'}\n({far} fast poles beyond the frame)",
        fontsize=10,
    )
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_margin_map(result, designs=None):
    """Worst GM, PM and bandwidth over jack position x bulk modulus, per design.

    ``designs``: list of (label, rows); default the result's P-only and tuned
    rows.  Each cell is the worst over the other envelope axes (laws, P_SR,
    loads, velocities), annotated with its value and the law that sets it.
    """
    import pandas as pd

    from .search import p_only_rows

    plt = _plt()
    if designs is None:
        designs = [("P only", p_only_rows(result)), ("tuned", result.points)]
        if result.controller.get("k_pf", 0.0) == 0.0:
            designs = designs[1:]
    cols = (
        ("gm_db", "worst GM [dB]", result.gm_spec),
        ("pm_deg", "worst PM [deg]", result.pm_spec),
        ("bandwidth", "worst bandwidth [rad/s]", None),
    )
    fig, axes = plt.subplots(
        len(designs), 3, figsize=(12.5, 3.2 * len(designs) + 0.6), squeeze=False
    )
    for i, (lab, rows) in enumerate(designs):
        df = pd.DataFrame(rows)
        df["x_mm"] = (df["x"] * 1e3).round(1)
        df["beta_gpa"] = (df["beta"] / 1e9).round(3)
        for j, (key, name, spec) in enumerate(cols):
            ax = axes[i, j]
            idx = df.groupby(["beta_gpa", "x_mm"])[key].idxmin()
            g = df.loc[list(idx)]
            xs, bs = sorted(df["x_mm"].unique()), sorted(df["beta_gpa"].unique())
            Z = np.full((len(bs), len(xs)), np.nan)
            for _, r in g.iterrows():
                Z[bs.index(r["beta_gpa"]), xs.index(r["x_mm"])] = r[key]
            lo, hi = np.nanmin(Z), np.nanmax(Z)
            if hi - lo < 1e-2 * max(abs(hi), 1e-12):  # a flat map: a readable colour range
                lo, hi = lo - 0.05 * abs(lo), hi + 0.05 * abs(hi)
            im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis", vmin=lo, vmax=hi)
            for _, r in g.iterrows():
                a, b = bs.index(r["beta_gpa"]), xs.index(r["x_mm"])
                bad = spec is not None and r[key] < spec - 1e-6
                rgb = np.asarray(im.cmap(im.norm(r[key])))[:3]  # dark text on light cells
                light = float(rgb @ np.array([0.299, 0.587, 0.114])) > 0.5
                ax.text(
                    b,
                    a,
                    f"{r[key]:.3g}\n{r['model']}",
                    ha="center",
                    va="center",
                    color="r" if bad else ("k" if light else "w"),
                    fontsize=9,
                    fontweight="bold" if bad else None,
                )
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
            ax.set_yticks(range(len(bs)), [f"{b:g}" for b in bs])
            ax.set_xlabel("jack position x_J [mm]")
            ax.set_ylabel("bulk modulus [GPa]")
            ax.set_title(
                f"{lab}: {name}" + (f" (spec {spec:g})" if spec is not None else ""), fontsize=9
            )
            fig.colorbar(im, ax=ax, shrink=0.85, format="%.3g")
    fig.suptitle(
        f"Margins over position x bulk modulus ({result.plant} plant; each cell the "
        "worst over laws, P_SR, loads and velocities)",
        fontsize=10,
    )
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


def plot_steps(panels, title=None):
    """Nonlinear verification: one panel per (title, curves), each curve
    (label, t, x, style); a curve labelled "Com" is the command trace."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.0), squeeze=False)
    for ax, (ptitle, curves, note) in zip(axes[0], panels, strict=True):
        for k, (lab, t, x, style) in enumerate(curves):
            color = "k" if lab == "Com" else f"C{k}"
            ax.plot(
                np.asarray(t) * 1e3, np.asarray(x) * 1e3, style, color=color, lw=1.2, label=lab
            )
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("x_J, Com [mm]")
        ax.set_title(ptitle, fontsize=9)
        if note:
            ax.text(
                0.98,
                0.04,
                note,
                transform=ax.transAxes,
                ha="right",
                va="bottom",
                fontsize=7,
                bbox=dict(fc="w", ec="0.7", alpha=0.9),
            )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
