"""The monitor's figure and its output set (``ehsvctl monitor --out DIR``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..io import jsonable, output_dir, versions, write_csv

__all__ = ["plot_monitor", "save_monitor", "OUTPUT_NAMES"]

#: the files of ``--out``
OUTPUT_NAMES = (
    "monitor.json",
    "residuals.csv",
    "residuals.csv-metadata.json",  # its units (W3C CSVW)
    "residuals.png",
    "report.md",
)
#: SI unit of every column of ``residuals.csv`` (``MonitorResult.to_pandas``):
#: the flow residual is a velocity ratio, the hold one a current over i_rated,
#: the sensor one an apparent speed; scores are multiples of the acceptance
RESIDUAL_UNITS = dict(
    t="s", com="m", x_meas="m", i="A", p12="Pa", psr_meas="Pa",
    twin_x="m", twin_i="A", twin_p12="Pa",
    flow_residual="1", flow_score="1", hold_residual="1", hold_score="1",
    sensor_residual="m/s", sensor_score="1",
)  # fmt: skip


def plot_monitor(res):
    """Five panels: position, current, flow ratio and hold current with their
    nominal bands, and each channel's score (alarm above 1)."""
    import matplotlib.pyplot as plt

    cal = res.calibration
    t, p, tw = res.t, res.plant_run, res.twin_run
    fig, ax = plt.subplots(5, 1, sharex=True, figsize=(8, 11))
    ax[0].plot(t, 1e3 * p["x_meas"], label="x measured (plant)")
    ax[0].plot(t, 1e3 * tw["x"], "--", label=f"x twin ({cal.twin})")
    ax[0].plot(t, 1e3 * p["com"], "k:", lw=0.8, label="Com")
    ax[0].set_ylabel("x_J [mm]")
    ax[1].plot(t, 1e3 * p["i"], label="i measured")
    ax[1].plot(t, 1e3 * tw["i"], "--", label="i twin")
    ax[1].set_ylabel("i [mA]")
    panels = ((ax[2], "flow", "v_meas / v_twin [-]"), (ax[3], "hold", "Δi / i_rated [-]"))
    for a, ch, label in panels:
        r, b = res.residuals[ch]
        lo, hi = cal.bands_[ch]
        on = (b >= 0) & np.isfinite(lo[np.maximum(b, 0)])
        bb = np.maximum(b, 0)
        a.plot(t, np.where(on, r, np.nan), ".", ms=2, label=f"{ch} residual")
        a.fill_between(t, np.where(on, lo[bb], np.nan), np.where(on, hi[bb], np.nan),
                       color="tab:green", alpha=0.25, label="nominal band")  # fmt: skip
        a.set_ylabel(label)
    for ch in res.score:
        ax[4].plot(t, res.score[ch], label=ch)
    ax[4].axhline(1.0, color="k", lw=0.8)
    ax[4].set_ylabel("score (alarm > 1)")
    ax[4].set_xlabel("t [s]")
    for f in res.faults:
        for a in ax:
            a.axvline(f.onset, color="tab:red", lw=0.8, ls="--")
    if res.alarm:
        for a in ax:
            a.axvline(res.t_alarm, color="tab:red", lw=1.5)
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize="x-small")
    faults = ", ".join(map(str, res.faults)) or "no fault"
    verdict = f"alarm at {res.t_alarm:.3f} s ({res.channel})" if res.alarm else "no alarm"
    ax[0].set_title(f"plant {cal.plant}, twin {cal.twin}: {faults}; {verdict}", fontsize=10)
    fig.tight_layout()
    return fig


def _report(res) -> str:
    d = res.to_dict()
    cal = res.calibration
    lines = [
        f"# Health monitor: plant {cal.plant}, twin {cal.twin}",
        "",
        f"Faults injected: {', '.join(d['faults']) or 'none'}.",
        "",
        "| alarm | t_alarm [s] | delay [s] | channel | isolated | candidates |",
        "|---|---|---|---|---|---|",
        "| {} | {} | {} | {} | {} | {} |".format(
            d["alarm"],
            "-" if d["t_alarm"] is None else f"{d['t_alarm']:.3f}",
            "-" if d["delay"] is None else f"{d['delay']:.3f}",
            d["channel"] or "-",
            d["isolated"] or "-",
            ", ".join(d["candidates"]) or "-",
        ),
        "",
        f"Calibration: {cal.n_runs_} nominal runs; thresholds (exceedance units) "
        + ", ".join(f"{k} {v:.3g}" for k, v in cal.theta_.items())
        + f"; false-alarm rate 0 of {cal.n_runs_} left-out calibration runs.",
        "",
        "![residuals](residuals.png)",
        "",
    ]
    return "\n".join(lines)


def save_monitor(res, out, force: bool = False) -> Path:
    """Write ``monitor.json``, ``residuals.csv``, ``residuals.png`` and ``report.md``
    into ``out`` (all or nothing; existing files kept unless ``force``)."""
    from .._mpl import pyplot_for_files

    plt = pyplot_for_files()
    record = dict(res.to_dict(), calibration=res.calibration.to_dict(), versions=versions())
    with output_dir(out, OUTPUT_NAMES, force=force) as tmp:
        (tmp / "monitor.json").write_text(json.dumps(jsonable(record), indent=2) + "\n")
        write_csv(res.to_pandas(), tmp / "residuals.csv", RESIDUAL_UNITS)
        fig = res.plot()
        fig.savefig(tmp / "residuals.png", dpi=110)
        plt.close(fig)
        (tmp / "report.md").write_text(_report(res))
    return Path(out)
