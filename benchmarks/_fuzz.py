"""The fuzzed envelope: random EHA/valve parameters and scenarios, every law, and a
verdict per case (shared by tests/test_fuzz.py and benchmarks/fuzz_envelope.py).

Cases
-----
Parameters come from their documented ranges (the ``Params`` metadata, the
same ranges ``ehsvctl params --show`` prints): log-uniform where the range
spans two decades or more (an open zero bound starts six decades below the top),
uniform otherwise, exactly zero now and then where zero is allowed.  Most
cases (:data:`FEW`) perturb one to three fields and keep the rest at their
defaults; the others draw every field at once.  Cross-field constraints
(f_dynamic <= f_static, |i_null| <= i_rated) are kept by construction in nine
cases out of ten, so the tenth tests their refusal.  Scenarios: 1-4 command steps
inside the drawn stroke, 1-3 load steps up to 2.5 x the stall force, 1-3
supply steps between 0.2 and 51.75 MPa, x0 inside the stroke, 0.05-0.4 s; a
few cases (:data:`ABUSE`) carry one input outside the envelope.  Every law,
a quarter of the flow-form ones with compressible chambers, a tenth on the
Rosenbrock solver.

Outcomes (:func:`run_case`)
---------------------------
``valid``: a result that passes both ``ehsvctl.plausibility`` and the
independent check below; ``flagged``: a result ``ehsvctl.plausibility``
flagged (not silent); ``simulation_error``/``budget``: SimulationError /
BudgetExceeded naming the model and a time; ``value_error``: a ValueError
naming the input.  Failures of the bar: ``silent_invalid`` (unflagged, but the
independent check fails), ``bad_error`` (an error that names nothing, or any
other exception), ``hang`` (the case outlived its budget by more than
:data:`HANG_MARGIN`).

Independent check (different physics from the module it checks): finite
signals; the servo current within its rating; P12 equal to the valve law
evaluated in numpy at the output (x_S, A v, P_SR) for incompressible laws
(the graph and the closed form agree); and the jack no farther beyond a stop
than four times what energy allows from the inputs alone: all the work the
largest pushing force F = A P12_cap + max|F_R| can do over the stroke S goes
into the stop spring, k d^2 / 2 <= F (S + d).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field, fields

import numpy as np

import ehsvctl
from ehsvctl import EHA, EHAParams, Scenario
from ehsvctl.errors import BudgetExceeded, SimulationError
from ehsvctl.plausibility import LOAD_STALL_MULTIPLE, PSR_MAX
from ehsvctl.valves import VALVE_MODELS, law_class

OUTCOMES = (
    "valid",
    "flagged",
    "simulation_error",
    "budget",
    "value_error",
    "silent_invalid",
    "bad_error",
    "hang",
)
#: outcomes that break the bar (zero of each over the run)
FAILURES = ("silent_invalid", "bad_error", "hang")
FEW = 0.8  # share of cases that perturb only a few fields
ABUSE = 0.05  # share of cases with one input outside the envelope
HANG_MARGIN = 2.0  # s past the budget that counts as a hang
FLOW_FORM = ("linear", "A", "C5", "HF")


@dataclass
class Case:
    seed: int
    law: str
    eha: dict = field(default_factory=dict)
    valve: dict = field(default_factory=dict)
    compressible: bool = False
    solver: str = "auto"
    scenario: dict = field(default_factory=dict)
    abuse: str = ""


def _draw(rng, m, default):
    """One value from a field's documented range (see module doc)."""
    lo, hi = float(m["lo"]), float(m["hi"])
    if lo < 0 < hi or not math.isfinite(lo) or not math.isfinite(hi):
        return float(rng.uniform(max(lo, -1e3), min(hi, 1e3)))
    if lo == 0.0 and not m["lo_open"] and rng.random() < 0.1:
        return 0.0
    a = lo if lo > 0 else hi * 1e-6
    if hi / a >= 100:
        v = float(np.exp(rng.uniform(math.log(a), math.log(hi))))
    else:
        v = float(rng.uniform(a, hi))
    return min(max(v, lo), hi) if not m["lo_open"] or v > lo else default


def _params(rng, cls, skip=()):
    fs = [f for f in fields(cls) if "unit" in f.metadata and f.name not in skip]
    if rng.random() < FEW:
        pick = rng.choice(len(fs), size=int(rng.integers(1, 4)), replace=False)
        fs = [fs[k] for k in pick]
    elif rng.random() < 0.5:
        return {}  # every draw at once for the other object
    return {f.name: _draw(rng, f.metadata, f.default) for f in fs}


def sample_case(seed: int) -> Case:
    """The case of ``seed`` (deterministic)."""
    rng = np.random.default_rng(seed)
    law = str(rng.choice(VALVE_MODELS))
    eha = _params(rng, EHAParams, skip=("x_min", "x_max"))
    if "i_null" in eha and rng.random() < 0.9:  # mostly within |i_null| <= i_rated
        eha["i_null"] = eha.get("i_rated", EHAParams().i_rated) * float(rng.uniform(-1, 1))
    if ("f_static" in eha or "f_dynamic" in eha) and rng.random() < 0.9:
        # mostly the documented f_dynamic <= f_static; a tenth tests the refusal
        fs = eha.get("f_static", EHAParams().f_static)
        eha["f_dynamic"] = fs * float(rng.uniform(0.0, 1.0))
    if rng.random() < 0.3:  # the stroke, drawn as a pair around the null
        eha["x_max"] = float(np.exp(rng.uniform(math.log(1e-3), math.log(10.0))))
        eha["x_min"] = -float(np.exp(rng.uniform(math.log(1e-3), math.log(10.0))))
    valve = _params(rng, law_class(law).Params) if rng.random() < 0.5 else {}
    c = Case(seed=seed, law=law, eha=eha, valve=valve)
    c.compressible = law in FLOW_FORM and rng.random() < 0.25
    c.solver = "rosenbrock" if rng.random() < 0.1 else "auto"
    d = EHAParams()
    x_min, x_max = eha.get("x_min", d.x_min), eha.get("x_max", d.x_max)
    area = eha.get("area", d.area)
    t_end = float(rng.uniform(0.05, 0.4))

    def steps(n, lo, hi, log=False):
        times = np.sort(rng.uniform(0.0, t_end, size=n - 1)) if n > 1 else np.zeros(0)
        vals = np.exp(rng.uniform(np.log(lo), np.log(hi), n)) if log else rng.uniform(lo, hi, n)
        return [[0.0, float(vals[0])]] + [
            [round(float(t), 6), float(v)] for t, v in zip(times, vals[1:], strict=True)
        ]

    psr = steps(int(rng.integers(1, 4)), 2e5, PSR_MAX, log=True)
    psr = [[t, v] for k, (t, v) in enumerate(psr) if k == 0 or t > psr[k - 1][0]]
    cap = LOAD_STALL_MULTIPLE * area * max(v for _, v in psr) * float(rng.uniform(0, 1))
    c.scenario = dict(
        t_end=t_end,
        x0=float(rng.uniform(0.9 * x_min, 0.9 * x_max)),
        com=steps(int(rng.integers(1, 5)), 0.9 * x_min, 0.9 * x_max),
        load=steps(int(rng.integers(1, 4)), -cap, cap),
        psr=psr,
    )
    if rng.random() < ABUSE:
        c.abuse = str(rng.choice(["psr_in_mpa", "psr_high", "load_huge", "com_outside"]))
        s = c.scenario
        if c.abuse == "psr_in_mpa":
            s["psr"] = [[0.0, float(rng.uniform(1, 50))]]
        elif c.abuse == "psr_high":
            s["psr"] = [[0.0, float(10 ** rng.uniform(8, 300))]]
        elif c.abuse == "load_huge":
            s["load"] = [[0.0, 0.0], [t_end / 2, float(10 ** rng.uniform(7, 300))]]
        else:
            s["com"] = [[0.0, 2.0 * x_max + 1.0]]
    return c


#: names a ValueError may give for its input: parameters, scenario inputs, ranges
_NAMED = re.compile(
    r"parameter \w+|psr|P_SR|load|com|stroke|x0|t_end|dt|lap_s|lap_r|pr=|f_dynamic|i_null|"
    r"x_min|x_max|flow form|samples"
)


def _message_ok(kind: str, msg: str, law: str) -> bool:
    if kind == "value_error":
        return bool(_NAMED.search(msg))
    return msg.startswith(f"model {law}:") and bool(re.search(r"\bt = [-+0-9.]", msg))


def _p12_cap(eha, psr_max):
    # the spool stays within 1.1 x_SM in a result plausibility passes
    x = eha.params.x_sm * np.linspace(-1.1, 1.1, 11)
    return float(np.max(np.abs(eha.valve.p12(x, np.zeros(11), np.full(11, psr_max)))))


def _outside_neighbours(p12, ref):
    """How far each sample lies outside the closed form's values at it and its
    two neighbours.  Where P12 swings steeply (a sign change at a low supply) the
    closed form at IDAS's loosely integrated x_S, v is far more sensitive than
    the DAE's own P12: seed 593 at rtol 1e-5 gives P12 -4.13 kPa, the closed form
    -11.7 kPa, and at rtol 1e-9 both are -3.82 kPa; its neighbours bracket it."""
    prev, nxt = np.r_[ref[:1], ref[:-1]], np.r_[ref[1:], ref[-1:]]
    lo = np.minimum(np.minimum(prev, ref), nxt)
    hi = np.maximum(np.maximum(prev, ref), nxt)
    return np.maximum(0.0, np.maximum(lo - p12, p12 - hi))


def independent_check(eha, res) -> list[str]:
    """Reasons the result is physically wrong by the independent check (module doc)."""
    sig = {k: np.asarray(v, float) for k, v in res.signals.items()}
    bad = [k for k, v in sig.items() if not np.all(np.isfinite(v))]
    if bad:
        return [f"non-finite {', '.join(bad)}"]
    p = eha.params
    out = []
    if np.max(np.abs(sig["i"])) > p.i_rated * (1 + 1e-9):
        out.append("current beyond the rated current")
    psr_max = float(np.max(sig["psr"]))
    if not p.compressible:
        ref = eha.valve.p12(sig["xs"], p.area * sig["v"], sig["psr"])
        if eha.valve.explicit:
            dev, tol = np.abs(sig["p12"] - ref), 1e-6 * psr_max
        else:  # the DAE's ports against the closed form, to IDAS's tolerance
            dev, tol = _outside_neighbours(sig["p12"], ref), 2e-2 * psr_max
        if np.max(dev) > tol:
            out.append("P12 differs from the valve law at the output")
    f = p.area * max(_p12_cap(eha, psr_max), psr_max) + float(np.max(np.abs(sig["load"])))
    span = p.x_max - p.x_min
    d = (f + math.sqrt(f * f + 2.0 * p.k_stop * f * span)) / p.k_stop
    # x4: a gross-failure detector (a stop bounced off repeatedly can be pumped up
    # by the valve past one stroke's work; ehsvctl.plausibility is the finer check)
    d = (8.0 if p.compressible else 4.0) * d + 5.0 * p.stop_width
    over = max(sig["x"].max() - p.x_max, p.x_min - sig["x"].min(), 0.0)
    if over > d:
        out.append(f"jack {over:.3g} m beyond a stop, energy allows {d:.3g} m")
    return out


def run_case(case: Case, budget: float) -> dict:
    """Run one case within ``budget`` seconds of wall time; its outcome record."""
    t0 = time.perf_counter()
    rec = dict(seed=case.seed, law=case.law, abuse=case.abuse, compressible=case.compressible)
    try:
        eha = EHA(
            case.law,
            valve_params=case.valve or None,
            compressible=case.compressible,
            **case.eha,
        )
        sc = Scenario(**case.scenario)
        res = eha.simulate(sc, solver=case.solver, max_wall_time=budget)
    except BudgetExceeded as exc:
        kind, msg = "budget", str(exc)
    except SimulationError as exc:
        kind, msg = "simulation_error", str(exc)
    except ValueError as exc:
        kind, msg = "value_error", str(exc)
    except Exception as exc:
        kind, msg = "bad_error", f"{type(exc).__name__}: {exc}"
    else:
        why = independent_check(eha, res)
        if res.invalid:
            kind, msg = "flagged", "; ".join(res.invalid)
        elif why:
            kind, msg = "silent_invalid", "; ".join(why)
        else:
            kind, msg = "valid", ""
    if kind in ("budget", "simulation_error", "value_error") and not _message_ok(
        kind, msg, case.law
    ):
        kind = "bad_error"
    wall = time.perf_counter() - t0
    if wall > budget + HANG_MARGIN:
        kind = "hang"
    if case.abuse and kind != "value_error":
        kind, msg = "bad_error", f"abuse {case.abuse} not refused: {kind} {msg}"
    return dict(rec, outcome=kind, message=msg[:300], wall_s=wall)


def summarise(records) -> dict:
    """Counts per outcome, overall and per law."""
    total = dict.fromkeys(OUTCOMES, 0)
    per_law = {law: dict.fromkeys(OUTCOMES, 0) for law in VALVE_MODELS}
    for r in records:
        total[r["outcome"]] += 1
        per_law[r["law"]][r["outcome"]] += 1
    return dict(
        cases=len(records),
        counts=total,
        per_law=per_law,
        failures=sum(total[k] for k in FAILURES),
        wall_s=dict(
            median=float(np.median([r["wall_s"] for r in records])) if records else 0.0,
            max=float(max((r["wall_s"] for r in records), default=0.0)),
        ),
        versions=ehsvctl.io.versions(),
    )
