"""Study designs: unit-cube samples mapped to each factor's distribution.

* ``lhs``: scipy.stats.qmc Latin hypercube, scrambled, seeded.
* ``mc``: plain Monte Carlo (numpy ``default_rng(seed)``).
* ``sobol``: SALib's Saltelli/Sobol' sampler (``samples`` = N, a power of 2;
  N (D + 2) runs, N (2D + 2) with ``second_order``), for Sobol' indices.
* ``morris``: SALib's Morris trajectories (``samples`` trajectories on a
  ``levels`` grid; samples (D + 1) runs), for elementary effects.
* ``full``: full factorial over each factor's ``levels``.

SALib's samplers draw on the unit cube; the map to SI values is the factor's
inverse CDF (uniform, log-uniform, normal, normal truncated to ``range``), the
same for every method, so the sensitivity analysers see the unit problem.  A
categorical factor (names as levels) takes level ``floor(u n)`` of its n.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np

__all__ = ["design", "design_values", "unit_sample", "to_values", "salib_problem"]

#: keeps an unbounded normal factor finite where a sampler hits the cube's faces
_EDGE = 1e-9


def salib_problem(spec) -> dict:
    """SALib's problem on the unit cube (the factors' own scales are mapped after)."""
    d = len(spec.factors)
    return {"num_vars": d, "names": list(spec.factor_names), "bounds": [[0.0, 1.0]] * d}


def unit_sample(spec) -> np.ndarray:
    """Design points on the unit cube, rows = runs of one valve law."""
    d = len(spec.factors)
    m = spec.method
    if m == "lhs":
        from scipy.stats import qmc

        return qmc.LatinHypercube(d=d, scramble=True, seed=spec.seed).random(spec.samples)
    if m == "mc":
        return np.random.default_rng(spec.seed).random((spec.samples, d))
    if m == "sobol":
        from SALib.sample import sobol

        with warnings.catch_warnings():
            # SALib re-warns about balance properties of scipy's Sobol' engine
            warnings.simplefilter("ignore", UserWarning)
            return sobol.sample(
                salib_problem(spec),
                spec.samples,
                calc_second_order=spec.second_order,
                scramble=True,
                seed=spec.seed,
            )
    if m == "morris":
        from SALib.sample import morris

        return morris.sample(
            salib_problem(spec), spec.samples, num_levels=spec.levels, seed=spec.seed
        )
    raise ValueError(f"method {m!r} has no unit-cube sample (full factorial uses levels)")


def _ppf(f, u):
    """SI values of factor ``f`` at unit-cube coordinates ``u``."""
    u = np.asarray(u, dtype=float)
    if f.dist == "normal":
        from scipy import stats

        if f.lo is None:
            return stats.norm.ppf(np.clip(u, _EDGE, 1 - _EDGE), f.mean, f.std)
        a, b = (f.lo - f.mean) / f.std, (f.hi - f.mean) / f.std
        return stats.truncnorm.ppf(u, a, b, loc=f.mean, scale=f.std)
    if f.scale == "log":
        return np.exp(np.log(f.lo) + u * (np.log(f.hi) - np.log(f.lo)))
    return f.lo + u * (f.hi - f.lo)


def _levels(f) -> np.ndarray:
    if f.categorical:
        return np.array(f.levels, dtype=object)
    if isinstance(f.levels, tuple):
        return np.array(f.levels, dtype=float)
    return _ppf(f, np.linspace(0.0, 1.0, int(f.levels)))


def _column(f, u) -> np.ndarray:
    if f.categorical:
        from .categorical import level_of

        return level_of(f, u)
    return _ppf(f, u)


def to_values(spec, U: np.ndarray) -> np.ndarray:
    """Unit-cube rows to SI factor values (same shape; object dtype with a
    categorical factor)."""
    return np.column_stack([_column(f, U[:, k]) for k, f in enumerate(spec.factors)])


def design_values(spec) -> np.ndarray:
    """The design's factor values (SI), one row per point of one law; object
    dtype where a factor is categorical or the design is a full factorial."""
    if spec.method == "full":
        rows = list(itertools.product(*[_levels(f) for f in spec.factors]))
        return np.array(rows, dtype=object).reshape(len(rows), len(spec.factors))
    return to_values(spec, unit_sample(spec))


def needs_scipy(spec) -> bool:
    """Whether drawing the design imports SciPy's samplers or distributions
    (SALib's samplers import them too)."""
    return spec.method in ("lhs", "sobol", "morris") or any(
        f.dist == "normal" for f in spec.factors
    )


def design(spec, values: np.ndarray | None = None):
    """The run table before running: ``run``, ``valve`` and every factor (SI).

    Every law of the study gets the same factor rows; runs are numbered law by
    law (0..N-1).  Deterministic for a given spec (seed included).  ``values``:
    :func:`design_values` of this spec, drawn elsewhere (another process).
    """
    import pandas as pd

    names = list(spec.factor_names)
    X = design_values(spec) if values is None else values
    cols = {
        n: X[:, k].astype(str if f.categorical else float)
        for k, (n, f) in enumerate(zip(names, spec.factors, strict=True))
    }
    frames = []
    for law in spec.valves:
        df = pd.DataFrame(cols, columns=names)
        df.insert(0, "valve", law)
        frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    out.insert(0, "run", np.arange(len(out), dtype=np.int64))
    return out
