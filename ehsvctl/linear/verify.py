"""Nonlinear verification of a tuned controller: seed scenario, steps, their decay.

A linear margin is only as true as the plant it was taken from, so every tuned
controller is run on the nonlinear model it was designed for (compressible
chambers unless the rigid plant was asked for):

* the seed scenario (section 7): tracking NRMSE of x_J against Com and the
  first step's overshoot (:func:`verify_gain`), and the decay of any
  oscillation after the last command step;
* a small step (0.2 mm: linear range) and a large step (10 mm: the current
  saturates, the jack slews) from rest at mid-stroke, 20 MPa, no load.

The decay of an oscillation is measured, not inferred from an NRMSE
(:func:`oscillation_decay`): the extrema of x_J - x_final after the step,
an exponential envelope fitted to them (decay rate sigma [1/s]) and the
logarithmic decrement between successive half-periods (damping ratio).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "verify_gain",
    "verify_controller",
    "oscillation_decay",
    "step_run",
    "sine_dwell_check",
    "SIM_RETRIES",
    "STEPS",
]

#: simulator options tried in turn: CVODES on this bench occasionally stops
#: (CV_TOO_MUCH_WORK) at a step for one tolerance and not another.
SIM_RETRIES: tuple[dict[str, float], ...] = (
    {},
    {"rtol": 1e-8, "atol": 1e-10},
    {"rtol": 1e-7, "atol": 1e-9},
)
#: verification steps: name -> (height [m], duration [s])
STEPS = {"small_step": (2e-4, 0.6), "large_step": (1e-2, 0.8)}
#: extrema below this fraction of the step are the noise floor (friction stick, solver)
NOISE = 2e-3


def _simulate(eha, sc, dt=1e-3):
    from ..eha import SimulationError
    from ..errors import BudgetExceeded

    err = None
    for opts in SIM_RETRIES:
        try:
            return eha.simulate(sc, dt=dt, **opts), opts, None
        except BudgetExceeded:
            raise  # the budget is spent: no retry
        except SimulationError as exc:
            err = str(exc)
    return None, None, err


def oscillation_decay(t, y, y_final, height) -> dict:
    """Decay of the oscillation of ``y`` about ``y_final`` after a step of ``height``.

    Returns ``oscillating`` (at least three extrema above the noise floor,
    ``NOISE`` x height), ``extrema``, ``decay_rate`` sigma [1/s] of the fitted
    envelope |e_k| ~ exp(-sigma t_k), ``zeta`` from the mean logarithmic
    decrement of successive half-period extrema (ln ratio d: zeta =
    2d / sqrt(4 pi^2 + 4 d^2)), ``tail_ptp`` the peak-to-peak of y about its
    straight-line trend over the last 20 % of the window (what oscillates, not
    what creeps), and ``decays``: sigma > 0 (or no oscillation) and that tail
    within 2 % of the step.
    """
    t, e = np.asarray(t, float), np.asarray(y, float) - float(y_final)
    de = np.diff(e)
    k = np.nonzero(np.sign(de[:-1]) * np.sign(de[1:]) < 0)[0] + 1
    k = k[np.abs(e[k]) > NOISE * abs(height)]
    tail = t >= t[0] + 0.8 * (t[-1] - t[0])
    if np.count_nonzero(tail) > 2:  # oscillation left in the tail: drift (creep) removed
        yt = np.asarray(y, float)[tail]
        tail_ptp = float(np.ptp(yt - np.polyval(np.polyfit(t[tail], yt, 1), t[tail])))
    else:
        tail_ptp = math.nan
    out: dict[str, Any] = dict(extrema=int(k.size), tail_ptp=tail_ptp)
    if k.size < 3:
        out.update(oscillating=False, decay_rate=None, zeta=None)
    else:
        a = np.abs(e[k])
        sigma = -float(np.polyfit(t[k], np.log(a), 1)[0])
        d = float(np.mean(np.log(a[:-1] / a[1:])))
        out.update(
            oscillating=True,
            decay_rate=sigma,
            zeta=2 * d / math.sqrt(4 * math.pi**2 + 4 * d * d),
        )
    grows = out["oscillating"] and out["decay_rate"] <= 0
    out["decays"] = bool(not grows and tail_ptp <= 0.02 * abs(height))
    return out


def step_run(eha, height, t_end, psr=20e6, t_step=0.01, dt=5e-4) -> dict:
    """Command step of ``height`` [m] from rest at x_J = 0: overshoot, settling, decay."""
    from ..eha import Scenario

    sc = Scenario(
        com=((0.0, 0.0), (t_step, height)),
        load=((0.0, 0.0),),
        psr=((0.0, psr),),
        t_end=t_end,
        x0=0.0,
    )
    r, opts, err = _simulate(eha, sc, dt)
    if r is None:
        return dict(error=err)
    t, x = r.t, np.asarray(r["x"])
    after = t >= t_step
    x_end = float(x[-1])
    over = 100.0 * max(float(np.max(x[after]) - height), 0.0) / abs(height)
    band = np.abs(x - height) > 0.02 * abs(height)
    late = np.nonzero(band & after)[0]
    settle = float(t[late[-1]] - t_step) if late.size else 0.0
    return dict(
        height=height,
        overshoot_pct=over,
        settling_time=settle if late.size == 0 or late[-1] < t.size - 1 else None,
        final_error=x_end - height,
        decay=oscillation_decay(t[after], x[after], x_end, height),
        sim_options=dict(opts),
        invalid=list(r.invalid),
        trace=dict(t=t, x=x, com=np.asarray(r["com"])),
    )


def verify_gain(params, gain, models, scenario=None, valve_params=None) -> dict:
    """Nonlinear seed-scenario run at ``gain``: tracking NRMSE and first-step overshoot.

    A model whose simulation fails with every option set in ``SIM_RETRIES``
    is reported with ``error`` (the solver message) instead of numbers.
    """
    from ..eha import EHA, seed_scenario

    sc = scenario or seed_scenario()
    out: dict[str, dict[str, Any]] = {}
    for model in models:
        vp = (valve_params or {}).get(model)
        r, opts, err = _simulate(EHA(model, params=params.replace(kp=gain), valve_params=vp), sc)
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
        last = t >= (switch[-2] if len(switch) > 1 else 0.0)
        h = float(com[last][-1] - com[~last][-1]) if (~last).any() else span
        out[model] = dict(
            tracking_nrmse=track,
            overshoot_pct=float(max(over, 0.0)),
            first_step_end=switch[0],
            last_step_decay=oscillation_decay(t[last], x[last], x[-1], h or span),
            sim_options=dict(opts),
            invalid=list(r.invalid),
        )
    return out


def verify_controller(params, ctrl, models, scenario=None, bar=None, valve_params=None) -> dict:
    """Seed scenario, both :data:`STEPS` and the sine dwell per model with ``ctrl`` applied."""
    from ..eha import EHA

    p = params.replace(**ctrl.overrides())
    seed = verify_gain(p, ctrl.kp, models, scenario, valve_params)
    out = {}
    for model in models:
        eha = EHA(model, params=p, valve_params=(valve_params or {}).get(model))
        out[model] = dict(seed=seed[model])
        for name, (h, t_end) in STEPS.items():
            out[model][name] = step_run(eha, h, t_end)
        out[model]["sine_dwell"] = sine_dwell_check(params, ctrl, model, valve_params=valve_params)
        if bar is not None:
            bar.update(1)
    return out


def sine_dwell_check(
    params, ctrl, model, *, psr=20e6, amplitude=1e-5, omega=None, valve_params=None
) -> dict:
    """Nonlinear sine dwell against the linear com -> x_J response (hold, mid-stroke).

    Dry friction is removed: at a hold point its regularised stick would set a
    small dwell's response (``docs/linearisation.md``, section 2); everything
    else, the chamber compliance and the pressure-feedback filter included, is
    the model the controller was tuned on.  Default frequencies: 0.2, 1 and 3
    times the point's closed-loop bandwidth and its hydraulic mode.  Returns the
    frequencies, the gain [dB] and phase [deg] differences and their maxima.
    """
    from ..eha import EHA
    from .analysis import fast_bandwidth
    from .linearize import linearize
    from .plant import actuator_plant, hydraulic_mode
    from .sinedwell import estimate_frequency_response
    from .trim import trim

    p = params.replace(**ctrl.overrides(), f_static=0.0, f_dynamic=0.0)
    eha = EHA(model, params=p, valve_params=(valve_params or {}).get(model))
    op = trim(eha, com=p.x_mid, load=0.0, psr=psr)
    sys = linearize(eha, op, warn=False)
    G = sys[sys.output_labels.index("x"), sys.input_labels.index("com")]
    if omega is None:
        bw = fast_bandwidth(G)
        wh, _ = hydraulic_mode(actuator_plant(eha, op), eha)
        omega = [0.2 * bw, bw, 3.0 * bw] + ([wh] if math.isfinite(wh) else [])
    omega = np.asarray(omega, float)
    frd: Any = estimate_frequency_response(eha, op, omega, amplitude)
    ratio = frd.complex.ravel() / np.array([complex(G(1j * w)) for w in omega])
    db, deg = 20 * np.log10(np.abs(ratio)), np.degrees(np.angle(ratio))
    return dict(
        model=model,
        omega=omega.tolist(),
        amplitude=amplitude,
        db_diff=db.tolist(),
        deg_diff=deg.tolist(),
        max_db=float(np.max(np.abs(db))),
        max_deg=float(np.max(np.abs(deg))),
        agrees=bool(np.max(np.abs(db)) <= 1.0 and np.max(np.abs(deg)) <= 5.0),
    )
