"""Loop analysis on python-control systems: margins, bandwidth, steps, stiffness.

Everything here takes plain ``control.StateSpace`` / ``TransferFunction``
objects, so it works on the EHA linearisation and on hand-made systems alike.
Margins (:func:`stability_margins`) have the definitions of
:func:`control.stability_margins` but are read off the frequency response
(modal form, crossings refined by brentq), never through a polynomial
conversion: python-control's default ``"poly"`` method converts to a transfer
function, through slycot's ``tb04ad`` when slycot is installed, and on stiff
loops (a dry-friction stick point, 4e6 N s/m) that conversion returns a
different, wrong, polynomial than SciPy's, so the margins depended on an
optional package.  The closed-loop
bandwidth has the definition of :func:`control.bandwidth` (first frequency
where |T| falls 3 dB below its DC gain), but it is evaluated on the modal
(pole-residue) form of a SISO system: python-control's bisection calls the
system ~40 times and costs ~20 ms, which alone would blow the 10 ms budget of
one operating point.  Tests check both agree.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import control as ct
import numpy as np
from scipy.optimize import brentq

__all__ = [
    "LoopMetrics",
    "loop_metrics",
    "stability_margins",
    "closed_loop",
    "modal_response",
    "fast_bandwidth",
    "bandwidth_vs_gain",
    "step_metrics",
    "dynamic_stiffness",
    "crossing_gain_limits",
]


@dataclass(frozen=True)
class LoopMetrics:
    """Stability margins of a loop transfer L and bandwidth of T = L/(1+L).

    ``wcg`` is the phase-crossover frequency (where the gain margin is read,
    python-control's ``wpc``), ``wcp`` the gain-crossover frequency (where the
    phase margin is read, ``wgc``), both in rad/s.  ``gm_db`` is ``inf`` when
    the phase never reaches -180 deg.  ``stable`` is from the closed-loop poles.
    """

    gm_db: float
    pm_deg: float
    wcg: float
    wcp: float
    bandwidth: float
    stable: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (inf/nan become None)."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in asdict(self).items()
        }

    def __repr__(self):
        hz = self.bandwidth / (2 * math.pi)
        return (
            f"LoopMetrics(GM {self.gm_db:.3g} dB at {self.wcg:.4g} rad/s, "
            f"PM {self.pm_deg:.3g} deg at {self.wcp:.4g} rad/s, "
            f"bandwidth {self.bandwidth:.4g} rad/s ({hz:.3g} Hz), "
            f"{'stable' if self.stable else 'UNSTABLE'})"
        )


#: eigenvector condition number below which the modal form is used (error ~1e-10)
MODAL_COND = 1e6


def _siso(sys, what="system"):
    sys = ct.ss(sys)
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(
            f"{what} must be SISO, got {sys.ninputs} inputs and "
            f"{sys.noutputs} outputs; select one with sys[out, in]"
        )
    return sys


def closed_loop(L):
    """Unity-feedback closed loop T = L / (1 + L) of a SISO loop transfer."""
    return ct.feedback(_siso(L, "loop transfer"), 1)


def modal_response(sys):
    """Fast vectorised frequency response of a SISO state-space system.

    Returns a function ``H(s)`` (complex array in, complex array out) using the
    eigen-decomposition of A; falls back to direct solves if A is defective or
    nearly so (cond(V) >= ``MODAL_COND``: the modal form loses ~eps cond(V) of
    relative accuracy), or if the modal form misses direct solves by more than
    1e-8 at 7 probe frequencies across the poles' band.
    """
    sys = _siso(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    d = float(D[0, 0])
    if A.shape[0] == 0:
        return lambda s: np.full(np.shape(s), d, dtype=complex)
    eye = np.eye(A.shape[0])
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < MODAL_COND:
        r = (C @ V).ravel() * np.linalg.solve(V, B).ravel()

        def modal(s):
            return (r[None, :] / (np.asarray(s, complex).reshape(-1, 1) - lam[None, :])).sum(
                1
            ).reshape(np.shape(s)) + d

        # checked against direct solves across the poles' band: a mode the
        # eigenvectors resolve badly (a near-zero pole beside the integrator, as
        # at an end stop) can lose its residue although cond(V) is small
        mag = np.abs(lam)
        mag = mag[mag > 1e-9]
        lo, hi = (mag.min(), mag.max()) if mag.size else (1.0, 1.0)
        probe = 1j * np.logspace(math.log10(lo) - 1.0, math.log10(hi) + 1.0, 7)
        ref = np.array([_solve_at(A, B, C, d, eye, si) for si in probe])
        got = modal(probe)
        if np.all(np.abs(got - ref) <= 1e-8 * np.abs(ref) + 1e-300):
            return modal

    def H(s):
        s = np.asarray(s, complex)
        flat = s.ravel()
        try:  # one batched LU per frequency (no Python loop)
            X = np.linalg.solve(
                flat[:, None, None] * eye - A, np.broadcast_to(B, (flat.size, *B.shape))
            )
            out = (C @ X)[:, 0, 0] + d
        except np.linalg.LinAlgError:  # s on a pole (the loop's integrator at s = 0)
            out = np.array([_solve_at(A, B, C, d, eye, si) for si in flat], dtype=complex)
        return out.reshape(s.shape)

    return H


def _solve_at(A, B, C, d, eye, si):
    try:
        return (C @ np.linalg.solve(si * eye - A, B))[0, 0] + d
    except np.linalg.LinAlgError:
        return complex(math.inf)


def _grid(sys, n=400):
    sys = ct.ss(sys)
    p = np.abs(np.linalg.eigvals(sys.A)) if sys.nstates else np.array([1.0])
    p = p[p > 1e-9]
    lo = (p.min() if p.size else 1.0) / 100.0
    hi = (p.max() if p.size else 1.0) * 100.0
    return np.logspace(math.log10(lo), math.log10(hi), n)


def fast_bandwidth(T, dbdrop=-3.0):
    """Same definition as :func:`control.bandwidth`, evaluated in modal form."""
    H = modal_response(T)
    dc = (
        abs(complex(H(np.array([0j]))[0]))
        if np.all(np.abs(np.linalg.eigvals(ct.ss(T).A)) > 1e-12)
        else math.inf
    )
    if not math.isfinite(dc):
        return math.nan
    level = dc * 10 ** (dbdrop / 20)
    w = _grid(T)
    mag = np.abs(H(1j * w))
    f = lambda x: abs(complex(H(np.array([1j * x]))[0])) - level
    return _first_crossing(f, w, mag < level)


def _first_crossing(f, w, below):
    """First frequency where ``f`` turns negative, given ``below = f(w) < 0`` on
    a grid: brentq in the bracketing interval; if the grid starts below, widen
    it downwards by decades rather than clip to its first point."""
    idx = np.nonzero(below)[0]
    if idx.size == 0:
        return math.inf
    j = idx[0]
    if j > 0:
        return float(brentq(f, w[j - 1], w[j], xtol=1e-12, rtol=1e-10))
    hi, lo = w[0], w[0] / 10.0
    while f(lo) < 0.0 and lo > 1e-9 * w[0]:
        hi, lo = lo, lo / 10.0
    if f(lo) < 0.0:
        return 0.0
    return float(brentq(f, lo, hi, xtol=1e-14, rtol=1e-10))


def bandwidth_vs_gain(L0, gains, dbdrop=-3.0):
    """Bandwidth of T = kL0/(1+kL0) for every multiplier k in ``gains``.

    Same definition as :func:`fast_bandwidth`, but L0 is evaluated once on a
    grid and reused for all k (no closed-loop system is built per gain).
    """
    H = modal_response(L0)
    w = _grid(L0, 800)
    h = H(1j * w)
    with np.errstate(divide="ignore", invalid="ignore"):
        h0 = complex(H(np.array([0j]))[0])
    out = []
    for k in np.atleast_1d(np.asarray(gains, float)):
        t0 = 1.0 if not np.isfinite(h0) or abs(h0) > 1e15 else abs(k * h0 / (1 + k * h0))
        level = t0 * 10 ** (dbdrop / 20)
        mag = np.abs(k * h / (1 + k * h))

        def f(x, k=k, level=level):
            hx = complex(H(np.array([1j * x]))[0])
            return abs(k * hx / (1 + k * hx)) - level

        out.append(_first_crossing(f, w, mag < level))
    return np.array(out)


def _margin_grid(sys, n=3000):
    """Log grid over the system's poles (``_grid``) with 17 extra points across
    each lightly damped mode, where crossings can lie close together."""
    w = _grid(sys, n)
    sys = ct.ss(sys)
    if not sys.nstates:
        return w
    lam = np.linalg.eigvals(np.asarray(sys.A, float))
    extra = [
        abs(p) * (1.0 + (-p.real / abs(p)) * np.arange(-8, 9) / 4.0)
        for p in lam
        if p.imag > 0 and -p.real < 0.3 * abs(p)
    ]
    w = np.unique(np.concatenate([w, *extra])) if extra else w
    return w[w > 0]


def _roots(f, w, vals):
    """Every sign change of ``vals = f(w)`` on the grid, refined by brentq."""
    out = []
    for i in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) <= 0)[0]:
        a, b = w[i], w[i + 1]
        fa, fb = vals[i], vals[i + 1]
        if fa == 0.0:
            out.append(a)
        elif fb != 0.0:
            out.append(brentq(f, a, b, xtol=1e-14 * b, rtol=1e-12))
    return np.unique(np.array(out, float))


def stability_margins(L, returnall: bool = False):
    """:func:`control.stability_margins` of a continuous-time SISO loop, from its
    frequency response (see the module docstring for why).

    Phase crossovers are the roots of Im L(jw) with Re L <= 0 (GM = 1/|L|),
    gain crossovers the roots of |L(jw)| - 1 (PM = remainder(angle L, 360) -
    180 deg), stability margins the local minima of |1 + L(jw)|; all found on
    a log grid spanning the poles (100 x beyond them, denser across lightly
    damped modes; widened downwards by decades while |L| < 1 at its start)
    and refined by brentq on the exact modal response.  Returns ``(gm, pm,
    sm, wpc, wgc, wms)`` as python-control: with ``returnall`` the arrays,
    else the smallest |log GM|, smallest |PM| and smallest SM (inf / nan when
    none).  Unlike python-control, ``sm`` holds only the global minimum.
    """
    from scipy.optimize import minimize_scalar

    L = _siso(L, "loop transfer")
    H = modal_response(L)
    w = _margin_grid(L)
    h = H(1j * w)
    while np.isfinite(h[0]) and abs(h[0]) < 1.0 and w[0] > 1e-12:  # crossover below the grid
        lo = np.logspace(math.log10(w[0]) - 2.0, math.log10(w[0]), 50)[:-1]
        w, h = np.concatenate([lo, w]), np.concatenate([H(1j * lo), h])
        if abs(h[0]) >= 1.0 or not _has_integrator(L):
            break
    one = lambda x: complex(H(np.array([1j * x]))[0])
    ok = np.isfinite(h)
    w, h = w[ok], h[ok]
    w180 = _roots(lambda x: one(x).imag, w, h.imag)
    r180 = np.array([one(x) for x in w180], complex)
    keep = r180.real <= 0.0
    w180, r180 = w180[keep], r180[keep]
    wc = _roots(lambda x: abs(one(x)) - 1.0, w, np.abs(h) - 1.0)
    rc = np.array([one(x) for x in wc], complex)
    d = np.abs(h + 1.0)
    i = int(np.argmin(d))  # the smallest distance to -1, refined around its grid minimum
    r = minimize_scalar(
        lambda x: abs(one(x) + 1.0),
        bounds=(w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]),
        method="bounded",
        options=dict(xatol=1e-10 * w[i]),
    )
    ws_a = np.array([float(r.x)]) if w.size else np.zeros(0)
    with np.errstate(divide="ignore"):
        gm = 1.0 / np.abs(r180)
    pm = np.remainder(np.degrees(np.angle(rc)), 360.0) - 180.0
    sm = np.array([abs(one(x) + 1.0) for x in ws_a], float)
    if returnall:
        return gm, pm, sm, w180, wc, ws_a
    if gm.size and not np.isinf(gm).all():
        with np.errstate(divide="ignore"):
            i = int(np.argmin(np.abs(np.log(gm))))
        gm1, w1 = float(gm[i]), float(w180[i])
    else:
        gm1, w1 = math.inf, math.nan
    if pm.size:
        j = int(np.argmin(np.abs(pm)))
        pm1, w2 = float(pm[j]), float(wc[j])
    else:
        pm1, w2 = math.inf, math.nan
    if sm.size:
        k = int(np.argmin(sm))
        sm1, w3 = float(sm[k]), float(ws_a[k])
    else:
        sm1, w3 = math.inf, math.nan
    return gm1, pm1, sm1, w1, w2, w3


def _has_integrator(L) -> bool:
    A = np.asarray(ct.ss(L).A, float)
    return bool(A.size and np.min(np.abs(np.linalg.eigvals(A))) < 1e-9)


def loop_metrics(L: ct.LTI, *, fast: bool = True) -> LoopMetrics:
    """Gain/phase margins of a SISO loop transfer and closed-loop bandwidth.

    Parameters
    ----------
    L : control.LTI
        Loop transfer broken at the position error (x_J / err for the EHA).
    fast : bool
        Use :func:`fast_bandwidth` (default) instead of ``control.bandwidth``.
    """
    L = _siso(L, "loop transfer")
    gm, pm, _sm, wpc, wgc, _wms = stability_margins(L)
    A, B, C, D = (np.asarray(M, float) for M in (L.A, L.B, L.C, L.D))
    if D.size and D[0, 0] == 0.0:  # strictly proper: T = (A - B C, B, C), no interconnection
        T = ct.ss(A - B @ C, B, C, D)
    else:
        T = closed_loop(L)
    poles = np.linalg.eigvals(np.asarray(T.A, float)) if T.nstates else np.zeros(0)
    stable = bool(np.all(poles.real < 0))
    bw = fast_bandwidth(T) if fast else float(ct.bandwidth(T))
    gm = float(gm)
    gm_db = (
        20 * math.log10(gm)
        if (math.isfinite(gm) and gm > 0)
        else (math.inf if not math.isfinite(gm) else -math.inf)
    )
    return LoopMetrics(
        gm_db=gm_db,
        pm_deg=float(pm),
        wcg=float(wpc),
        wcp=float(wgc),
        bandwidth=float(bw),
        stable=stable,
    )


def crossing_gain_limits(L0, gm_db, pm_deg, omega=None):
    """Largest gain multipliers k with k*L0 meeting the GM and PM specs.

    With L(k) = k L0 every gain crossing of k L0 is a frequency where
    |L0| = 1/k.  The PM spec fails for k if any frequency with unwrapped
    phase below -180 + PM has |L0| = 1/k, so the first violation is at
    k_pm = 1 / max{|L0(jw)| : phase(w) < -180 + PM}; likewise the GM spec
    fails once k |L0(jw180)| > 10^(-GM/20) at a phase crossover w180.
    Returns ``(k_gm, k_pm)`` (``inf`` when a spec never binds).
    """
    L0 = _siso(L0, "loop transfer")
    H = modal_response(L0)
    w = _grid(L0, 4000) if omega is None else np.asarray(omega, float)
    h = H(1j * w)
    mag = np.abs(h)
    ph = np.degrees(np.unwrap(np.angle(h)))
    # reference: the low-frequency phase of a type-0/1/2 loop lies in (-270, 90]
    ph -= 360.0 * np.round((ph[0] + 90.0) / 360.0)
    bad = ph < -180.0 + pm_deg
    k_pm = 1.0 / mag[bad].max() if bad.any() else math.inf
    if bad.any():  # refine the first bad sample against its good neighbour
        i = int(np.argmax(mag * bad))
        j = None
        if i > 0 and not bad[i - 1]:
            j = i - 1
        elif i + 1 < w.size and not bad[i + 1]:
            j = i + 1
        if j is not None:

            def g(x):
                hx = complex(H(np.array([1j * x]))[0])
                phx = math.degrees(math.atan2(hx.imag, hx.real))
                phx += 360.0 * round((ph[i] - phx) / 360.0)
                return phx - (-180.0 + pm_deg)

            try:
                wx = brentq(g, min(w[i], w[j]), max(w[i], w[j]), xtol=1e-12)
                k_pm = 1.0 / abs(complex(H(np.array([1j * wx]))[0]))
            except ValueError:
                pass
    # phase crossovers: unwrapped phase crosses -180 - 360 n
    q = (ph + 180.0) / 360.0
    cross = np.nonzero(np.floor(q[:-1]) != np.floor(q[1:]))[0]
    k_gm = math.inf
    for c in cross:
        target = 360.0 * max(math.floor(q[c]), math.floor(q[c + 1])) - 180.0

        def g180(x, target=target, ref=ph[c]):
            hx = complex(H(np.array([1j * x]))[0])
            phx = math.degrees(math.atan2(hx.imag, hx.real))
            phx += 360.0 * round((ref - phx) / 360.0)
            return phx - target

        try:
            w180 = brentq(g180, w[c], w[c + 1], xtol=1e-12)
        except ValueError:
            w180 = w[c]
        m180 = abs(complex(H(np.array([1j * w180]))[0]))
        k_gm = min(k_gm, 10 ** (-gm_db / 20) / m180)
    return float(k_gm), float(k_pm)


def step_metrics(T, **kwargs) -> dict:
    """:func:`control.step_info` of a SISO closed loop (times in s, overshoot in %)."""
    return {k: float(v) for k, v in ct.step_info(_siso(T), **kwargs).items()}


def dynamic_stiffness(G_xF, omega):
    """Dynamic stiffness |F / x_J| [N/m] from the load -> x_J response.

    Parameters
    ----------
    G_xF : control.LTI
        SISO closed-loop transfer from load force [N] to jack position [m].
    omega : array_like
        Frequencies [rad/s]; 0 gives the static stiffness.
    """
    H = modal_response(G_xF)
    w = np.atleast_1d(np.asarray(omega, float))
    h = H(1j * w)
    with np.errstate(divide="ignore"):
        return np.where(np.abs(h) > 0, 1.0 / np.abs(h), math.inf)
