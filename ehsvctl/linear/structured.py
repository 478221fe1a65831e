"""Structured controller (kp, k_pf, w_pf) on a set of linear actuator plants.

The servo controller (:mod:`ehsvctl.eha.controller`) feeds back the jack
position and the high-passed load pressure through one servo command,

    u = kp (Com - x_J) - k_pf HP(s) P12,   HP(s) = s / (s + w_pf),

so with the plant G = [G_x; G_p] from u (:func:`~ehsvctl.linear.plant.actuator_plant`)

* the loop broken at the servo command (the actuator input, where the valve's
  gain uncertainty enters every path at once) is L_u = kp G_x + k_pf HP G_p;
* the position loop broken at the error, with the pressure loop closed (what
  :func:`ehsvctl.loop_transfer` returns for an EHA with pressure feedback), is
  L_e = kp G_x / (1 + k_pf HP G_p);
* the pressure loop broken at the pressure feedback, position loop closed, is
  L_p = k_pf HP G_p / (1 + kp G_x) (its margins bound how much the pressure
  gain may grow, e.g. a transducer's gain error);
* the command response is T = kp G_x / (1 + L_u).

:class:`Controller` builds these as python-control systems (for the exact
margins, disk margins and poles of a result).  :class:`LoopSet` evaluates them
for many operating points at once on a frequency grid, which is what the
search in :mod:`ehsvctl.linear.tune` calls hundreds of times: the position
loop is linear in kp, so its gain limit is exact for any crossing pattern
(the rule of :func:`~ehsvctl.linear.analysis.crossing_gain_limits`); the
actuator-input margins and closed-loop stability are checked on top by
bisection on kp.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control as ct
import numpy as np

from .analysis import modal_response, stability_margins

__all__ = ["Controller", "LoopSet", "input_margins", "disk_margin"]

_X, _P = 0, 2  # rows of the plant outputs (x, v, p12)
#: gain limit [A/m] reported where no margin limits kp (beyond any kp_range)
NO_LIMIT = 1e4


@dataclass(frozen=True)
class Controller:
    """Servo controller gains: kp [A/m], k_pf [A/Pa], w_pf [rad/s] (k_pf = 0: P only)."""

    kp: float
    k_pf: float = 0.0
    w_pf: float = 50.0

    def overrides(self) -> dict:
        """EHAParams field values of this controller (``EHAParams.replace(**...)``)."""
        return asdict(self)

    def feedback(self) -> ct.StateSpace:
        """K(s): (x, p12) -> the servo command's feedback part [kp, k_pf HP(s)]."""
        if self.k_pf == 0.0:
            return ct.ss([], [], [], [[self.kp, 0.0]], inputs=["x", "p12"], outputs=["uf"])
        w = self.w_pf
        return ct.ss(
            [[-w]],
            [[0.0, 1.0]],
            [[-self.k_pf * w]],
            [[self.kp, self.k_pf]],
            inputs=["x", "p12"],
            outputs=["uf"],
        )

    def _blocks(self, G):
        """Plant matrices with the filter state appended: (A, B, Cx, Cp) of [x; w]."""
        A, B = np.asarray(G.A, float), np.asarray(G.B, float)
        Cx, Cp = np.asarray(G.C[_X : _X + 1], float), np.asarray(G.C[_P : _P + 1], float)
        if self.k_pf == 0.0:
            return A, B, Cx, Cp, None
        n = A.shape[0]
        w = self.w_pf
        # the filter state in units of the plant's pressure row (sigma ~ 1e7 Pa on a
        # scaled plant), so the composed loop stays as well conditioned as G
        sigma = float(np.abs(Cp).max()) or 1.0
        Aw = np.block([[A, np.zeros((n, 1))], [w * Cp / sigma, -w * np.ones((1, 1))]])
        Bw = np.vstack([B, np.zeros((1, 1))])
        # the high-passed pressure is P12 - sigma w
        Cpw = np.hstack([Cp, -sigma * np.ones((1, 1))])
        return Aw, Bw, np.hstack([Cx, np.zeros((1, 1))]), Cpw, n

    def input_loop(self, G) -> ct.StateSpace:
        """L_u = kp G_x + k_pf HP G_p: the loop broken at the servo command (SISO)."""
        A, B, Cx, Cp, _n = self._blocks(G)
        C = self.kp * Cx + (self.k_pf * Cp if self.k_pf else 0.0)
        return ct.ss(A, B, C, np.zeros((1, 1)), inputs=["u"], outputs=["uf"])

    def position_loop(self, G) -> ct.StateSpace:
        """L_e = x_J / err with the pressure loop closed (SISO)."""
        A, B, Cx, Cp, _n = self._blocks(G)
        if self.k_pf:
            A = A - self.k_pf * B @ Cp  # u = kp err - k_pf (P12 - w)
        return ct.ss(A, self.kp * B, Cx, np.zeros((1, 1)), inputs=["err"], outputs=["x"])

    def pressure_loop(self, G) -> ct.StateSpace:
        """L_p = k_pf HP G_p / (1 + kp G_x): broken at the pressure feedback, position
        loop closed (SISO; zero without pressure feedback)."""
        A, B, Cx, Cp, _n = self._blocks(G)
        if not self.k_pf:
            return ct.ss([], [], [], [[0.0]])
        return ct.ss(A - self.kp * B @ Cx, B, self.k_pf * Cp, np.zeros((1, 1)))

    def command_response(self, G) -> ct.StateSpace:
        """T = x_J / Com (SISO)."""
        L = self.position_loop(G)
        A, B, C = (np.asarray(M, float) for M in (L.A, L.B, L.C))
        return ct.ss(A - B @ C, B, C, np.zeros((1, 1)), inputs=["com"], outputs=["x"])

    def closed_loop_poles(self, G) -> np.ndarray:
        L = self.position_loop(G)
        return np.linalg.eigvals(np.asarray(L.A - L.B @ L.C, float))


def input_margins(L) -> tuple[float, float]:
    """Loop-at-a-time margins at the actuator input (python-control's definitions,
    read off the frequency response: :func:`~ehsvctl.linear.analysis.stability_margins`).

    GM [dB]: the smallest |20 log10 |L|| over the phase crossovers, i.e. how far
    the loop gain may grow *or shrink* before the curve reaches -1 (a loop that
    pressure feedback stabilises becomes unstable when that feedback shrinks);
    PM [deg]: the smallest angular distance of a gain crossover from -180 deg,
    either way, 180 - |angle L| in [0, 180].  Both are read with the closed
    loop's stability, checked apart.  With
    two feedback paths the curve can cross the unit circle in the upper half
    plane, where python-control's lag-only PM (remainder(angle, 360) - 180)
    reads a stable crossing at +90 deg as -90 deg.
    """
    gm, pm, _sm, w180, _wc, _ws = stability_margins(L, returnall=True)
    gm, w180 = np.atleast_1d(np.asarray(gm, float)), np.atleast_1d(np.asarray(w180, float))
    # w = 0 is the integrator's pole, not a phase crossover
    gm = gm[np.isfinite(gm) & (gm > 0) & (w180 > 1e-9)]
    gm_db = float(np.min(np.abs(20 * np.log10(gm)))) if gm.size else math.inf
    pm = np.atleast_1d(np.asarray(pm, float))
    pm_deg = float(np.min(np.abs(pm))) if pm.size else math.inf
    return gm_db, pm_deg


def disk_margin(L_jw) -> tuple[float, float, float]:
    """Balanced (skew 0) disk margin of a SISO loop from its frequency response.

    The formula of ``control.disk_margins`` for SISO loops, on a response the
    caller already has: alpha = min over w of 1 / |S(jw) - 1/2|, S = 1/(1 + L);
    gain margin [dB] from the disk's real-axis intercepts (1 + alpha/2) /
    (1 - alpha/2), phase margin [deg] 2 atan(alpha / 2) (90 deg once alpha >= 2).
    Returns ``(alpha, gm_db, pm_deg)``.
    """
    alpha = float(np.min(1.0 / np.abs(1.0 / (1.0 + np.asarray(L_jw)) - 0.5)))
    if alpha >= 2.0:
        return alpha, math.inf, 90.0
    g_max = (1.0 + 0.5 * alpha) / (1.0 - 0.5 * alpha)
    return alpha, float(20 * np.log10(g_max)), float(np.degrees(2.0 * np.arctan(0.5 * alpha)))


def _grid_margins(L):
    """Per row: (GM [dB], symmetric PM [deg]) of loop responses ``L`` on the grid,
    crossings interpolated between samples (the rule of :func:`input_margins`)."""
    mag = np.abs(L)
    a, b = L[:, :-1], L[:, 1:]
    ma, mb = mag[:, :-1], mag[:, 1:]
    c = (ma - 1.0) * (mb - 1.0) <= 0.0
    f = np.where(c, (ma - 1.0) / np.where(c, ma - mb, 1.0), 0.0)
    pm = np.where(c, 180.0 - np.abs(np.degrees(np.angle(a + f * (b - a)))), np.inf)
    ia, ib = a.imag, b.imag
    cc = (ia * ib <= 0.0) & (a.real + b.real < 0.0)
    g = np.where(cc, ia / np.where(cc, ia - ib, 1.0), 0.0)
    re = np.abs(a.real + g * (b.real - a.real))
    with np.errstate(divide="ignore"):
        gmv = np.where(cc, np.abs(20.0 * np.log10(re)), np.inf)
    return gmv.min(-1), pm.min(-1)


def default_grid(plants, n=300, lo=0.02, hi=3e4) -> np.ndarray:
    """Log grid over [lo, hi] rad/s plus 9 points across each distinct lightly
    damped mode (zeta < 0.3: w_n (1 + zeta k/2), k = -4..4) of the plants."""
    base = np.logspace(math.log10(lo), math.log10(hi), n)
    modes = set()
    for G in plants:
        lam = np.linalg.eigvals(np.asarray(G.A, float))
        for p in lam[(lam.imag > 0) & (np.abs(lam) > lo) & (np.abs(lam) < hi)]:
            wn, z = abs(p), -p.real / abs(p)
            if z < 0.3:  # one set per 1 % of frequency and 5 % of damping
                modes.add((round(math.log(wn) / 0.01), round(math.log(max(z, 1e-4)) / 0.05)))
    extra = [
        math.exp(0.01 * a) * (1.0 + math.exp(0.05 * b) * np.arange(-4, 5) / 2.0)
        for a, b in sorted(modes)
    ]
    return np.unique(np.concatenate([base, *extra])) if extra else base


class LoopSet:
    """Frequency responses of many actuator plants on one grid, for fast loop algebra.

    Parameters
    ----------
    plants : list of control.StateSpace
        From :func:`~ehsvctl.linear.plant.actuator_plant` (input u, outputs x, v, p12).
    omega : array_like, optional
        Frequency grid [rad/s]; default :func:`default_grid`.
    """

    def __init__(self, plants, omega=None):
        self.plants = list(plants)
        self.omega = np.asarray(default_grid(self.plants) if omega is None else omega, float)
        s = 1j * self.omega
        self.Hx = np.array([modal_response(G[_X, 0])(s) for G in self.plants])
        self.Hp = np.array([modal_response(G[_P, 0])(s) for G in self.plants])
        self.s = s
        self._mats = [
            tuple(np.asarray(M, float) for M in (G.A, G.B, G.C[_X : _X + 1], G.C[_P : _P + 1]))
            for G in self.plants
        ]
        # plants stacked by state count, for batched closed-loop eigenvalues
        self._groups: dict[int, tuple[np.ndarray, ...]] = {}
        for n in sorted({m[0].shape[0] for m in self._mats}):
            idx = np.array([j for j, m in enumerate(self._mats) if m[0].shape[0] == n])
            stack = [np.array([self._mats[j][k] for j in idx]) for k in range(4)]
            self._groups[n] = (idx, *stack)

    def __len__(self):
        return len(self.plants)

    # -- loop algebra on the grid ------------------------------------------------
    def _pressure(self, k_pf, w_pf):
        if k_pf == 0.0:
            return np.zeros_like(self.Hx)
        s = 1j * self.omega
        return k_pf * (s / (s + w_pf)) * self.Hp

    def position_limits(self, k_pf, w_pf, gm, pm):
        """Per point: largest kp keeping the position loop's GM/PM specs, and which binds.

        L_e = kp H_e with H_e = G_x / (1 + k_pf HP G_p): every gain crossover
        of kp H_e is a frequency with |H_e| = 1/kp, so the PM spec first fails at
        kp = 1 / max |H_e| over the phases within PM of -180 deg, the GM spec at
        kp = 10^(-GM/20) / max |H_e| over the phase crossovers.
        """
        He = self.Hx / (1.0 + self._pressure(k_pf, w_pf))
        mag = np.abs(He)
        ph = np.degrees(np.unwrap(np.angle(He), axis=-1))
        ph -= 360.0 * np.round((ph[:, :1] + 90.0) / 360.0)
        bad = ph < -180.0 + pm
        with np.errstate(divide="ignore"):
            k_pm = 1.0 / np.max(np.where(bad, mag, 0.0), axis=-1)
        q = np.floor((ph + 180.0) / 360.0)
        cross = q[:, :-1] != q[:, 1:]
        # |H_e| at the crossing, interpolated in log-magnitude against phase
        target = 360.0 * np.maximum(q[:, :-1], q[:, 1:]) - 180.0
        dph = np.where(cross, ph[:, 1:] - ph[:, :-1], 1.0)
        f = np.clip((target - ph[:, :-1]) / dph, 0.0, 1.0)
        lm = np.log(np.maximum(mag, 1e-300))
        m180 = np.where(cross, np.exp(lm[:, :-1] + f * (lm[:, 1:] - lm[:, :-1])), 0.0).max(-1)
        with np.errstate(divide="ignore"):
            k_gm = 10 ** (-gm / 20) / m180
        return np.minimum(k_gm, k_pm), np.where(k_gm <= k_pm, "GM", "PM")

    def input_margins(self, kp, k_pf, w_pf):
        """Grid estimate of :func:`input_margins` per point; ``kp`` scalar or per point."""
        kp = np.broadcast_to(np.asarray(kp, float), (len(self),))[:, None]
        return _grid_margins(kp * self.Hx + self._pressure(k_pf, w_pf))

    def pressure_margins(self, kp, k_pf, w_pf, rows=None):
        """Grid margins of the pressure loop (broken at the pressure feedback, position
        loop closed): L_p = k_pf HP G_p / (1 + kp G_x), per point (or per ``rows``)."""
        sel = slice(None) if rows is None else np.asarray(rows)
        Hx, Hp = self.Hx[sel], self.Hp[sel]
        kp = np.broadcast_to(np.asarray(kp, float), (Hx.shape[0],))[:, None]
        F = k_pf * (self.s / (self.s + w_pf)) * Hp
        return _grid_margins(F / (1.0 + kp * Hx))

    def stable(self, kp, k_pf, w_pf, rows=None) -> np.ndarray:
        """Closed-loop poles in the open left half plane, per point (or per ``rows``)."""
        kp_all = np.broadcast_to(
            np.asarray(kp, float), (len(self) if rows is None else len(rows),)
        )
        sel = np.arange(len(self)) if rows is None else np.asarray(rows)
        kp_of = np.full(len(self), np.nan)
        kp_of[sel] = kp_all
        out = np.ones(len(self), bool)
        for idx, A, B, Cx, Cp in self._groups.values():
            m = np.isin(idx, sel)
            if not m.any():
                continue
            A, B, Cx, Cp, k = A[m], B[m], Cx[m], Cp[m], kp_of[idx[m]][:, None, None]
            top = A - B @ (k * Cx + k_pf * Cp)
            if k_pf:
                n = A.shape[0]
                row = np.concatenate([w_pf * Cp, np.full((n, 1, 1), -w_pf)], axis=2)
                top = np.concatenate([np.concatenate([top, k_pf * B], axis=2), row], axis=1)
            out[idx[m]] = np.all(np.linalg.eigvals(top).real < 0.0, axis=-1)
        return out[sel]

    def bandwidths(self, kp, k_pf, w_pf, dbdrop=-3.0):
        """Grid estimate of the -3 dB bandwidth of T = x_J/Com per point [rad/s]."""
        kp = np.broadcast_to(np.asarray(kp, float), (len(self),))[:, None]
        num = kp * self.Hx
        T = np.abs(num / (1.0 + num + self._pressure(k_pf, w_pf)))
        below = T < T[:, :1] * 10 ** (dbdrop / 20)
        first = np.argmax(below, axis=-1)
        return np.where(below.any(-1), self.omega[first], math.inf)

    def input_limits(self, k_pf, w_pf, gm, pm):
        """Per point: largest kp keeping the actuator-input GM/PM specs (grid).

        L_u = kp H_x + F is affine in kp, so at each frequency the gain
        crossovers are the positive roots kp of |kp H_x + F| = 1 (a quadratic)
        and the phase crossover the kp making L_u real and negative (linear).
        A root where the crossover misses the spec is a bad gain; the limit
        is the smallest bad gain over the grid.  Returns ``(kp, "GM"|"PM")``.
        """
        H, F = self.Hx, self._pressure(k_pf, w_pf)
        a = np.abs(H) ** 2
        b = 2.0 * np.real(H * np.conj(F))
        c = np.abs(F) ** 2 - 1.0
        disc = b * b - 4.0 * a * c
        sq = np.sqrt(np.maximum(disc, 0.0))
        k_pm = np.full(len(self), math.inf)
        with np.errstate(divide="ignore", invalid="ignore"):  # |H| = 0: no crossover there
            roots = ((-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a))
            for r in roots:
                ph = np.degrees(np.angle(r * H + F))
                bad = (disc >= 0.0) & (r > 0.0) & (180.0 - np.abs(ph) < pm)
                k_pm = np.minimum(k_pm, np.where(bad, r, math.inf).min(-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = -F.imag / H.imag
        L = r * H.real + F.real  # real where r is the phase-crossover gain
        bad = (r > 0.0) & (L < 0.0) & (np.abs(L) > 10 ** (-gm / 20))
        k_gm = np.where(bad, r, math.inf).min(-1)
        return np.minimum(k_gm, k_pm), np.where(k_gm <= k_pm, "GM", "PM")

    # -- gain limit with every spec ----------------------------------------------
    def gain_limits(self, k_pf, w_pf, gm, pm, iters=8):
        """Per point: largest kp meeting GM/PM at both break points with a stable loop.

        The smaller of the position-loop and actuator-input limits (both exact
        on the grid); where the loop is unstable there or the pressure loop
        (:meth:`pressure_margins`) misses the specs, kp is bisected (log scale)
        down to 1e-3 of it.  Returns ``(kp_max, limit_by)`` with limit_by
        "GM"/"PM" (position loop), "GM_u"/"PM_u" (actuator input) or
        "stability/p-loop"; kp_max is 0 where no kp in that range works.
        """
        k_e, by_e = self.position_limits(k_pf, w_pf, gm, pm)
        if k_pf == 0.0:  # P only: the input loop is the position loop
            k, by = k_e, by_e
        else:
            k_u, by_u = self.input_limits(k_pf, w_pf, gm, pm)
            k = np.minimum(k_e, k_u)
            by = np.where(k_e <= k_u, by_e, np.char.add(by_u, "_u"))
        # no margin limit (loop gain ~ 0, e.g. the spool near its end stop), or one
        # beyond any gain a servo amplifier has: cap it (a gain of 1e200 A/m would
        # overflow the stability check's matrices)
        k = np.where(np.isfinite(k) & (k < NO_LIMIT), k, NO_LIMIT)
        ok = self._ok(k, k_pf, w_pf, gm, pm)
        if ok.all():
            return k, by
        bad = np.nonzero(~ok)[0]  # bisect on the failing points alone
        lo = np.where(k[bad] >= NO_LIMIT, 1e-7, 1e-3) * k[bad]
        hi = k[bad].copy()
        lo_ok = self._ok(lo, k_pf, w_pf, gm, pm, bad)
        for _ in range(iters):
            mid = np.sqrt(lo * hi)
            m_ok = self._ok(mid, k_pf, w_pf, gm, pm, bad)
            lo = np.where(m_ok, mid, lo)
            hi = np.where(m_ok, hi, mid)
        k, by = k.copy(), by.astype(object)
        k[bad] = np.where(lo_ok, lo, 0.0)
        by[bad] = "stability/p-loop"
        return k, by.astype(str)

    def _ok(self, kp, k_pf, w_pf, gm, pm, rows=None):
        """Stable closed loop and (with pressure feedback) the pressure loop's margins."""
        ok = self.stable(kp, k_pf, w_pf, rows)
        if k_pf:
            g, p = self.pressure_margins(kp, k_pf, w_pf, rows)
            ok &= (g >= gm) & (p >= pm)
        return ok
