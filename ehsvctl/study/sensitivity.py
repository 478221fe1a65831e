"""Global sensitivity of the study's metrics to its factors.

* ``sobol`` designs: SALib's Sobol' analyser, first-order ``S1`` and total
  ``ST`` indices with bootstrap confidence (95 %), per metric and law; with
  ``second_order = true`` also ``S2`` for every factor pair, named
  ``"a:b"`` in the factor column.
* ``morris`` designs: SALib's Morris analyser, ``mu_star`` (mean absolute
  elementary effect, in the metric's unit per unit of the factor's range
  mapped to [0, 1]) with its confidence, and ``sigma``.
* other designs (lhs, mc, full): Spearman rank correlation ``spearman``
  (no SALib index applies: the Pearson correlation of the ranks, ties at
  their mean rank, as ``scipy.stats.spearmanr``), with a 95 % Fisher-z
  interval half width.

Rows: ``metric, factor, index, value, conf, valve``.  A metric with failed
runs (NaN) cannot be analysed by SALib's estimators, which need the complete
design: it gets NaN rows and is named in ``skipped``.  Text metrics
(``isolated``, ...) get no rows, flags (``alarm``) count as 0/1; a
categorical factor has Sobol' and Morris indices over its coded levels but
no rank correlation (its levels have no order).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

__all__ = ["sensitivity", "COLUMNS"]

COLUMNS = ("metric", "factor", "index", "value", "conf", "valve")


def sensitivity(table, spec):
    """The indices table (pandas) and the (law, metric) pairs skipped."""
    import pandas as pd

    from .metrics import METRICS
    from .sampling import salib_problem, unit_sample

    rows, skipped = [], []
    problem = salib_problem(spec)
    U = unit_sample(spec) if spec.method in ("sobol", "morris") else None
    for law in spec.valves:
        part = table[table["valve"] == law].sort_values("run")
        for metric in spec.metrics:
            if not METRICS[metric].numeric:
                continue
            y = part[metric].to_numpy(dtype=float, na_value=np.nan)
            if not np.all(np.isfinite(y)) or np.ptp(y) == 0:
                skipped.append((law, metric))
                for idx in _index_names(spec.method):
                    rows += [(metric, f, idx, math.nan, math.nan, law) for f in _analysed(spec)]
                continue
            rows += [(metric, *r, law) for r in _indices(spec, problem, U, part, y)]
    return pd.DataFrame(rows, columns=list(COLUMNS)), skipped


def _analysed(spec) -> list[str]:
    """Factors with indices (no rank correlation for a categorical one)."""
    if spec.method in ("sobol", "morris"):
        return list(spec.factor_names)
    return [f.name for f in spec.factors if not f.categorical]


def _index_names(method):
    return {"sobol": ("S1", "ST"), "morris": ("mu_star", "sigma")}.get(method, ("spearman",))


def _indices(spec, problem, U, part, y):
    names = spec.factor_names
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SALib's small-sample and deprecation chatter
        if spec.method == "sobol":
            from SALib.analyze import sobol

            si = sobol.analyze(problem, y, calc_second_order=spec.second_order, seed=spec.seed)
            for k, f in enumerate(names):
                yield f, "S1", float(si["S1"][k]), float(si["S1_conf"][k])
                yield f, "ST", float(si["ST"][k]), float(si["ST_conf"][k])
            if spec.second_order:  # SALib's upper triangle: S2[j, k], j < k
                for a, b in zip(*np.triu_indices(len(names), 1), strict=True):
                    s2, c2 = float(si["S2"][a, b]), float(si["S2_conf"][a, b])
                    yield f"{names[a]}:{names[b]}", "S2", s2, c2
            return
        if spec.method == "morris":
            from SALib.analyze import morris

            si = morris.analyze(problem, U, y, num_levels=spec.levels, seed=spec.seed)
            for k, f in enumerate(names):
                yield f, "mu_star", float(si["mu_star"][k]), float(si["mu_star_conf"][k])
                yield f, "sigma", float(si["sigma"][k]), math.nan
            return
    n = len(y)
    ry = _ranks(y)
    for f in (f.name for f in spec.factors if not f.categorical):
        x = part[f].to_numpy(dtype=float)
        if np.ptp(x) == 0:
            yield f, "spearman", math.nan, math.nan
            continue
        rho = float(np.corrcoef(_ranks(x), ry)[0, 1])
        conf = 1.96 / math.sqrt(n - 3) * (1 - rho**2) if n > 3 else math.nan
        yield f, "spearman", rho, conf


def _ranks(v):
    """Ranks 1..n, ties sharing their mean rank (as ``scipy.stats.rankdata``;
    pandas', which needs no SciPy import in the study's parent process)."""
    import pandas as pd

    return pd.Series(v).rank(method="average").to_numpy(dtype=float)
