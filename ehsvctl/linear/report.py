"""Linearised stability report: report.html, report.md, margins.json, PNGs.

The report tunes the position-loop gain over the envelope
(:func:`~ehsvctl.linear.tune.tune_gain`) and documents it: Bode of the
binding loop with margins marked, root locus with the chosen gain, margin
maps over the envelope, small-step responses linear versus nonlinear and a
table of numbers.  HTML embeds the PNGs (base64) so it is one
self-contained file; the Markdown links the PNGs shipped next to it.
Everything is written through :func:`ehsvctl.io.output_dir` (temporary
directory, then rename; no silent overwrite).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..eha import EHAParams
    from .tune import Envelope, TuneResult


__all__ = ["write_report", "FIGURES", "REPORT_FILES"]

FIGURES = ("bode.png", "root_locus.png", "margin_map.png", "steps.png")
REPORT_FILES = ("report.html", "report.md", "margins.json") + FIGURES
STEP_HEIGHT = 2e-4  # m: small enough to keep the current below saturation


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _fmt(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "inf" if v == math.inf else "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


_COLUMNS = (
    ("model", "law", None),
    ("psr", "P_SR [MPa]", 1e-6),
    ("load", "F_R [kN]", 1e-3),
    ("v", "v [mm/s]", 1e3),
    ("gm_db", "GM [dB]", 1),
    ("pm_deg", "PM [deg]", 1),
    ("wcg", "w_180 [rad/s]", 1),
    ("wcp", "w_c [rad/s]", 1),
    ("bandwidth", "BW [rad/s]", 1),
    ("kp_max", "kp_max [A/m]", 1),
    ("limit_by", "limit", None),
    ("flags", "flags", None),
)


def _rows(points):
    out = []
    for p in points:
        row = []
        for key, _, scale in _COLUMNS:
            v = p.get(key)
            row.append(
                _fmt(v * scale)
                if (scale and isinstance(v, (int, float)) and v is not None)
                else _fmt(v)
            )
        out.append(row)
    return [c[1] for c in _COLUMNS], out


def _summary(res, nominal, steps, baseline):
    m, b = nominal["metrics"], res.binding
    lines = [
        ("tuned servo gain kp", f"{res.gain:.4g} A/m (started from kp0 = {res.kp0:.4g} A/m)"),
        ("specs", f"GM >= {res.gm_spec:g} dB, PM >= {res.pm_spec:g} deg at every point"),
        (
            "binding point",
            f"{b['model']}, P_SR = {b['psr'] / 1e6:g} MPa, F_R = "
            f"{b['load'] / 1e3:.3g} kN, v = {b['v'] * 1e3:.3g} mm/s "
            f"({b['limit_by']}-limited)",
        ),
        (
            f"nominal point ({nominal['where']['model']}, "
            f"{nominal['where']['psr'] / 1e6:g} MPa, no load, hold)",
            f"GM {_fmt(m['gm_db'])} dB at {_fmt(m['wcg'])} rad/s, PM {_fmt(m['pm_deg'])} deg "
            f"at {_fmt(m['wcp'])} rad/s, bandwidth {_fmt(m['bandwidth'])} rad/s",
        ),
        (
            "nominal linear step (tuned)",
            f"rise {nominal['step']['RiseTime'] * 1e3:.3g} ms, "
            f"overshoot {nominal['step']['Overshoot']:.3g} %, "
            f"settling {nominal['step']['SettlingTime'] * 1e3:.3g} ms",
        ),
        ("static stiffness (tuned, nominal)", f"{nominal['stiffness'] / 1e6:.4g} N/um"),
    ]
    for model, s in steps.items():
        lines.append(
            (
                f"small step, linear vs nonlinear with dry friction ({model})",
                f"max abs difference {s['max_abs_diff'] * 1e6:.3g} um for a "
                f"{STEP_HEIGHT * 1e3:g} mm step ({s['rel'] * 100:.2g} % of it)",
            )
        )
    for label, ver in (("tuned gain", res.verification), ("kp0", baseline)):
        for model, v in ver.items():
            if "error" in v:
                lines.append(
                    (f"seed scenario at {label} ({model})", f"simulation failed: {v['error']}")
                )
                continue
            lines.append(
                (
                    f"seed scenario at {label} ({model})",
                    f"tracking NRMSE {v['tracking_nrmse']:.3g} %, first-step "
                    f"overshoot {v['overshoot_pct']:.3g} %",
                )
            )
    return lines


def _nominal(res):
    """Analysis at the first model, highest P_SR, no load, hold."""
    from .analysis import closed_loop, dynamic_stiffness, loop_metrics, step_metrics
    from .linearize import linearize
    from .trim import trim

    cands = [
        (w, op, L0)
        for (w, op, L0) in res.loops
        if w["load_fraction"] == 0
        and w["speed_fraction"] == 0
        and w["model"] == res.envelope.models[0]
    ]
    w, op, L0 = max(cands, key=lambda c: c[0]["psr"]) if cands else res.loops[0]
    L = (res.gain / res.kp0) * L0
    from ..eha import EHA

    eha = EHA(w["model"], params=res.params.replace(kp=res.gain))
    op = trim(eha, com=w["com"], load=w["load"], psr=w["psr"], v=w["v"])
    sys = linearize(eha, op, loop="closed", warn=False)
    G_xF = sys[sys.output_labels.index("x"), sys.input_labels.index("load")]
    return dict(
        where=w,
        op=op,
        L=L,
        L0=L0,
        eha=eha,
        sys=sys,
        metrics=loop_metrics(L).to_dict(),
        step=step_metrics(closed_loop(L)),
        stiffness=float(dynamic_stiffness(G_xF, [0.0])[0]),
    )


def write_report(
    out: str | Path,
    params: EHAParams | str | Path | None = None,
    *,
    params_file: str | Path | None = None,
    gm: float = 6.0,
    pm: float = 45.0,
    envelope: Envelope | None = None,
    friction: str = "viscous",
    force: bool = False,
    invocation: dict[str, Any] | None = None,
) -> tuple[Path, TuneResult]:
    """Tune the loop over the envelope and write the stability report to ``out``.

    Parameters
    ----------
    out : path
        Output directory (created); existing report files need ``force``.
    params : EHAParams or path, optional
        EHA parameters, or a TOML file with an ``[eha]`` table.
    gm, pm, envelope, friction
        As :func:`ehsvctl.tune_gain`.
    invocation : dict, optional
        Run record of the calling command (command line, options, input file
        hashes), written into margins.json.

    Returns
    -------
    (Path, TuneResult)
        The report directory and the tuning result it documents.
    """
    from ..io import check_outputs, jsonable, output_dir, versions
    from .figures import (
        plot_loop_bode,
        plot_margin_map,
        plot_root_locus,
        plot_steps,
        step_comparison,
    )
    from .tune import tune_gain

    check_outputs(out, REPORT_FILES, force)  # fail before the expensive part
    if isinstance(params, (str, Path)):
        params_file = params_file or str(params)
    res = tune_gain(params, envelope=envelope, gm=gm, pm=pm, friction=friction)
    from ..eha import EHA
    from .linearize import linearize
    from .trim import trim

    nom = _nominal(res)
    b = res.binding
    Lb0 = res.loops[res.binding_index][2]
    figs = {
        "bode.png": plot_loop_bode(
            (res.gain / res.kp0) * Lb0,
            title=f"Loop at the binding point ({b['model']}, "
            f"{b['psr'] / 1e6:g} MPa), kp = {res.gain:.3g} A/m",
        ),
        "root_locus.png": plot_root_locus(Lb0, res.kp0, res.gain),
        "margin_map.png": plot_margin_map(res),
    }
    curves, steps = [], {}
    for model in res.envelope.models:
        eha = EHA(model, params=res.params.replace(kp=res.gain))
        op0 = trim(eha, com=0.0, load=0.0, psr=nom["where"]["psr"])
        sys = linearize(eha, op0, warn=False)
        t, yl, yn = step_comparison(eha, sys, STEP_HEIGHT, psr=nom["where"]["psr"])
        curves.append((model, t, yl, yn))
        d = float(np.max(np.abs(yl - yn)))
        steps[model] = dict(max_abs_diff=d, rel=d / STEP_HEIGHT)
    figs["steps.png"] = plot_steps(curves)
    pngs = {k: _png(f) for k, f in figs.items()}
    from .tune import verify_gain

    baseline = verify_gain(res.params, res.kp0, res.envelope.models)
    meta = dict(
        date=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        params_file=params_file or "(defaults: EHAParams())",
        versions=versions("control"),
        friction=friction,
    )
    margins = jsonable(
        dict(
            meta,
            gain=res.gain,
            kp0=res.kp0,
            gm_spec=res.gm_spec,
            pm_spec=res.pm_spec,
            binding=res.binding,
            verification=res.verification,
            verification_kp0=baseline,
            small_step=steps,
            nominal=dict(nom["metrics"], step=nom["step"], static_stiffness=nom["stiffness"]),
            points=res.points,
            invalid=list(res.invalid),
            invocation=invocation,
        )
    )
    summary = _summary(res, nom, steps, baseline)
    head, rows = _rows(res.points)
    with output_dir(out, REPORT_FILES, force=force) as tmp:
        for k, data in pngs.items():
            (tmp / k).write_bytes(data)
        (tmp / "margins.json").write_text(json.dumps(margins, indent=2))
        (tmp / "report.md").write_text(_markdown(meta, summary, head, rows))
        (tmp / "report.html").write_text(_html(meta, summary, head, rows, pngs))
    return Path(out), res


_CAPTIONS = {
    "bode.png": "Bode of the loop L = x_J/err at the binding point, margins marked",
    "root_locus.png": "Root locus vs the servo gain, the tuned gain marked",
    "margin_map.png": "Gain/phase margins and bandwidth over the envelope",
    "steps.png": "Small command step (0.2 mm, tuned gain): linear model (dry "
    "friction as viscous) vs nonlinear simulation (with dry friction)",
}


def _intro(meta):
    return (
        f"Parameter file: {meta['params_file']}. Generated {meta['date']} with "
        + ", ".join(f"{k} {v}" for k, v in meta["versions"].items())
        + f". Dry friction at hold points linearised as: {meta['friction']}. "
        "Margins from python-control stability_margins on the CasADi AD "
        "linearisation of the loop broken at the position error."
    )


def _markdown(meta, summary, head, rows):
    out = [
        "# ehsvctl linearised stability report",
        "",
        _intro(meta),
        "",
        "## Summary",
        "",
        "| quantity | value |",
        "|---|---|",
    ]
    out += [f"| {k} | {v} |" for k, v in summary]
    for name, cap in _CAPTIONS.items():
        out += ["", f"## {cap}", "", f"![{cap}]({name})"]
    out += [
        "",
        "## Margins at every operating point (tuned gain)",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + "\n"


def _html(meta, summary, head, rows, pngs):
    e = html.escape
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>ehsvctl stability report</title><style>body{font-family:sans-serif;"
        "max-width:1100px;margin:auto}table{border-collapse:collapse;font-size:90%}"
        "td,th{border:1px solid #bbb;padding:2px 6px}</style></head><body>",
        "<h1>ehsvctl linearised stability report</h1>",
        f"<p>{e(_intro(meta))}</p>",
        "<h2>Summary</h2><table>",
    ]
    parts += [f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in summary]
    parts.append("</table>")
    for name, cap in _CAPTIONS.items():
        b64 = base64.b64encode(pngs[name]).decode("ascii")
        parts.append(f"<h2>{e(cap)}</h2><img alt='{e(cap)}' src='data:image/png;base64,{b64}'>")
    parts.append(
        "<h2>Margins at every operating point (tuned gain)</h2><table><tr>"
        + "".join(f"<th>{e(h)}</th>" for h in head)
        + "</tr>"
    )
    parts += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows]
    parts.append("</table></body></html>")
    return "\n".join(parts) + "\n"
