"""EHA components: each one small equation, numpy or CasADi alike.

Non-smooth pieces (saturations, dry friction, end-stops, play) use smooth
regularisations with documented widths (see ``docs/eha.md``) so CVODES and
IDAS neither stall nor settle on a kink:

* ``softplus(u, w) = max(u, 0) + w log(1 + exp(-|u|/w))``: smooth ramp that is
  exact to ``w exp(-|u|/w)``; its AD derivative at ``u = 0`` is exactly 1/2.
* ``smooth_sat(u, L, w) = u - softplus(u - L, w) + softplus(-u - L, w)``.
* ``dead_zone(u, b, w) = softplus(u - b, w) - softplus(-u - b, w)``.
"""

from __future__ import annotations

from ..valves import _ops as op

__all__ = [
    "softplus",
    "smooth_sat",
    "dead_zone",
    "step",
    "control_current",
    "ehsv_rhs",
    "friction_force",
    "end_stop_force",
    "backlash_rate",
    "chamber_rate",
    "air_pressure",
    "bulk_modulus",
    "P_ATM",
    "P_CAV_WIDTH",
]


# the exponentially exact ramp and its corner live with the other backend ops
softplus = op.softplus
_corner = op.corner


def smooth_sat(u, limit, w):
    """Saturation to [-limit, limit] with corners rounded over ``w``.

    Equal to u - softplus(u - L) + softplus(-u - L), written so that it
    stays finite for any input.
    """
    return op.sat(u, limit) + _corner(u + limit, w) - _corner(u - limit, w)


def dead_zone(u, b, w):
    """Zero on [-b, b], slope one outside, corners rounded over ``w``."""
    return u - op.sat(u, b) + _corner(u - b, w) - _corner(u + b, w)


def step(u, w):
    """Smooth Heaviside 0.5 (1 + tanh(u / w))."""
    return 0.5 * (1.0 + op.tanh(u / w))


# -- servo-amplifier -----------------------------------------------------------
def control_current(err, p):
    """Servo-amplifier: i = sat(kp err, i_rated) [A], corners over sat_width."""
    return smooth_sat(p.kp * err, p.i_rated, p.sat_width * p.i_rated)


# -- third-order EHSV -----------------------------------------------------------
def ehsv_rhs(i, i_f, xs, vs, p):
    """Derivatives of the EHSV states (i_f, x_S, v_S).

    First stage (torque motor and flapper-nozzle): first-order lag ``tau_tm``
    from the coil current ``i`` to the equivalent current ``i_f``, through the
    torque-motor gain factor and the null bias (health terms, 1 and 0 when
    healthy: then the expression is exactly today's).  Second
    stage: spool with feedback spring, second order (``wn_sv``, ``zeta_sv``)
    towards ``k_sv i_f``, and a stiff smooth end-stop at +-x_SM.
    """
    di = (p.tm_gain * i + p.i_null - i_f) / p.tau_tm
    w2 = p.wn_sv**2
    w = p.spool_stop_width * p.x_sm
    g = p.spool_stop_gain
    # stop spring g wn^2 and critical contact damping 2 sqrt(g) wn
    contact = step(xs - p.x_sm, w) + step(-xs - p.x_sm, w)
    stop = g * dead_zone(xs, p.x_sm, w) + 2.0 * g**0.5 * vs / p.wn_sv * contact
    dvs = w2 * (p.k_sv * i_f - xs - stop) - 2.0 * p.zeta_sv * p.wn_sv * vs
    return di, vs, dvs


# -- jack mechanics ---------------------------------------------------------------
def friction_force(v, p):
    """Viscous plus Stribeck dry friction [N], opposing v.

    F = (F_d + (F_s - F_d) exp(-(v/v_St)^2)) tanh(v / v_eps) + c v.
    """
    level = p.f_dynamic + (p.f_static - p.f_dynamic) * op.exp(-((v / p.v_stribeck) ** 2))
    return level * op.tanh(v / p.v_eps) + p.c_visc * v


def end_stop_force(x, v, p):
    """Contact force of the stroke end-stops [N] (positive pushes toward -x).

    Smooth stiff springs with damping active only in contact.
    """
    w = p.stop_width
    pen_hi, pen_lo = x - p.x_max, p.x_min - x
    spring = p.k_stop * (softplus(pen_hi, w) - softplus(pen_lo, w))
    damp = p.c_stop * v * (step(pen_hi, w) + step(pen_lo, w))
    return spring + damp


def backlash_rate(x, y, p):
    """Rate of the load-side position y behind a play of +-backlash.

    The linkage takes up the play within ``tau_backlash``; inside the play
    the load side does not move.
    """
    w = op.fmax(0.1 * p.backlash, 1e-7)
    return dead_zone(x - y, p.backlash, w) / p.tau_backlash


# -- compressible chambers ----------------------------------------------------------
#: Atmospheric pressure [Pa]: the reference at which the entrained-air fraction is given.
P_ATM = 101325.0
#: Smoothing scale [Pa] of the air partial pressure at the vapour pressure (chosen:
#: 5 % of the 2 kPa vapour pressure; it bounds how far below p_vap a chamber can be
#: pushed, a few widths over any horizon, far inside the 1 kPa result check).
P_CAV_WIDTH = 100.0


def air_pressure(pa, p):
    """Partial pressure [Pa] of the entrained air in a chamber at absolute ``pa``.

    The bubbles hold air and saturated vapour (Dalton): p_g = pa - p_vap, made
    smooth and positive as softplus(pa - p_vap, P_CAV_WIDTH) (exact to
    w exp(-|u|/w) away from p_vap), plus 1e-9 w so that every power of it
    stays finite.
    """
    return softplus(pa - p.p_vap, P_CAV_WIDTH) + 1e-9 * P_CAV_WIDTH


def bulk_modulus(pa, p):
    """Effective bulk modulus [Pa] of liquid with entrained air at absolute ``pa``.

    Mixture volume V = V_l + V_a with V_l = V_l0 exp(-(pa - P_ATM)/beta) and
    V_a = V_a0 (p_g0 / p_g)^(1/n) (polytropic air at its partial pressure p_g,
    p_g0 = P_ATM - p_vap), V_a0 / (V_l0 + V_a0) = air_fraction at P_ATM.  With
    r = V_a / V_l:  beta_eff = -V dp/dV = (1 + r) / (1/beta + r / (n p_g)),
    written with s = 1/r as n p_g (1 + s) / (1 + n p_g s / beta), which stays
    finite as p_g -> 0 (beta_eff -> 0: the chamber cannot be pulled below p_vap).
    With p_vap = 0 this is the entrained-air mixture of Simscape Fluids (see
    ``docs/eha.md``).
    """
    n, a0 = p.polytropic, p.air_fraction
    pg = air_pressure(pa, p)
    s = (1.0 - a0) / a0 * (pg / (P_ATM - p.p_vap)) ** (1.0 / n) * op.exp(-(pa - P_ATM) / p.beta)
    return n * pg * (1.0 + s) / (1.0 + n * pg * s / p.beta)


def chamber_rate(q_in, v, volume, p, sign, pa=None):
    """dP/dt [Pa/s] of a chamber of ``volume`` receiving ``q_in`` [m^3/s].

    ``sign`` = +1 for chamber 1 (grows with x), -1 for chamber 2.  ``pa``: the
    chamber's absolute pressure [Pa]; given, the modulus is the mixture's
    :func:`bulk_modulus` (entrained air, vapour floor), else the constant ``beta``.
    """
    beta = p.beta if pa is None else bulk_modulus(pa, p)
    return beta / volume * (q_in - sign * p.area * v)
