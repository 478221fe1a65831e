"""Non-smooth points of the EHA: where a linearisation is not to be trusted.

Each check measures the distance of a switching argument to its kink:

* exact kinks of the compact valve laws (``fmax``/``fabs``/``sat``: C5 and C3
  ``max(|x_S|, x_SS)``, the C1/C2/C3 pressure saturation): flagged within
  ``KINK_RTOL`` (0.1 %) of the switching value.  There CasADi's AD returns a
  one-sided or 0.5 derivative, valid only for perturbations smaller than the
  distance to the kink.
* smoothed corners of the EHA (current saturation, spool and jack
  end-stops): flagged within ``CORNER_WIDTHS`` (3) corner widths, where the
  local slope differs from both straight sides by more than ~5 %.  The play
  is not flagged: its load-side state feeds nothing back.
* dry friction ``tanh(v / v_eps)``: flagged for |v| < 3 v_eps, where its slope
  F / v_eps (4e6 N s/m by default) dwarfs the viscous 2e3 N s/m: the "stick"
  linearisation.
"""

from __future__ import annotations

__all__ = ["kink_flags", "KINK_RTOL", "CORNER_WIDTHS", "STICK"]

KINK_RTOL = 1e-3
CORNER_WIDTHS = 3.0
STICK = "dry-friction stick"


def _near(a, b, tol):
    return abs(abs(a) - b) <= tol


def kink_flags(eha, outputs: dict, com: float, psr: float) -> tuple[str, ...]:
    """Names of the non-smooth features an operating point sits on."""
    p, law = eha.params, eha.valve
    flags = []
    v, xs, x = outputs["v"], outputs["xs"], outputs["x"]
    if (p.f_static > 0 or p.f_dynamic > 0) and abs(v) < CORNER_WIDTHS * p.v_eps:
        flags.append(STICK)
    u_i = p.kp * (com - x)
    w_i = p.sat_width * p.i_rated
    if _near(u_i, p.i_rated, CORNER_WIDTHS * w_i):
        flags.append("current-saturation corner (|kp err| = i_rated)")
    elif abs(u_i) > p.i_rated:
        flags.append("current saturated (loop gain ~ 0)")
    w_s = p.spool_stop_width * p.x_sm
    if _near(xs, p.x_sm, CORNER_WIDTHS * w_s):
        flags.append("spool end-of-travel corner (|x_S| = x_SM)")
    elif abs(xs) > p.x_sm:
        flags.append("spool on its end stop")
    if x > p.x_max - CORNER_WIDTHS * p.stop_width or x < p.x_min + CORNER_WIDTHS * p.stop_width:
        flags.append("jack end-stop contact")
    # The play's load-side state x_load is driven by x_J but feeds nothing
    # back (F_R acts on the rod), so its corner never reaches the outputs.
    vp = law.params
    xss = getattr(vp, "xss", None)
    if law.name in ("C5", "C3") and xss is not None:
        if _near(xs, xss, KINK_RTOL * xss):
            flags.append(f"{law.name} max(|x_S|, x_SS) corner")
    if law.name in ("C1", "C2", "C3"):
        arg = psr / vp.xss * xs - outputs["q"] * vp.gpq
        if law.name == "C2":
            arg = arg / (1 + vp.gpq * vp.clk)
        if _near(arg, psr, KINK_RTOL * psr):
            flags.append(f"{law.name} P12 saturation corner")
        elif abs(arg) > psr:
            flags.append(f"{law.name} P12 saturated (dP12/dx_S = 0)")
    return tuple(flags)
