"""Work-precision comparison of ehsvctl solver configurations against a baseline.

The error of every solver here is not monotone in the tolerance (stick-slip
makes the step sequence, and so the error, jump), so one lucky or unlucky
tolerance must not decide "equal accuracy".  Each solver's points over the
tolerance sweep get a least-squares line log t = a + b log err (a
work-precision curve); the ratio of the baseline's line to a solver's line at
the baseline's error at the default tolerance is that solver's equal-accuracy
ratio, read only where that error lies inside the errors the solver itself
reached over the sweep (no extrapolation; otherwise ``None``).  The model-free
check beside it: for each baseline point, the fastest point of the solver that
is at least as accurate.  Every run is timed once per round, ``rounds`` rounds
interleaved, for the solvers and the baseline alike.
"""

from __future__ import annotations

import statistics

import numpy as np
from _timing import times

#: tolerance factors of the sweep (rtol and atol scaled together)
SWEEP = tuple(float(f) for f in 2.0 ** np.arange(-3.0, 2.01, 0.5))


def fit_loglog(err, t) -> tuple[float, float]:
    """Least-squares log10 t = a + b log10 err; returns (a, b)."""
    b, a = np.polyfit(np.log10(err), np.log10(t), 1)
    return float(a), float(b)


def work_precision(
    eha, sc, grid, x_ref, rtol, atol, configs: dict, baseline, rounds: int = 5
) -> dict:
    """Every configuration (name -> ``simulate`` keywords) and ``baseline`` over ``SWEEP``.

    ``baseline(rtol, atol)`` (positional) returns x_J on ``grid`` (the strongest plain-Python
    competitor); it is reported under the name ``"baseline"``.
    """
    pts = []
    for f in SWEEP:
        kw = dict(rtol=rtol * f, atol=atol * f)
        p = dict(factor=f, **kw)
        fns = {
            name: (lambda cfg=cfg, kw=kw: eha.simulate(sc, **cfg, **kw))
            for name, cfg in configs.items()
        }
        fns["baseline"] = lambda kw=kw: baseline(kw["rtol"], kw["atol"])
        for name in configs:
            r = fns[name]()  # builds; its error
            p[f"{name}_nsteps"] = r.stats["nsteps"]
            p[f"{name}_max_abs_x_m"] = float(np.max(np.abs(np.asarray(r["x"]) - x_ref)))
        p["baseline_max_abs_x_m"] = float(np.max(np.abs(fns["baseline"]() - x_ref)))
        # interleaved rounds, so every solver at this tolerance sees the same load
        ts = {name: [] for name in fns}
        for _ in range(rounds):
            for name, fn in fns.items():
                ts[name] += times(fn, 1)
        p.update({f"{name}_s": statistics.median(v) for name, v in ts.items()})
        pts.append(p)

    def fit(name):
        return fit_loglog([p[f"{name}_max_abs_x_m"] for p in pts], [p[f"{name}_s"] for p in pts])

    def at(ab, e):
        return float(10.0 ** (ab[0] + ab[1] * np.log10(e)))

    fits = {name: fit(name) for name in (*configs, "baseline")}
    e_star = pts[SWEEP.index(1.0)]["baseline_max_abs_x_m"]
    t_base = at(fits["baseline"], e_star)
    solvers = {}
    for name in configs:
        errs = [p[f"{name}_max_abs_x_m"] for p in pts]
        inside = min(errs) <= e_star <= max(errs)
        pareto = []
        for p in pts:
            ok = [
                q[f"{name}_s"]
                for q in pts
                if q[f"{name}_max_abs_x_m"] <= p["baseline_max_abs_x_m"]
            ]
            pareto.append(p["baseline_s"] / min(ok) if ok else None)
        found = [r for r in pareto if r is not None]
        solvers[name] = dict(
            simulate_options=configs[name],
            error_range_m=[min(errs), max(errs)],
            baseline_error_inside_range=inside,
            s_at_baseline_error=at(fits[name], e_star) if inside else None,
            speed_ratio_at_baseline_error=t_base / at(fits[name], e_star) if inside else None,
            pareto_ratio_per_baseline_point=pareto,
            pareto_ratio_median=float(np.median(found)) if found else None,
        )
    return dict(
        method="least-squares work-precision lines log10 t = a + b log10(max|x_J error|), "
        "one per solver, over rtol/atol x "
        + ", ".join(f"{f:g}" for f in SWEEP)
        + "; read only inside both solvers' measured error ranges",
        points=pts,
        fits={k: dict(a=a, b=b) for k, (a, b) in fits.items()},
        baseline_error_m=e_star,
        baseline_s_at_baseline_error=t_base,
        solvers=solvers,
    )
