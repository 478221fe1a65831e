"""Trajectory metrics: the seed's NRMSE against a reference model (Figure 9)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ._args import array
from ._typing import ArrayLike

__all__ = ["nrmse", "nrmse_table", "NRMSE_SIGNALS"]

#: Signals the bench scores against HF: jack position and velocity, spool
#: position and load pressure.
NRMSE_SIGNALS: tuple[str, ...] = ("x", "v", "xs", "p12")


def nrmse(y: ArrayLike, y_ref: ArrayLike) -> float:
    """Normalised RMS error in percent of the reference's range.

    ``NRMSE% = 100 * sqrt(mean((y - y_ref)^2)) / (max(y_ref) - min(y_ref))``

    Parameters
    ----------
    y, y_ref : array_like
        Samples of the model and the reference on the same time grid.

    Returns
    -------
    float
        NRMSE in percent (0 for identical signals).

    Raises
    ------
    ValueError
        If shapes differ, a sample is NaN/inf, there are no samples or the
        reference is constant (its range is the normaliser).

    Examples
    --------
    >>> nrmse([0.0, 1.0, 2.0], [0.0, 1.0, 1.0])
    57.735
    """
    a, ref = array("y", y), array("y_ref", y_ref)
    if a.shape != ref.shape:
        raise ValueError(
            f"nrmse: shapes differ ({a.shape} vs reference {ref.shape}); "
            "sample both on the same grid"
        )
    if a.size == 0:
        raise ValueError("nrmse: no samples")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(ref))):
        raise ValueError("nrmse: signals contain NaN or inf; allowed: finite values")
    span = float(np.max(ref) - np.min(ref))
    if not span > 0.0:
        raise ValueError("nrmse: the reference is constant (range 0), NRMSE undefined")
    return float(100.0 * np.sqrt(np.mean((a - ref) ** 2)) / span)


def nrmse_table(trajectories, reference: str = "HF", signals: Iterable[str] = NRMSE_SIGNALS):
    """NRMSE% of every model against ``reference`` from a tidy trajectory table.

    Parameters
    ----------
    trajectories : pandas.DataFrame
        Tidy table with a ``model`` column, a common ``t`` grid per model and
        one column per signal.
    reference : str
        Model whose trajectories are the truth (default ``"HF"``).
    signals : iterable of str
        Columns to score.

    Returns
    -------
    pandas.DataFrame
        Columns ``model, signal, nrmse_pct``, one row per (model, signal),
        models in their order of appearance, the reference excluded.
    """
    import pandas as pd

    signals = tuple(signals)
    missing = [s for s in ("model", "t", *signals) if s not in trajectories.columns]
    if missing:
        raise ValueError(f"nrmse_table: trajectories lack column(s) {', '.join(missing)}")
    groups = dict(tuple(trajectories.groupby("model", sort=False)))
    if reference not in groups:
        raise ValueError(
            f"nrmse_table: reference model {reference!r} not in trajectories; "
            f"present: {', '.join(groups)}"
        )
    ref = groups[reference]
    rows = []
    for model, g in groups.items():
        if model == reference:
            continue
        if len(g) != len(ref) or not np.allclose(
            g["t"].to_numpy(), ref["t"].to_numpy(), rtol=0.0, atol=1e-9
        ):
            raise ValueError(f"nrmse_table: model {model!r} is not on the reference's time grid")
        for s in signals:
            rows.append(
                dict(model=model, signal=s, nrmse_pct=nrmse(g[s].to_numpy(), ref[s].to_numpy()))
            )
    return pd.DataFrame(rows, columns=["model", "signal", "nrmse_pct"])
