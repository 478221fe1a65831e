"""What :func:`ehsvctl.fit` differentiates: model outputs and their AD Jacobians.

Both models map a parameter vector ``p`` (the free parameters, in order) to
the predicted data and ``dy/dp``, as one CasADi Function each:

* :class:`MapModel`: the valve law's P12 at every test point, the law written
  with its free parameters as symbols (the parametric model's law view);
* :class:`SeriesModel`: the actuator's measured signals on the data's time
  base, from the parametric EHA (:class:`~ehsvctl.eha.parametric.ParametricEHA`,
  parameters as the integrator's ``p``): the segment integrators of the
  scenario are chained in one MX graph, so ``dy/dp`` comes from CVODES's
  forward sensitivities.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..eha import EHA
from ..eha import integrators as ig
from ..eha.parametric import ParametricEHA, _law_view
from ..eha.runner import _NAMES, _ramp

__all__ = ["MapModel", "SeriesModel"]


class MapModel:
    """A compact law at the map's points, with its derivative in ``p``.

    ``space="p12"``: P12(x_S, Q_J, P_SR) against the measured P12;
    ``space="flow"``: the flow form Q_J(x_S, P12, P_SR) against the measured
    flow (a load-flow rig imposes the pressures and measures the flow).
    """

    def __init__(self, law, names, data, space="p12"):
        if not law.explicit:
            raise ValueError(
                f"valve law {law.name} is implicit (the physics reference); fit a compact law"
            )
        if space not in ("p12", "flow"):
            raise ValueError(f"space={space!r}; allowed: 'p12' or 'flow'")
        if space == "flow" and not law.has_flow_form:
            raise ValueError(f"valve law {law.name} has no flow form; use space='p12'")
        self.names, self.signal = tuple(names), "p12" if space == "p12" else "q"
        psym = ca.SX.sym("p", len(self.names))
        view = _law_view(law, {n: psym[k] for k, n in enumerate(self.names)})
        xs, w, psr = (ca.SX.sym(n) for n in ("xs", "w", "psr"))
        e = view.law(xs, w, psr) if space == "p12" else view.flow(xs, w, psr)
        f = ca.Function(self.signal, [psym, xs, w, psr], [e, ca.jacobian(e, psym)])
        self._f = f.map("law_map", "serial", len(data), [0], [])
        given = data.q if space == "p12" else data.p12
        self._args = [ca.DM(np.asarray(a).reshape(1, -1)) for a in (data.xs, given, data.psr)]

    def __call__(self, p) -> tuple[dict, dict]:
        y, jac = self._f(np.asarray(p, dtype=float), *self._args)
        n, s = len(self.names), self.signal
        return {s: np.asarray(y).ravel()}, {s: np.asarray(jac).reshape(-1, n)}


def _outputs_at(names, m):
    """Function (x, u, p) -> the measured outputs ``names`` (physical)."""
    y = ca.vertcat(*[m.outputs[n] for n in names])
    return ca.Function("meas", [m.x, m.u, m.p], [y])


#: Built series Functions by (actuator, free parameters, signals, inputs): a refit
#: of the same inputs with other measurements reuses the graph.
_CACHE: dict = {}
_CACHE_SIZE = 4


@dataclass(frozen=True)
class _SeriesPlan:
    grid: np.ndarray
    segments: tuple  # (start, relative times, inputs, n kept, ramp) as runner._plan's
    U: np.ndarray  # inputs on the grid columns


def _segments(scenario, times, extra=()) -> _SeriesPlan:
    """:func:`ehsvctl.eha.runner._plan` on an explicit grid: ``times`` plus the
    scenario's switches and knots (so held inputs need not sample uniformly),
    with segment boundaries also at the times ``extra`` (a fault's onset)."""
    t_end = float(times[-1])
    cuts = sorted({*scenario.switch_times, *(float(e) for e in extra if 0 < e < t_end)})
    sw = [t for t in (*cuts, *scenario.knots) if t < t_end]
    grid = np.unique(np.concatenate([np.asarray(times, dtype=float), sw]))
    grid = grid[np.concatenate([[True], np.diff(grid) > 1e-12])]
    bounds = [0.0, *[t for t in cuts if t < t_end], t_end]
    segs, cols = [], []
    for k, (a, b) in enumerate(itertools.pairwise(bounds)):
        rel = np.round(grid[(grid > a - 1e-12) & (grid <= b + 1e-12)] - a, 12)
        ins = scenario.inputs_at(0.5 * (a + b))
        u = np.array([float(ins[n]) for n in _NAMES])
        keep = len(rel) if k == len(bounds) - 2 else len(rel) - 1
        ramp = _ramp(scenario, a, rel)
        segs.append((a, rel, u, keep, ramp))
        at = scenario.inputs_at(a + rel[:keep])
        cols.append(np.array([at[n] for n in _NAMES], dtype=float).reshape(3, keep))
    return _SeriesPlan(grid, tuple(segs), np.hstack(cols))


class SeriesModel:
    """The actuator's signals ``signals`` on ``data.t`` and their sensitivities.

    The parameter vector is the free parameters followed by the initial jack
    position x0 [m] (the actuator starts at rest there): a measured first
    sample carries the sensor's noise, so x0 is estimated with the rest.
    With ``onset`` the free parameters act from that time on (before it they
    keep ``eha``'s values: a fault) and only the samples from it on are output.
    """

    def __init__(self, eha: EHA, names, data, signals, rtol=1e-7, atol=1e-9, onset=None):
        if eha.implicit:
            raise ValueError(f"fitting time series needs an explicit valve law, not {eha.name}")
        self.names, self.signals = tuple(names), tuple(signals)
        sc = data.scenario
        self.onset = None if onset is None else float(onset)
        inputs = (np.asarray(a).tobytes() for a in (data.t, data.com, data.load, data.psr))
        key = (eha.cache_key, self.names, self.signals, rtol, atol, data.held, self.onset, *inputs)
        hit = _CACHE.get(key)
        if hit is None:
            hit = self._build(eha, data, sc, rtol, atol)
            while len(_CACHE) >= _CACHE_SIZE:
                _CACHE.pop(next(iter(_CACHE)))
            _CACHE[key] = hit
        self._f, self.n, (lo, hi, stroke) = hit
        # start: the first measured sample; bounds: the stroke; scale: the stroke
        self.nuisance = {"x0": (float(sc.x0), lo, hi, stroke)}

    def _build(self, eha, data, sc, rtol, atol):
        """The outputs-and-Jacobian Function (the costly part: kept for refits of
        the same inputs, e.g. Monte Carlo noise draws or a bootstrap)."""
        pm = ParametricEHA(eha, free=self.names)
        m = pm.dae("closed", ca.SX)
        point = pm.at()
        t_obs = data.t_obs
        onset = self.onset
        # the grid: the data's times, the switches (and the onset)
        plan = _segments(sc, t_obs, () if onset is None else (onset,))
        if onset is not None:
            t_obs = t_obs[t_obs >= onset - 1e-12]
        idx = np.searchsorted(plan.grid, t_obs - 1e-9)
        if not np.allclose(plan.grid[np.minimum(idx, len(plan.grid) - 1)], t_obs, atol=1e-9):
            raise ValueError("internal error: data times are not on the integration grid")
        opts = dict(rtol=rtol, atol=atol, max_num_steps=20000, jit=False, solver="cvodes")
        # the second-order correction of the augmented (sensitivity) Jacobian cost
        # 3x the run here and moved dx/dp by 1e-8 relative: off
        sopts = dict(ig._options(point, "cvodes", opts, None), second_order_correction=False)
        base = m.dae_dict()
        P = ca.MX.sym("p", len(self.names) + 1)
        Pm, x0 = P[: len(self.names)], P[len(self.names)]
        rest0, _ = point.initial_state(0.0, float(sc.value("load", 0.0)), sc.value("psr", 0))
        rest = ca.DM(rest0 * point.x_scale())
        names_x = m.state_names
        at = ca.DM([1.0 if n in ("x", "x_load") else 0.0 for n in names_x])
        scale = ca.Function("scale", [m.p], [m.x_scale_expr])
        nominal = pm.nominal_values()
        before = ca.DM([nominal[n] for n in self.names])  # the healthy values
        seg_p = [before if onset is not None and seg[0] < onset - 1e-12 else Pm
                 for seg in plan.segments]  # fmt: skip
        cols, pcols = [], []
        x = (rest + at * x0) / scale(seg_p[0])
        for k, (a, rel, u, keep, ramp) in enumerate(plan.segments):
            Pk = seg_p[k]
            if ramp is None:
                dae, ucols = base, np.repeat(u[:, None], len(rel), axis=1)
            else:
                dae, ucols = ig.ramped(base), np.vstack([ramp[0] + ramp[1] * a, ramp[1]])
            F = ca.integrator(f"fit_seg{k}", "cvodes", dae, 0.0, rel, sopts)
            Xk = F(x0=x, p=Pk, u=ca.DM(ucols))["xf"]
            cols.append(Xk[:, :keep])
            pcols.append(ca.repmat(Pk, 1, keep))
            x = Xk[:, -1]
            if k + 1 < len(seg_p) and seg_p[k + 1] is not Pk:
                # the state is scaled by the parameters' x_scale: carry it across the onset
                x = x * scale(Pk) / scale(seg_p[k + 1])
        Xall = ca.horzcat(*cols)
        U = ca.DM(plan.U)
        meas = _outputs_at(self.signals, m).map(Xall.shape[1], "serial")
        Y = meas(Xall, U, ca.horzcat(*pcols))[:, idx]
        yv = ca.vec(Y.T)  # signal by signal
        f = ca.Function("series", [P], [yv, ca.jacobian(yv, P)])
        stroke = max(abs(point.params.x_min), abs(point.params.x_max))
        return f, len(t_obs), (point.params.x_min, point.params.x_max, stroke)

    def __call__(self, p) -> tuple[dict, dict]:
        y, jac = self._f(np.asarray(p, dtype=float))
        y, jac = np.asarray(y).ravel(), np.asarray(jac)
        out, d = {}, {}
        for k, s in enumerate(self.signals):
            sl = slice(k * self.n, (k + 1) * self.n)
            out[s], d[s] = y[sl], jac[sl]
        return out, d
