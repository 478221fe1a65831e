"""Position-loop gain tuning over an operating envelope.

The servo-amplifier gain enters the loop linearly (i = kp err below current
saturation, and at a steady point the current is fixed by the load, so the
local slope of the saturation does not move with kp), hence
L(s; kp) = (kp / kp0) L0(s) at every operating point.  For each point
:func:`~ehsvctl.linear.analysis.crossing_gain_limits` gives the largest kp
meeting the GM and PM specs (exact for any crossing pattern, no monotonicity
assumed); the envelope's common gain is the smallest of those, the point that
gives it is the binding one.  Bandwidth is then maximised over gains up to
that limit (it is checked, not assumed, to grow with kp), margins are
recomputed with python-control at every point, and the tuned gain is
verified by nonlinear simulation of the seed scenario.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import guard
from ..plausibility import check_psr
from .analysis import bandwidth_vs_gain, crossing_gain_limits, loop_metrics
from .linearize import loop_transfer
from .trim import stall_force, trim

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

    import pandas as pd
    from matplotlib.figure import Figure

    from ..eha import EHAParams, Scenario

__all__ = ["Envelope", "TuneResult", "tune_gain", "check_specs", "DEFAULT_MODELS"]

DEFAULT_MODELS = ("C5", "HF")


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


@dataclass(frozen=True)
class Envelope:
    """Operating points the tuned gain must hold its margins at.

    ``psr`` [Pa] levels; ``load`` as fractions of the (static) stall force
    A P12max at each P_SR (+ opposes +x); ``speed`` as fractions of the no-load speed at each
    P_SR (steady motion moves the spool out of its null region, x_S > x_SS);
    ``com`` [m] positions; ``models`` valve laws.  Defaults: the P_SR levels
    of the seed scenario (12 and 20 MPa), loads 0 and +-0.5 stall, speeds 0
    and 0.25 of the no-load speed, mid-stroke, C5 and HF.
    """

    psr: tuple = (12e6, 20e6)
    load: tuple = (-0.5, 0.0, 0.5)
    speed: tuple = (0.0, 0.25)
    com: tuple = (0.0,)
    models: tuple = DEFAULT_MODELS

    def __post_init__(self):
        from ..valves import check_models

        for name in ("psr", "load", "speed", "com", "models"):
            val = getattr(self, name)
            val = (val,) if isinstance(val, (int, float, str)) else tuple(val)
            if not val:
                raise ValueError(f"envelope {name} is empty; give at least one value")
            object.__setattr__(self, name, val)
        for v in self.psr:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"envelope psr={v!r}; allowed: pressures [Pa]")
            check_psr(v, what="envelope psr")  # vapour pressure < P_SR <= 51.7 MPa
        for name in ("load", "speed"):
            for v in getattr(self, name):
                if not (isinstance(v, (int, float)) and -1.0 < v < 1.0):
                    ref = "stall force" if name == "load" else "no-load speed"
                    raise ValueError(
                        f"envelope {name} fraction {v!r}; allowed (-1, 1) of the {ref}"
                    )
        object.__setattr__(self, "models", check_models(self.models, "envelope models"))

    @classmethod
    def from_dict(cls, data: dict) -> Envelope:
        known = {"psr", "load", "speed", "com", "models"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(
                f"unknown envelope key(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(sorted(known))}"
            )
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    def __len__(self):
        return len(self.psr) * len(self.load) * len(self.speed) * len(self.com) * len(self.models)

    def points(self) -> Iterator[tuple[str, float, float, float, float]]:
        """(model, com, psr, load_fraction, speed_fraction) tuples."""
        return itertools.product(self.models, self.com, self.psr, self.load, self.speed)


def no_load_speed(eha, psr: float) -> float:
    """Jack speed [m/s] at full spool opening, zero load: Q_J(x_SM, P12=0)/A."""
    p = eha.params
    if eha.valve.has_flow_form:
        return float(eha.valve.flow(p.x_sm, 0.0, psr)) / p.area
    # laws without a flow form: bisect A P12(x_SM, A v) - c v = 0 on v
    lo, hi = 0.0, 10.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        f = p.area * float(eha.valve.p12(p.x_sm, p.area * mid, psr)) - p.c_visc * mid
        lo, hi = (mid, hi) if f > 0 else (lo, mid)
    return lo


@dataclass
class TuneResult:
    """Outcome of :func:`tune_gain`.

    ``gain`` is the tuned kp [A/m]; ``kp0`` the gain the loops were linearised
    at; ``binding`` the operating point that limits the gain; ``points`` one
    row per envelope point (margins and bandwidth at ``gain``, its own gain
    limit ``kp_max``, flags); ``verification`` per valve law: tracking NRMSE
    [%] of x_J against Com over the seed scenario (RMS error over the command
    excursion, x0 included) and the overshoot [%] of
    its first step.
    """

    gain: float
    kp0: float
    gm_spec: float
    pm_spec: float
    binding: dict
    points: list
    envelope: Envelope
    params: EHAParams
    verification: dict = field(default_factory=dict)
    binding_index: int = 0
    loops: list = field(default_factory=list, repr=False)
    bandwidth_scan: dict = field(default_factory=dict, repr=False)
    #: why the result is not to be trusted as is (empty: fine): a gain set by the
    #: kp_range cap, a verification run flagged by ehsvctl.plausibility
    invalid: tuple = ()

    def to_pandas(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.points)

    def __repr__(self):
        from .._repr import si

        b = self.binding or {}
        where = ", ".join(
            f"{k} {si(b[k], u)}" for k, u in (("com", "m"), ("psr", "Pa"), ("load", "N")) if k in b
        )
        ver = "; ".join(
            f"{m} tracking NRMSE {v['tracking_nrmse']:.3g} %"
            for m, v in self.verification.items()
            if "tracking_nrmse" in v
        )
        return (
            f"TuneResult(kp {self.gain:.4g} A/m (linearised at {self.kp0:.4g} A/m) for "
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
        cols = ["model", "com", "psr", "load", "v", "kp_max", "gm_db", "pm_deg", "bandwidth"]
        df = self.to_pandas()
        df = df[[c for c in cols if c in df.columns]]
        units = dict(com="m", psr="Pa", load="N", v="m/s", kp_max="A/m", gm_db="dB")
        units.update(pm_deg="deg", bandwidth="rad/s")
        df.columns = [f"{c} [{units[c]}]" if c in units else c for c in df.columns]
        return f"<p><b>TuneResult</b>: {head}</p>" + df.to_html(float_format=lambda v: f"{v:.4g}")

    def to_dict(self) -> dict:
        from ..io import jsonable

        return jsonable(
            dict(
                gain=self.gain,
                kp0=self.kp0,
                gm_spec=self.gm_spec,
                pm_spec=self.pm_spec,
                binding=self.binding,
                points=self.points,
                verification=self.verification,
                invalid=list(self.invalid),
            )
        )

    def plot(self) -> Figure:
        """Margin maps over the envelope (see :func:`ehsvctl.linear.figures.plot_margin_map`)."""
        from .figures import plot_margin_map

        return plot_margin_map(self)


def _point_loops(params, envelope, friction):
    from ..eha import EHA

    out = []
    for model in envelope.models:
        eha = EHA(model, params=params)
        for com, psr, lf, sf in itertools.product(
            envelope.com, envelope.psr, envelope.load, envelope.speed
        ):
            v = sf * no_load_speed(eha, psr)
            fmin, fmax = stall_force(eha, psr, 0.0)
            load = lf * (fmax if lf >= 0 else -fmin)
            where = dict(
                model=model, com=com, psr=psr, load=load, v=v, load_fraction=lf, speed_fraction=sf
            )
            try:
                op = trim(eha, com=com, load=load, psr=psr, v=v)
            except ValueError as exc:
                raise ValueError(
                    f"envelope point {_label(where)} has no operating point: {exc}"
                ) from None
            L0 = loop_transfer(eha, op, friction=friction, warn=False)
            out.append((where, op, L0))
    return out


def _label(w):
    return (
        f"{w['model']} P_SR={w['psr'] / 1e6:g} MPa load={w['load']:.0f} N "
        f"v={w['v']:.3g} m/s com={w['com']:g} m"
    )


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
    max_wall_time: float | None = None,
) -> TuneResult:
    """Position-loop gain maximising bandwidth under GM/PM specs on an envelope.

    Parameters
    ----------
    params : EHAParams or path, optional
        EHA parameters (``kp`` there is the starting gain kp0).
    envelope : Envelope, optional
        Operating points; default :class:`Envelope`.
    gm, pm : float
        Minimum gain margin [dB] and phase margin [deg] at every point.
    friction : {"viscous", "regularised"}
        Dry friction at hold points, see :func:`ehsvctl.linearize`.
    verify : bool
        Simulate the seed scenario (or ``scenario``) with the tuned gain.
    kp_range : (float, float)
        Allowed gains [A/m].
    max_wall_time : float, optional
        Wall-clock budget [s] of the whole tuning (trims, linearisations,
        verification runs); default: the enclosing one, else 900 s
        (:mod:`ehsvctl.guard`).  Past it: BudgetExceeded.

    Returns
    -------
    TuneResult

    Raises
    ------
    ValueError
        Specs out of range, or no gain in ``kp_range`` meets the specs at
        some point (named in the message).
    """
    from ..bench import _load_params
    from ..eha import EHAParams

    gm, pm = check_specs(gm, pm)
    kp_range = _check_kp_range(kp_range)
    params = _load_params(params) or EHAParams()
    envelope = envelope or Envelope()
    if not isinstance(envelope, Envelope):
        raise TypeError(f"envelope={envelope!r} must be an ehsvctl.Envelope")
    with guard.budget("tune", ",".join(envelope.models), max_wall_time):
        return _tune(params, envelope, gm, pm, friction, verify, kp_range, scenario)


def _check_kp_range(kp_range) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in kp_range)
    except (TypeError, ValueError):
        raise ValueError(f"kp_range={kp_range!r} must be two gains (low, high) [A/m]") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"kp_range={kp_range!r}; allowed: 0 < low < high, finite [A/m]")
    return lo, hi


def _tune(params, envelope, gm, pm, friction, verify, kp_range, scenario) -> TuneResult:
    kp0 = params.kp
    loops = _point_loops(params, envelope, friction)
    limits = []
    for where, _op, L0 in loops:
        k_gm, k_pm = crossing_gain_limits(L0, gm, pm)
        limits.append(kp0 * min(k_gm, k_pm))
        where.update(kp_max=limits[-1], limit_by="GM" if k_gm <= k_pm else "PM")
    ib = int(np.argmin(limits))
    k_star = min(limits[ib], kp_range[1])
    if limits[ib] < kp_range[0]:
        raise ValueError(
            f"no feasible gain: envelope point {_label(loops[ib][0])} "
            f"allows kp <= {limits[ib]:.3g} A/m "
            f"(GM >= {gm:g} dB, PM >= {pm:g} deg), below the smallest allowed "
            f"kp {kp_range[0]:g} A/m"
        )
    # maximise the worst bandwidth over gains up to the limit (checked, not assumed)
    ks = k_star * np.linspace(0.1, 1.0, 10)
    bw = np.array([bandwidth_vs_gain(L0, ks / kp0) for _, _, L0 in loops])
    worst = bw.min(axis=0).tolist()
    gain = float(ks[int(np.argmax(worst))])
    points = []
    for where, op, L0 in loops:
        m = loop_metrics((gain / kp0) * L0)
        points.append(dict(where, **m.to_dict(), flags="; ".join(op.flags)))
    unstable = [p for p in points if not p["stable"]]
    if unstable:  # margins met yet unstable: only for an open-loop unstable L0
        raise ValueError(
            f"kp = {gain:.4g} A/m meets the margins but the closed loop is "
            f"unstable at envelope point {_label(unstable[0])}"
        )
    binding = dict(points[ib])
    res = TuneResult(
        gain=gain,
        kp0=kp0,
        gm_spec=gm,
        pm_spec=pm,
        binding=binding,
        points=points,
        envelope=envelope,
        loops=loops,
        binding_index=ib,
        params=params,
        bandwidth_scan=dict(gain=ks.tolist(), worst_bandwidth=worst),
    )
    if limits[ib] > kp_range[1]:
        res.invalid = (
            f"kp = {gain:.4g} A/m is set by the top of kp_range ({kp_range[1]:g} A/m), not by "
            f"the margins (the envelope allows kp <= {limits[ib]:.3g} A/m): widen kp_range "
            "or check the envelope (a supply this low?)",
        )
    if verify:
        res.verification = verify_gain(params, gain, envelope.models, scenario)
        res.invalid += tuple(
            f"seed-scenario run of {m} at the tuned gain: {why}"
            for m, v in res.verification.items()
            for why in v.get("invalid", ())
        )
    return res


#: simulator options tried in turn: CVODES on this bench occasionally stops
#: (CV_TOO_MUCH_WORK) at a step for one tolerance and not another.
SIM_RETRIES: tuple[dict[str, float], ...] = (
    {},
    {"rtol": 1e-8, "atol": 1e-10},
    {"rtol": 1e-7, "atol": 1e-9},
)


def verify_gain(params, gain, models, scenario=None) -> dict:
    """Nonlinear seed-scenario run at ``gain``: tracking NRMSE and first-step overshoot.

    A model whose simulation fails with every option set in ``SIM_RETRIES``
    is reported with ``error`` (the solver message) instead of numbers.
    """
    from ..eha import EHA, SimulationError, seed_scenario
    from ..errors import BudgetExceeded

    sc = scenario or seed_scenario()
    out: dict[str, dict[str, Any]] = {}
    for model in models:
        eha = EHA(model, params=params.replace(kp=gain))
        r, err = None, None
        for opts in SIM_RETRIES:
            try:
                r = eha.simulate(sc, **opts)
                break
            except BudgetExceeded:
                raise  # the budget is spent: no retry
            except SimulationError as exc:
                err = str(exc)
        if r is None:
            out[model] = dict(error=err)
            continue
        df = r.to_pandas()
        t, x, com = df["t"].to_numpy(), df["x"].to_numpy(), df["com"].to_numpy()
        switch = [s for s in sc.switch_times if s > 0] + [sc.t_end]
        first = t < switch[0]
        c0, c1 = sc.x0, float(com[first][-1])
        over = (
            (np.max(x[first]) - c1) / (c1 - c0) * 100
            if c1 > c0
            else (c1 - np.min(x[first])) / (c0 - c1) * 100
        )
        # normalise by the whole command excursion, x0 included (the first
        # step is at t = 0, so the sampled Com alone misses its start)
        span = max(np.max(com), c0) - min(np.min(com), c0)
        track = 100.0 * float(np.sqrt(np.mean((x - com) ** 2)) / span)
        out[model] = dict(
            tracking_nrmse=track,
            overshoot_pct=float(max(over, 0.0)),
            first_step_end=switch[0],
            sim_options=dict(opts),
            invalid=list(r.invalid),
        )
    return out
