"""Honest uncertainty: residual analysis, HAC widening, and Monte Carlo coverage.

A 95 % interval must cover the truth in about 95 % of repeated experiments:
with 200 fits the binomial standard deviation is 1.5 %, so 92-98 % is two
of them each way; an interval twice too wide covers ~100 % and fails, one
half too narrow ~68 % and fails.
"""

import json
import warnings

import numpy as np
import pytest

import ehsvctl
from ehsvctl.io import jsonable
from ehsvctl.twin import IdentifiabilityWarning, MapData, ModelErrorWarning, SeriesData, fit
from ehsvctl.twin.uncertainty import cross_correlation, ljung_box

N_FITS = 200
TRUE_MAP = dict(gpq=5e11, clk=4e-13)
SMALL_MAP = MapData.from_law(
    ehsvctl.valve("C5", **TRUE_MAP),
    xs=np.linspace(-3e-4, 3e-4, 25),
    q=[-2e-5, 0.0, 2e-5],
    psr=[12e6, 20e6],
)


def _map_noise(rng, rho):
    """1 % noise, AR(1) with coefficient rho along the map's curves."""
    e = rng.standard_normal(len(SMALL_MAP))
    for k in range(1, e.size):
        e[k] = rho * e[k - 1] + np.sqrt(1 - rho**2) * e[k]
    out = np.empty_like(e)
    out[np.lexsort((SMALL_MAP.xs, SMALL_MAP.q, SMALL_MAP.psr))] = e
    return 0.01 * np.max(np.abs(SMALL_MAP.p12)) * out


def _coverage(fits, truth):
    cover = {k: np.mean([f.ci_[k][0] < v < f.ci_[k][1] for f in fits]) for k, v in truth.items()}
    gn = {
        k: np.mean([abs(f.params_[k] - v) < 1.97 * f.sd_gauss_newton_[k] for f in fits])
        for k, v in truth.items()
    }
    return cover, gn


def _map_fits(rho, seed=0):
    rng = np.random.default_rng(seed)
    d = SMALL_MAP
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)  # judged below
        warnings.simplefilter("ignore", ModelErrorWarning)
        for _ in range(N_FITS):
            noisy = MapData(d.xs, d.q, d.psr, d.p12 + _map_noise(rng, rho))
            out.append(fit(noisy, "C5", ["gpq", "clk"]))
    return out


def test_map_intervals_cover_at_their_level():
    """White noise: 95 % intervals cover the truth in 92-98 % of 200 fits."""
    fits = _map_fits(0.0)
    cover, _ = _coverage(fits, TRUE_MAP)
    for k, c in cover.items():
        assert 0.92 <= c <= 0.98, (k, c)
    # white residuals keep the Gauss-Newton intervals (the whiteness tests run at 1 %)
    assert np.mean([f.residual_analysis_["covariance"] == "hac" for f in fits]) < 0.08


@pytest.mark.slow
def test_coloured_noise_widens_the_intervals():
    """AR(1) noise (0.8 between neighbouring points): the Gauss-Newton intervals
    cover 55-65 %; the residual tests catch it and the prewhitened HAC
    intervals cover about 90 % (measured 91 % and 95.5 %)."""
    fits = _map_fits(0.8)
    cover, gn = _coverage(fits, TRUE_MAP)
    assert all(f.residual_analysis_["covariance"] == "hac" for f in fits)
    for k in TRUE_MAP:
        assert gn[k] < 0.75, (k, gn[k])
        assert 0.88 <= cover[k] <= 0.99, (k, cover[k])


TRUE_SERIES = dict(gpq=6e11, clk=8e-13)
SHORT = ehsvctl.Scenario(
    com=[(0.0, 0.0), (0.01, 0.004), (0.08, -0.002)],
    load=[(0.0, 0.0), (0.05, 8e3)],
    psr=[(0.0, 20e6), (0.11, 14e6)],
    t_end=0.16,
)


@pytest.mark.slow
def test_series_intervals_cover_at_their_level():
    """200 fits of a short C5 record (x and x_S, 1 % noise, held inputs); the
    graph is built once and reused for every noise draw."""
    res = ehsvctl.EHA("C5", valve_params=TRUE_SERIES).simulate(
        SHORT, dt=1e-3, rtol=1e-10, atol=1e-12
    )
    fits = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        warnings.simplefilter("ignore", ModelErrorWarning)
        for i in range(N_FITS):
            d = SeriesData.from_result(res, signals=("x", "xs"), noise=0.01, seed=i, hold="all")
            fits.append(fit(d, "C5", ["gpq", "clk"]))
    cover, _ = _coverage(fits, TRUE_SERIES)
    for k, c in cover.items():
        assert 0.92 <= c <= 0.98, (k, c)


def test_model_error_is_said_plainly(tmp_path):
    """C5 fitted to HF's load-flow map: the residual is the laws' difference, smooth
    along each curve; the fit says so, widens, and flags C_Lk's interval."""
    hf = MapData.load_flow("HF", xs=np.linspace(-3e-4, 3e-4, 31), psr=[12e6, 20e6])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        f = fit(hf, "C5", ["gpq", "clk"], space="flow")
    by = {c: [str(w.message) for w in rec if w.category is c]
          for c in (ModelErrorWarning, IdentifiabilityWarning)}  # fmt: skip
    # the residual findings are model error, apart from identifiability (a caller filters them)
    assert any("not white" in m for m in by[ModelErrorWarning])
    assert any("model error dominates" in m for m in by[ModelErrorWarning])
    assert not any("white" in m or "model error" in m for m in by[IdentifiabilityWarning])
    assert sorted(sum(by.values(), [])) == sorted(f.warnings_)
    ra = f.residual_analysis_
    assert not ra["white"] and ra["model_error"] and ra["covariance"] == "hac"
    q = ra["signals"]["q"]
    assert q["ljung_box"]["p"] < 1e-6 and q["rms_to_noise"] > 2
    assert f.stderr_["gpq"] > 2 * f.sd_gauss_newton_["gpq"]
    text = " ".join(f.warnings_)
    assert "model error dominates the residuals of q" in text and "HAC" in text
    rec = json.loads(json.dumps(jsonable(f.to_dict())))
    assert rec["residual_analysis"]["covariance"] == "hac"
    assert set(rec["flags"]) == {"gpq", "clk"}
    if rec["ci"]["clk"][0] < 0:
        assert rec["flags"]["clk"]["ci_crosses_bound"]
        assert any("crosses its physical range" in m for m in by[IdentifiabilityWarning])


def test_ljung_box_and_cross_correlation_by_hand():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(400)
    c = np.correlate(r - r.mean(), r - r.mean(), "full")[399:] / np.sum((r - r.mean()) ** 2)
    q = 400 * 402 * sum(c[k] ** 2 / (400 - k) for k in range(1, 11))
    lb = ljung_box(r, 10)
    assert lb["q"] == pytest.approx(q, rel=1e-12) and lb["p"] > 0.01
    ar = r.copy()
    for k in range(1, ar.size):
        ar[k] += 0.5 * ar[k - 1]
    assert ljung_box(ar, 10)["p"] < 1e-10
    u = np.sin(np.arange(400) / 10.0)
    assert cross_correlation(r, u)["max"] < cross_correlation(r, u)["bound"]
    lagged = np.roll(u, 3) + 0.1 * r  # r follows u three samples late
    xc = cross_correlation(lagged, u)
    assert xc["lag"] == 3 and xc["max"] > 0.9
