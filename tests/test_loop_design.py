"""The default `tune` result on the physical (compressible) actuator (issue 8).

Done when: the default controller, applied to the compressible model, holds
GM >= 6 dB and PM >= 45 deg for C5 and HF at mid-stroke and near an end stop,
nominal and 2/3 of nominal bulk modulus, holding and moving at +-50 mm/s,
loads from -5 to +5 kN; its nonlinear compressible step decays.  The margins
are checked here on the EHA's own linearisation (``loop_transfer`` of an EHA
carrying the tuned kp, k_pf, w_pf: the pressure-feedback filter is part of
its graph), independently of the tuner's plant-plus-controller algebra; the
actuator-input loop is composed from the plant.
"""

import itertools

import numpy as np
import pytest

import ehsvctl
from ehsvctl.linear import loop_metrics, loop_transfer, trim
from ehsvctl.linear.plant import actuator_plant
from ehsvctl.linear.structured import Controller, input_margins
from ehsvctl.linear.tune import Envelope, tune_gain
from ehsvctl.linear.verify import step_run

GM, PM = 6.0, 45.0
OLD_RIGID_GAIN = 7.264  # A/m: the first version's default tune (rigid oil)


@pytest.fixture(scope="module")
def default_tune():
    return tune_gain()  # defaults: compressible plant, P + pressure feedback, verification


def _done_when_points():
    p = ehsvctl.EHAParams()
    for model, com, bf, v, load in itertools.product(
        ("C5", "HF"), (0.0, 0.9 * p.x_max), (1.0, 2.0 / 3.0), (-0.05, 0.0, 0.05), (-5e3, 0.0, 5e3)
    ):
        yield model, com, bf * p.beta, v, load


def _margins_at(params):
    """Per Done-when point: (where, position-loop metrics, input-loop margins)."""
    out = []
    ehas = {}
    for model, com, beta, v, load in _done_when_points():
        key = (model, beta)
        if key not in ehas:
            ehas[key] = ehsvctl.EHA(model, params=params.replace(compressible=True, beta=beta))
        eha = ehas[key]
        op = trim(eha, com=com, load=load, psr=20e6, v=v)
        m = loop_metrics(loop_transfer(eha, op, warn=False))
        c = Controller(params.kp, params.k_pf, params.w_pf)
        G = actuator_plant(eha, op)
        gu, pu = input_margins(c.input_loop(G))
        if params.k_pf:  # the pressure loop, broken at the feedback, counts too
            gp, pp = input_margins(c.pressure_loop(G))
            gu, pu = min(gu, gp), min(pu, pp)
        out.append(((model, com, beta, v, load), m, gu, pu))
    return out


def test_default_tune_holds_the_specs_on_the_compressible_plant_at_every_done_when_point(
    default_tune,
):
    res = default_tune
    assert res.plant == "compressible" and res.controller["k_pf"] > 0
    rows = _margins_at(res.params)
    assert len(rows) == 72
    bad = [
        w
        for w, m, gu, pu in rows
        if not (
            m.stable
            and m.gm_db >= GM - 1e-6
            and m.pm_deg >= PM - 1e-6
            and gu >= GM - 1e-6
            and pu >= PM - 1e-6
        )
    ]
    assert not bad, bad


def test_the_first_versions_rigid_gain_fails_on_the_compressible_plant():
    """7.264 A/m (P only, tuned on rigid oil) misses the specs on the compressible
    plant: the same check as above fails, and the loop is even unstable somewhere."""
    rows = _margins_at(ehsvctl.EHAParams(kp=OLD_RIGID_GAIN))
    assert any(m.gm_db < GM or m.pm_deg < PM for _w, m, _gu, _pu in rows)
    assert any(not m.stable for _w, m, _gu, _pu in rows)


def test_tuned_rows_meet_the_specs_and_pressure_feedback_pays(default_tune):
    res = default_tune
    df = res.to_pandas()
    assert len(df) == len(Envelope())
    for k in ("gm_db", "gm_u_db", "gm_p_db"):
        assert (df[k] >= GM - 1e-6).all()
    for k in ("pm_deg", "pm_u_deg", "pm_p_deg"):
        assert (df[k] >= PM - 1e-6).all()
    assert df["stable"].all() and (df["disk_margin"] > 0).all()
    # some spec binds somewhere (the search walks up to the edge of the feasible set)
    slack = [
        min(
            r["gm_db"] - GM,
            r["pm_deg"] - PM,
            r["gm_u_db"] - GM,
            r["pm_u_deg"] - PM,
            r["gm_p_db"] - GM,
            r["pm_p_deg"] - PM,
        )
        for r in res.points
    ]
    assert min(slack) < 0.3
    # issue 8 goal: at least twice the P-only worst-case bandwidth at the same specs
    assert df["bandwidth"].min() >= 2.0 * res.p_only["worst_bandwidth"]
    # the P-only design obeys the textbook bound K_v < 2 zeta_h w_h where it binds
    pb = res.p_only["binding"]
    assert pb["kv"] < pb["kv_bound"] * 1.5 and np.isfinite(pb["wh"])
    d = res.to_dict()
    assert set(d["params"]) == {"kp", "k_pf", "w_pf"} and d["params"]["kp"] == res.gain


def test_hydraulic_mode_is_read_at_every_point(default_tune):
    df = default_tune.to_pandas()
    assert (df["wh"] > 150).all() and (df["wh"] < 600).all()  # 25-95 Hz oil-spring modes
    assert (df["zeta_h"] > 0).all() and (df["zeta_h"] < 1).all()
    # softer oil, lower mode: w_h ~ sqrt(beta)
    mid = df[(df.com == 0) & (df.v == 0) & (df.load_fraction == 0) & (df.model == "C5")]
    ratio = mid.groupby("beta_fraction")["wh"].mean()
    assert ratio[2 / 3] / ratio[1.0] == pytest.approx(np.sqrt(2 / 3), rel=0.02)


def test_nonlinear_compressible_steps_decay_at_the_tuned_gains(default_tune):
    for model, v in default_tune.verification.items():
        for run in ("small_step", "large_step"):
            assert "error" not in v[run], (model, run)
            assert v[run]["decay"]["decays"], (model, run, v[run]["decay"])
        assert v["seed"]["last_step_decay"]["decays"], model
        assert v["seed"]["tracking_nrmse"] < 25.0  # 20.6 / 18.7 % measured


def test_the_rigid_gain_grows_an_oscillation_on_the_compressible_actuator():
    """What the decay check must catch: 7.264 A/m, C5, 0.1 mm step."""
    eha = ehsvctl.EHA("C5", compressible=True, kp=OLD_RIGID_GAIN)
    r = step_run(eha, 1e-4, 0.4)
    assert r["decay"]["oscillating"] and not r["decay"]["decays"]
    assert r["decay"]["decay_rate"] < 0  # the envelope grows


def test_sine_dwell_agrees_with_the_linear_model_at_the_tuned_gains(default_tune):
    for model, v in default_tune.verification.items():
        sd = v["sine_dwell"]
        assert len(sd["omega"]) >= 3
        assert sd["max_db"] <= 1.0 and sd["max_deg"] <= 5.0, (model, sd)


def test_rigid_plant_is_asked_for_by_name_and_allows_a_higher_gain():
    env = Envelope(psr=(20e6,), models=("C5",), beta=(1.0,))
    rigid = tune_gain(envelope=env, plant="rigid", pressure_feedback=False, verify=False)
    comp = tune_gain(envelope=env, pressure_feedback=False, verify=False)
    assert rigid.plant == "rigid" and comp.plant == "compressible"
    assert rigid.gain > 2 * comp.gain  # the oil spring is what limits the real loop
    assert all(np.isnan(r["wh"]) for r in rigid.points)
