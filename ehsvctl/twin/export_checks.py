"""Export checks: the tolerances of ``--check`` and the verdict on a score set.

Below both :mod:`.export` and :mod:`.fmu` (each judges its own run).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CHECK_TOL", "judge", "tolerances"]

#: ``--check`` tolerances: largest NRMSE [%] against ``eha.simulate`` per signal.
#: C: the fixed step at ``h`` (x is the documented accuracy of the step; v, xs
#: and p12 carry the 200 Hz EHSV and the pressure transients, which a fixed
#: step resolves less well); FMU: an adaptive or fine fixed-step integration of
#: the same ODE (the default C5 run scores < 1e-3 %).  See docs/export.md.
CHECK_TOL = {
    "c": {"x": 0.5, "v": 5.0, "xs": 10.0, "p12": 10.0},
    "fmu": {"x": 0.5, "v": 0.5, "xs": 0.5, "p12": 0.5},
}
_CHECKED = ("x", "v", "xs", "p12")


def judge(scores: dict, tol: dict) -> list[str]:
    """The signals whose NRMSE [%] exceeds ``tol`` (or is not finite), as text."""
    bad = []
    for k, lim in tol.items():
        v = scores.get(f"{k}_nrmse_pct", float("nan"))
        if not (np.isfinite(v) and v <= lim):
            bad.append(f"{k} {v:.3g} % > {lim:g} %")
    return bad


def tolerances(format: str, tol) -> dict:
    """The format's tolerances with the caller's overrides, checked."""
    out = dict(CHECK_TOL[format])
    if tol is None:
        return out
    if not isinstance(tol, dict):
        raise TypeError(
            f"tol={tol!r} must be a dict of signal -> NRMSE %, not {type(tol).__name__}"
        )
    for k, v in tol.items():
        if k not in out:
            raise ValueError(f"tol names unknown signal {k!r}; allowed: {', '.join(_CHECKED)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < np.inf):
            raise ValueError(f"tol {k}={v!r} %; allowed range (0, inf) %")
        out[k] = float(v)
    return out
