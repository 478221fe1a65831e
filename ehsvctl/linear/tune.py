"""Loop design over an operating envelope: P only, and P plus pressure feedback.

At every envelope point the actuator is trimmed and linearised once into the
plant G from the servo command to (x_J, v, P12) (:mod:`~ehsvctl.linear.plant`);
the plant is the compressible one unless the rigid one is asked for.  Every
controller of the form u = kp (Com - x_J) - k_pf HP(s) P12 is then loop algebra
on G (:mod:`~ehsvctl.linear.structured`), so the search costs no further
linearisation.

Specs: GM >= gm and PM >= pm both on the position loop (broken at the error,
pressure loop closed) and at the actuator input (broken at the servo command,
all paths at once), and a stable closed loop, at every point.  The objective
is the worst closed-loop bandwidth over the envelope.

* **P only**: the largest kp meeting the specs at every point (the smallest
  per-point limit, exact for any crossing pattern); bandwidth is then scanned
  over kp up to it, and the best kept (it is checked, not assumed, to grow).
* **P + pressure feedback**: for each (k_pf, w_pf) the same kp limit; the pair is
  searched on a log grid, then polished by Nelder-Mead (scipy.optimize), for
  the largest worst-case bandwidth.

Both results are re-evaluated exactly with python-control at every point
(margins, disk margins, poles; :func:`~ehsvctl.linear.results.evaluate`), and
verified by nonlinear simulation (:mod:`~ehsvctl.linear.verify`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from .. import guard
from .envelope import (
    DEFAULT_MODELS,
    PLANTS,
    Envelope,
    EnvelopePoint,
    _label,
    build_points,
    no_load_speed,
)
from .results import evaluate, meets
from .search import _best_kp, _given, _p_only_summary, _search_pf
from .structured import Controller, LoopSet
from .verify import SIM_RETRIES, verify_controller, verify_gain

if TYPE_CHECKING:
    from pathlib import Path

    import pandas as pd
    from matplotlib.figure import Figure

    from ..eha import EHAParams, Scenario

__all__ = [
    "Envelope",
    "TuneResult",
    "EnvelopePoint",
    "tune_gain",
    "check_specs",
    "build_points",
    "DEFAULT_MODELS",
    "PLANTS",
    "no_load_speed",
    "verify_gain",
    "SIM_RETRIES",
]

#: searched pressure-feedback corners [rad/s] (the gains: search.K_PF_RANGE)
CORNER_RANGE = (30.0, 300.0)


def check_specs(gm_db: float, pm_deg: float) -> tuple[float, float]:
    """Validate margin specs: 0 <= GM < 60 dB, 0 <= PM < 90 deg."""
    for name, val, hi, unit in (("gm", gm_db, 60.0, "dB"), ("pm", pm_deg, 90.0, "deg")):
        try:
            v = float(val)
        except (TypeError, ValueError):
            raise ValueError(f"{name}={val!r} is not a number [{unit}]") from None
        if not (math.isfinite(v) and 0.0 <= v < hi):
            raise ValueError(
                f"{name}={val!r} {unit} is out of range; allowed [0, {hi:g}) {unit}"
                + (
                    " (a type-1 loop never has PM >= 90 deg at a finite crossover)"
                    if name == "pm"
                    else ""
                )
            )
    return float(gm_db), float(pm_deg)


def _no_traces(d):
    """``d`` without the simulated traces (``trace`` keys), for JSON."""
    if isinstance(d, dict):
        return {k: _no_traces(v) for k, v in d.items() if k != "trace"}
    return d


@dataclass
class TuneResult:
    """Outcome of :func:`tune_gain`.

    ``controller`` (kp, k_pf, w_pf) is the recommended design: P + pressure
    feedback where it was searched, else P only; ``gain`` its kp [A/m];
    ``params`` the EHA parameters with it applied (``params_overrides()``
    gives the fields a TOML needs); ``plant`` "compressible" or "rigid";
    ``points`` one row per envelope point at ``controller`` (margins at both
    break points, disk margin, bandwidth, hydraulic mode, K_v, the point's own
    kp limit); ``binding`` the row that limits kp; ``p_only`` the same for the
    best proportional controller; ``verification`` per valve law the nonlinear
    runs (seed scenario, small and large steps with their decay).
    """

    gain: float
    kp0: float
    gm_spec: float
    pm_spec: float
    binding: dict
    points: list
    envelope: Envelope
    params: EHAParams
    controller: dict = field(default_factory=dict)
    plant: str = "compressible"
    valve_params: dict = field(default_factory=dict)
    p_only: dict = field(default_factory=dict)
    verification: dict = field(default_factory=dict)
    binding_index: int = 0
    loops: list = field(default_factory=list, repr=False)
    bandwidth_scan: dict = field(default_factory=dict, repr=False)
    search: dict = field(default_factory=dict, repr=False)
    #: why the result is not to be trusted as is (empty: fine): a gain set by the
    #: kp_range cap, a verification run flagged by ehsvctl.plausibility
    invalid: tuple = ()
    #: searched gains that ended on an end of their search range (and why that
    #: range is kept); empty when the optimum is inside every range
    at_bounds: tuple = ()
    #: HF geometries (``HFParams`` preset names) the envelope's HF points cover;
    #: empty: the default (the seed's overlapped valve) only
    hf_presets: tuple = ()

    def __repr__(self):
        from .._repr import si

        b = self.binding or {}
        where = ", ".join(
            f"{n} {si(b[k], u)}"
            for k, n, u in (
                ("x", "x_J", "m"),
                ("com", "com", "m"),
                ("psr", "psr", "Pa"),
                ("load", "load", "N"),
            )
            if k in b
        )
        seeds = {m: v.get("seed", v) for m, v in self.verification.items()}
        ver = "; ".join(
            f"{m} tracking NRMSE {v['tracking_nrmse']:.3g} %"
            for m, v in seeds.items()
            if "tracking_nrmse" in v
        )
        c = self.controller or {}
        pf = f", k_pf {c['k_pf']:.4g} A/Pa, w_pf {c['w_pf']:.4g} rad/s" if c.get("k_pf") else ""
        return (
            f"TuneResult(kp {self.gain:.4g} A/m{pf} on the {self.plant} plant for "
            f"GM >= {self.gm_spec:g} dB, PM >= {self.pm_spec:g} deg over "
            f"{len(self.points)} points; binding {b.get('model', '?')} at {where}: "
            f"GM {b.get('gm_db', float('nan')):.3g} dB, PM {b.get('pm_deg', float('nan')):.3g} "
            f"deg, bandwidth {b.get('bandwidth', float('nan')):.4g} rad/s"
            + (f"; {ver}" if ver else "")
            + ")"
        )

    def _repr_html_(self):
        import html

        head = html.escape(repr(self).removeprefix("TuneResult(").removesuffix(")"))
        cols = ["model", "x", "com", "psr", "load", "v", "wh", "zeta_h", "kp_max", "gm_db"]
        cols += ["pm_deg"]
        cols += ["gm_u_db", "pm_u_deg", "disk_margin", "bandwidth"]
        df = self.to_pandas()
        df = df[[c for c in cols if c in df.columns]]
        units = dict(x="m", com="m", psr="Pa", load="N", v="m/s", wh="rad/s", kp_max="A/m")
        units.update(gm_db="dB", gm_u_db="dB", pm_deg="deg", pm_u_deg="deg", bandwidth="rad/s")
        df.columns = [f"{c} [{units[c]}]" if c in units else c for c in df.columns]
        return f"<p><b>TuneResult</b>: {head}</p>" + df.to_html(float_format=lambda v: f"{v:.4g}")

    def params_overrides(self) -> dict:
        """The tuned controller as EHAParams overrides (``kp``, ``k_pf``, ``w_pf``)."""
        return dict(self.controller)

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.points)

    def to_dict(self) -> dict:
        from ..io import jsonable

        keys = ("gain", "kp0", "gm_spec", "pm_spec", "plant", "controller", "binding")
        d = {k: getattr(self, k) for k in keys}
        d["beta"] = self.params.beta
        d["at_bounds"] = list(self.at_bounds)
        d["hf_presets"] = list(self.hf_presets)
        d.update(params=self.params_overrides(), points=self.points)
        d["verification"] = _no_traces(self.verification)
        d["p_only"] = _no_traces({k: v for k, v in self.p_only.items() if k != "points"})
        d["envelope"] = self.envelope.to_dict()
        d["invalid"] = list(self.invalid)
        return jsonable(d)

    def plot(self) -> Figure:
        """Margin maps over the envelope (see :func:`ehsvctl.linear.figures.plot_margin_map`)."""
        from .figures import plot_margin_map

        return plot_margin_map(self)


def tune_gain(
    params: EHAParams | str | Path | None = None,
    *,
    envelope: Envelope | None = None,
    gm: float = 6.0,
    pm: float = 45.0,
    friction: str = "viscous",
    verify: bool = True,
    kp_range: tuple[float, float] = (1e-3, 1e3),
    scenario: Scenario | None = None,
    plant: str = "compressible",
    pressure_feedback: bool = True,
    corner_range: tuple[float, float] = CORNER_RANGE,
    valve_params: dict | None = None,
    hf_presets: tuple[str, ...] = (),
    fixed: bool = False,
    progress: bool | None = False,
    max_wall_time: float | None = None,
) -> TuneResult:
    """Servo controller maximising the worst-case bandwidth under GM/PM specs.

    Parameters
    ----------
    params : EHAParams or path, optional
        EHA parameters (``kp`` there is only the starting gain kp0; any
        pressure feedback in them is replaced by the tuned one).
    envelope : Envelope, optional
        Operating points; default :class:`Envelope` (144 points).
    gm, pm : float
        Minimum gain margin [dB] and phase margin [deg], at every point and at
        both break points.
    friction : {"viscous", "regularised"}
        Dry friction at hold points, see :func:`ehsvctl.linearize`.
    verify : bool
        Nonlinear verification on the same plant (seed scenario or
        ``scenario``, small and large steps).
    kp_range : (float, float)
        Allowed gains [A/m].
    plant : {"compressible", "rigid"}
        The plant designed on (default: chamber volumes by jack position and
        the bulk modulus; "rigid": incompressible oil, as the seed bench).
    pressure_feedback : bool
        Also tune k_pf and w_pf (P only if False).
    corner_range : (float, float)
        Searched corners w_pf [rad/s].
    valve_params : dict, optional
        Valve-law name -> parameter overrides (e.g. HF's ``near-zero-lap`` preset).
    hf_presets : sequence of str
        Also hold the specs with these HF geometries (:data:`ehsvctl.valves.hf_params.PRESETS`
        names; ``"seed"`` is the default geometry): every HF envelope point is
        repeated per preset (its row's ``preset``).  Empty: the default only.
    fixed : bool
        Evaluate the controller in ``params`` (kp, k_pf, w_pf) as it is instead
        of tuning it (the P-only design beside it is still tuned); points where
        it misses a spec are listed in ``invalid``.
    progress : bool or None
        tqdm bar on stderr (None: only when stderr is a terminal).
    max_wall_time : float, optional
        Wall-clock budget [s] (:mod:`ehsvctl.guard`).  Past it: BudgetExceeded.

    Returns
    -------
    TuneResult

    Raises
    ------
    ValueError
        Specs out of range, a point without a steady state, or no gain in
        ``kp_range`` meets the specs at some point (named in the message).
    """
    from ..bench import _load_params
    from ..eha import EHAParams

    gm, pm = check_specs(gm, pm)
    kp_range = _check_kp_range(kp_range)
    params = _load_params(params) or EHAParams()
    envelope = envelope or Envelope()
    if not isinstance(envelope, Envelope):
        raise TypeError(f"envelope={envelope!r} must be an ehsvctl.Envelope")
    envelope.for_plant(plant)  # validates plant
    lo, hi = (float(c) for c in corner_range)
    if not (0.1 <= lo <= hi <= 1e5):
        raise ValueError(f"corner_range={corner_range!r}; allowed 0.1 <= lo <= hi <= 1e5 rad/s")
    with guard.budget("tune", ",".join(envelope.models), max_wall_time):
        bar = _bar(progress, envelope.for_plant(plant), verify)
        try:
            design = dict(
                friction=friction,
                verify=verify,
                kp_range=kp_range,
                scenario=scenario,
                plant=plant,
                fixed=fixed,
                corners=(lo, hi),
                pf=pressure_feedback and not fixed,
                valve_params=valve_params or {},
                hf_presets=_check_presets(hf_presets, envelope),
            )
            return _tune(params, envelope, gm, pm, design, bar)
        finally:
            if bar is not None:
                bar.close()


def _check_presets(hf_presets, envelope) -> tuple[str, ...]:
    from ..valves.hf_params import PRESETS

    names = (hf_presets,) if isinstance(hf_presets, str) else tuple(hf_presets or ())
    allowed = ("seed", *PRESETS)
    bad = [n for n in names if n not in allowed]
    if bad:
        raise ValueError(f"hf_presets {', '.join(map(repr, bad))}; allowed: {', '.join(allowed)}")
    if names and "HF" not in envelope.models:
        raise ValueError("hf_presets given but HF is not among the envelope's models")
    return tuple(dict.fromkeys(names))


def _check_kp_range(kp_range) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in kp_range)
    except (TypeError, ValueError):
        raise ValueError(f"kp_range={kp_range!r} must be two gains (low, high) [A/m]") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"kp_range={kp_range!r}; allowed: 0 < low < high, finite [A/m]")
    return lo, hi


def _bar(progress, envelope, verify):
    """tqdm bar on stderr: ``progress`` True (always), None (on a terminal), False (never)."""
    if progress is False:
        return None
    import sys

    from tqdm.auto import tqdm

    total = len(envelope) + 2 + (len(envelope.models) if verify else 0)
    return tqdm(
        total=total,
        desc="ehsvctl tune",
        unit="step",
        file=sys.stderr,
        leave=False,
        disable=None if progress is None else False,
    )


def _tune(params, envelope, gm, pm, design, bar) -> TuneResult:
    friction, verify, kp_range = design["friction"], design["verify"], design["kp_range"]
    scenario, plant, pf, corners = (design[k] for k in ("scenario", "plant", "pf", "corners"))
    valve_params, fixed = design["valve_params"], design["fixed"]
    unknown = sorted(set(valve_params) - set(envelope.models))
    if unknown:
        raise ValueError(
            f"valve_params for {', '.join(unknown)}, not in the envelope's models "
            f"{', '.join(envelope.models)}"
        )
    pts = build_points(params, envelope, plant, friction, bar, valve_params, design["hf_presets"])
    ls = LoopSet([p.G for p in pts])
    p_ctrl, p_scan = _best_kp(ls, 0.0, 1.0, gm, pm, kp_range, pts)
    search: dict = dict(p_only=p_scan)
    ctrl = p_ctrl
    if pf:
        ctrl, search["pf"] = _search_pf(ls, gm, pm, kp_range, corners, p_ctrl, p_scan, pts)
    if bar is not None:
        bar.update(1)
    # every P-only row where it is the design (no pressure feedback searched, or
    # none that pays: the rigid plant, a PM spec near 90 deg); else on demand
    p_full = not pf or ctrl.k_pf == 0
    p_rows, p_ctrl, p_ib = evaluate(
        pts, ls, p_ctrl, gm, pm, kp_range, p_scan["fraction"], full=p_full
    )
    if fixed:
        rows, ctrl, ib = _given(pts, ls, Controller(params.kp, params.k_pf, params.w_pf), gm, pm)
    elif ctrl.k_pf == 0:
        rows, ctrl, ib = p_rows, p_ctrl, p_ib
    else:
        rows, ctrl, ib = evaluate(pts, ls, ctrl, gm, pm, kp_range, search["pf"]["fraction"])
    if bar is not None:
        bar.update(1)
    # the design names its plant: a saved TOML re-creates the actuator designed on
    tuned = params.replace(**ctrl.overrides(), compressible=plant == "compressible")
    res = TuneResult(
        gain=ctrl.kp,
        kp0=params.kp,
        gm_spec=gm,
        pm_spec=pm,
        binding=dict(rows[ib]),
        points=rows,
        envelope=envelope.for_plant(plant),
        params=tuned,
        controller=ctrl.overrides(),
        plant=plant,
        valve_params=dict(valve_params),
        p_only=_p_only_summary(pts, ls, p_ctrl, p_rows, p_ib),
        binding_index=ib,
        loops=pts,
        bandwidth_scan=(search["pf"] if "pf" in search and ctrl.k_pf else p_scan)["scan"],
        search=search,
        hf_presets=design["hf_presets"],
    )
    if not fixed:
        res.at_bounds = _at_bounds(ctrl, p_ctrl, kp_range, corners, pf)
    if fixed:
        res.bandwidth_scan = {}
        res.invalid = tuple(
            f"the given controller misses GM >= {gm:g} dB / PM >= {pm:g} deg at {_label(r)}"
            for r in rows
            if not meets(r, gm, pm)
        )
    elif search["pf" if ctrl.k_pf else "p_only"]["kp_max"] >= kp_range[1]:
        res.invalid = (
            f"kp = {ctrl.kp:.4g} A/m is set by the top of kp_range ({kp_range[1]:g} A/m), not "
            "by the margins: widen kp_range or check the envelope (a supply this low?)",
        )
    if verify:
        sim = params.replace(compressible=plant == "compressible")
        models, vp = envelope.models, valve_params
        res.verification = verify_controller(sim, ctrl, models, scenario, bar, vp)
        res.p_only["verification"] = verify_controller(sim, p_ctrl, models, scenario, None, vp)
        res.invalid += tuple(
            f"{run} run of {m} with the tuned controller: {why}"
            for m, v in res.verification.items()
            for run, r in v.items()
            for why in r.get("invalid", ())
        )
    return res


def _at_bounds(ctrl, p_ctrl, kp_range, corners, pf) -> tuple:
    """Searched gains that ended on an end of their range, with the range's reason."""
    from .search import K_PF_RANGE

    out = []

    def on(v, lo, hi):
        return "lower" if v <= lo * (1 + 1e-6) else ("upper" if v >= hi * (1 - 1e-6) else "")

    if pf and ctrl.k_pf:
        end = on(ctrl.w_pf, *corners)
        if end:
            why = (
                "kept: the linear optimum lies lower, but below ~30 rad/s the washout is "
                "slow enough that under dry friction a small step creeps in with time "
                "constant ~1/w_pf (docs/linearisation.md, section 5)"
                if end == "lower"
                else "beyond it the feedback is washed out at the hydraulic mode"
            )
            out.append(
                f"w_pf = {ctrl.w_pf:.4g} rad/s is on the {end} end of corner_range "
                f"({corners[0]:g}-{corners[1]:g} rad/s): {why}"
            )
        end = on(ctrl.k_pf, *K_PF_RANGE)
        if end:
            out.append(
                f"k_pf = {ctrl.k_pf:.4g} A/Pa is on the {end} end of the searched gains "
                f"({K_PF_RANGE[0]:g}-{K_PF_RANGE[1]:g} A/Pa)"
            )
    for lab, c in (("kp", ctrl), ("P-only kp", p_ctrl)):
        if on(c.kp, *kp_range) == "lower":
            out.append(f"{lab} = {c.kp:.4g} A/m is on the lower end of kp_range")
    return tuple(out)
