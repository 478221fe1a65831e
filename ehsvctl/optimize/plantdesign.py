"""Envelope plants as functions of plant parameters: trim and linearise in the graph.

Where the design frees a plant parameter (area, x_SM, a valve-law field...)
the plant G from the servo command to (x_J, P12) changes with it.  Per
envelope point, on the parametric EHA without pressure feedback
(:class:`~ehsvctl.eha.parametric.ParametricEHA`, the free plant parameters as
``p``):

1. **Trim**: the steady-state equations of :func:`ehsvctl.trim` (every state
   rate zero except the translating positions, at the point's velocity; HF's
   port residuals) with the jack held at the point's position ``x`` and the
   command com as the extra unknown (as ``trim(x=...)`` holds it), a CasADi
   Newton ``rootfinder`` in the graph, started from the point trimmed at the
   start design (public :func:`~ehsvctl.trim`).  Its derivative in ``p`` is
   the implicit-function theorem's, exact (CasADi differentiates a rootfinder
   so): the command moves with the design, the jack position does not.
2. **Linearise**: AD Jacobians of the open-loop DAE (input err, current
   sat(kp err)) at the trimmed point; algebraic unknowns eliminated
   (A = f_x - f_z g_z^-1 g_x, likewise B, C, D), the input divided by kp, as
   :func:`~ehsvctl.linear.plant.actuator_plant` does.
3. **Respond**: H(jw) = C (jw I - A)^-1 B + D on the frequency grid (a real
   2n x 2n solve per frequency, mapped).

The point's jack position [m], load [N] and velocity [m/s] are those of the
start design's envelope rows (an envelope load given as a fraction of the
stall force is taken at the start); the re-check trims the optimum at its own
stall force.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .margins import Complex

__all__ = ["parametric_responses", "N_FREQ"]

#: log-spaced frequencies of the plant-parameter path (plus the start plants' modes)
N_FREQ = 250


def _mode_bands(pts) -> np.ndarray:
    """2 %-spaced frequencies over a factor 2 either side of every lightly damped
    mode of the start plants: the modes move with the design (w_h ~ sqrt(A)), and
    the margins are read near them."""
    out = []
    for q in pts:
        lam = np.linalg.eigvals(np.asarray(q.G.A, float))
        for p in lam[(lam.imag > 0) & (np.abs(lam) > 1.0)]:
            if -p.real / abs(p) < 0.3:
                out.append(abs(p) * np.exp(np.linspace(-0.7, 0.7, 71)))
    return np.unique(np.round(np.concatenate(out), 6)) if out else np.zeros(0)


def _response_fn(n: int, nw: int) -> ca.Function:
    """(A, B, C, D, w) -> (Re H, Im H) rows over the 1 x nw frequencies ``w``."""
    A, B, C, D = (
        ca.MX.sym(s, *sh) for s, sh in (("A", (n, n)), ("B", (n, 1)), ("C", (2, n)), ("D", (2, 1)))
    )
    w = ca.MX.sym("w")
    eye = ca.MX.eye(n)
    M = ca.vertcat(ca.horzcat(-A, -w * eye), ca.horzcat(w * eye, -A))
    X = ca.solve(M, ca.vertcat(B, ca.MX.zeros(n, 1)))
    H = ca.Function("H", [A, B, C, D, w], [C @ X[:n] + D, C @ X[n:]])
    return H.map("H_map", "serial", nw, [0, 1, 2, 3], [])


def _linear_fns(pm):
    """Open-loop Jacobians with the algebraic part eliminated: (w, u, p) -> A, B, C, D."""
    m = pm.dae("open", ca.SX)
    x, z, u, p = m.x, m.z, m.u, m.p
    y = ca.vertcat(m.outputs["x"], m.outputs["p12"])
    fx, fu = ca.jacobian(m.ode, x), ca.jacobian(m.ode, u[0])
    yx, yu = ca.jacobian(y, x), ca.jacobian(y, u[0])
    if z.numel():
        gz_inv_gx = ca.solve(ca.jacobian(m.alg, z), ca.jacobian(m.alg, x))
        gz_inv_gu = ca.solve(ca.jacobian(m.alg, z), ca.jacobian(m.alg, u[0]))
        fz, yz = ca.jacobian(m.ode, z), ca.jacobian(y, z)
        fx, fu = fx - fz @ gz_inv_gx, fu - fz @ gz_inv_gu
        yx, yu = yx - yz @ gz_inv_gx, yu - yz @ gz_inv_gu
    w = ca.vertcat(x, z)
    return ca.Function("lin", [w, u, p], [fx, fu, yx, yu]), m


def _trim_fn(pm, v: float):
    """Rootfinder (w*, com*)((w0, com0), [x_J, load, psr, p]) of the closed loop's
    steady state at velocity ``v`` with the jack at x_J (com the extra unknown)."""
    m = pm.dae("closed", ca.SX)
    x, z, u, p = m.x, m.z, m.u, m.p
    scale = m.x_scale_expr
    names = m.state_names
    moving = [k for k, n in enumerate(names) if n in ("x", "x_load")]
    ix = names.index("x")
    target = ca.DM.zeros(x.numel(), 1)
    for k in moving:
        target[k] = 1.0
    com, xj = ca.SX.sym("com"), ca.SX.sym("x_J")
    # u is (com, load, psr): com becomes an unknown, x_J takes its place as a parameter
    sub = ca.vertcat(com, u[1:])
    r = ca.substitute(m.ode, u, sub) - (v / scale[ix]) * target
    if z.numel():
        r = ca.vertcat(r, ca.substitute(m.alg, u, sub))
    # the held position, in the jack's scaled units (row of the size of the others)
    r = ca.vertcat(r, ca.substitute(x[ix] - xj / scale[ix], u, sub))
    w = ca.vertcat(x, z, com)
    F = ca.Function("steady", [w, ca.vertcat(xj, u[1:], p)], [r])
    opts = {"error_on_fail": False, "abstol": 1e-12, "max_iter": 30}
    return ca.rootfinder("opt_trim", "newton", F, opts), m


def parametric_responses(problem):
    """``(Hx, Hp, omega)``: Complex expressions (points x frequencies) of the design."""
    from ..eha import EHA
    from ..eha.parametric import ParametricEHA
    from ..linear.envelope import build_points
    from ..linear.flags import STICK
    from ..linear.structured import default_grid
    from ..linear.trim import trim
    from .catalog import CONTROLLER
    from .spec import required_frequencies

    spec = problem.spec
    from .starts import start_points

    z0 = start_points(spec, 1)[0]
    start = {d.name: float(d.from_unit(float(u))) for d, u in zip(spec.design, z0, strict=True)}
    plant_free = [d for d in spec.design if d.name not in CONTROLLER[1:]]
    eha_start = {d.name: start[d.name] for d in spec.design if d.side == "eha"}
    p0 = spec.params.replace(**eha_start, k_pf=0.0)
    plant = "compressible" if p0.compressible else "rigid"
    env = spec.the_envelope().for_plant(plant)
    vp = {
        m: {
            **spec.valve_params.get(m, {}),
            **{d.name: start[d.name] for d in spec.design if d.side == "valve"},
        }
        for m in env.models
    }
    pts = build_points(p0, env, plant, friction="viscous", valve_params=vp)
    lo = 0.02
    omega = np.union1d(
        default_grid([q.G for q in pts], n=N_FREQ, lo=lo, hi=3e4),
        [*required_frequencies(spec), *_mode_bands(pts)],
    )
    resp = None
    P = ca.vertcat(*[problem.values[d.name] for d in plant_free])
    names = [f"valve.{d.name}" if d.side == "valve" else d.name for d in plant_free]
    models: dict = {}
    rows_r, rows_i = [], []
    kp = problem.value("kp")
    for q in pts:
        wh = q.where
        stick = STICK in q.op.flags
        key = (wh["model"], wh["beta_fraction"], wh["v"], stick)
        if key not in models:
            pb = p0.replace(beta=spec.params.beta * wh["beta_fraction"])
            base = EHA(wh["model"], params=pb, valve_params=vp.get(wh["model"]))
            pm = ParametricEHA(base, names)
            # at a stick point the plant is the viscous twin's (dry friction off), as
            # ehsvctl.linearize(friction="viscous") and the tuner take it
            twin = (
                ParametricEHA(base.with_params(f_static=0.0, f_dynamic=0.0), names)
                if stick
                else pm
            )
            lin, mo = _linear_fns(twin)
            rf, mc = _trim_fn(pm, wh["v"])
            models[key] = (pm, lin, rf, mo, mc)
        pm, lin, rf, mo, mc = models[key]
        point = pm.at({n.rpartition(".")[2]: start[n.rpartition(".")[2]] for n in names})
        op = trim(point, x=wh["x"], load=wh["load"], psr=wh["psr"], v=wh["v"])
        w0 = np.concatenate([op.x_scaled, op.z_scaled, [op.com]])
        sol = rf(w0, ca.vertcat(wh["x"], wh["load"], wh["psr"], P))
        wstar, com = sol[: w0.size - 1], sol[w0.size - 1]
        u_open = ca.vertcat(com - wh["x"], wh["load"], wh["psr"])
        A, B, C, D = lin(wstar, u_open, P)
        if resp is None or resp.size1_in(0) != A.shape[0]:
            resp = _response_fn(A.shape[0], omega.size)
        Hr, Hi = resp(A, B / kp, C, D / kp, ca.DM(omega.reshape(1, -1)))
        rows_r.append(Hr)
        rows_i.append(Hi)
    Re, Im = ca.vertcat(*rows_r), ca.vertcat(*rows_i)  # (2 npts) x nw: x, p12 rows interleaved
    n = len(pts)
    ix, ip = list(range(0, 2 * n, 2)), list(range(1, 2 * n, 2))
    return Complex(Re[ix, :], Im[ix, :]), Complex(Re[ip, :], Im[ip, :]), omega
