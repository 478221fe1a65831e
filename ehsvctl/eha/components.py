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
def chamber_rate(q_in, v, volume, p, sign):
    """dP/dt [Pa/s] of a chamber of ``volume`` receiving ``q_in`` [m^3/s].

    ``sign`` = +1 for chamber 1 (grows with x), -1 for chamber 2.
    """
    return p.beta / volume * (q_in - sign * p.area * v)
