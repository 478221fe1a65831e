"""Residual analysis and model-error-robust intervals for :func:`ehsvctl.fit`.

Gauss-Newton intervals assume white residuals: the measurement noise alone.
Model error (a law that cannot follow the data) and coloured noise make the
residuals autocorrelated, and then those intervals are too narrow.  So each
fit reports, per fitted signal (in time order for a series; for a map in the
order of its curves, P_SR, then Q_J, then x_S):

* the **Ljung-Box** portmanteau test of whiteness on ``h`` lags,
  ``Q = n (n + 2) sum_k rho_k^2 / (n - k)``, against chi-square(h);
* the **input-residual cross-correlation** at lags 0..h (residual after the
  input, as in Ljung's system-identification tests): with white residuals
  each is N(0, 1/n) whatever the input's own spectrum; the largest is compared
  with a Bonferroni bound at 1 %;
* the RMS of the residual against the noise level read from successive
  differences, ``sigma_d = std(diff(r)) / sqrt(2)``: noise alone gives a ratio
  near 1, a smooth model-error residual a large one.

When the residuals fail either test, the covariance is the **HAC** sandwich
``B S B`` with ``B = (J^T J)^-1`` and ``S`` the long-run covariance of the
scores ``g_t = J_t^T r_t`` (summed over signals at one sample): prewhitened by
a VAR(1) (Andrews and Monahan 1992), then Newey-West (Bartlett kernel) with
Andrews' (1991) AR(1) plug-in bandwidth, then recoloured; the intervals use
the larger of the two standard errors.  When the RMS is more
than twice the difference-noise level, the fit says plainly that model error
dominates: the intervals then measure how well this model's parameters are
determined, not how far they are from the physical values.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ljung_box", "cross_correlation", "residual_analysis", "hac_covariance", "ALPHA"]

#: Significance level of the whiteness tests.
ALPHA = 0.01
#: RMS / difference-noise ratio above which model error is said to dominate.
MODEL_ERROR_RATIO = 2.0


def _lags(n: int) -> int:
    return int(max(1, min(20, n // 10)))


def _acf(r: np.ndarray, h: int) -> np.ndarray:
    r = r - r.mean()
    d = float(r @ r)
    if d <= 0:
        return np.zeros(h)
    return np.array([float(r[k:] @ r[:-k]) / d for k in range(1, h + 1)])


def ljung_box(r, h: int | None = None) -> dict:
    """Ljung-Box test of ``r``'s whiteness on ``h`` lags: ``{q, lags, p, acf1}``."""
    from scipy.stats import chi2

    r = np.asarray(r, dtype=float)
    n = r.size
    h = _lags(n) if h is None else int(h)
    rho = _acf(r, h)
    q = float(n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, h + 1))))
    return dict(q=q, lags=h, p=float(chi2.sf(q, h)), acf1=float(rho[0]) if h else 0.0)


def cross_correlation(r, u, h: int | None = None) -> dict:
    """Largest abs correlation of ``r`` with ``u`` lagged 0..h (r after u), and its bound."""
    from scipy.stats import norm

    r, u = np.asarray(r, dtype=float), np.asarray(u, dtype=float)
    n = r.size
    h = _lags(n) if h is None else int(h)
    r, u = r - r.mean(), u - u.mean()
    den = math.sqrt(float(r @ r) * float(u @ u))
    if den <= 0:
        return dict(max=0.0, lag=0, bound=math.inf)
    c = np.array([float(r[k:] @ u[: n - k]) / den for k in range(h + 1)])
    k = int(np.argmax(np.abs(c)))
    bound = float(norm.ppf(1 - ALPHA / (2 * (h + 1)))) / math.sqrt(n)
    return dict(max=float(abs(c[k])), lag=k, bound=bound)


def residual_analysis(resid: dict, inputs: dict) -> dict:
    """Per signal: Ljung-Box, cross-correlation with each varying input, RMS and
    difference noise; ``white`` (both tests pass) and ``model_error`` overall."""
    out: dict = {"signals": {}}
    white, dominated = True, False
    for s, r in resid.items():
        r = np.asarray(r, dtype=float)
        lb = ljung_box(r)
        xc = {n: cross_correlation(r, u) for n, u in inputs.items() if np.ptp(u) > 0}
        rms = float(np.sqrt(np.mean(r**2)))
        noise = float(np.std(np.diff(r)) / math.sqrt(2))
        ok = lb["p"] >= ALPHA and all(v["max"] <= v["bound"] for v in xc.values())
        ratio = rms / noise if noise > 0 else (math.inf if rms > 0 else 1.0)
        out["signals"][s] = dict(
            ljung_box=lb, cross_correlation=xc, rms=rms, noise_rms=noise,
            rms_to_noise=ratio, white=bool(ok),
        )  # fmt: skip
        white &= ok
        dominated |= ratio > MODEL_ERROR_RATIO
    out["white"] = bool(white)
    out["model_error"] = bool(dominated)
    return out


def _bandwidth(g: np.ndarray) -> int:
    """Andrews' AR(1) plug-in bandwidth for the Bartlett kernel (scores g, n x k)."""
    n = g.shape[0]
    num = den = 0.0
    for col in g.T:
        c = col - col.mean()
        d = float(c[:-1] @ c[:-1])
        if d <= 0:
            continue
        rho = float(np.clip(c[1:] @ c[:-1] / d, -0.99, 0.99))
        s2 = float(np.mean((c[1:] - rho * c[:-1]) ** 2))
        num += 4 * rho**2 * s2**2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s2**2 / (1 - rho) ** 4
    alpha = num / den if den > 0 else 0.0
    return int(min(max(1, math.ceil(1.1447 * (alpha * n) ** (1 / 3))), n // 4))


def _long_run(g: np.ndarray) -> tuple[np.ndarray, int]:
    """Bartlett-kernel long-run covariance of scores ``g`` (n x k), and the bandwidth."""
    L = _bandwidth(g)
    S = g.T @ g
    for lag in range(1, L + 1):
        G = g[lag:].T @ g[:-lag]
        S += (1.0 - lag / (L + 1)) * (G + G.T)
    return S, L


def hac_covariance(J: np.ndarray, r: np.ndarray, n_signals: int) -> tuple[np.ndarray, int]:
    """Prewhitened Newey-West covariance of least-squares parameters, and its bandwidth.

    ``J`` (m x k) and ``r`` (m) stack ``n_signals`` signals of equal length
    in order (signal by signal); scores at one sample are summed over them.
    The scores are prewhitened by a VAR(1) (Andrews and Monahan 1992, its
    singular values capped at 0.97), whose residuals get the Bartlett kernel
    and are recoloured: plain Newey-West under-covers badly for strongly
    autocorrelated residuals.
    """
    m, k = J.shape
    n = m // n_signals
    g = (J * r[:, None]).reshape(n_signals, n, k).sum(axis=0)
    A = np.linalg.lstsq(g[:-1], g[1:], rcond=None)[0].T  # g_t = A g_{t-1} + e_t
    u, sv, vt = np.linalg.svd(A)
    A = u @ np.diag(np.minimum(sv, 0.97)) @ vt
    e = g[1:] - g[:-1] @ A.T
    Se, L = _long_run(e)
    Inv = np.linalg.inv(np.eye(k) - A)
    S = Inv @ Se @ Inv.T * (n / (n - 1))
    B = np.linalg.pinv(J.T @ J)
    dof = max(m - k, 1)
    return B @ S @ B * (m / dof), L


def fixed_b_critical(b: float) -> float:
    """Two-sided 95 % critical value of a Bartlett-kernel HAC t statistic at
    bandwidth ratio ``b = L / n`` (Kiefer and Vogelsang 2005, fixed-b
    asymptotics: the normal 1.96 is too small when L is a fair share of n)."""
    return 1.96 + 2.9694 * b + 0.4160 * b**2 - 0.5324 * b**3


#: Residual RMS below this fraction of a signal's range is an exact fit (noise-free
#: data: what is left is the integrator's error, not a model's).
EXACT = 1e-5


def analyse(Jz, r, signals, order, inputs, spans) -> tuple[dict, np.ndarray | None]:
    """Residual analysis of a fit and, if the residuals are not white, the HAC
    covariance in the (scaled) parameters of ``Jz``.

    ``r`` and ``Jz`` stack ``signals`` (each ``len(order)`` rows, weighted);
    ``order`` puts one signal's rows in time (or curve) order; ``inputs`` are
    the inputs in that order; ``spans`` the weights' signal ranges.
    """
    n = len(order)
    rows = np.concatenate([k * n + np.asarray(order) for k in range(len(signals))])
    r, Jz = r[rows], Jz[rows]
    w = math.sqrt(n * len(signals))  # the fit's weights: span * sqrt(total points)
    resid = {s: r[k * n : (k + 1) * n] * spans[s] * w for k, s in enumerate(signals)}
    ra = residual_analysis(resid, inputs)
    rel = max(ra["signals"][s]["rms"] / spans[s] for s in signals)
    ra["exact"] = bool(rel < EXACT)
    ra["covariance"] = "gauss-newton"
    if ra["exact"] or ra["white"]:
        return ra, None
    cov, L = hac_covariance(Jz, r, len(signals))
    ra["covariance"] = "hac"
    ra["hac_bandwidth"] = L
    ra["hac_critical_value"] = fixed_b_critical(L / n)
    return ra, cov


def residual_messages(ra: dict, sd_gn: dict, sd: dict, names) -> list[str]:
    """Plain statements of what the residual analysis found (empty if white)."""
    if ra["exact"]:
        return []
    out = []
    for s, a in ra["signals"].items():
        if a["white"]:
            continue
        lb = a["ljung_box"]
        worst = max(a["cross_correlation"].items(), key=lambda kv: kv[1]["max"] / kv[1]["bound"],
                    default=None)  # fmt: skip
        xc = ""
        if worst is not None and worst[1]["max"] > worst[1]["bound"]:
            n, v = worst
            xc = f"; correlated with {n} at lag {v['lag']} ({v['max']:.2g} > {v['bound']:.2g})"
        out.append(
            f"residuals of {s} are not white (Ljung-Box p = {lb['p']:.2g} on {lb['lags']} lags, "
            f"lag-1 autocorrelation {lb['acf1']:.2f}{xc}): model error or coloured noise"
        )
    if ra["covariance"] == "hac":
        wid = ", ".join(f"{n} x{sd[n] / sd_gn[n]:.2g}" for n in names if sd_gn[n] > 0)
        out.append(
            f"the intervals use a HAC (Newey-West, bandwidth {ra['hac_bandwidth']}) covariance, "
            f"wider than the Gauss-Newton ones: {wid}"
        )
    for s, a in ra["signals"].items():
        if a["rms_to_noise"] > MODEL_ERROR_RATIO:
            out.append(
                f"model error dominates the residuals of {s} (RMS {a['rms_to_noise']:.3g} x the "
                "noise level read from successive differences): the intervals say how well this "
                "model's parameters are determined, not how far they are from the physical values"
            )
    return out


def bound_flags(params: dict, ci: dict, metas, lohi, scale) -> tuple[dict, list[str]]:
    """Per parameter ``{at_bound, ci_crosses_bound}``, and messages for the crossings."""
    flags, out = {}, []
    for (nm, v), m, (lo, hi), sc in zip(params.items(), metas, lohi, scale, strict=True):
        tol = 1e-8 * max(abs(v), sc)
        a, b = ci[nm]
        plo, phi = m["lo"], m["hi"]
        cross = (a <= plo if m["lo_open"] else a < plo) or (b >= phi if m["hi_open"] else b > phi)
        flags[nm] = dict(at_bound=bool(abs(v - lo) <= tol or abs(v - hi) <= tol),
                         ci_crosses_bound=bool(cross))  # fmt: skip
        if cross:
            out.append(
                f"the 95 % interval of {nm} [{a:.4g}, {b:.4g}] crosses its physical range "
                f"[{plo:g}, {phi:g}] {m['unit']}: the data do not determine it there (the "
                "symmetric interval is not valid beyond the bound)"
            )
    return flags, out
