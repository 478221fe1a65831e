"""Checks of fit data: the simulator's envelope, unit typos, smeared input steps.

:func:`check_series` and :func:`check_map` refuse (ValueError with a hint) what
would give a confident garbage fit; :func:`smeared_steps` warns of a linear
input that steps within one sampling interval (docs/fit.md, "Checked data"
and "Inputs as they were measured").
"""

from __future__ import annotations

import numpy as np

from .data import INPUTS, MapData, SeriesData

__all__ = ["check_series", "check_map", "smeared_steps", "DT_TYPO", "LOAD_TYPO"]


def smeared_steps(data: SeriesData, tau: float, label: str = "") -> list[str]:
    """Warnings for linear inputs that step within one sampling interval comparable
    with the fastest dynamics ``tau`` [s]: their replay as a ramp biases a fit.

    A step is a change of at least 10 % of the signal's range over one interval,
    over 4x the changes of the intervals beside it; the interval is comparable
    when it exceeds ``tau / 10`` (the ramp moves the step's centre by h / 2).
    """
    out = []
    t = data.t
    h = np.diff(t)
    for n in INPUTS:
        if n in data.held:
            continue
        v = getattr(data, n)
        span = float(np.ptp(v))
        if span <= 0 or v.size < 3:
            continue
        dv = np.abs(np.diff(v))
        side = np.maximum(np.append(dv[1:], 0.0), np.insert(dv[:-1], 0, 0.0))
        step = (h > 0) & (dv >= 0.1 * span) & (dv > 4.0 * side) & (h > 0.1 * tau)
        if np.any(step):
            k = np.flatnonzero(step)
            out.append(
                f"input {n} steps by up to {dv[k].max():.3g} {_UNIT[n]} within one sampling "
                f"interval ({k.size} time(s), first over t = {t[k[0]]:.6g}-{t[k[0] + 1]:.6g} s, "
                f"interval {h[k].max() * 1e3:.3g} ms) and is replayed as a ramp over it, "
                f"comparable with the fastest dynamics{label} ({tau * 1e3:.3g} ms): the ramp "
                f"biases the fit. If {n} was held between samples, use hold=[{n!r}] "
                f"(--hold {n}), or give the step's time twice in the file (a jump)"
            )
    return out


_UNIT = {"com": "m", "load": "N", "psr": "Pa"}


#: Median sampling interval [s] from which a series' ``t`` is taken to be in ms: an
#: actuator sampled this slowly says nothing about its dynamics (a few ms).
DT_TYPO = 0.1
#: Peak |F_R| below this fraction of the stall force A P_SR is flagged (a load in kN?).
LOAD_TYPO = 0.005


def _where(data) -> str:
    return data.source or f"{data.kind} data"


def check_series(data: SeriesData, eha) -> list[str]:
    """The envelope of :func:`ehsvctl.simulate` and unit typos, on fit data.

    Raises ValueError (naming the value, the limit and the likely unit
    mistake) for: ``t`` sampled every 0.1 s or slower (ms?); the inputs outside
    the simulator's envelope (:func:`ehsvctl.plausibility.check_scenario`:
    supply, load up to 2.5 stall forces, command and start in the stroke);
    a measured ``x`` beyond the stroke, ``xs`` beyond 1.5 x_SM or |P12| beyond
    2.5 P_SR (mm? kPa?).  Returns flags for what is merely suspect: a load
    peaking below 0.5 % of the stall force (kN?).
    """
    from .. import plausibility

    where, p = _where(data), eha.params
    h = float(np.median(np.diff(data.t_obs)))
    if h >= DT_TYPO:
        raise ValueError(
            f"{where}: t is sampled every {h:g} s (median), far slower than the actuator's "
            "dynamics (ms): it looks like ms; give t in s"
        )
    stroke = (p.x_min, p.x_max)
    try:
        plausibility.check_scenario(eha, data.scenario)
    except ValueError as exc:
        hint = ""
        com = np.abs(np.append(data.com, data.signals["x"][0]))
        if "stroke" in str(exc) and np.all(com / 1000 <= max(map(abs, stroke))):
            hint = " (in mm? give positions in m)"
        raise ValueError(f"{where}: {exc}{hint}") from None
    margin = 0.02 * (p.x_max - p.x_min)  # the end-stop contact, with room to spare
    x = data.signals["x"]
    if x.min() < p.x_min - margin or x.max() > p.x_max + margin:
        k = int(np.argmax(np.maximum(p.x_min - x, x - p.x_max)))
        raise ValueError(
            f"{where}: measured x = {x[k]:g} m at t = {data.t[k]:g} s leaves the stroke "
            f"[{p.x_min:g}, {p.x_max:g}] m (in mm? give m; or pass the actuator's stroke "
            "in the EHA parameters)"
        )
    if "xs" in data.signals and np.max(np.abs(data.signals["xs"])) > 1.5 * p.x_sm:
        top = float(np.max(np.abs(data.signals["xs"])))
        raise ValueError(
            f"{where}: measured xs reaches {top:g} m, beyond 1.5 x the spool's travel "
            f"x_SM = {p.x_sm:g} m (in mm? give m)"
        )
    psr_max = float(np.max(data.psr))
    if "p12" in data.signals:
        top = float(np.max(np.abs(data.signals["p12"])))
        if top > plausibility.LOAD_STALL_MULTIPLE * psr_max:
            raise ValueError(
                f"{where}: measured |P12| reaches {top:g} Pa, beyond "
                f"{plausibility.LOAD_STALL_MULTIPLE:g} x P_SR = {psr_max:g} Pa (the burst "
                "pressure): give P12 and P_SR in the same unit, Pa"
            )
        if 0 < top < 1e-4 * psr_max:
            raise ValueError(
                f"{where}: measured |P12| peaks at {top:g} Pa, below 1e-4 x P_SR = "
                f"{psr_max:g} Pa: it looks like MPa or bar; give P12 in Pa"
            )
    out = []
    stall = p.area * psr_max
    top = float(np.max(np.abs(data.load)))
    if 0 < top < LOAD_TYPO * stall:
        out.append(
            f"load peaks at {top:g} N, below {LOAD_TYPO:.1%} of the stall force A P_SR = "
            f"{stall:g} N: if it is in kN, give it in N (x 1000)"
        )
    return out


def check_map(data: MapData, law) -> None:
    """Map data in the law's envelope (supply) and without unit typos (P12 in MPa,
    flows in L/min), as ValueError with a hint."""
    from .. import plausibility

    where = _where(data)
    try:
        plausibility.check_psr(data.psr, law, "map psr")
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    top = float(np.max(np.abs(data.p12)))
    if 0 < top < 1e-4 * float(np.max(data.psr)):
        raise ValueError(
            f"{where}: |P12| peaks at {top:g} Pa, below 1e-4 x P_SR: it looks like MPa or "
            "bar; give P12 in Pa"
        )
    if np.max(np.abs(data.q)) > 0.01:
        raise ValueError(
            f"{where}: |q| reaches {np.max(np.abs(data.q)):g} m^3/s (600 L/min is 0.01): it "
            "looks like L/min; give flows in m^3/s (1 L/min = 1/60000 m^3/s)"
        )
