"""Text of the stability report: summary lines, point tables, Markdown."""

from __future__ import annotations

import math

__all__ = ["summary_lines", "point_tables", "markdown_report", "intro"]


def _fmt(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "inf" if v == math.inf else "-"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


#: (key, header, scale) of the per-point tables; the tuned design's is split in
#: two (the plant, then the margins) so each fits a laptop-width page
COLUMNS = (
    ("model", "law", None),
    ("preset", "HF preset", None),
    ("x", "x_J [mm]", 1e3),
    ("com", "com [mm]", 1e3),
    ("beta", "beta [GPa]", 1e-9),
    ("psr", "P_SR [MPa]", 1e-6),
    ("load", "F_R [kN]", 1e-3),
    ("v", "v [mm/s]", 1e3),
    ("wh", "w_h [rad/s]", 1),
    ("zeta_h", "zeta_h", 1),
    ("kv", "K_v [1/s]", 1),
    ("kv_bound", "2 zeta_h w_h [1/s]", 1),
    ("gm_db", "GM [dB]", 1),
    ("pm_deg", "PM [deg]", 1),
    ("gm_u_db", "GM input [dB]", 1),
    ("pm_u_deg", "PM input [deg]", 1),
    ("gm_p_db", "GM p-loop [dB]", 1),
    ("pm_p_deg", "PM p-loop [deg]", 1),
    ("disk_margin", "disk margin", 1),
    ("bandwidth", "BW [rad/s]", 1),
    ("kp_max", "kp_max [A/m]", 1),
    ("limit_by", "limit", None),
    ("binds", "binds", None),
    ("flags", "flags", None),
)
#: the columns that say where an operating point is
_WHERE = ("model", "preset", "x", "com", "beta", "psr", "load", "v")
_PLANT = (
    *_WHERE,
    "wh",
    "zeta_h",
    "kv",
    "kv_bound",
    "bandwidth",
    "kp_max",
    "limit_by",
    "binds",
)
_MARGINS = (
    *_WHERE,
    "gm_db",
    "pm_deg",
    "gm_u_db",
    "pm_u_deg",
    "gm_p_db",
    "pm_p_deg",
    "disk_margin",
    "flags",
)
_SHORT = (
    *_WHERE,
    "gm_db",
    "pm_deg",
    "disk_margin",
    "bandwidth",
    "kp_max",
    "binds",
)


def _table(rows, ib, keys):
    if not any(r.get("preset") for r in rows):  # one HF geometry: no preset column
        keys = tuple(k for k in keys if k != "preset")
    cols = [c for c in COLUMNS if c[0] in keys]
    out = []
    for j, p in enumerate(rows):
        p = dict(p, binds="yes" if j == ib else "")
        out.append(
            [
                _fmt(float(p[k]) * s)
                if (s and isinstance(p.get(k), (int, float)))
                else _fmt(p.get(k))
                for k, _h, s in cols
            ]
        )
    return [c[1] for c in cols], out


def point_tables(res, p_rows):
    """(title, header, rows) of the tuned design (every column) and of the P-only one."""
    ib_p = res.p_only.get("binding_index")
    if ib_p is None:
        ib_p = min(range(len(p_rows)), key=lambda j: p_rows[j].get("kp_max") or math.inf)
    t = [
        (
            f"Every operating point, tuned controller ({res.plant} plant): plant and bandwidth",
            *_table(res.points, res.binding_index, _PLANT),
        ),
        (
            f"Every operating point, tuned controller ({res.plant} plant): margins at the "
            "three break points",
            *_table(res.points, res.binding_index, _MARGINS),
        ),
    ]
    if res.controller.get("k_pf"):
        t.append(
            (f"Every operating point, P only ({res.plant} plant)", *_table(p_rows, ib_p, _SHORT))
        )
    return t


def _design(c):
    pf = f", k_pf = {c['k_pf']:.4g} A/Pa, w_pf = {c['w_pf']:.4g} rad/s" if c.get("k_pf") else ""
    return f"kp = {c['kp']:.4g} A/m{pf}"


def _where(b):
    return (
        f"{b['model']}, P_SR = {b['psr'] / 1e6:g} MPa, F_R = {b['load'] / 1e3:.3g} kN, "
        f"v = {b['v'] * 1e3:.3g} mm/s, x_J = {b['x'] * 1e3:.3g} mm "
        f"(com = {b['com'] * 1e3:.4g} mm), "
        f"beta = {b['beta'] / 1e9:.3g} GPa ({b['limit_by']}-limited)"
    )


def summary_lines(res, nom, steps):
    """(quantity, value) rows of the summary table."""
    b, pb = res.binding, res.p_only["binding"]
    worst = min(r["bandwidth"] for r in res.points)
    pw = res.p_only["worst_bandwidth"]
    lines = [
        (
            "plant",
            f"{res.plant}"
            + (
                " (chamber volumes by jack position, bulk modulus)"
                if res.plant == "compressible"
                else " (incompressible oil)"
            ),
        ),
        (
            "specs",
            f"GM >= {res.gm_spec:g} dB, PM >= {res.pm_spec:g} deg at every point, loop at a "
            "time: the position loop, the actuator input (servo command) and the pressure "
            "loop; closed loop stable",
        ),
        ("tuned controller", _design(res.controller) + f" (kp0 = {res.kp0:.4g} A/m)"),
        ("P-only controller", _design(res.p_only["controller"])),
        (
            "worst-case closed-loop bandwidth",
            f"tuned {worst:.4g} rad/s, P only {pw:.4g} rad/s ({worst / pw:.3g}x)",
        ),
        ("binding point (tuned)", _where(b)),
        ("binding point (P only)", _where(pb)),
        (
            "margins at the binding point (tuned)",
            _margins_text(b),
        ),
        (
            "smallest disk margin over the envelope (tuned)",
            _fmt(min(r["disk_margin"] for r in res.points)),
        ),
    ]
    if math.isfinite(b["wh"]):
        lines.append(
            (
                "hydraulic mode at the binding point",
                f"w_h = {b['wh']:.4g} rad/s ({b['wh'] / 2 / math.pi:.3g} Hz), zeta_h = "
                f"{b['zeta_h']:.3g}; K_v = {b['kv']:.3g} 1/s (tuned) and "
                f"{pb['kv']:.3g} 1/s (P only) against 2 zeta_h w_h = {b['kv_bound']:.3g} 1/s",
            )
        )
        whs = [r["wh"] for r in res.points]
        lines.append(
            (
                "hydraulic mode over the envelope",
                f"w_h {min(whs):.4g}-{max(whs):.4g} rad/s, zeta_h "
                f"{min(r['zeta_h'] for r in res.points):.3g}-"
                f"{max(r['zeta_h'] for r in res.points):.3g}",
            )
        )
    m = nom["metrics"]
    lines += [
        (
            f"nominal point ({nom['where']['model']}, {nom['where']['psr'] / 1e6:g} MPa, hold)",
            _nominal_text(m, nom),
        ),
    ]
    for model, s in steps.items():
        lines.append(
            (
                f"small step, linear vs nonlinear with dry friction ({model})",
                f"max abs difference {s['max_abs_diff'] * 1e6:.3g} um for a 0.2 mm step "
                f"({s['rel'] * 100:.2g} % of it)",
            )
        )
    for label, ver in (
        ("tuned", res.verification),
        ("P only", res.p_only.get("verification", {})),
    ):
        for model, v in ver.items():
            lines.append((f"nonlinear verification, {label} ({model})", _verif_text(v)))
    for why in getattr(res, "at_bounds", ()):
        lines.append(("search bound reached", why))
    if res.invalid:
        lines.append(("INVALID", "; ".join(res.invalid)))
    return lines


def _margins_text(b):
    pos = f"GM {_fmt(b['gm_db'])} dB, PM {_fmt(b['pm_deg'])} deg"
    inp = f"input GM {_fmt(b['gm_u_db'])} dB, PM {_fmt(b['pm_u_deg'])} deg"
    if b.get("gm_p_db") is not None and math.isfinite(b["gm_p_db"]):
        inp += f"; pressure loop GM {_fmt(b['gm_p_db'])} dB, PM {_fmt(b['pm_p_deg'])} deg"
    disk = f"+-{_fmt(b['disk_gm_db'])} dB, +-{_fmt(b['disk_pm_deg'])} deg"
    return f"{pos}; {inp}; disk margin {_fmt(b['disk_margin'])} ({disk})"


def _nominal_text(m, nom):
    lin = f"GM {_fmt(m['gm_db'])} dB, PM {_fmt(m['pm_deg'])} deg, bandwidth {_fmt(m['bandwidth'])}"
    st = nom["step"]
    step = f"rise {st['RiseTime'] * 1e3:.3g} ms, overshoot {st['Overshoot']:.3g} %"
    return f"{lin} rad/s; linear step {step}; static stiffness {nom['stiffness'] / 1e6:.4g} N/um"


def _verif_text(v):
    s = v["seed"]
    if "error" in s:
        return f"seed scenario failed: {s['error']}"
    out = [
        f"seed NRMSE {s['tracking_nrmse']:.3g} %, first-step overshoot {s['overshoot_pct']:.3g}"
        f" %, last step {'decays' if s['last_step_decay']['decays'] else 'DOES NOT DECAY'}"
    ]
    for n in ("small_step", "large_step"):
        st = v.get(n, {})
        if "error" in st:
            out.append(f"{n} failed")
        elif st:
            d = st["decay"]
            osc = (
                f"oscillation decays at {d['decay_rate']:.3g} 1/s (zeta {d['zeta']:.2f})"
                if d["oscillating"]
                else "no oscillation"
            )
            out.append(
                f"{n.replace('_', ' ')} overshoot {st['overshoot_pct']:.3g} %, {osc}"
                + ("" if d["decays"] else ", DOES NOT DECAY")
            )
    sd = v.get("sine_dwell")
    if sd:
        out.append(
            f"sine dwell vs linear (no dry friction, {len(sd['omega'])} frequencies): "
            f"{sd['max_db']:.2g} dB, {sd['max_deg']:.2g} deg"
        )
    return "; ".join(out)


def intro(meta):
    return (
        f"Parameter file: {meta['params_file']}. Generated {meta['date']} with "
        + ", ".join(f"{k} {v}" for k, v in meta["versions"].items())
        + f". Plant: {meta['plant']}. Dry friction at hold points linearised as: "
        f"{meta['friction']}. Margins with python-control's definitions (stability_margins, "
        "read off the frequency response; the disk margin by the formula of "
        "control.disk_margins) on the CasADi AD linearisation; "
        + (
            "the controller of the parameter file, evaluated as it is."
            if meta.get("fixed")
            else "controller tuned by ehsvctl.tune_gain."
        )
    )


def markdown_report(meta, summary, tables, captions):
    out = [
        f"# ehsvctl linearised stability report: {meta['plant']} plant",
        "",
        intro(meta),
        "",
        "## Summary",
        "",
        "| quantity | value |",
        "|---|---|",
    ]
    out += [f"| {k} | {v} |" for k, v in summary]
    for name, cap in captions.items():
        out += ["", f"## {cap}", "", f"![{cap}]({name})"]
    for title, head, rows in tables:
        out += ["", f"## {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out) + "\n"
