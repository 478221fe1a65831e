"""Virtual valve tests: blocked-port, no-load flow and null leakage.

:func:`characterise` runs, on any :class:`~ehsvctl.valves.ValveLaw`, the
acceptance tests a servovalve lab runs on a real unit, and turns the
measurements into the equivalent compact-law parameters G_P, G_Q, G_PQ, x_SS
and C_Lk of the seed (sections 4-5).

Tests (all at one supply pressure P_SR)
--------------------------------------
1. **Blocked-port pressure test**: Q_J = 0 imposed, x_S swept over
   [-x_max, x_max], P12 measured.  Gives the null pressure gain
   K_P = dP12/dx_S (0, 0) and the saturated tail, x_max/2 <= |x_S| <= x_max.
2. **No-load flow test**: P12 = 0 imposed (ports short-circuited), x_S swept,
   Q_J solved by CasADi ``rootfinder`` (Newton, continuation from null).
   Gives the flow gain G_Q = Q_J(x_max) / x_max (rated flow over rated
   opening) and the null slope K_Q.
3. **Null internal-leakage test**: x_S = 0 imposed, Q_J swept, P12 measured:
   the null pressure-flow coefficient K_PQ = -dP12/dQ_J (0, 0) and the
   water hammer.  Where the law models the supply-to-return flow
   (``supply_flow``, HF) the blocked-port null leakage Q_leak is measured and
   C_Lk = Q_leak / P_SR, the standard internal-leakage rating.

Identification (the C5 structure, exact for the six compact laws)
----------------------------------------------------------------
With k = G_PQ C_Lk every compact law has K_P = G_P / (1 + k),
K_PQ = G_PQ / (1 + k) and K_Q = G_Q = G_P / G_PQ at null: two independent
numbers, so C_Lk is not separable by null tests.  Without a supply-flow test
it is read from the blocked-port tail, modelled as
P_SR / P12(x) - 1 = a + b / |x| (non-negative least squares): C1 has a = k,
b = 0 (flat level P_SR / (1 + k)); C3 and C5 have a = 0, b = k x_SS
(P12 -> P_SR as the spool opens).  Then x_SS (1 + a) + b = P_SR / K_P and
k = a + b / x_SS.  With a supply-flow test, x_SS (1 + G_PQ C_Lk) = P_SR / K_P
with G_PQ = P_SR / (x_SS G_Q) gives x_SS = P_SR / K_P - P_SR C_Lk / G_Q.
Always G_P = P_SR / x_SS and G_PQ = G_P / G_Q (the seed's definitions).
A law whose tail reaches P_SR (C2) or exceeds it (linear, A) shows no leakage
signature: C_Lk = 0 and (x_SS, G_PQ) are the equivalent leak-free pair
(x_SS (1 + k), G_PQ / (1 + k)), which gives the identical law.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ._params import check_value
from .metering import metering_opening
from .plausibility import check_psr
from .valves import X_SM
from .valves import valve as make_valve
from .valves.base import ValveLaw

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from .valves import SemiEmpiricalParams


__all__ = ["characterise", "Characterisation"]

_M3S_TO_LPM = 6e4
#: Points per sweep at most (checked before anything is computed): a lab sweep has ~10^2-10^3.
MAX_N = 100_001


def _positive(name, value, unit):
    return check_value(
        name, value, dict(lo=0.0, hi=math.inf, lo_open=True, hi_open=True, unit=unit)
    )


@dataclass(frozen=True)
class Characterisation:
    """Equivalent compact-law parameters of a valve, with the test curves.

    Attributes
    ----------
    model : str
        Registry name of the characterised law.
    psr : float
        Supply-return pressure of the tests [Pa].
    G_P, G_Q, G_PQ, x_SS, C_Lk : float
        Equivalent pressure gain [Pa/m], rated flow gain [m^2/s], gain ratio
        [Pa s/m^3], saturation opening [m] and leakage coefficient [m^3/s/Pa].
    K_P, K_Q, K_PQ : float
        Measured null slopes: dP12/dx_S, dQ_J/dx_S at P12 = 0, -dP12/dQ_J.
        For the compact laws K_Q = G_Q and K_PQ = G_PQ / (1 + G_PQ C_Lk); an
        overlapped valve (HF) departs from both at null.
    tail_a, tail_b : float
        Tail fit ``P_SR/P12 - 1 = a + b/|x_S|`` (b in m); 0 where no leakage shows.
    saturates : bool
        False where the blocked-port P12 exceeds P_SR (no pressure saturation).
    q_leak : float or None
        Blocked-port null supply-to-return flow [m^3/s] (laws with ``supply_flow``).
    C_Lk_sr : float or None
        Q_leak / P_SR, the datasheet internal-leakage coefficient [m^3/s/Pa].
    lap, edge : float
        The metering's flow dead band and edge rounding over x_SS, read off the
        no-load flow curve (:mod:`ehsvctl.metering`; the two parameters C5LQ
        adds to the seed's).
    leak_test : str
        Where C_Lk comes from: ``"supply_flow"`` (null supply-to-return leakage)
        or ``"blocked_tail"`` (the blocked-port tail fit).
    note : str
        Why a test was not used (e.g. a supply leakage too large for the C5
        structure, as in critical-centre valves); empty otherwise.
    xs_blocked, p12_blocked, xs_noload, q_noload, q_null, p12_null, q_supply : ndarray
        The test curves (SI); ``q_supply`` is empty without ``supply_flow``.
    """

    model: str
    psr: float
    G_P: float
    G_Q: float
    G_PQ: float
    x_SS: float
    C_Lk: float
    K_P: float
    K_Q: float
    K_PQ: float
    tail_a: float
    tail_b: float
    saturates: bool
    q_leak: float | None
    C_Lk_sr: float | None
    lap: float
    edge: float
    leak_test: str
    note: str
    xs_blocked: np.ndarray = field(repr=False)
    p12_blocked: np.ndarray = field(repr=False)
    xs_noload: np.ndarray = field(repr=False)
    q_noload: np.ndarray = field(repr=False)
    q_null: np.ndarray = field(repr=False)
    p12_null: np.ndarray = field(repr=False)
    q_supply: np.ndarray = field(repr=False)

    _CURVES = (
        "xs_blocked",
        "p12_blocked",
        "xs_noload",
        "q_noload",
        "q_null",
        "p12_null",
        "q_supply",
    )

    def to_dict(self) -> dict:
        """Scalar results (SI), without the curves."""
        d = asdict(self)
        for k in self._CURVES:
            d.pop(k)
        return d

    def to_pandas(self) -> pd.DataFrame:
        """Tidy curves: columns ``test, xs, q, p12, q_supply`` (SI)."""
        import pandas as pd

        n1, n2, n3 = len(self.xs_blocked), len(self.xs_noload), len(self.q_null)
        qs = self.q_supply if self.q_supply.size else np.full(n1, np.nan)
        frames = [
            pd.DataFrame(
                dict(
                    test="blocked_port",
                    xs=self.xs_blocked,
                    q=np.zeros(n1),
                    p12=self.p12_blocked,
                    q_supply=qs,
                )
            ),
            pd.DataFrame(
                dict(
                    test="no_load",
                    xs=self.xs_noload,
                    q=self.q_noload,
                    p12=np.zeros(n2),
                    q_supply=np.nan,
                )
            ),
            pd.DataFrame(
                dict(
                    test="null_leakage",
                    xs=np.zeros(n3),
                    q=self.q_null,
                    p12=self.p12_null,
                    q_supply=np.nan,
                )
            ),
        ]
        return pd.concat(frames, ignore_index=True)

    def params(self, **extra: float) -> SemiEmpiricalParams:
        """The equivalent :class:`SemiEmpiricalParams` (``extra`` e.g. ``pvap``)."""
        from .valves import SemiEmpiricalParams

        return SemiEmpiricalParams(xss=self.x_SS, gpq=self.G_PQ, clk=self.C_Lk, **extra)

    def valve(self, name: str = "C5") -> ValveLaw:
        """A compact law built from the equivalent parameters (C5LQ: with the
        measured lap and edge)."""
        if name == "C5LQ":
            return make_valve(name, xss=self.x_SS, gpq=self.G_PQ, clk=self.C_Lk,
                              lap=self.lap, edge=self.edge)  # fmt: skip
        return make_valve(name, self.params())

    def plot(self, compare: str | None = "C5") -> Figure:
        """Figure of the three tests; ``compare`` overlays that compact law
        built from the equivalent parameters (dashed)."""
        import matplotlib.pyplot as plt

        n = 4 if self.q_supply.size else 3
        fig, ax = plt.subplots(1, n, figsize=(3.6 * n, 3.4), layout="constrained")
        ref = self.valve(compare) if compare else None
        mm, mpa, lpm = 1e3, 1e-6, _M3S_TO_LPM
        ax[0].plot(self.xs_blocked * mm, self.p12_blocked * mpa, label=self.model)
        ax[0].set(xlabel="x_S [mm]", ylabel="P12 [MPa]", title="blocked ports (Q_J = 0)")
        ax[1].plot(self.xs_noload * mm, self.q_noload * lpm, label=self.model)
        ax[1].set(xlabel="x_S [mm]", ylabel="Q_J [L/min]", title="no load (P12 = 0)")
        ax[2].plot(self.q_null * lpm, self.p12_null * mpa, label=self.model)
        ax[2].set(xlabel="Q_J [L/min]", ylabel="P12 [MPa]", title="null (x_S = 0)")
        if ref is not None:
            kw = dict(ls="--", label=f"{compare}, equivalent parameters")
            ax[0].plot(self.xs_blocked * mm, ref.p12(self.xs_blocked, 0.0, self.psr) * mpa, **kw)
            ax[1].plot(self.xs_noload * mm, self.G_Q * self.xs_noload * lpm, **kw)
            ax[2].plot(self.q_null * lpm, ref.p12(0.0, self.q_null, self.psr) * mpa, **kw)
        if n == 4:
            ax[3].plot(self.xs_blocked * mm, self.q_supply * lpm)
            ax[3].set(
                xlabel="x_S [mm]",
                ylabel="Q_SR [L/min]",
                title="supply-to-return leakage (Q_J = 0)",
            )
        for a in ax:
            a.grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        fig.suptitle(
            f"Valve {self.model} characterisation, P_SR = {self.psr * mpa:g} MPa: "
            f"x_SS = {self.x_SS * mm:.4g} mm, G_PQ = {self.G_PQ:.3g} Pa s/m^3, "
            f"C_Lk = {self.C_Lk:.3g} m^3/s/Pa",
            fontsize=9,
        )
        return fig


def _null_slopes(law: ValveLaw, psr: float):
    """(dP12/dx_S, dP12/dQ_J) at x_S = Q_J = 0 by CasADi AD."""
    xs, q = ca.MX.sym("xs"), ca.MX.sym("q")
    p = law.function(xs, q, psr)
    jac = ca.Function("null_slopes", [xs, q], [ca.jacobian(p, ca.vertcat(xs, q))])
    j = np.asarray(jac(0.0, 0.0), dtype=float).ravel()
    if not np.all(np.isfinite(j)) or j[0] <= 0 or j[1] >= 0:
        raise ValueError(
            f"valve {law.name}: null slopes dP12/dx_S={j[0]:g}, "
            f"dP12/dQ_J={j[1]:g} are not a valve's (need > 0 and < 0)"
        )
    return float(j[0]), float(j[1])


def _no_load_flows(
    law: ValveLaw, xs_grid: np.ndarray, psr: float, k_q: float, x_max: float
) -> np.ndarray:
    """Q_J with P12(x_S, Q_J) = 0 on ``xs_grid`` (sorted, containing 0)."""
    q_ref = k_q * x_max  # scale: O(1) unknown, O(1) residual
    qs, xs = ca.MX.sym("q"), ca.MX.sym("xs")
    g = ca.Function("g", [qs, xs], [law.function(xs, qs * q_ref, psr) / psr])
    rf = ca.rootfinder("no_load", "newton", g, {"abstol": 1e-12, "max_iter": 50})
    out = np.empty_like(xs_grid)
    i0 = int(np.argmin(np.abs(xs_grid)))
    # Continuation outward from null: each solve starts at the previous root
    # extrapolated with the null slope, inside the law's unsaturated band.
    for idx in (range(i0, len(xs_grid)), range(i0, -1, -1)):
        prev_x, prev_q = 0.0, 0.0
        for i in idx:
            x = float(xs_grid[i])
            guess = prev_q + k_q * (x - prev_x) / q_ref
            sol = float(rf(guess, x))
            res = float(g(sol, x)) if math.isfinite(sol) else math.inf
            if not abs(res) < 1e-9:
                raise ValueError(
                    f"valve {law.name}: no-load flow not found at x_S={x:g} m (residual {res:g})"
                )
            out[i] = sol * q_ref
            prev_x, prev_q = x, sol
    return out


def _tail_fit(xs, p12, psr, x_max):
    """Non-negative least squares (a, b) of P_SR/|P12| - 1 = a + b/|x| over the tail."""
    from scipy.optimize import nnls

    tail = np.abs(xs) >= 0.5 * x_max
    y = psr / np.abs(p12[tail]) - 1.0
    u = 1.0 / np.abs(xs[tail])
    scale = 0.5 * x_max  # fit b / scale: both unknowns O(k)
    (a, b), _ = nnls(np.column_stack([np.ones_like(u), u * scale]), y)
    return float(a), float(b * scale)


def characterise(
    valve: ValveLaw | str,
    psr: float = 20e6,
    *,
    x_max: float | None = None,
    q_max: float | None = None,
    n: int = 201,
) -> Characterisation:
    """Run the blocked-port, no-load and null-leakage tests on a valve law.

    Parameters
    ----------
    valve : ValveLaw or str
        A valve law (``ehsvctl.valve(...)``) or a registry name.
    psr : float
        Supply-return pressure P_SR [Pa], > 0.
    x_max : float, optional
        Half-range of the spool sweeps [m]; default ``X_SM`` (0.5 mm).  The
        blocked-port tail fit uses ``x_max/2 <= |x_S| <= x_max``, so x_max must be
        at least twice the valve's x_SS for the leakage to be identified.
    q_max : float, optional
        Half-range of the null flow sweep [m^3/s]; default 2 P_SR / K_PQ (the
        flow whose linearised water hammer is twice P_SR).
    n : int
        Points per sweep (odd, so null is on the grid), >= 11.

    Returns
    -------
    Characterisation
        Equivalent G_P, G_Q, G_PQ, x_SS, C_Lk, the measured slopes, the curves,
        ``.plot()``, ``.to_pandas()``, ``.to_dict()``, ``.valve(name)``.

    Examples
    --------
    >>> import ehsvctl
    >>> r = ehsvctl.characterise(ehsvctl.valve("C5", clk=1e-13), psr=20e6)
    >>> round(r.C_Lk / 1e-13, 6), round(r.x_SS * 1e3, 6)
    (1.0, 0.1)
    """
    law = make_valve(valve) if isinstance(valve, str) else valve
    if not isinstance(law, ValveLaw):
        raise ValueError(f"valve must be a ValveLaw or a model name, got {type(valve).__name__}")
    psr = _positive("psr", psr, "Pa")
    check_psr(psr, law, "psr")  # vapour pressure < P_SR <= 51.7 MPa
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 11 <= n <= MAX_N:
        raise ValueError(f"n={n!r} is out of range; allowed: integer in [11, {MAX_N}]")
    x_max = X_SM if x_max is None else _positive("x_max", x_max, "m")
    n = int(n) | 1

    dp_dx, dp_dq = _null_slopes(law, psr)
    k_p, k_pq = dp_dx, -dp_dq
    k_q = k_p / k_pq  # implicit-function slope at P12 = 0
    q_max = 2.0 * psr / k_pq if q_max is None else _positive("q_max", q_max, "m^3/s")

    # Test 1: blocked ports.
    xs = np.linspace(-x_max, x_max, n)
    p_blk = law.p12(xs, 0.0, psr)
    # Test 2: no load.
    q_nl = _no_load_flows(law, xs, psr, k_q, x_max)
    # Test 3: null pressure-flow and supply leakage.
    q_null = np.linspace(-q_max, q_max, n)
    p_null = law.p12(0.0, q_null, psr)
    supply = getattr(law, "supply_flow", None)
    if supply is not None:
        q_sup = np.asarray(supply(xs, 0.0, psr), dtype=float)
        q_leak = float(np.asarray(supply(0.0, 0.0, psr)))
        c_sr = q_leak / psr
    else:
        q_sup, q_leak, c_sr = np.empty(0), None, None

    if 0.5 * x_max * k_p <= psr:
        raise ValueError(
            f"x_max={x_max:g} m is too small for valve {law.name}: the "
            f"blocked-port tail |x_S| >= x_max/2 must lie beyond the null "
            f"linear range P_SR/K_P = {psr / k_p:g} m; allowed x_max > "
            f"{2 * psr / k_p:g} m"
        )
    g_q = float(0.5 * (q_nl[-1] - q_nl[0]) / x_max)
    if not g_q > 0:
        raise ValueError(f"valve {law.name}: no-load flow gain {g_q:g} m^2/s is not positive")
    tail = np.abs(xs) >= 0.5 * x_max
    saturates = bool(np.all(np.abs(p_blk[tail]) <= psr * (1 + 1e-9)))
    a, b = _tail_fit(xs, p_blk, psr, x_max) if saturates else (0.0, 0.0)
    note = ""
    x_ss = psr / k_p - psr * c_sr / g_q if c_sr is not None else 0.0
    if c_sr is not None and x_ss > 0:
        leak_test, c_lk = "supply_flow", c_sr
    else:
        if c_sr is not None:
            # Critical-centre or underlapped valves leak supply-to-return
            # through open metering edges, more than the C5 structure's
            # port-to-port leakage can carry at this null pressure gain.
            note = (
                f"supply leakage Q_leak/P_SR = {c_sr:.3g} m^3/s/Pa exceeds "
                f"G_Q/K_P = {g_q / k_p:.3g} (C5 structure): C_Lk from the blocked-port tail"
            )
        leak_test = "blocked_tail"
        x_ss = (psr / k_p - b) / (1.0 + a)
    if not x_ss > 0:
        raise ValueError(
            f"valve {law.name}: the tests give x_SS={x_ss:g} m "
            f"({leak_test} leakage test); the law does not fit the compact "
            f"structure over x_max={x_max:g} m"
        )
    g_p = psr / x_ss
    g_pq = g_p / g_q
    if leak_test == "blocked_tail":
        c_lk = (a + b / x_ss) / g_pq
    lap, edge, _ = metering_opening(xs, q_nl, p_blk, psr, x_ss, g_pq, c_lk)
    return Characterisation(
        model=law.name,
        psr=psr,
        G_P=g_p,
        G_Q=g_q,
        G_PQ=g_pq,
        x_SS=x_ss,
        C_Lk=c_lk,
        K_P=k_p,
        K_Q=k_q,
        K_PQ=k_pq,
        tail_a=a,
        tail_b=b,
        saturates=saturates,
        lap=lap,
        edge=edge,
        q_leak=q_leak,
        C_Lk_sr=c_sr,
        leak_test=leak_test,
        note=note,
        xs_blocked=xs,
        p12_blocked=p_blk,
        xs_noload=xs,
        q_noload=q_nl,
        q_null=q_null,
        p12_null=p_null,
        q_supply=q_sup,
    )
