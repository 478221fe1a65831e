"""Figures of the twin tools: a calibration's fit and residuals."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_fit"]

_LABELS = {
    "x": ("x_J [mm]", 1e3),
    "xs": ("x_S [mm]", 1e3),
    "p12": ("P12 [MPa]", 1e-6),
    "q": ("Q_J [L/min]", 6e4),
}


def plot_fit(cal):
    """Per signal: data, start and fitted model (top), residuals (bottom)."""
    import matplotlib.pyplot as plt

    data = cal.data_
    sigs = list(cal.residuals_)
    fig, axes = plt.subplots(
        2,
        len(sigs),
        figsize=(max(5.2 * len(sigs), 7.5), 5.8),
        squeeze=False,
        layout="constrained",
    )
    for k, s in enumerate(sigs):
        label, f = _LABELS[s]
        top, bot = axes[0, k], axes[1, k]
        if data.kind == "series":
            m = len(cal.residuals_[s])  # the samples fitted (from an onset on)
            xv, xl = data.t_obs[-m:], "t [s]"
            y = data.measured[s][-m:]
            top.plot(xv, f * y, ".", ms=2, color="0.6", label="data")
        else:
            order = np.lexsort((data.xs, data.q, data.psr))
            xv, xl = np.arange(len(data))[order], "test point (sorted by P_SR, Q_J, x_S)"
            top.plot(
                np.arange(len(data)), f * data.p12[order], ".", ms=2, color="0.6", label="data"
            )
            xv = np.arange(len(data))
        pick = slice(None) if data.kind == "series" else order
        top.plot(xv, f * cal.prediction_before_[s][pick], "--", lw=1, label="start")
        top.plot(xv, f * cal.prediction_[s][pick], lw=1.2, label="fitted")
        top.set(ylabel=label, title=(
            f"{cal.law_.name} {s}: NRMSE {cal.nrmse_before_[s]:.3g} % -> "
            f"{cal.nrmse_after_[s]:.3g} %"))  # fmt: skip
        top.legend(fontsize=7)
        bot.plot(xv, f * cal.residuals_[s][pick], ".", ms=2)
        bot.axhline(0.0, color="k", lw=0.6)
        bot.set(xlabel=xl, ylabel=f"residual {label}")
        for a in (top, bot):
            a.grid(alpha=0.3)
    txt = ", ".join(
        f"{n} = {v:.4g} [{lo:.3g}, {hi:.3g}]"
        for n, v, (lo, hi) in ((n, cal.params_[n], cal.ci_[n]) for n in cal.names_)
    )
    fig.suptitle(f"fit to {data.kind} data (n = {cal.n_obs_}), 95 % CI:\n{txt}", fontsize=9)
    return fig
