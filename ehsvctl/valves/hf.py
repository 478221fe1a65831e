"""HF: physics-based four-way spool valve (the seed's section 3.1 reference).

Four passageways S->1, 1->R, S->2, 2->R, each a linear-quadratic restriction

    dP = R_lam(u) Q + R_turb(u) Q |Q|

whose coefficients follow the passage's signed opening ``u`` (u > 0 open,
u < 0 overlapped by |u|): laminar flow along the radial clearance of an
overlapped land, a sharp-edged orifice (turbulent with a low-Reynolds laminar
term) once it opens.  Port pressures follow from flow continuity at ports 1
and 2 and are floored smoothly at the vapour pressure.  ``docs/hf.md`` has the
equations, defaults and measured consistency with the compact laws.

Two ways to the same port pressures:

* ``p12`` (numpy): the exact closed form.  Each port's continuity is one
  monotone equation in the flow through its supply passage, piecewise
  quadratic (the resistances depend on x_S only), so it is solved region by
  region with cancellation-free quadratic roots.
* ``expr`` / ``function`` / ``alg_residual``: CasADi Newton (``rootfinder``) on
  the pressure-form continuity residual, started from that closed form, with
  derivatives by the implicit function theorem; the EHA uses the same residual
  as algebraic equations of its DAE.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from . import _extreme
from . import _ops as op
from .base import ValveLaw, check_operating_inputs
from .hf_params import HFParams

__all__ = ["HF", "HFParams", "P_REF", "Q_REF"]

#: Pressure scale of the algebraic unknowns: z = P / P_REF (absolute port pressures).
P_REF = 1e7
#: Flow scale of the continuity residuals (order of the rated flow).
Q_REF = 1e-4

_ROOT_OPTS = {"abstol": 1e-12, "abstolStep": 1e-14, "max_iter": 60, "error_on_fail": True}


def _where(cond, a, b):
    if op.is_symbolic(cond, a, b):
        return ca.if_else(cond, a, b)
    return np.where(cond, a, b)


def _no_diff(e):
    """The initial guess carries no derivative (the rootfinder's IFT does)."""
    return ca.stop_diff(e, 1) if isinstance(e, ca.MX) else e


def _stack(a, b):
    if op.is_symbolic(a, b):
        return ca.vertcat(a, b)
    return np.stack(np.broadcast_arrays(a, b))


def _drop(q, rl, rt):
    """Pressure drop of a passage carrying flow ``q``."""
    return rl * q + rt * q * op.fabs(q)


def passage_flow(dp, rl, rt):
    """Flow of a passage under drop ``dp``: inverse of ``rl Q + rt Q|Q| = dp``.

    Written 2 dp / (rl + sqrt(rl^2 + 4 rt |dp|)): no cancellation, and
    dQ/d(dp) = 1/rl at dp = 0 (finite, because rl > 0).
    """
    return 2.0 * dp / (rl + op.sqrt(rl * rl + 4.0 * rt * op.fabs(dp)))


def _port_supply_flow(ra, rb, j, psr):
    """Exact flow ``q`` in the supply-side passage of one port.

    The port takes ``q`` through passage a (from P_S) and passes ``q - j``
    through passage b (to P_R), ``j`` leaving to the jack:
    h(q) = drop_a(q) + drop_b(q - j) = P_SR.  h is strictly increasing and
    quadratic between its breakpoints 0 and j, so the root is found in the
    region bracketing P_SR, as q = anchor +- y with
    y = 2C / (B + sqrt(B^2 + 4 a C)), C >= 0, B = h'(anchor) > 0.
    """
    (la, ta), (lb, tb) = ra, rb
    lo, hi = op.fmin(j, 0.0), op.fmax(j, 0.0)

    def h(s):
        return _drop(s, la, ta) + _drop(s - j, lb, tb)

    def dh(s):
        return la + lb + 2.0 * ta * op.fabs(s) + 2.0 * tb * op.fabs(s - j)

    h_lo, h_hi, b_lo, b_hi = h(lo), h(hi), dh(lo), dh(hi)
    a_out = ta + tb
    c_hi = op.fmax(psr - h_hi, 0.0)
    y_hi = 2.0 * c_hi / (b_hi + op.sqrt(b_hi * b_hi + 4.0 * a_out * c_hi))
    c_lo = op.fmax(h_lo - psr, 0.0)
    y_lo = 2.0 * c_lo / (b_lo + op.sqrt(b_lo * b_lo + 4.0 * a_out * c_lo))
    # between the breakpoints the two Q|Q| terms have opposite signs
    a_mid = _where(j >= 0.0, ta - tb, tb - ta)
    c_mid = op.fmax(psr - h_lo, 0.0)
    # the discriminant equals h'(root)^2 >= (la + lb)^2: the floor only guards rounding
    d_mid = op.fmax(b_lo * b_lo + 4.0 * a_mid * c_mid, (la + lb) ** 2)
    y_mid = 2.0 * c_mid / (b_lo + op.sqrt(d_mid))
    return _where(psr >= h_hi, hi + y_hi, _where(psr <= h_lo, lo - y_lo, lo + y_mid))


class HF(ValveLaw[HFParams]):
    """Physics-based four-way spool valve, P12 from port-flow continuity.

    Parameters
    ----------
    params : HFParams, optional
    **overrides
        :class:`~ehsvctl.valves.hf_params.HFParams` field values (SI).

    Notes
    -----
    Spool displacement x_S > 0 opens S->1 and 2->R.  Signed openings:
    u_S1 = x_S - lap_s, u_1R = -x_S - lap_r, u_S2 = -x_S - lap_s,
    u_2R = x_S - lap_r.  Q_J leaves port 1 through the jack and returns into
    port 2.  Pressures P1, P2 are absolute; P_S = pr + P_SR, P_R = pr.
    """

    name = "HF"
    Params = HFParams
    explicit = False
    has_flow_form = True
    #: algebraic unknowns: z = (P1, P2) / P_REF, unconstrained port pressures
    n_alg = 2

    # -- passage law ----------------------------------------------------------
    def passage(self, u):
        """(R_lam [Pa s/m^3], R_turb [Pa s^2/m^6]) of a passage of signed opening u [m].

        Opening sp(u), overlap sp(-u), sp = ``_ops.smooth_ramp`` with scale eps_c * c.
        Orifice area w sp(u) in quadrature with the clearance annulus
        w_edge c; laminar clearance channel of length sp(-u); orifice laminar
        term mu / (2 delta^2 D_h A) (Cd = delta sqrt(Re)), D_h = 2 sqrt(sp^2 + c^2).
        """
        p = self.params
        eps = p.eps_c * p.c
        s_open, s_lap = op.smooth_ramp(u, eps), op.smooth_ramp(-u, eps)
        area = op.sqrt((p.w * s_open) ** 2 + (p.w_edge * p.c) ** 2)
        d_h = 2.0 * op.sqrt(s_open * s_open + p.c * p.c)
        r_lam = 12.0 * p.mu * s_lap / (p.w_leak * p.c**3) + p.mu / (2.0 * p.delta**2 * d_h * area)
        r_turb = p.rho / (2.0 * p.cd**2 * area * area)
        return r_lam, r_turb

    def _passages(self, xs):
        p = self.params
        return (
            self.passage(xs - p.lap_s),
            self.passage(-xs - p.lap_r),
            self.passage(-xs - p.lap_s),
            self.passage(xs - p.lap_r),
        )

    def _floor(self, pa):
        """Smooth max(P, P_vap) = P_vap + p_eps ln(1 + exp((P - P_vap) / p_eps)).

        Written max(u, 0) + p_eps log1p(exp(-|u| / p_eps)) (no overflow); the
        exponential tail leaves non-cavitating pressures exact (an algebraic
        softplus would shift P by p_eps^2 / 4(P - P_vap), ~1 Pa at 0.3 MPa).
        """
        p = self.params
        return p.pvap + op.softplus(pa - p.pvap, p.p_eps)

    # -- closed form (numpy or CasADi) -----------------------------------------
    def _solve(self, xs, q, psr):
        """Unconstrained absolute (P1, P2) and supply-passage flows (Q_S1, Q_S2)."""
        s1, r1, s2, r2 = self._passages(xs)
        ps = self.params.pr + psr
        q_s1 = _port_supply_flow(s1, r1, q, psr)
        q_s2 = _port_supply_flow(s2, r2, -q, psr)
        return ps - _drop(q_s1, *s1), ps - _drop(q_s2, *s2), q_s1, q_s2

    def _p12_closed(self, xs, q, psr):
        p1, p2, _, _ = self._solve(xs, q, psr)
        return self._floor(p1) - self._floor(p2)

    def law(self, xs, q, psr):
        """P12: closed form for numpy, Newton (:meth:`expr`) for CasADi inputs."""
        if op.is_symbolic(xs, q, psr):
            return self.expr(xs, q, psr)
        return self._p12_closed(xs, q, psr)

    def p12(self, xs, q, psr):
        """Vectorised P12 [Pa] (numpy, broadcasting), exact closed form; finite
        with the right sign for any finite input (long-double re-evaluation where
        float64 overflows, :mod:`ehsvctl.valves._extreme`)."""
        xs, q, psr = np.broadcast_arrays(*check_operating_inputs(xs, q, psr))
        return _extreme.finite(
            self._p12_closed, lambda *a: _extreme.extended(self._p12_closed, *a), xs, q, psr
        )

    def port_pressures(self, xs, q, psr):
        """Physical absolute port pressures (P1, P2) [Pa], cavitation floor applied."""
        xs, q, psr = np.broadcast_arrays(*check_operating_inputs(xs, q, psr))
        p1, p2, _, _ = self._solve(xs, q, psr)
        return np.asarray(self._floor(p1)), np.asarray(self._floor(p2))

    def supply_flow(self, xs, q, psr):
        """Flow drawn from the supply, Q_S1 + Q_S2 [m^3/s]; at Q_J = 0, the internal leakage.

        Evaluated at the floored port pressures (a cavitating port takes no
        more than its passage delivers at P_vap).
        """
        xs, q, psr = np.broadcast_arrays(*check_operating_inputs(xs, q, psr))
        p1, p2 = self.port_pressures(xs, q, psr)
        s1, _, s2, _ = self._passages(xs)
        ps = self.params.pr + psr
        return np.asarray(passage_flow(ps - p1, *s1) + passage_flow(ps - p2, *s2))

    # -- algebraic form (the EHA's DAE) ------------------------------------------
    def chamber_flows(self, p1, p2, xs, psr):
        """(q1, q2) [m^3/s] at absolute port pressures p1, p2 [Pa].

        q1: net flow from the valve into port 1, q2: net flow from port 2 back
        into the valve.  numpy or CasADi.
        """
        s1, r1, s2, r2 = self._passages(xs)
        pr, ps = self.params.pr, self.params.pr + psr
        q1 = passage_flow(ps - p1, *s1) - passage_flow(p1 - pr, *r1)
        q2 = passage_flow(p2 - pr, *r2) - passage_flow(ps - p2, *s2)
        return q1, q2

    def alg_residual(self, z, xs, q, psr):
        """Scaled continuity residuals at ports 1 and 2; z = (P1, P2) / P_REF.

        ((q1 - Q_J) / Q_REF, (Q_J - q2) / Q_REF): each strictly decreasing
        in its own port pressure, so the root is unique for any Q_J.
        """
        q1, q2 = self.chamber_flows(P_REF * z[0], P_REF * z[1], xs, psr)
        return _stack((q1 - q) / Q_REF, (q - q2) / Q_REF)

    def p12_from_alg(self, z, psr):
        """P12 [Pa] from z, applying the cavitation floor to each port."""
        return self._floor(P_REF * z[0]) - self._floor(P_REF * z[1])

    def alg_guess(self, xs, q, psr):
        """z of the closed-form solution (numpy; exact up to rounding)."""
        xs, q, psr = np.broadcast_arrays(*check_operating_inputs(xs, q, psr))
        p1, p2, _, _ = self._solve(xs, q, psr)
        return np.stack([p1, p2]) / P_REF

    # -- CasADi: Newton with IFT derivatives -------------------------------------
    @cached_property
    def _guess_fn(self) -> ca.Function:
        xs, q, psr = (ca.SX.sym(n) for n in ("xs", "q", "psr"))
        p1, p2, _, _ = self._solve(xs, q, psr)
        return ca.Function("hf_guess", [xs, q, psr], [ca.vertcat(p1, p2) / P_REF])

    @cached_property
    def _rootfinder(self) -> ca.Function:
        z, prm = ca.SX.sym("z", 2), ca.SX.sym("p", 3)
        res = ca.Function(
            "hf_continuity", [z, prm], [self.alg_residual(z, prm[0], prm[1], prm[2])]
        )
        return ca.rootfinder("hf_ports", "newton", res, _ROOT_OPTS)

    def solve_alg(self, xs, q, psr):
        """z solving :meth:`alg_residual` by CasADi Newton (MX or numeric)."""
        z0 = _no_diff(self._guess_fn(xs, q, psr))
        return self._rootfinder(z0, ca.vertcat(xs, q, psr))

    @cached_property
    def function(self) -> ca.Function:
        """``casadi.Function`` p12_HF(xs, q, psr) -> p12 (MX graph with rootfinder)."""
        xs, q, psr = (ca.MX.sym(n) for n in ("xs", "q", "psr"))
        e = self.p12_from_alg(self.solve_alg(xs, q, psr), psr)
        return ca.Function("p12_HF", [xs, q, psr], [e], ["xs", "q", "psr"], ["p12"])

    def expr(self, xs, q, psr):
        """P12 for MX (or numeric) inputs; SX cannot carry the rootfinder."""
        if any(isinstance(a, ca.SX) for a in (xs, q, psr)):
            raise ValueError(
                "HF.expr needs casadi.MX (or numeric) inputs: its P12 comes "
                "from a rootfinder; with SX use alg_residual/p12_from_alg "
                "(DAE) or chamber_flows (compressible chambers)"
            )
        return self.function(xs, q, psr)

    @cached_property
    def jacobian_function(self) -> ca.Function:
        """``casadi.Function`` d P12 / d(xs, q, psr) (implicit function theorem)."""
        xs, q, psr = (ca.MX.sym(n) for n in ("xs", "q", "psr"))
        e = self.function(xs, q, psr)
        return ca.Function(
            "dp12_HF",
            [xs, q, psr],
            [ca.jacobian(e, ca.vertcat(xs, q, psr))],
            ["xs", "q", "psr"],
            ["jac"],
        )

    # -- inverse law ---------------------------------------------------------------
    @cached_property
    def _flow_fn(self) -> ca.Function:
        # unknowns (z1, z2, Q_J / Q_REF): continuity at both ports + the P12 target
        w, prm = ca.SX.sym("w", 3), ca.SX.sym("p", 3)
        xs, p12, psr = prm[0], prm[1], prm[2]
        res = ca.vertcat(
            self.alg_residual(w[:2], xs, Q_REF * w[2], psr),
            (self.p12_from_alg(w[:2], psr) - p12) / P_REF,
        )
        rf = ca.rootfinder(
            "hf_flow", "newton", ca.Function("hf_flow_res", [w, prm], [res]), _ROOT_OPTS
        )
        # guess: symmetric-valve estimate P1 = (P_S + P_R + P12) / 2, then exact ports
        p1 = self.params.pr + 0.5 * (psr + p12)
        qg = self.chamber_flows(p1, p1 - p12, xs, psr)[0]
        z1, z2, _, _ = self._solve(xs, qg, psr)
        g_fn = ca.Function(
            "hf_flow_guess", [prm], [ca.vertcat(z1 / P_REF, z2 / P_REF, qg / Q_REF)]
        )
        x_, p_, s_ = (ca.MX.sym(n) for n in ("xs", "p12", "psr"))
        sol = rf(_no_diff(g_fn(ca.vertcat(x_, p_, s_))), ca.vertcat(x_, p_, s_))
        return ca.Function("flow_HF", [x_, p_, s_], [Q_REF * sol[2]], ["xs", "p12", "psr"], ["q"])

    def flow(self, xs, p12, psr):
        """Inverse law Q_J [m^3/s] with P1(Q_J) - P2(Q_J) = P12 (CasADi Newton).

        P12 is strictly decreasing in Q_J at fixed x_S, so the root is unique.
        numpy in (broadcasting) -> numpy out; MX in -> MX out.
        """
        if op.is_symbolic(xs, p12, psr):
            return self._flow_fn(xs, p12, psr)
        xs, p12, psr = np.broadcast_arrays(*check_operating_inputs(xs, p12, psr))
        shape = xs.shape
        n = max(xs.size, 1)
        f = self._flow_fn.map(n)
        out = f(xs.reshape(1, -1), p12.reshape(1, -1), psr.reshape(1, -1))
        return np.asarray(out, dtype=float).reshape(shape)
