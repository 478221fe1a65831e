"""Physical plausibility: the envelope inputs must lie in, and the checks every result passes.

One place for both (docs/robustness.md quotes this module).

Inputs (a ValueError saying why, before any work)
-------------------------------------------------
* **Supply-return pressure** P_SR: above the fluid's vapour pressure (the
  valve law's ``pvap``, 2 kPa by default: below it the fluid boils, no law
  holds) and at most :data:`PSR_MAX` = 51.7 MPa, the proof pressure
  (1.5 x rated) of the highest-pressure aircraft systems in service (5000 psi,
  34.5 MPa).  A scenario written in MPa by mistake (``psr = [[0, 15]]``, 15 Pa)
  fails here.
* **Load** F_R: at most :data:`LOAD_STALL_MULTIPLE` = 2.5 times the stall force
  A P_SR of the highest supply of the run.  Beyond it the load alone drives a
  chamber past the burst pressure of the system (2.5 x rated, MIL-H-5440 /
  SAE AS5440): the hardware has failed, the model no longer describes it.
* **Command** and initial position: inside the stroke [x_min, x_max].
* **First-stage null bias** |i_null| <= i_rated (beyond it the first stage is
  saturated: a hard-over, not a bias; twin faults stay within it).

Results (flagged in ``SimResult.invalid``, run.json and on stderr; the CLI
exits 2 unless ``--allow-invalid``)
---------------------------------------------------------------------------
* **non-finite** values in any signal;
* the **spool beyond its end of travel** by more than 10 % of x_SM: the real
  stop is hard (the model's is a stiff regularised spring); driven further (a
  first-stage bias or gain far beyond the rated current, a soft
  ``spool_stop_gain``) the valve law is evaluated where no valve exists;
* HF's port pressures (the DAE's algebraic states) off **port-flow continuity**
  by more than 1 % of P_SR, checked against the closed form at 32 samples;
* the jack **beyond an end stop by more than the contact model allows**: the
  stop is a spring k_stop (regularised over ``stop_width``), so a penetration
  delta needs a pushing force F or an impact at speed v with
  delta <= 2 F / k_stop + v sqrt(m / k_stop) (energy balance); allowed is
  twice that with F = A P12_cap + max |F_R| (P12_cap: the law's blocked-port
  P12 at the spool's end of travel and the highest supply) and v the run's
  peak speed (capped at sqrt(2 F S / m), what F gives the mass over one stroke
  S), plus 5 stop widths; and, whatever k_stop is, never more than
  :data:`OVERTRAVEL_SHARE` = 1 % of the stroke x_max - x_min (a real stop,
  metal or cushioned, gives way by well under a millimetre: a deeper
  penetration is a stop too soft to be one);
* a chamber's **absolute pressure** (``p1``, ``p2`` of a compressible run)
  below the fluid's vapour pressure ``p_vap`` by more than :data:`CAVITATION_TOL`
  = 1 kPa: a liquid cannot be in tension; the mixture modulus keeps the states
  above p_vap by construction, so this flags a solver that stepped through it;
* a chamber's absolute pressure **above the burst pressure**,
  :data:`BURST_MULTIPLE` = 2.5 times the run's highest supply (MIL-H-5440 /
  SAE AS5440): a cavity collapsing under a load reversal beyond the stall force
  spikes a closed chamber far past it (145-219 MPa at +-30 kN, 20 MPa), where a
  real actuator bursts or its relief valves, not modelled, open.
"""

from __future__ import annotations

import math

import numpy as np

from .valves.base import P_VAP

__all__ = [
    "PSR_MAX",
    "LOAD_STALL_MULTIPLE",
    "psr_range",
    "check_psr",
    "check_load",
    "check_params",
    "check_scenario",
    "check_dwell",
    "overtravel_allowance",
    "check_result",
    "OVERTRAVEL_SHARE",
    "CAVITATION_TOL",
    "BURST_MULTIPLE",
]

#: Highest P_SR accepted [Pa]: 1.5 x 34.5 MPa (proof pressure of 5000-psi systems).
PSR_MAX = 1.5 * 34.5e6
#: Largest |F_R| accepted, in stall forces A P_SR,max (burst pressure 2.5 x rated).
LOAD_STALL_MULTIPLE = 2.5
#: A chamber above this multiple of the run's highest P_SR is past the burst
#: pressure (2.5 x rated, MIL-H-5440 / SAE AS5440): the result is flagged.
BURST_MULTIPLE = 2.5


def psr_range(valve=None) -> tuple[float, float]:
    """(lowest exclusive, highest inclusive) P_SR [Pa] for a valve law (or any law)."""
    pvap = getattr(getattr(valve, "params", None), "pvap", P_VAP)
    return float(pvap), PSR_MAX


def check_psr(psr, valve=None, what: str = "P_SR") -> np.ndarray:
    """Validate supply pressures [Pa]; returns them as an array."""
    a = np.atleast_1d(np.asarray(psr, dtype=float))
    lo, hi = psr_range(valve)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains NaN or inf; allowed range ({lo:g}, {hi:g}] Pa")
    bad = a[(a <= lo) | (a > hi)]
    if bad.size:
        v = float(bad[0])
        if v <= 0:
            why = f"not positive (a supply must exceed the vapour pressure {lo:g} Pa)"
        elif v <= lo:
            why = f"at or below the vapour pressure {lo:g} Pa (the fluid boils; a value in MPa?)"
        else:
            why = f"above {hi / 1e6:g} MPa, the proof pressure of a 5000-psi system"
        raise ValueError(f"{what} = {v:g} Pa is {why}; allowed range ({lo:g}, {hi:g}] Pa")
    return a


def check_load(load, area: float, psr_max: float, what: str = "load F_R") -> None:
    """Validate loads [N] against LOAD_STALL_MULTIPLE x the stall force A psr_max."""
    a = np.atleast_1d(np.asarray(load, dtype=float))
    cap = LOAD_STALL_MULTIPLE * area * psr_max
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains NaN or inf [N]")
    worst = float(a[np.argmax(np.abs(a))])
    if abs(worst) > cap:
        raise ValueError(
            f"{what} = {worst:g} N exceeds {LOAD_STALL_MULTIPLE:g} x the stall force "
            f"A P_SR = {area * psr_max:g} N (P_SR {psr_max / 1e6:g} MPa): the chambers would "
            f"pass the burst pressure; allowed |F_R| <= {cap:g} N"
        )


def _values(scenario, name, t_end):
    """Values of a timeline that act before ``t_end`` (and the first one after it)."""
    line = getattr(scenario, name)
    out = [float(v) for t, v in line if t < t_end]
    later = [float(v) for t, v in line if t >= t_end]
    return out + later[:1]


def check_params(eha) -> None:
    """Parameter combinations each field's own range cannot exclude."""
    p = eha.params
    if abs(p.i_null) > p.i_rated:
        raise ValueError(
            f"parameter i_null={p.i_null:g} A exceeds the rated current i_rated={p.i_rated:g} A: "
            "a null bias beyond it is a saturated first stage, not a bias; allowed "
            "|i_null| <= i_rated"
        )


def check_scenario(eha, scenario, t_end: float | None = None) -> None:
    """Inputs of a simulation inside the envelope (ValueError naming the input and why)."""
    check_params(eha)
    p = eha.params
    t_end = float(scenario.t_end if t_end is None else t_end)
    psr = check_psr(_values(scenario, "psr", t_end), eha.valve, "scenario psr")
    check_load(_values(scenario, "load", t_end), p.area, float(psr.max()), "scenario load")
    coms = [*_values(scenario, "com", t_end), float(scenario.x0)]
    if min(coms) < p.x_min or max(coms) > p.x_max:
        raise ValueError(
            f"scenario command/initial position range [{min(coms):g}, "
            f"{max(coms):g}] m leaves the stroke [{p.x_min:g}, {p.x_max:g}] m"
        )


def check_dwell(eha, op, drive: str, amplitude: float) -> None:
    """A sine dwell's excursion (trimmed input +- amplitude) inside the envelope."""
    p = eha.params
    lo, hi = getattr(op, drive) - amplitude, getattr(op, drive) + amplitude
    if drive == "com" and (lo < p.x_min or hi > p.x_max):
        raise ValueError(
            f"sine dwell command {lo:g} .. {hi:g} m leaves the stroke "
            f"[{p.x_min:g}, {p.x_max:g}] m; reduce the amplitude"
        )
    if drive == "psr":
        check_psr([lo, hi], eha.valve, "sine dwell P_SR")
    if drive == "load":
        check_load([lo, hi], p.area, op.psr, "sine dwell load")


def _p12_cap(eha, psr_max: float) -> float:
    """Largest |P12| the law gives at zero flow over the spool's travel, at psr_max."""
    x = 1.01 * eha.params.x_sm * np.array([-1.0, -0.5, 0.5, 1.0])
    p12 = eha.valve.p12(x, np.zeros(4), np.full(4, psr_max))
    return float(np.max(np.abs(p12)))


def overtravel_allowance(eha, psr_max: float, load_max: float, v_peak: float) -> float:
    """Penetration [m] of an end stop the contact model allows (module doc).

    The impact speed is the run's peak speed, but no more than the pushing
    force F can give the mass over one stroke S, sqrt(2 F S / m): a result
    whose speed came from nowhere does not buy itself a larger allowance.
    """
    p = eha.params
    f = p.area * max(_p12_cap(eha, psr_max), psr_max) + abs(load_max)
    v = min(abs(v_peak), math.sqrt(2.0 * f * (p.x_max - p.x_min) / p.mass))
    return 2.0 * (2.0 * f / p.k_stop + v * math.sqrt(p.mass / p.k_stop)) + 5.0 * p.stop_width


#: end-stop penetration allowed whatever the contact model, as a share of the stroke
OVERTRAVEL_SHARE = 1e-2
#: a chamber's absolute pressure may undershoot the vapour pressure by this much [Pa]
CAVITATION_TOL = 1e3
#: DAE port pressures may depart from the closed form by this share of P_SR
PORT_TOL = 1e-2
#: the spool may pass its end of travel x_SM by this share (the regularised stop)
SPOOL_TOL = 0.1
_CLOSED: dict = {}  # HF closed form as a CasADi map, per valve parameter set


def _closed_form(valve, n: int):
    key = (repr(valve.params), n)
    f = _CLOSED.get(key)
    if f is None:
        import casadi as ca

        xs, q, psr = (ca.SX.sym(k) for k in ("xs", "q", "psr"))
        f = ca.Function("p12_closed", [xs, q, psr], [valve._p12_closed(xs, q, psr)]).map(n)
        if len(_CLOSED) > 32:
            _CLOSED.clear()
        _CLOSED[key] = f
    return f


def _port_check(res, eha) -> str | None:
    """HF's DAE: P12 of the integrated port pressures against the valve's closed form
    at 32 samples (evenly spread, plus the fastest instant); the algebraic solution
    loses accuracy for extreme valve geometry (tiny clearances and flows)."""
    v, n = np.asarray(res["v"]), len(res.t)
    k = np.unique(np.append(np.linspace(0, n - 1, 31).astype(int), np.argmax(np.abs(v))))
    k = np.resize(k, 32)
    f = _closed_form(eha.valve, 32)
    ref = np.asarray(
        f(res["xs"][k][None], eha.params.area * v[k][None], res["psr"][k][None])
    ).ravel()
    dev = float(np.max(np.abs(np.asarray(res["p12"])[k] - ref)))
    psr_max = float(np.max(res["psr"]))
    if dev > PORT_TOL * psr_max:
        return (
            f"HF port pressures depart from port-flow continuity by up to {dev / 1e6:.3g} MPa "
            f"(> {PORT_TOL:g} P_SR): the algebraic solution is inaccurate for this valve"
        )
    return None


def check_result(res, eha, finite: bool = False) -> tuple[str, ...]:
    """Reasons a simulation result leaves the valid region (empty: valid).

    ``finite``: the caller has checked every signal is finite (the
    simulator, which raises on a non-finite trajectory, and whose inputs are
    the scenario's checked values).  Cheap on the fast path: the end-stop
    allowance is only worked out when the jack went past a stop by more than
    its smoothing band.
    """
    reasons = []
    arrays = [] if finite else [np.ravel(np.asarray(s, float)) for s in res.signals.values()]
    if arrays and not np.isfinite(np.concatenate(arrays)).all():  # one pass; names if needed
        bad = [n for n, a in zip(res.signals, arrays, strict=True) if not np.isfinite(a).all()]
        return (f"non-finite values in {', '.join(bad)}",)
    p = eha.params
    x, v = np.asarray(res["x"]), np.asarray(res["v"])
    if not eha.valve.explicit and not p.compressible and len(res.t) > 1:
        why = _port_check(res, eha)
        if why:
            reasons.append(why)
    xs_over = float(np.max(np.abs(res["xs"]))) / p.x_sm - 1.0 if "xs" in res.signals else 0.0
    if xs_over > SPOOL_TOL:
        k = int(np.argmax(np.abs(res["xs"])))
        reasons.append(
            f"spool {xs_over * 100:.3g} % beyond its end of travel x_SM at t = {res.t[k]:.6g} s "
            f"(> {SPOOL_TOL:.0%}: the first stage drives it far past a hard stop; "
            "check tm_gain, i_null against i_rated and spool_stop_gain)"
        )
    reasons += _cavitation(res, p)
    reasons += _burst(res)
    overs = (("extended", x.max() - p.x_max), ("retracted", p.x_min - x.min()))
    if max(o for _, o in overs) <= 5.0 * p.stop_width:  # inside the smoothing band
        return tuple(reasons)
    psr_max = float(np.max(res["psr"]))
    load_max = float(np.max(np.abs(res["load"])))
    allow = overtravel_allowance(eha, psr_max, load_max, float(np.max(np.abs(v))))
    fixed = OVERTRAVEL_SHARE * (p.x_max - p.x_min)
    for side, over in overs:
        if over > min(allow, fixed):
            k = int(np.argmax(x) if side == "extended" else np.argmin(x))
            why = (
                f"the contact model allows {allow * 1e3:.3g} mm"
                if allow <= fixed
                else f"a physical stop gives way by at most {OVERTRAVEL_SHARE:.0%} of the "
                f"stroke, {fixed * 1e3:.3g} mm: k_stop={p.k_stop:g} N/m is too soft"
            )
            reasons.append(
                f"jack {over * 1e3:.4g} mm beyond the {side} end stop at t = "
                f"{res.t[k]:.6g} s ({why})"
            )
    return tuple(reasons)


def _burst(res) -> list[str]:
    """Chamber pressures above :data:`BURST_MULTIPLE` times the run's highest supply."""
    out: list[str] = []
    if "psr" not in res.signals or not len(res.t):
        return out
    limit = BURST_MULTIPLE * float(np.max(res["psr"]))
    for name in ("p1", "p2"):
        if name not in res.signals:
            continue
        a = np.asarray(res[name])
        k = int(np.argmax(a))
        if a[k] > limit:
            out.append(
                f"chamber pressure {name} = {a[k] / 1e6:.4g} MPa at t = {res.t[k]:.6g} s, above "
                f"the burst pressure {BURST_MULTIPLE:g} x the supply ({limit / 1e6:.4g} MPa, "
                "MIL-H-5440 / SAE AS5440): the hardware would have failed or a relief valve "
                "(not modelled) opened"
            )
    return out


def _cavitation(res, p) -> list[str]:
    """Chamber absolute pressures below p_vap - CAVITATION_TOL (compressible runs)."""
    out = []
    for name in ("p1", "p2"):
        if name not in res.signals or not len(res.t):
            continue
        a = np.asarray(res[name])
        k = int(np.argmin(a))
        if a[k] < p.p_vap - CAVITATION_TOL:
            out.append(
                f"chamber pressure {name} = {a[k] / 1e3:.4g} kPa absolute at t = "
                f"{res.t[k]:.6g} s, below the vapour pressure p_vap = {p.p_vap / 1e3:.3g} kPa "
                f"by more than {CAVITATION_TOL / 1e3:g} kPa (a liquid cannot be in tension)"
            )
    return out
