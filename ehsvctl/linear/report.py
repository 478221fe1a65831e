"""Linearised stability report: report.html, report.md, margins.json, PNGs.

The report designs the servo controller over the envelope
(:func:`~ehsvctl.linear.tune.tune_gain`, on the compressible plant unless the
rigid one is asked for) and documents it beside the best proportional
controller: per point the hydraulic mode (w_h, zeta_h read off the plant's
poles), the K_v < 2 zeta_h w_h check, GM/PM at both break points, the disk
margin and which point binds; a Bode of the binding loop that shows the
resonance, the root locus, a margin map over jack position x bulk modulus,
and the nonlinear verification (small and large steps, seed scenario, with
the decay of any oscillation measured; sine dwell against the linear model).
HTML embeds the PNGs (one self-contained file), the Markdown links them.
Everything is written through :func:`ehsvctl.io.output_dir` (temporary
directory, then rename; no silent overwrite).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .report_text import markdown_report, point_tables, summary_lines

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


def _nominal(res):
    """Analysis at the first law, highest P_SR, no load, hold, mid-stroke, nominal beta."""
    from ..eha import EHA
    from .analysis import closed_loop, dynamic_stiffness, loop_metrics, step_metrics
    from .linearize import linearize
    from .structured import Controller
    from .trim import trim

    cands = [
        j
        for j, pt in enumerate(res.loops)
        if pt.where["load_fraction"] == 0
        and pt.where["v"] == 0
        and pt.where["model"] == res.envelope.models[0]
        and pt.where["beta_fraction"] == 1.0
    ]
    j = max(cands, key=lambda j: (res.loops[j].where["psr"], -abs(res.loops[j].where["x"])))
    pt = res.loops[j]
    ctrl = Controller(**res.controller)
    L = ctrl.position_loop(pt.G)
    w = pt.where
    p = res.params.replace(compressible=res.plant == "compressible")
    eha = EHA(w["model"], params=p, valve_params=res.valve_params.get(w["model"]))
    op = trim(eha, x=w["x"], load=w["load"], psr=w["psr"], v=w["v"])
    sys = linearize(eha, op, loop="closed", warn=False)
    G_xF = sys[sys.output_labels.index("x"), sys.input_labels.index("load")]
    return dict(
        where=w,
        index=j,
        L=L,
        eha=eha,
        sys=sys,
        metrics=loop_metrics(L).to_dict(),
        step=step_metrics(closed_loop(L)),
        stiffness=float(dynamic_stiffness(G_xF, [0.0])[0]),
    )


def _figures(res, nom, p_rows):
    from ..eha import EHA
    from .figures import (
        plot_loop_bode,
        plot_margin_map,
        plot_root_locus,
        plot_steps,
        step_comparison,
    )
    from .linearize import linearize
    from .structured import Controller
    from .trim import trim

    ctrl, p_ctrl = Controller(**res.controller), Controller(**res.p_only["controller"])
    pt, b = res.loops[res.binding_index], res.binding
    where = (
        f"{b['model']}, {b['psr'] / 1e6:g} MPa, F_R {b['load'] / 1e3:.3g} kN, "
        f"v {b['v'] * 1e3:.3g} mm/s, x_J {b['x'] * 1e3:.3g} mm (com {b['com'] * 1e3:.4g} mm), "
        f"beta {b['beta'] / 1e9:.3g} GPa"
    )
    loops = [("tuned", ctrl.position_loop(pt.G))]
    if ctrl.k_pf:
        loops.insert(0, (f"P only (kp {p_ctrl.kp:.3g})", p_ctrl.position_loop(pt.G)))
    figs = {
        "bode.png": plot_loop_bode(
            loops,
            wh=pt.wh,
            title=f"Position loop x_J/err at the binding point, {res.plant} plant\n({where})",
        ),
        "root_locus.png": plot_root_locus(
            Controller(1.0, ctrl.k_pf, ctrl.w_pf).position_loop(pt.G),
            res.kp0,
            ctrl.kp,
            wh=pt.wh,
            title=f"Root locus vs kp at the binding point ({b['model']}, {res.plant} plant), "
            "k_pf, w_pf fixed",
        ),
        "margin_map.png": plot_margin_map(
            res,
            [("P only", p_rows), ("tuned", res.points)] if ctrl.k_pf else [("tuned", res.points)],
        ),
    }
    psr = nom["where"]["psr"]
    small: list[tuple[str, Any, Any, str]] = [("Com", None, None, "-")]
    steps: dict[str, dict[str, float]] = {}
    p = res.params.replace(compressible=res.plant == "compressible")
    for model in res.envelope.models:
        eha = EHA(model, params=p, valve_params=res.valve_params.get(model))
        sys = linearize(eha, trim(eha, com=0.0, load=0.0, psr=psr), warn=False)
        t, yl, yn = step_comparison(eha, sys, STEP_HEIGHT, psr=psr)
        small[0] = ("Com", t, np.where(t >= 0.01, STEP_HEIGHT, 0.0), "-")
        small += [(f"{model} nonlinear", t, yn, "-"), (f"{model} linear", t, yl, "--")]
        d = float(np.max(np.abs(yl - yn)))
        steps[model] = dict(max_abs_diff=d, rel=d / STEP_HEIGHT)
    panels = [(f"Small step 0.2 mm, tuned, {res.plant}: linear vs nonlinear", small, "")]
    large: list[tuple[str, Any, Any, str]] = []
    note: list[str] = []
    for lab, ver in (("tuned", res.verification), ("P only", res.p_only.get("verification", {}))):
        for model, v in ver.items():
            st = v.get("large_step", {})
            if "trace" in st:
                if not large:
                    large.append(("Com", st["trace"]["t"], st["trace"]["com"], "-"))
                large.append(
                    (
                        f"{model} {lab}",
                        st["trace"]["t"],
                        st["trace"]["x"],
                        "-" if lab == "tuned" else ":",
                    )
                )
                note.append(f"{model} {lab}: {_decay_text(st['decay'])}")
    if large:
        panels.append(("Large step 10 mm (current saturates), nonlinear", large, "\n".join(note)))
    seed = _seed_curves(res)
    if seed:
        panels.append(("Seed scenario (section 7), nonlinear, tuned", *seed))
    figs["steps.png"] = plot_steps(
        panels, title=f"Nonlinear verification on the {res.plant} plant"
    )
    return figs, steps


def _decay_text(d):
    if not d["oscillating"]:
        return f"no oscillation (tail {d['tail_ptp'] * 1e6:.2g} um)"
    return f"decay {d['decay_rate']:.3g} 1/s, zeta {d['zeta']:.2f}"


def _seed_curves(res):
    from ..eha import EHA, seed_scenario

    p = res.params.replace(compressible=res.plant == "compressible")
    curves: list[tuple[str, Any, Any, str]] = []
    note: list[str] = []
    for model in res.envelope.models:
        r = EHA(model, params=p, valve_params=res.valve_params.get(model)).simulate(
            seed_scenario()
        )
        if not curves:
            curves.append(("Com", r.t, r["com"], "-"))
        curves.append((model, r.t, r["x"], "-"))
        v = res.verification.get(model, {}).get("seed", {})
        if "last_step_decay" in v:
            note.append(
                f"{model}: NRMSE {v['tracking_nrmse']:.3g} %, last step "
                f"{_decay_text(v['last_step_decay'])}"
            )
    return (curves, "\n".join(note)) if curves else None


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
    plant: str = "compressible",
    pressure_feedback: bool = True,
    corner_range: tuple[float, float] | None = None,
    valve_params: dict[str, dict[str, float]] | None = None,
    hf_presets: tuple[str, ...] = (),
    fixed: bool = False,
    progress: bool | None = False,
) -> tuple[Path, TuneResult]:
    """Design (or, with ``fixed``, evaluate) the controller and write the report to ``out``.

    Parameters
    ----------
    out : path
        Output directory (created); existing report files need ``force``.
    params : EHAParams or path, optional
        EHA parameters, or a TOML file with an ``[eha]`` table.
    gm, pm, envelope, friction, plant, pressure_feedback, corner_range, valve_params, fixed
        As :func:`ehsvctl.tune_gain`.
    hf_presets : sequence of str
        As :func:`ehsvctl.tune_gain`.
    invocation : dict, optional
        Run record of the calling command, written into margins.json.
    progress : bool or None
        tqdm bar on stderr (tuning, then the report's own steps); None: only
        when stderr is a terminal.

    Returns
    -------
    (Path, TuneResult)
        The report directory and the result it documents.
    """
    from .._mpl import pyplot_for_files
    from ..io import check_outputs, jsonable, output_dir, versions
    from .search import p_only_rows
    from .tune import CORNER_RANGE, tune_gain

    check_outputs(out, REPORT_FILES, force)  # fail before the expensive part
    if isinstance(params, (str, Path)):
        params_file = params_file or str(params)
    res = tune_gain(
        params,
        envelope=envelope,
        gm=gm,
        pm=pm,
        friction=friction,
        plant=plant,
        pressure_feedback=pressure_feedback,
        corner_range=corner_range or CORNER_RANGE,
        valve_params=valve_params,
        hf_presets=hf_presets,
        fixed=fixed,
        progress=progress,
    )
    bar = _bar(progress)
    p_rows = p_only_rows(res)
    nom = _nominal(res)
    pyplot_for_files()  # Agg for the PNGs unless the user chose a backend
    figs, steps = _figures(res, nom, p_rows)
    _tick(bar)
    pngs = {k: _png(f) for k, f in figs.items()}
    _tick(bar)
    meta = dict(
        date=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        params_file=params_file or "(defaults: EHAParams())",
        versions=versions("control"),
        friction=friction,
        plant=res.plant,
        fixed=fixed,
    )
    d = res.to_dict()
    margins = jsonable(
        dict(
            meta,
            **{
                k: d[k]
                for k in (
                    "gain",
                    "kp0",
                    "gm_spec",
                    "pm_spec",
                    "controller",
                    "params",
                    "binding",
                    "verification",
                    "envelope",
                    "invalid",
                    "at_bounds",
                    "beta",
                    "hf_presets",
                )
            },
            p_only=dict(d["p_only"], points=p_rows),
            small_step=steps,
            nominal=dict(nom["metrics"], step=nom["step"], static_stiffness=nom["stiffness"]),
            points=res.points,
            invocation=invocation,
        )
    )
    summary = summary_lines(res, nom, steps)
    tables = point_tables(res, p_rows)
    with output_dir(out, REPORT_FILES, force=force) as tmp:
        for k, data in pngs.items():
            (tmp / k).write_bytes(data)
        (tmp / "margins.json").write_text(json.dumps(margins, indent=2))
        (tmp / "report.md").write_text(markdown_report(meta, summary, tables, _CAPTIONS))
        (tmp / "report.html").write_text(_html(meta, summary, tables, pngs))
    if bar is not None:
        bar.close()
    return Path(out), res


def _bar(progress):
    if progress is False:
        return None
    import sys

    from tqdm.auto import tqdm

    return tqdm(
        total=2,
        desc="ehsvctl report",
        unit="step",
        file=sys.stderr,
        leave=False,
        disable=None if progress is None else False,
    )


def _tick(bar):
    if bar is not None:
        bar.update(1)


_CAPTIONS = {
    "bode.png": "Bode of the position loop x_J/err at the binding point, P only and tuned, "
    "margins and the hydraulic mode marked",
    "root_locus.png": "Root locus vs kp (pressure-feedback gains fixed), tuned kp and kp0 marked",
    "margin_map.png": "Worst GM, PM and bandwidth over jack position x bulk modulus",
    "steps.png": "Nonlinear verification: small step (linear vs nonlinear), large step and "
    "seed scenario with the command, oscillation decay measured",
}


def _html(meta, summary, tables, pngs):
    from .report_text import intro

    e = html.escape
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>ehsvctl stability report ({e(meta['plant'])} plant)</title>",
        "<style>body{font-family:sans-serif;"
        "max-width:1300px;margin:auto}table{border-collapse:collapse;font-size:80%}"
        "td,th{border:1px solid #bbb;padding:2px 4px}img{max-width:100%;height:auto}"
        "</style></head><body>",
        f"<h1>ehsvctl linearised stability report: {e(meta['plant'])} plant</h1>",
        f"<p>{e(intro(meta))}</p>",
        "<h2>Summary</h2><table>",
    ]
    parts += [f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in summary]
    parts.append("</table>")
    for name, cap in _CAPTIONS.items():
        b64 = base64.b64encode(pngs[name]).decode("ascii")
        parts.append(f"<h2>{e(cap)}</h2><img alt='{e(cap)}' src='data:image/png;base64,{b64}'>")
    for title, head, rows in tables:
        parts.append(
            f"<h2>{e(title)}</h2><table><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr>"
        )
        parts += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows]
        parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
