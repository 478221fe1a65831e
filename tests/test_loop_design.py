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
import sys

import control as ct
import numpy as np
import pytest
from _slycot import has_slycot, no_slycot, slycot_mode  # noqa: F401 (fixture)

import ehsvctl
from ehsvctl.linear import loop_metrics, loop_transfer, trim
from ehsvctl.linear.plant import actuator_plant
from ehsvctl.linear.structured import Controller, input_margins
from ehsvctl.linear.tune import Envelope, tune_gain
from ehsvctl.linear.verify import step_run

GM, PM = 6.0, 45.0
OLD_RIGID_GAIN = 7.264  # A/m: the first version's default tune (rigid oil)


# default_tune (tests/conftest.py): tune_gain() with its defaults (compressible plant,
# P + pressure feedback, verification), built once per session for this file and
# tests/test_oracles.py


def _done_when_points():
    p = ehsvctl.EHAParams()
    for model, com, bf, v, load in itertools.product(
        ("C5", "HF"), (0.0, 0.9 * p.x_max), (1.0, 2.0 / 3.0), (-0.05, 0.0, 0.05), (-5e3, 0.0, 5e3)
    ):
        yield model, com, bf * p.beta, v, load


_ROWS: dict = {}


def _margins_at(params):
    """Per Done-when point: (where, position-loop metrics, input-loop margins).
    Read once per parameter set and python-control code path (slycot blocked by
    ``no_slycot`` or not): the default-mode tests below share the rows."""
    key = (params, sys.modules.get("slycot", "") is None)
    if key not in _ROWS:
        _ROWS[key] = _read_margins(params)
    return _ROWS[key]


def _read_margins(params):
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


@pytest.mark.usefixtures("slycot_mode")
def test_default_controller_margins_are_the_same_with_and_without_slycot(default_tune):
    """The Done-when margins of the tuned controller, read on the EHA's own
    linearisation, hold in both of python-control's code paths."""
    rows = _margins_at(default_tune.params)
    assert all(np.isfinite(m.gm_db) and np.isfinite(m.pm_deg) for _w, m, _gu, _pu in rows)
    assert all(
        m.stable and m.gm_db >= GM - 1e-6 and m.pm_deg >= PM - 1e-6 for _w, m, _g, _p in rows
    )


def _c5_hold():
    eha = ehsvctl.EHA("C5", params=ehsvctl.EHAParams(compressible=True))
    return loop_transfer(eha, trim(eha, com=0.0, load=0.0, psr=20e6), warn=False)


def _physical(L):
    from ehsvctl.linear.linearize import physical_units

    return physical_units(L)


def test_c5_hold_margins_are_the_same_with_and_without_slycot():
    """Issue 25 Done when: loop_metrics on the compressible C5 hold, slycot or not,
    within 0.01 dB / 0.01 deg; both equal an independent reading of the margins off
    the frequency response (brentq on the phase and gain crossings of L(jw))."""
    from ehsvctl.linear.analysis import modal_response

    L = _c5_hold()
    with no_slycot():
        m0 = loop_metrics(L)
        m_phys = loop_metrics(_physical(L))  # SciPy's ss2tf copes with physical units
    assert np.isfinite(m0.gm_db) and np.isfinite(m0.pm_deg) and 0 < m0.gm_db < 60
    assert abs(m_phys.gm_db - m0.gm_db) < 0.01 and abs(m_phys.pm_deg - m0.pm_deg) < 0.01
    # the frequency response alone (no polynomial): the phase crossover and |L| there
    from scipy.optimize import brentq

    H = modal_response(L)
    ph = lambda w: np.degrees(np.angle(H(np.array([1j * w]))[0])) % 360.0 - 180.0
    mag = lambda w: abs(H(np.array([1j * w]))[0]) - 1.0
    w = np.logspace(0, 4, 2000)
    a = np.abs(H(1j * w))
    k = int(np.nonzero(a < 1.0)[0][0])
    wc = brentq(mag, w[k - 1], w[k])
    assert 180.0 + np.degrees(np.angle(H(np.array([1j * wc]))[0])) == pytest.approx(
        m0.pm_deg, abs=1e-6
    )
    ang = np.unwrap(np.angle(H(1j * w)))
    j = int(np.nonzero(ang < -np.pi)[0][0])
    w180 = brentq(lambda x: ph(x) if x > w[j - 1] else ph(x), w[j - 1], w[j])
    gm_db = -20 * np.log10(abs(H(np.array([1j * w180]))[0]))
    assert gm_db == pytest.approx(m0.gm_db, abs=1e-6)
    if not has_slycot():
        pytest.skip("slycot is not installed: the slycot half cannot run")
    m1 = loop_metrics(L)
    assert abs(m1.gm_db - m0.gm_db) < 0.01 and abs(m1.pm_deg - m0.pm_deg) < 0.01
    assert m1.wcg == pytest.approx(m0.wcg, rel=1e-6) and m1.wcp == pytest.approx(m0.wcp, rel=1e-6)


@pytest.mark.usefixtures("slycot_mode")
def test_tf_and_root_locus_are_the_loop_with_and_without_slycot():
    """control.tf of the linearisation is L itself (on the frequency response), and
    the root locus is the closed-loop eigenvalues of k L, in both code paths."""
    L = _c5_hold()
    w = np.logspace(0, 3.5, 30)
    Ltf = ct.tf(L)
    np.testing.assert_allclose(Ltf(1j * w), L(1j * w), rtol=1e-6)
    A, B, C = (np.asarray(M, float) for M in (L.A, L.B, L.C))
    gains = np.array([0.5, 1.0, 2.0])
    rl = ct.root_locus_map(L, gains)
    eigs = [np.linalg.eigvals(A - k * B @ C) for k in gains]
    for row, eig in zip(rl.loci, eigs, strict=True):
        got = np.sort_complex(np.asarray(row)[np.isfinite(row)])
        if len(got) < len(eig):
            # a minimal realisation (slycot) drops the modes no gain moves: at a
            # mid-stroke hold the mean chamber pressure, invisible in x_J
            fixed = [all(np.min(np.abs(o - e)) <= 1e-9 * abs(e) for o in eigs) for e in eig]
            eig = eig[~np.asarray(fixed)]
        want = np.sort_complex(eig)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.abs(want).max())


def test_no_slycot_really_hides_slycot():
    """The switch the two-way tests rely on: inside no_slycot, python-control's
    slycot imports fail and its check says False; after it, all is back."""
    from control.exception import slycot_check

    before = has_slycot()
    with no_slycot():
        with pytest.raises(ImportError):
            from slycot import tb04ad  # noqa: F401
        assert not slycot_check()
    assert has_slycot() == before


@pytest.mark.usefixtures("slycot_mode")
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
    mid = df[(df.x == 0) & (df.v == 0) & (df.load_fraction == 0) & (df.model == "C5")]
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
    # the envelope grows into a limit cycle 16 times the step (its tail no longer grows)
    assert r["decay"]["tail_ptp"] > 10 * 1e-4


def test_sine_dwell_agrees_with_the_linear_model_at_the_tuned_gains(default_tune):
    for model, v in default_tune.verification.items():
        sd = v["sine_dwell"]
        assert len(sd["omega"]) >= 3
        assert sd["max_db"] <= 1.0 and sd["max_deg"] <= 5.0, (model, sd)


def test_the_tuner_chooses_the_same_controller_with_and_without_slycot():
    """A reduced envelope tuned in both code paths: the same controller."""
    env = Envelope(psr=(20e6,), models=("C5",), load=(0.0, 0.5), velocity=(0.0,))
    with no_slycot():
        a = tune_gain(envelope=env, verify=False)
    if not has_slycot():
        pytest.skip("slycot is not installed: the slycot half cannot run")
    b = tune_gain(envelope=env, verify=False)
    for k in ("kp", "k_pf", "w_pf"):
        assert b.controller[k] == pytest.approx(a.controller[k], rel=1e-9), k
    for ra, rb in zip(a.points, b.points, strict=True):
        assert rb["gm_db"] == pytest.approx(ra["gm_db"], abs=0.01)
        assert rb["pm_deg"] == pytest.approx(ra["pm_deg"], abs=0.01)


def test_rigid_plant_is_asked_for_by_name_and_allows_a_higher_gain():
    env = Envelope(psr=(20e6,), models=("C5",), beta=(1.0,))
    rigid = tune_gain(envelope=env, plant="rigid", pressure_feedback=False, verify=False)
    comp = tune_gain(envelope=env, pressure_feedback=False, verify=False)
    assert rigid.plant == "rigid" and comp.plant == "compressible"
    assert rigid.gain > 2 * comp.gain  # the oil spring is what limits the real loop
    assert all(np.isnan(r["wh"]) for r in rigid.points)


def test_every_row_is_where_the_tuned_actuator_holds_its_command(default_tune):
    """Issue 25 item 4, checked on the EHA's own graph (pressure-feedback filter
    included): the tuned actuator given a row's command holds the jack at the row's
    x, and its loop there has the row's margins; the command differs from x_J."""
    res = default_tune
    p = res.params
    assert p.compressible is True and p.kp == res.gain  # the design names its plant
    picks = [
        j
        for j, r in enumerate(res.points)
        if r["v"] != 0 and r["x"] != 0 and r["load_fraction"] != 0 and r["psr"] == 20e6
    ][::3] + [res.binding_index]
    assert len(picks) >= 4
    for j in picks:
        r = res.points[j]
        eha = ehsvctl.EHA(r["model"], params=p.replace(beta=r["beta"]))
        op = trim(eha, com=r["com"], load=r["load"], psr=r["psr"], v=r["v"])
        assert op.outputs["x"] == pytest.approx(r["x"], abs=1e-9)
        assert abs(r["com"] - r["x"]) > 1e-5  # a moving, loaded point lags
        m = loop_metrics(loop_transfer(eha, op, warn=False))
        assert m.gm_db == pytest.approx(r["gm_db"], abs=1e-5), r
        assert m.pm_deg == pytest.approx(r["pm_deg"], abs=1e-5), r


def test_trim_at_a_jack_position_is_independent_of_the_gain():
    """trim(x=...) solves for the command; every state but the command is the same
    for any kp (hence one plant per point for every candidate controller)."""
    ops = []
    for kp in (0.5, 2.0, 6.0):
        eha = ehsvctl.EHA("HF", params=ehsvctl.EHAParams(compressible=True, kp=kp))
        ops.append(trim(eha, x=0.03, load=-4000.0, psr=12e6, v=0.04))
    for op in ops:
        assert op.outputs["x"] == pytest.approx(0.03, abs=1e-12)
        np.testing.assert_allclose(op.x_scaled, ops[0].x_scaled, rtol=1e-9, atol=1e-12)
    # err = u0 / kp: the command's offset scales with 1/kp
    e = [op.com - op.outputs["x"] for op in ops]
    assert e[0] * 0.5 == pytest.approx(e[1] * 2.0, rel=1e-6) == e[2] * 6.0
    with pytest.raises(ValueError, match="not both"):
        trim(ehsvctl.EHA("C5"), com=0.0, x=0.0)
    with pytest.raises(ValueError, match="outside the stroke"):
        trim(ehsvctl.EHA("C5"), x=1.0)


def test_search_bounds_that_bind_are_reported():
    env = Envelope(psr=(20e6,), models=("C5",), load=(0.0, 0.5), velocity=(0.0,))
    res = tune_gain(envelope=env, verify=False, corner_range=(40.0, 40.0))
    assert res.controller["k_pf"] > 0 and res.controller["w_pf"] == pytest.approx(40.0)
    assert any(w.startswith("w_pf = 40 rad/s is on the lower end") for w in res.at_bounds)
    assert res.to_dict()["at_bounds"] == list(res.at_bounds)


def test_hf_presets_repeat_the_hf_points_per_geometry():
    env = Envelope(psr=(20e6,), models=("HF",), load=(0.0,), velocity=(0.0, 0.05))
    res = tune_gain(
        envelope=env, verify=False, pressure_feedback=False, hf_presets=("seed", "near-zero-lap")
    )
    presets = [r["preset"] for r in res.points]
    assert presets.count("seed") == presets.count("near-zero-lap") == len(presets) // 2 == 8
    # different valves, different plants: the null flow gain sets the hold points' loop
    by = {(r["preset"], r["x"], r["v"], r["beta_fraction"]): r for r in res.points}
    assert any(
        abs(by[("seed", *k[1:])]["kv"] - r["kv"]) > 0.1 * r["kv"]
        for k, r in by.items()
        if k[0] == "near-zero-lap"
    )
    with pytest.raises(ValueError, match="allowed: seed"):
        tune_gain(envelope=env, verify=False, hf_presets=("nope",))
