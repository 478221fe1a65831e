"""Smooth stand-ins for the loop margins, on a frequency grid.

Gain and phase margins are not differentiable (they jump between crossings),
so the NLP holds a smooth *sufficient* condition and the result reports the
true margins (:mod:`.recheck`).  For specs GM >= g dB and PM >= phi:

* **Exclusion disc.**  The Nyquist curve L(jw) stays outside the disc D whose
  centre -c lies on the negative real axis and whose boundary passes through
  -a (a = 10^(-g/20)) and the two points e^{j(180 +- phi)} of the unit circle:
  c = (1 - a^2) / (2 (cos phi - a)), radius r = c - a.  Outside D implies
  GM >= g (D holds the real segment [-(c + r), -a]: gain increase beyond 1/a
  and decrease beyond 1/(c + r), the latter checked >= g as well) and PM >=
  phi (the unit circle meets D's boundary only at e^{j(180 +- phi)}, and -1
  lies inside D, so the arc within phi of -180 deg is in D).  This is the
  classical M-circle bound |S| <= M_s (a disc about -1 of radius 1/M_s, which
  gives GM >= M_s/(M_s - 1), PM >= 2 asin(1/(2 M_s))) with the disc moved to
  the specs' own points, hence less conservative: for 6 dB / 45 deg,
  c = 1.817, r = 1.316, where the M_s disc needs M_s = 1.31 (GM 12.6 dB).
  Where cos phi - a < 0.05 the disc would degenerate into a half plane; a is
  then lowered to cos phi - 0.05 (more GM than asked).
* **Balanced disk margin alpha**: |S(jw) - 1/2| <= 1/alpha, i.e. the curve
  outside the disc with real intercepts -(2 - alpha)/(2 + alpha) and
  -(2 + alpha)/(2 - alpha) (the formula of ``control.disk_margins``): exact.
* **Bandwidth >= w_b**: |T(jw)| >= 10^(-3/20) |T(j w_0)| at every grid
  frequency w <= w_b (the bandwidth is the first -3 dB crossing): exact on the grid.

Each condition is h(w) >= 0 per frequency; per operating point the grid's
minimum is replaced by the Kreisselmeier-Steinhauser smooth minimum
-ln(sum exp(-rho h)) / rho, which is <= the minimum (so still sufficient),
below it by at most ln(N)/rho (rho = 200: 0.035 for N = 1000 points, in units
of the disc's radius).  The disc condition does not itself prove closed-loop
stability (the number of encirclements), so stability is checked on the
optimum's exact closed-loop poles (:mod:`.recheck`).

The margins are held at the three break points the tuner checks
(:mod:`ehsvctl.linear.structured`): the actuator input L_u = kp G_x + k_pf
HP G_p, the position loop L_e = kp G_x / (1 + k_pf HP G_p) and the pressure
loop L_p = k_pf HP G_p / (1 + kp G_x).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["margin_disc", "disk_disc", "ks_min", "Complex", "LoopGraph", "KS_RHO"]

KS_RHO = 200.0
#: least cos(phi) - a of the exclusion disc (see the module docstring)
MIN_GAP = 0.05
HALF_POWER = 10 ** (-3.0 / 20.0)


def margin_disc(gm_db: float, pm_deg: float) -> tuple[float, float]:
    """(c, r): the exclusion disc |L + c| >= r for GM >= gm_db and PM >= pm_deg."""
    a = 10 ** (-gm_db / 20.0)
    cphi = math.cos(math.radians(pm_deg))
    if not 0.0 < pm_deg < 90.0 or gm_db <= 0.0:
        raise ValueError(
            f"margins gm_db = {gm_db:g}, pm_deg = {pm_deg:g}; "
            "allowed: 0 < GM [dB], 0 < PM < 90 deg"
        )
    a = min(a, cphi - MIN_GAP)
    if a <= 0:
        raise ValueError(f"pm_deg = {pm_deg:g} is too large for the disc; allowed < 87 deg")
    c = (1.0 - a * a) / (2.0 * (cphi - a))
    r = c - a
    if 20 * math.log10(c + r) < gm_db:  # the gain-decrease side (never for practical specs)
        raise ValueError(f"gm_db = {gm_db:g}: the disc misses the gain-decrease margin")
    return c, r


def disk_disc(alpha: float) -> tuple[float, float]:
    """(c, r) of the balanced disk margin ``alpha`` (0 < alpha < 2)."""
    if not 0.0 < alpha < 2.0:
        raise ValueError(f"disk_margin min = {alpha:g}; allowed (0, 2)")
    lo, hi = -(2.0 + alpha) / (2.0 - alpha), -(2.0 - alpha) / (2.0 + alpha)
    return -(lo + hi) / 2.0, (hi - lo) / 2.0


def ks_min(h, rho: float = KS_RHO):
    """Row-wise smooth minimum of ``h`` (h >= -1, so exp(-rho h) stays finite)."""
    return -ca.log(ca.sum2(ca.exp(-rho * h))) / rho


class Complex:
    """Elementwise complex arithmetic on (real, imag) pairs of CasADi matrices."""

    def __init__(self, re, im):
        self.re, self.im = re, im

    def __add__(self, o):
        o = _c(o)
        return Complex(self.re + o.re, self.im + o.im)

    __radd__ = __add__

    def __mul__(self, o):
        o = _c(o)
        return Complex(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = _c(o)
        d = o.re**2 + o.im**2
        return Complex(
            (self.re * o.re + self.im * o.im) / d, (self.im * o.re - self.re * o.im) / d
        )

    def abs2(self):
        return self.re**2 + self.im**2


def _c(o):
    return o if isinstance(o, Complex) else Complex(o, 0.0)


class LoopGraph:
    """The three loops and the command response as expressions of the controller.

    ``Hx``, ``Hp``: complex responses of the plant's x and P12 rows (points x
    frequencies: numpy arrays for plants that do not depend on the design, or
    :class:`Complex` expressions of it); ``omega`` [rad/s].
    """

    def __init__(self, Hx, Hp, omega, kp, k_pf, w_pf):
        Hx = Hx if isinstance(Hx, Complex) else Complex(ca.DM(Hx.real), ca.DM(Hx.imag))
        Hp = Hp if isinstance(Hp, Complex) else Complex(ca.DM(Hp.real), ca.DM(Hp.imag))
        w = np.asarray(omega, float).reshape(1, -1)
        w2 = ca.DM(w**2)
        den = w_pf**2 + w2
        hp = Complex(
            ca.repmat(w2 / den, Hx.re.shape[0], 1),
            ca.repmat(ca.DM(w) * w_pf / den, Hx.re.shape[0], 1),
        )
        F = k_pf * (hp * Hp)
        P = kp * Hx
        self.omega = w.ravel()
        self.Lu = P + F
        self.Le = P / (1.0 + F)
        self.Lp = F / (1.0 + P)
        self.T = P / (1.0 + self.Lu)
        self.pressure = k_pf

    def disc(self, c: float, r: float):
        """Per point: smooth minimum over frequencies and loops of |L + c| / r - 1."""
        hs = [ca.sqrt((L + c).abs2() + 1e-30) / r - 1.0 for L in (self.Lu, self.Le, self.Lp)]
        return ks_min(ca.horzcat(*hs))

    def bandwidth(self, w_b: float):
        """Per point: smooth min over w <= w_b of |T|^2 / |T(j w_0)|^2 - 10^(-3/10)."""
        k = np.flatnonzero(self.omega <= w_b)
        if k.size == 0:
            raise ValueError(
                f"bandwidth min = {w_b:g} rad/s is below the grid ({self.omega[0]:g})"
            )
        T2 = self.T.abs2()
        g = T2[:, k.tolist()] / ca.repmat(T2[:, 0], 1, k.size) - HALF_POWER**2
        return ks_min(g)
