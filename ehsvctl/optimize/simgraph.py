"""The scenario's nonlinear run as a CasADi graph of the free parameters.

The parametric EHA (:class:`~ehsvctl.eha.parametric.ParametricEHA`: the free
parameters are the integrator's ``p``) is integrated segment by segment
between the scenario's switch times, the segments chained in one MX graph,
as the calibration's series model does (:mod:`ehsvctl.twin._models`).  Any
metric written on the sampled outputs is then an MX expression of ``p`` whose
derivatives IPOPT takes through CVODES/IDAS (forward or adjoint sensitivities,
CasADi's choice).  The run starts at rest at the scenario's x0, the rest state
taken at the start design (at rest it depends on no controller gain, and on a
plant parameter only through the mean chamber pressure of the compressible HF).

Smooth forms of the trajectory metrics (:func:`metric_expr`): ``track_nrmse``
is smooth as defined; a maximum over time (``x_max``, ``v_max``, ``p12_max``,
``overshoot``) is, as a ``max`` constraint, one inequality per sample (exact);
as an objective or a ``min`` bound it is the Kreisselmeier-Steinhauser
smooth maximum, above the true maximum by at most ln(N)/rho of its scale;
``settling_time <= T`` is |x_J - x_end| <= 2 % of the step at every sample
from T after each step (exact on the grid).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..eha import integrators as ig
from ..eha.runner import _plan

__all__ = ["SimGraph", "ks_max"]

#: sharpness of the smooth maximum, in units of the signal's scale
KS_RHO = 200.0
_SIGNALS = ("x", "v", "p12")


def ks_max(y, scale: float, rho: float = KS_RHO):
    """Smooth maximum of the entries of ``y`` (>= max, by at most ln(N) scale / rho)."""
    m = ca.mmax(y)
    return m + scale / rho * ca.log(ca.sum2(ca.exp(rho * (y - m) / scale)))


class SimGraph:
    """Outputs of one scenario run as MX expressions of ``P`` (free parameters).

    Attributes: ``t`` (output instants), ``com`` (the command there),
    ``y[name]`` (1 x N MX rows of ``x``, ``v``, ``p12``), ``steps`` (index
    ranges and commands of the stepped intervals, as the study metrics use).
    """

    def __init__(self, pm, P, scenario, dt=1e-3, rtol=1e-6, atol=1e-8):
        m = pm.dae("closed", ca.SX)
        point = pm.at()
        solver = "idas" if point.implicit else "cvodes"
        plan = _plan(scenario, scenario.t_end, dt)
        opts = dict(rtol=rtol, atol=atol, max_num_steps=50000, jit=False, solver=solver)
        # the augmented Jacobian's second-order correction costs and buys nothing here
        sopts = dict(ig._options(point, solver, opts, None), second_order_correction=False)
        base = m.dae_dict()
        x0s, z0 = point.initial_state(
            scenario.x0, float(scenario.value("load", 0.0)), float(scenario.value("psr", 0.0))
        )
        scale = ca.Function("scale", [m.p], [m.x_scale_expr])
        Psym = ca.MX.sym("P", P.shape[0])
        x = ca.DM(x0s * point.x_scale()) / scale(Psym)
        z = ca.DM(z0) if z0.size else None
        cols = []
        for k, (a, rel, u, keep, ramp) in enumerate(plan.segments):
            if ramp is None:
                dae, ucols = base, np.repeat(u[:, None], len(rel), axis=1)
            else:
                dae, ucols = ig.ramped(base), np.vstack([ramp[0] + ramp[1] * a, ramp[1]])
            F = ca.integrator(f"opt_seg{k}", solver, dae, 0.0, rel, sopts)
            args: dict[str, Any] = dict(x0=x, p=Psym, u=ca.DM(ucols))
            if z is not None:
                args["z0"] = z
            r: Any = F(**args)
            cols.append(r["xf"][:, :keep])
            x = r["xf"][:, -1]
            if z is not None:
                z = r["zf"][:, -1]
        X = ca.horzcat(*cols)
        n = X.shape[1]
        if m.z.numel():
            raise ValueError("internal: algebraic outputs are read from the states only")
        out = ca.Function("y", [m.x, m.u, m.p], [ca.vertcat(*[m.outputs[s] for s in _SIGNALS])])
        Y = out.map(n, "serial")(X, ca.DM(plan.U), ca.repmat(Psym, 1, n))
        mask = np.flatnonzero(plan.mask)
        # one call node for every metric; forward sensitivities (ad_weight 0): a few
        # parameters and many outputs, where CasADi's default picked the adjoint (2-3x slower)
        run = ca.Function("trajectory", [Psym], [Y[:, mask.tolist()]], {"ad_weight": 0.0})
        Y = run(P)
        self.run = run
        self.y = {s: Y[k, :] for k, s in enumerate(_SIGNALS)}
        self.t = plan.t_out
        self.com = np.asarray(plan.inputs["com"], float)
        self.scenario = scenario
        self.steps = self._steps()

    def _steps(self):
        sc = self.scenario
        if getattr(sc, "interp", ("step",))[0] != "step":
            return None
        starts = [ts for ts, _ in sc.com if ts < self.t[-1]]
        idx = [int(np.searchsorted(self.t, ts - 1e-12)) for ts in starts] + [len(self.t)]
        return [
            (a, b, float(self.com[a])) for a, b in zip(idx[:-1], idx[1:], strict=True) if b > a
        ]

    # -- metrics ------------------------------------------------------------------------
    def track_nrmse(self):
        x0 = self.scenario.x0
        span = max(float(self.com.max()), x0) - min(float(self.com.min()), x0)
        if not span > 0:
            raise ValueError("track_nrmse needs a command that moves (max - min of Com > 0)")
        e = self.y["x"] - ca.DM(self.com.reshape(1, -1))
        return 100.0 * ca.sqrt(ca.sum2(e**2) / e.shape[1]) / span

    def _need_steps(self, name):
        if not self.steps:
            raise ValueError(f"{name} needs a stepped command in the scenario")
        return self.steps

    def samples(self, name, hi_bound=None):
        """Rows whose entries must all be <= ``hi_bound`` for ``name <= hi_bound``
        (exact), as one MX column; the bound is subtracted."""
        if name == "settling_time":
            rows = []
            x = self.y["x"]
            for a, b, c in self._need_steps(name):
                k0 = int(np.searchsorted(self.t, self.t[a] + hi_bound - 1e-12))
                if k0 >= b - 1:
                    continue
                band = 0.02 * ca.fabs(c - x[a])  # study metric: 2 % of the step the jack sees
                seg = x[max(k0, a) : b - 1] - x[b - 1]
                rows.append(ca.vec(seg**2 - band**2))
            return ca.vertcat(*rows) if rows else ca.DM.zeros(0, 1)
        return ca.vec(self._series(name)) - hi_bound

    def _series(self, name):
        x = self.y["x"]
        if name == "x_max":
            return x
        if name == "x_min":
            return -x
        if name == "v_max":
            return ca.sqrt(self.y["v"] ** 2 + 1e-12)
        if name == "p12_max":
            return ca.sqrt(self.y["p12"] ** 2 + 1.0)
        if name == "overshoot":
            parts = []
            for a, b, c in self._need_steps(name):
                s = np.sign(c - float(self.scenario.x0 if a == 0 else self.com[a - 1]))
                parts.append(s * (x[a:b] - c))
            return ca.horzcat(*parts)
        raise ValueError(f"internal: {name} is not a sampled metric")

    def smooth(self, name, scale):
        """Smooth value of ``name`` (objective or a ``min`` bound)."""
        if name == "track_nrmse":
            return self.track_nrmse()
        if name == "settling_time":
            raise ValueError("settling_time takes a max bound only (no smooth value)")
        y = self._series(name)
        return -ks_max(y, scale) if name == "x_min" else ks_max(y, scale)
