"""Calibration: fit a compact valve law (and EHA parameters) to data.

The problem (parameters, bounds, checked data, the model) is set up by
:mod:`ehsvctl.twin.fit_setup`; this module solves it and judges the result.

scikit-learn style: ``Calibration(law, params, ...).fit(data)`` sets the
fitted attributes (trailing underscore); :func:`fit` does both in one call.

The data are a valve map (P12 at test points) or an actuator time series (see
:mod:`ehsvctl.twin.data`).  Residuals are the model minus the data, each
signal divided by its range, so every signal weighs as its NRMSE.  The
Jacobian comes by AD (the law's graph for a map; CVODES forward sensitivities
through the parametric EHA for a series) and scipy ``least_squares``
(trust-region reflective, bounds) minimises in parameters scaled by their
start values.  At the optimum the Gauss-Newton covariance
``s^2 (J^T J)^-1`` with ``s^2 = RSS / (n - p)`` gives standard errors and 95 %
confidence intervals (Student t); the singular values of the scaled
Jacobian give its rank, and the correlation matrix flags pairs above 0.95:
both raise :class:`IdentifiabilityWarning`.  Residuals that are not white
(model error or coloured noise, :mod:`ehsvctl.twin.uncertainty`) widen the
intervals and raise :class:`ModelErrorWarning`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..eha import EHAParams
from ..metrics import nrmse
from ..valves import ValveLaw
from .data import MapData, SeriesData
from .fit_setup import param_field, residual_order, setup
from .uncertainty import analyse, bound_flags, residual_messages

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Calibration", "fit", "IdentifiabilityWarning", "ModelErrorWarning", "DataWarning"]
__all__ += ["CORRELATION_LIMIT"]

#: Absolute correlation above which a pair of parameters is reported as poorly separable.
CORRELATION_LIMIT = 0.95


class IdentifiabilityWarning(UserWarning):
    """The data do not determine the fitted parameters well."""


class ModelErrorWarning(UserWarning):
    """The residuals are not the measurement noise alone: they are not white,
    or model error dominates them.  The parameters may be well determined; the
    intervals are widened (HAC) and say how well this model's parameters are
    determined, not how far they are from the physical values."""


class DataWarning(UserWarning):
    """The data are usable but suspect: an input step smeared by its replay, a
    value outside the simulated envelope."""


class Calibration:
    """Least-squares calibration of a compact valve law (and EHA parameters).

    The attributes (trailing underscore) are set by :meth:`fit`.

    Parameters
    ----------
    law : str or ValveLaw
        The law to fit; its current parameters are the start values.
    params : sequence of str
        Parameters to fit: fields of the law's parameters (``gpq``, ``clk``,
        ``xss``...) and, for time-series data, ``EHAParams`` fields (friction
        ``f_dynamic``, ``c_visc``, ``mass``...).
    bounds : mapping, optional
        ``name -> (lower, upper)`` inside the parameter's documented range
        (which is the default).
    eha : EHAParams, optional
        The actuator for time-series data (default: the EHA defaults).
    signals : sequence of str, optional
        Measured series to fit (default: every one the data carry, of
        ``x``, ``xs``, ``p12``).
    hold : sequence of str or str, optional
        Time series: the inputs (``com``, ``load``, ``psr``, or ``"all"``) to
        replay by zero-order hold, the others linear between samples
        (default: the data's own setting, linear unless built with ``hold``).
    onset : float, optional
        Time series: the fitted parameters act from this time [s] on (before
        it they keep their start values) and only the samples from it on are
        residuals: a fault's severity fitted on the data since its onset.
    space : {"p12", "flow"}
        For map data: residuals of P12 at the given flows (default), or of
        the flow at the given pressures (the law's flow form).
    max_nfev : int
        Function evaluations allowed to ``least_squares``.
    progress : bool
        Show a bar of the model evaluations on stderr.
    max_wall_time : float, optional
        Wall-clock budget [s] (:func:`ehsvctl.guard.budget`; default: the
        enclosing one, e.g. ``--max-time``, else 600 s); past it
        :class:`~ehsvctl.errors.BudgetExceeded`.

    Attributes
    ----------
    params_, ci_, stderr_ : dict
        Fitted values, 95 % confidence intervals and standard errors (SI).
    cov_, corr_ : ndarray
        Gauss-Newton covariance and correlation matrices (order of ``names_``).
    rank_, singular_values_ : int, ndarray
        Of the Jacobian scaled by the fitted values.
    residuals_ : dict
        Model minus data per signal at the optimum (SI).
    nrmse_before_, nrmse_after_ : dict
        NRMSE % per signal at the start and at the optimum.
    law_ : ValveLaw
        The law with the fitted parameters; ``eha_params_`` the EHA's.
    warnings_ : list of str
        Data, identifiability, bound and model-error messages (also issued as
        :class:`DataWarning`, :class:`IdentifiabilityWarning` and
        :class:`ModelErrorWarning`).
    """

    def __init__(
        self,
        law: str | ValveLaw = "C5",
        params: Sequence[str] = ("gpq", "clk"),
        bounds: Mapping[str, tuple[float, float]] | None = None,
        eha: EHAParams | None = None,
        signals: Sequence[str] | None = None,
        hold: Sequence[str] | str | None = None,
        onset: float | None = None,
        space: str = "p12",
        max_nfev: int = 50,
        max_wall_time: float | None = None,
        progress: bool = False,
    ):
        self.law = law
        self.params = (params,) if isinstance(params, str) else tuple(params)
        self.bounds = dict(bounds or {})
        self.eha = eha
        self.signals = signals
        self.hold = hold
        self.onset = onset
        self.space = space
        self.max_nfev = max_nfev
        self.max_wall_time = max_wall_time
        self.progress = progress

    def __repr__(self):
        name = self.law if isinstance(self.law, str) else self.law.name
        done = f", params_={self.params_}" if hasattr(self, "params_") else ""
        return f"Calibration(law={name!r}, params={list(self.params)}{done})"

    # -- fit --------------------------------------------------------------------------
    def fit(self, data: MapData | SeriesData) -> Calibration:
        """Fit to ``data`` (MapData or SeriesData); returns self."""
        from .. import guard
        from .._progress import bar

        name = self.law if isinstance(self.law, str) else self.law.name
        ticks: list = []  # the bar, made at the first evaluation (not for bad input)

        def tick():
            if not ticks:
                ticks.append(bar(range(self.max_nfev + 1), "ehsvctl fit", "eval", self.progress))
            ticks[0].update(1)

        try:
            with guard.budget("fit", str(name), self.max_wall_time) as b:
                return self._fit(data, b, tick)
        finally:
            for t in ticks:
                t.close()

    def _fit(self, data, budget, tick) -> Calibration:
        from scipy.optimize import least_squares
        from scipy.stats import t as student

        pb = setup(self, data)
        law, eha_p, data, model, meas, spans = (
            pb.law, pb.eha, pb.data, pb.model, pb.measured, pb.spans
        )  # fmt: skip
        p0, lohi, metas = pb.start, pb.bounds, pb.metas
        scale = np.where(p0 != 0, np.abs(p0), [max(abs(lo), abs(hi), 1e-300) for lo, hi in lohi])
        # nuisance parameters of the model (a series' initial position), fitted alongside
        nuis = getattr(model, "nuisance", {})
        k_req = len(p0)
        p0 = np.concatenate([p0, [v[0] for v in nuis.values()]])
        lohi = lohi + [(v[1], v[2]) for v in nuis.values()]
        scale = np.concatenate([scale, [v[3] for v in nuis.values()]])
        sq = math.sqrt(sum(len(y) for y in meas.values()))

        cache: dict = {}

        def fun(z):
            if "z" not in cache or not np.array_equal(cache["z"], z):  # one call per point
                budget.check()
                y, d = budget.call(model, z * scale)
                tick()
                cache.update(
                    z=z.copy(),
                    y=y,
                    r=np.concatenate([(y[s] - meas[s]) / (spans[s] * sq) for s in meas]),
                    j=np.vstack([d[s] / (spans[s] * sq) for s in meas]) * scale,
                )
            return cache["r"]

        def jac(z):
            fun(z)
            return cache["j"]

        fun(p0 / scale)
        y0 = cache["y"]
        lo = np.array([b[0] for b in lohi]) / scale
        hi = np.array([b[1] for b in lohi]) / scale
        sol = least_squares(
            fun, p0 / scale, jac=jac, bounds=(lo, hi), method="trf", max_nfev=self.max_nfev,
            x_scale=1.0, xtol=1e-6, ftol=1e-6, gtol=1e-8,
        )  # fmt: skip
        p = sol.x * scale
        fun(sol.x)
        y, r, J = cache["y"], cache["r"], cache["j"] / scale  # d r / d p (physical)
        n, k = r.size, len(p)
        dof = max(n - k, 1)
        # rank of the fitted parameters' Jacobian in relative changes (d r / d ln p)
        rel = (J * np.where(p != 0, np.abs(p), scale))[:, :k_req]
        sv = np.linalg.svd(rel, compute_uv=False)
        rank = int(np.sum(sv > sv[0] * 1e-8)) if sv.size and sv[0] > 0 else 0
        Jz = J * scale  # in the scaled variables: J^T J is well conditioned there
        inv = np.linalg.pinv(Jz.T @ Jz)
        cov = float(r @ r) / dof * inv * np.outer(scale, scale)
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        order, inputs = residual_order(self, data)
        ra, hac = analyse(Jz, r, tuple(meas), order, inputs, spans)
        self.sd_gauss_newton_ = dict(zip(self.params + tuple(nuis), sd.tolist(), strict=True))
        if hac is not None:
            cov_h = hac * np.outer(scale, scale)
            sd = np.maximum(sd, np.sqrt(np.clip(np.diag(cov_h), 0.0, None)))
            cov = cov_h
        self.residual_analysis_ = ra
        with np.errstate(invalid="ignore", divide="ignore"):
            # from (J^T J)^-1 alone, so it is defined for noise-free data too
            d = np.sqrt(np.clip(np.diag(inv), 0.0, None))
            corr = inv / np.outer(d, d)
        tq = float(student.ppf(0.975, dof))
        if hac is not None:
            tq = max(tq, ra["hac_critical_value"])
        names = self.params + tuple(nuis)
        self.names_ = self.params
        self.params_ = {nm: float(v) for nm, v in zip(self.params, p, strict=False)}
        self.nuisance_ = {nm: float(v) for nm, v in zip(names[k_req:], p[k_req:], strict=True)}
        self.start_ = {nm: float(v) for nm, v in zip(names, p0, strict=True)}
        self.stderr_ = {nm: float(v) for nm, v in zip(names, sd, strict=True)}
        self.ci_ = {
            nm: (float(v - tq * e), float(v + tq * e))
            for nm, v, e in zip(self.params, p, sd, strict=False)
        }
        self.cov_, self.corr_ = cov[:k_req, :k_req], corr[:k_req, :k_req]
        p, lohi, scale = p[:k_req], lohi[:k_req], scale[:k_req]
        self.rank_, self.singular_values_ = rank, sv
        self.residuals_ = {s: y[s] - meas[s] for s in meas}
        self.nrmse_before_ = {s: nrmse(y0[s], meas[s]) for s in meas}
        self.nrmse_after_ = {s: nrmse(y[s], meas[s]) for s in meas}
        self.prediction_before_, self.prediction_ = y0, y
        self.n_obs_, self.success_, self.message_, self.nfev_ = (
            n,
            bool(sol.success),
            sol.message,
            sol.nfev,
        )
        self.data_ = data
        lawp = {nm: v for nm, v in self.params_.items() if param_field(law.params, nm) is not None}
        ehap = {nm: v for nm, v in self.params_.items() if nm not in lawp}
        self.law_ = type(law)(law.params.replace(**lawp)) if lawp else law
        self.eha_params_ = eha_p.replace(**ehap) if ehap else eha_p
        ident = self._diagnose(p, lohi, rank, corr, scale)
        model_err = residual_messages(ra, self.sd_gauss_newton_, self.stderr_, self.params)
        self.flags_, crossing = bound_flags(self.params_, self.ci_, metas, lohi, scale)
        self.warnings_ = pb.data_warnings + ident + model_err + crossing
        for msgs, category in (
            (pb.data_warnings, DataWarning),
            (ident, IdentifiabilityWarning),
            (model_err, ModelErrorWarning),
            (crossing, IdentifiabilityWarning),
        ):
            for w in msgs:
                warnings.warn(w, category, stacklevel=3)
        return self

    def _diagnose(self, p, lohi, rank, corr, scale) -> list[str]:
        out = []
        k = len(p)
        if rank < k:
            out.append(
                f"the Jacobian has rank {rank} < {k} parameters: the data cannot separate "
                f"{', '.join(self.params)}; fit fewer parameters or add data that excites them"
            )
        for i in range(k):
            for j in range(i + 1, k):
                c = corr[i, j]
                if np.isfinite(c) and abs(c) > CORRELATION_LIMIT:
                    out.append(
                        f"{self.params[i]} and {self.params[j]} are correlated "
                        f"(rho = {c:+.3f}, above {CORRELATION_LIMIT}): the data determine a "
                        "combination of them better than each"
                    )
        for nm, v, (lo, hi), sc in zip(self.params, p, lohi, scale, strict=True):
            tol = 1e-8 * max(abs(v), sc)
            if abs(v - lo) <= tol or abs(v - hi) <= tol:
                out.append(f"{nm} = {v:g} ended on its bound [{lo:g}, {hi:g}]")
        return out

    # -- results ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The fit record (``fit.json``): params, ci, nrmse_before, nrmse_after, ..."""
        self._check_fitted()
        return dict(
            law=self.law_.name,
            data=dict(kind=self.data_.kind, source=self.data_.source, n_obs=self.n_obs_,
                      space=self.space if self.data_.kind == "map" else None,
                      inputs=self.data_.interp if self.data_.kind == "series" else None),
            params=self.params_,
            ci=self.ci_,
            stderr=self.stderr_,
            start=self.start_,
            nrmse_before=self.nrmse_before_,
            nrmse_after=self.nrmse_after_,
            correlation={a: dict(zip(self.params, row, strict=True))
                         for a, row in zip(self.params, self.corr_.tolist(), strict=True)},
            jacobian_rank=self.rank_,
            residual_analysis=self.residual_analysis_,
            flags=self.flags_,
            stderr_gauss_newton={n: self.sd_gauss_newton_[n] for n in self.params},
            singular_values=self.singular_values_.tolist(),
            warnings=self.warnings_,
            success=self.success_,
            message=self.message_,
            nfev=self.nfev_,
        )  # fmt: skip

    def params_toml(self) -> str:
        """TOML with a ``[valve]`` table (model and every law parameter) and, for
        time-series fits, the ``[eha]`` table the fit used."""
        from .._params import dumps_toml

        self._check_fitted()
        doc = {"valve": {"model": self.law_.name, **self.law_.params.to_dict()}}
        if self.data_.kind == "series":
            doc["eha"] = self.eha_params_.to_dict()
        return dumps_toml(doc)

    def _check_fitted(self):
        if not hasattr(self, "params_"):
            raise ValueError("this Calibration is not fitted yet; call .fit(data) first")

    def plot(self) -> Figure:
        """Data, start and fitted model per signal, and the residuals."""
        from .plots import plot_fit

        self._check_fitted()
        return plot_fit(self)


def fit(
    data: MapData | SeriesData | str | Path,
    law: str | ValveLaw = "C5",
    params: Sequence[str] = ("gpq", "clk"),
    **kwargs: Any,
) -> Calibration:
    """Fit ``law``'s ``params`` to ``data``: ``Calibration(law, params, **kwargs).fit(data)``.

    ``data`` is a :class:`~ehsvctl.twin.data.MapData`, a
    :class:`~ehsvctl.twin.data.SeriesData` or a CSV path (see
    :func:`~ehsvctl.twin.data.load_data`).

    Examples
    --------
    >>> import ehsvctl
    >>> from ehsvctl.twin import MapData
    >>> f = ehsvctl.fit(MapData.from_law("C5", psr=[12e6, 20e6]), "C5", ["gpq"])
    >>> round(f.params_["gpq"] / 7.4e11, 6)
    1.0
    """
    if not isinstance(data, (MapData, SeriesData)):
        from .data import load_data

        data = load_data(data, model=kwargs.pop("model", None))
    return Calibration(law, params, **kwargs).fit(data)
