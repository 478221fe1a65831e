"""Issue 8's Done-when, checked outside the tuner's own code path.

The default ``ehsvctl tune`` is run as a user runs it (``--json --save FILE``),
the saved ``[eha]`` TOML is read back, and the compressible EHA it describes is
trimmed and linearised (CasADi AD, the pressure-feedback filter in its graph)
at every Done-when point: mid-stroke and 5 mm from either end stop, nominal and
2/3 nominal bulk modulus, holding and moving at +-50 mm/s, loads -5 .. +5 kN
(20 MPa).  The margins come from python-control directly:

* the position loop L = x_J / err of the EHA's own open loop: ``control.margin``,
  ``control.disk_margins`` and the closed loop's poles;
* the actuator-input loop (broken at the servo command), composed with
  python-control arithmetic from the P-only twin's linearisation (outputs x_J,
  P12) and the controller written out here: L_u = kp G_x + k_pf s/(s + w_pf) G_p;
* the pressure loop (broken at the feedback), HP G_p / (1 + kp G_x), read by
  ``control.stability_margins`` on its frequency response, every crossing
  (its high-pass leads the phase, and python-control's lag-only PM reads a
  leading crossing as negative, so the angle to -1 is |pm|).

The tuner's plant (``actuator_plant``), ``Controller`` and margin code are not
used.  The same check fails on the first version's 7.264 A/m.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json

import control as ct
import numpy as np
import pytest

import ehsvctl
from ehsvctl.cli import run as cli_run

GM_DB, PM_DEG = 6.0, 45.0
OLD_RIGID_GAIN = 7.264  # A/m: the first version's default tune (P only, rigid oil)
PSR = 20e6
LOADS = (-5e3, 0.0, 5e3)  # N
VELOCITIES = (-0.05, 0.0, 0.05)  # m/s
BETAS = (1.0, 2.0 / 3.0)  # of nominal
W = np.logspace(-2, 5, 600)  # rad/s, margins read on frequency responses
ONE = ct.ss([], [], [], [[1.0]])


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(params read back from ``tune --save``, the ``--json`` record)."""
    path = tmp_path_factory.mktemp("tuned") / "tuned.toml"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli_run(["tune", "--json", "--save", str(path), "--no-verify", "--no-progress"])
    assert code == 0
    record = json.loads(buf.getvalue())
    params = ehsvctl.EHAParams.from_toml(path)
    assert {k: getattr(params, k) for k in record["params"]} == record["params"]
    return params, record


def _points(p: ehsvctl.EHAParams):
    stroke = 0.9 * p.x_max  # 5 mm from each end stop at the default 50 mm half stroke
    return itertools.product((-stroke, 0.0, stroke), BETAS, VELOCITIES, LOADS)


def _pm_any_side(pms) -> float:
    return min((abs(float(p)) for p in pms), default=np.inf)


def _gm_any_side(gms) -> float:
    return min((abs(20 * np.log10(float(g))) for g in gms), default=np.inf)


def _check(params: ehsvctl.EHAParams, model: str, *, full: bool = True) -> list[dict]:
    rows = []
    for com, bf, v, load in _points(params):
        p = params.replace(compressible=True, beta=bf * params.beta)
        eha = ehsvctl.EHA(model, params=p)
        op = ehsvctl.trim(eha, com=com, load=load, psr=PSR, v=v)
        r = dict(model=model, com=com, beta=bf, v=v, load=load)
        L = ehsvctl.linearize(eha, op, loop="open", outputs=["x"], warn=False)[0, 0]
        gm, pm, _wcg, _wcp = ct.margin(L)
        r["gm_db"], r["pm_deg"] = 20 * np.log10(gm), pm
        closed = ehsvctl.linearize(eha, op, loop="closed", warn=False)
        r["stable"] = bool(np.all(np.linalg.eigvals(closed.A).real < 0))
        r["stable_L"] = bool(np.all(ct.feedback(L, 1).poles().real < 0))
        if full:
            alpha, dgm, dpm = _disk_margins(L)
            r["disk_margin"], r["disk_gm_db"], r["disk_pm_deg"] = float(alpha), dgm, dpm
            # the actuator seen by the servo command: P-only twin, open loop / kp
            twin = ehsvctl.EHA(model, params=p.replace(k_pf=0.0))
            top = ehsvctl.trim(twin, com=com, load=load, psr=PSR, v=v)
            S = ehsvctl.linearize(twin, top, loop="open", outputs=["x", "p12"], warn=False)
            gx, gp = S["x", "err"] / p.kp, S["p12", "err"] / p.kp
            hp = ct.ss(ct.tf([p.k_pf, 0.0], [1.0, p.w_pf]))
            gm_u, pm_u, _, _ = ct.margin(p.kp * gx + hp * gp)
            r["gm_u_db"], r["pm_u_deg"] = 20 * np.log10(gm_u), pm_u
            if p.k_pf:
                Lp = ct.frd(hp * gp * ct.feedback(ONE, p.kp * gx), W)
                gms, pms, *_ = ct.stability_margins(Lp, returnall=True)
                r["gm_p_db"], r["pm_p_deg"] = _gm_any_side(gms), _pm_any_side(pms)
        rows.append(r)
    return rows


def _disk_margins(L):
    """``control.disk_margins`` on W, refined on a fine grid around its minimum."""
    alphas = ct.disk_margins(L, W, returnall=True)[0]
    k = int(np.argmin(alphas))
    fine = np.geomspace(W[max(k - 1, 0)], W[min(k + 1, W.size - 1)], 200)
    return ct.disk_margins(L, fine)


def _misses(rows: list[dict]) -> list[dict]:
    keys = [("gm_db", GM_DB), ("pm_deg", PM_DEG), ("gm_u_db", GM_DB), ("pm_u_deg", PM_DEG)]
    keys += [("gm_p_db", GM_DB), ("pm_p_deg", PM_DEG)]
    return [
        r
        for r in rows
        if not (r["stable"] and r["stable_L"])
        or any(k in r and not r[k] >= spec for k, spec in keys)
        or ("disk_margin" in r and not r["disk_margin"] > 0)
    ]


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_saved_default_tune_holds_gm_pm_at_every_done_when_point(saved, model):
    params, record = saved
    assert record["plant"] == "compressible" and params.k_pf > 0
    rows = _check(params, model)
    assert len(rows) == 54 and all("gm_p_db" in r for r in rows)
    assert not _misses(rows), _misses(rows)
    # the disk margin's simultaneous gain/phase bounds never exceed the classical ones
    for r in rows:
        assert r["disk_gm_db"] <= r["gm_db"] + 1e-6 and r["disk_pm_deg"] <= r["pm_deg"] + 1e-6


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_the_same_check_fails_on_the_first_versions_rigid_gain(model):
    rows = _check(ehsvctl.EHAParams(kp=OLD_RIGID_GAIN), model, full=False)
    bad = _misses(rows)
    assert len(bad) > len(rows) / 2
    assert any(not r["stable"] for r in bad)


def _step_windows(params: ehsvctl.EHAParams, model: str, height: float = 1e-4):
    """0.1 mm step on the nonlinear compressible EHA (the issue's experiment): per 0.1 s
    window after 0.1 s, (largest |x_J - Com|, peak-to-peak of x_J about its trend),
    both as fractions of the step."""
    eha = ehsvctl.EHA(model, params=params.replace(compressible=True))
    sc = ehsvctl.Scenario(
        com=((0.0, 0.0), (0.01, height)),
        load=((0.0, 0.0),),
        psr=((0.0, PSR),),
        t_end=0.5,
        x0=0.0,
    )
    r = eha.simulate(sc, dt=2.5e-4)
    t, x = r.t, np.asarray(r["x"])
    out = []
    for a in (0.1, 0.2, 0.3, 0.4):
        m = (t >= a) & (t < a + 0.1)
        trend = np.polyval(np.polyfit(t[m], x[m], 1), t[m])
        out.append((np.max(np.abs(x[m] - height)) / height, np.ptp(x[m] - trend) / height))
    return np.array(out)


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_nonlinear_compressible_step_decays_at_the_saved_gains(saved, model):
    """Envelope ratio between successive 0.1 s windows: C5 0.47/0.46/0.37, HF
    0.62/0.64/0.64 measured (decay rates ~8-10 and ~4.5 1/s; entrained-air chambers);
    what oscillates stays within 2.1 % of the step."""
    w = _step_windows(saved[0], model)
    ratio = w[1:, 0] / w[:-1, 0]
    assert np.all(ratio < 0.8), ratio
    assert np.all(w[:, 1] < 0.05), w[:, 1]


def test_the_rigid_gains_step_grows_on_the_compressible_c5():
    w = _step_windows(ehsvctl.EHAParams(kp=OLD_RIGID_GAIN), "C5")
    assert w[1, 0] > 1.5 * w[0, 0] and w[1, 1] > 1.0  # a limit cycle larger than the step


@pytest.mark.parametrize("model", ["C5", "HF"])
def test_sine_dwell_at_the_saved_gains_tells_the_compressible_plant_from_the_rigid_one(
    saved, model
):
    """The 1 dB / 5 deg agreement has teeth: the nonlinear compressible dwell (dry
    friction off, 10 um) matches its own linearisation at 0.5 w_h and w_h, and misses
    the rigid-oil linear model there (measured at w_h: C5 +5.3 dB / -48 deg, HF
    +18.9 dB / -76 deg: the resonance the rigid model leaves out)."""
    from ehsvctl.linear.plant import actuator_plant, hydraulic_mode

    p = saved[0].replace(f_static=0.0, f_dynamic=0.0)
    comp = ehsvctl.EHA(model, params=p.replace(compressible=True))
    rigid = ehsvctl.EHA(model, params=p.replace(compressible=False))
    op = ehsvctl.trim(comp, com=0.0, load=0.0, psr=PSR)
    wh, _ = hydraulic_mode(actuator_plant(comp, op), comp)
    omega = np.array([0.5 * wh, wh])
    h = ehsvctl.estimate_frequency_response(comp, op, omega, 1e-5).complex.ravel()

    def error(eha):
        sys = ehsvctl.linearize(eha, ehsvctl.trim(eha, com=0.0, load=0.0, psr=PSR), warn=False)
        G = sys[sys.output_labels.index("x"), sys.input_labels.index("com")]
        r = h / np.array([complex(G(1j * w)) for w in omega])
        return np.abs(20 * np.log10(np.abs(r))), np.abs(np.degrees(np.angle(r)))

    db, deg = error(comp)
    assert np.all(db <= 1.0) and np.all(deg <= 5.0), (db, deg)
    db, deg = error(rigid)
    assert db[-1] > 1.0 and deg[-1] > 5.0, (db, deg)
