"""Health terms of the EHA model and fault injection on the plant."""

import casadi as ca
import numpy as np
import pytest

import ehsvctl
from ehsvctl.twin import fixed_step as fs


# -- health terms of the model ----------------------------------------------------------------
def _open_loop_steady(eha, err=1e-3, t=0.2):
    m = eha.dae(loop="open")
    F = ca.integrator("F", "cvodes", m.dae_dict(), 0.0, np.array([t]), {})
    x0, _ = eha.initial_state()
    xf = np.asarray(F(x0=x0, u=[err, 0.0, 20e6])["xf"]).ravel() * m.x_scale
    return dict(zip(m.state_names, xf, strict=True))


def test_torque_motor_gain_and_null_bias_act_on_the_first_stage():
    p = ehsvctl.EHAParams()
    i = p.kp * 1e-3
    healthy = _open_loop_steady(ehsvctl.EHA("C5"))
    assert healthy["xs"] == pytest.approx(p.k_sv * i, rel=1e-6)
    weak = _open_loop_steady(ehsvctl.EHA("C5", tm_gain=0.5))
    assert weak["i_f"] == pytest.approx(0.5 * i, rel=1e-6)
    assert weak["xs"] == pytest.approx(0.5 * p.k_sv * i, rel=1e-6)
    biased = _open_loop_steady(ehsvctl.EHA("C5", i_null=-1e-3), err=0.0)
    assert biased["xs"] == pytest.approx(-p.k_sv * 1e-3, rel=1e-6)  # opens at zero current


def test_sensor_bias_moves_the_jack_by_minus_the_bias():
    sc = ehsvctl.Scenario(com=((0.0, 0.01),), load=((0.0, 0.0),), psr=((0.0, 20e6),), t_end=0.5)
    x_h = ehsvctl.EHA("C5").simulate(sc)["x"][-1]
    x_b = ehsvctl.EHA("C5", x_bias=1e-3).simulate(sc)["x"][-1]
    # the controller holds x + bias at the command: the true position is 1 mm short
    assert x_b - x_h == pytest.approx(-1e-3, abs=2e-5)


def test_current_driven_model_reproduces_the_closed_loop_from_its_current():
    eha, sc = ehsvctl.EHA("C5"), ehsvctl.seed_scenario()
    x0, _ = eha.initial_state()
    err = []
    for h in (2e-3, 1e-3):
        closed = fs.simulate_fixed(eha, sc, h)
        U = fs.input_samples(sc, closed.t)
        U[0] = closed["i"]  # feed the closed loop's own servo current, sampled
        _, out, _ = fs.run_fixed(eha, x0, U[:, :-1], h, loop="current")
        err.append(np.max(np.abs(out["x"] - closed["x"])))
    # the only difference is the sample-and-hold of the current: first order in h
    assert err[0] < 4e-4 and 1.7 < err[0] / err[1] < 2.3
    assert eha.dae("current").input_names == ("i", "load", "psr")
    with pytest.raises(ValueError, match="allowed: 'closed', 'open' or 'current'"):
        eha.dae("cascade")


# -- fault specifications ------------------------------------------------------------------------
def test_fault_parse_and_bad_input():
    from ehsvctl.twin.faults import Fault, check_onsets, parse_faults

    f = Fault.parse(" tm_gain : 0.5 @ 0.3 ")
    assert (f.name, f.severity, f.onset) == ("tm_gain", 0.5, 0.3) and str(f) == "tm_gain:0.5@0.3"
    assert parse_faults([{"name": "leakage", "severity": 3}])[0].onset == 0.0
    for text, msg in (
        ("stuck:1@0.1", "unknown fault 'stuck'; allowed: leakage, friction"),
        ("tm_gain:0@0.1", r"severity=0.0 is out of range; allowed range \(0, 1\]"),
        ("leakage:0.5@0.1", r"allowed range \[1, 30\]"),
        ("sensor_bias:0.1@0.1", r"allowed range \[-0.01, 0.01\] m"),
        ("tm_gain:0.5", "NAME:SEVERITY@ONSET"),
        ("tm_gain:half@0.1", "must be numbers"),
        ("tm_gain:0.5@-1", "onset=-1.0 s; allowed: >= 0 s"),
    ):
        with pytest.raises(ValueError, match=msg):
            Fault.parse(text)
    with pytest.raises(ValueError, match=r"outside the scenario; allowed range \[0, 1.2\) s"):
        check_onsets(parse_faults(["friction:2@1.2"]), ehsvctl.seed_scenario())


def test_faults_from_a_scenario_toml(tmp_path):
    from ehsvctl.twin.faults import faults_from_toml

    p = tmp_path / "s.toml"
    p.write_text(
        ehsvctl.seed_scenario().to_toml()
        + '\n[[fault]]\nname = "null_bias"\nseverity = -0.2\nonset = 0.4\n'
    )
    assert [str(f) for f in faults_from_toml(p)] == ["null_bias:-0.2@0.4"]
    assert ehsvctl.Scenario.from_toml(p) == ehsvctl.seed_scenario()  # the scenario reads alike
    p.write_text('[[fault]]\nname = "tm_gain"\nseverity = 0.5\nwhen = 0.4\n')
    with pytest.raises(ValueError, match="unknown: when"):
        faults_from_toml(p)


# -- injection on the plant ---------------------------------------------------------------------
SEED = ehsvctl.seed_scenario()
UNLOADED = ehsvctl.Scenario(com=((0.0, 0.02),), load=((0.0, 0.0),), psr=((0.0, 20e6),), t_end=0.3)


def test_healthy_injection_is_the_plain_model():
    from ehsvctl.twin import faults as F

    for law, tol in (("C5", 0.0), ("HF", 1e-7)):
        eha = ehsvctl.EHA(law)
        res = F.simulate(eha, SEED)
        np.testing.assert_allclose(res["x"], eha.simulate(SEED)["x"], rtol=0, atol=tol)
        np.testing.assert_array_equal(res["x_meas"], res["x"])


def test_gain_loss_halves_the_unloaded_speed_from_its_onset():
    from ehsvctl.twin import faults as F

    eha = ehsvctl.EHA("C5")
    healthy = F.simulate(eha, UNLOADED)
    weak = F.simulate(eha, UNLOADED, ["tm_gain:0.5@0"])
    # no load: flow proportional to the opening, saturated at k_sv tm_gain i_rated
    assert np.max(weak["v"]) == pytest.approx(0.5 * np.max(healthy["v"]), rel=0.03)
    late = F.simulate(eha, UNLOADED, ["tm_gain:0.5@0.05"])
    k = int(0.05 / 1e-3)
    np.testing.assert_allclose(late["x"][: k + 1], healthy["x"][: k + 1], atol=1e-12)
    assert np.max(healthy["x"] - late["x"]) > 3e-3  # 3 mm behind once the fault acts


def test_supply_loss_reaches_the_valve_not_the_transducer():
    from ehsvctl.twin import faults as F

    res = F.simulate(ehsvctl.EHA("C5"), SEED, ["supply_loss:0.4@0.5"])
    after = res.t >= 0.5
    np.testing.assert_allclose(res["psr"][after], 0.6 * SEED.value("psr", res.t[after]))
    np.testing.assert_allclose(res["psr"][~after], SEED.value("psr", res.t[~after]))
    np.testing.assert_allclose(res["psr_meas"], SEED.value("psr", res.t))


def test_sensor_bias_is_seen_by_controller_and_monitor():
    from ehsvctl.twin import faults as F

    sc = ehsvctl.Scenario(com=((0.0, 0.01),), load=((0.0, 0.0),), psr=((0.0, 20e6),), t_end=0.6)
    res = F.simulate(ehsvctl.EHA("C5"), sc, ["sensor_bias:0.002@0.3"])
    after = res.t >= 0.3
    np.testing.assert_allclose(res["x_meas"][after] - res["x"][after], 0.002)
    assert res["x_meas"][-1] == pytest.approx(res["x"][-1] + 0.002)
    assert res["x"][-1] == pytest.approx(0.01 - 0.002, abs=5e-5)  # holds x + b at Com


def test_null_bias_shifts_the_hold_current():
    from ehsvctl.twin import faults as F

    sc = ehsvctl.Scenario(com=((0.0, 0.0),), load=((0.0, 0.0),), psr=((0.0, 20e6),), t_end=0.5)
    res = F.simulate(ehsvctl.EHA("C5"), sc, ["null_bias:0.3@0.1"])
    # at rest the first stage nulls: tm_gain i + i_null = 0 -> i = -0.3 i_rated (to the
    # 1 % the dry friction leaves: the jack sticks just short of the null)
    assert res["i"][-1] == pytest.approx(-0.3 * 0.01, rel=0.02)
    assert abs(res["v"][-1]) < 1e-4  # creeping to its hold


def test_leakage_and_friction_change_their_parameters():
    from ehsvctl.twin import faults as F

    hf = ehsvctl.EHA("HF")
    inj = F.inject(hf, SEED, ["leakage:4@0.3", "friction:3@0.5"])
    free = F.plant_model(hf).free
    rows = {
        a: dict(zip(free, r, strict=True))
        for a, r in zip((0, 0.2, 0.3, 0.35, 0.45, 0.5, 0.75), inj.segment_params, strict=True)
    }
    c = rows[0.3]["c"]
    law = type(hf.valve)
    q = [float(law(hf.valve.params.replace(c=v)).supply_flow(0.0, 0.0, 20e6)) for v in (6e-6, c)]
    assert q[1] / q[0] == pytest.approx(4.0, rel=1e-6)  # the null leakage x 4
    assert rows[0.2]["c"] == 6e-6 and rows[0.45]["f_static"] == 400.0
    assert rows[0.5]["f_static"] == 1200.0 and rows[0.75]["f_dynamic"] == 900.0
    c5 = F.inject(ehsvctl.EHA("C5"), SEED, ["leakage:4@0.3"])
    assert c5.segment_params[-1, 0] == pytest.approx(8e-13)  # C_Lk x 4
    c30 = F.inject(hf, SEED, ["leakage:30@0.3"]).segment_params[-1, 0]
    assert 6e-6 < c30 <= 5e-5  # the top of the range is reachable within HF's clearance range


def test_hf_leakage_fault_through_a_supply_drop_completes():
    # each segment's IDAS start guess uses that segment's clearance, not the nominal one
    from ehsvctl.twin import faults as F

    res = F.simulate(ehsvctl.EHA("HF"), SEED, ["leakage:30@0.3"])
    ros = F.simulate(ehsvctl.EHA("HF"), SEED, ["leakage:30@0.3"], solver="rosenbrock")
    assert np.max(np.abs(res["x"] - ros["x"])) < 2e-4


def test_each_segment_outputs_with_its_own_parameters():
    # the servo current depends on x_bias: before the onset it is the healthy plant's,
    # from it on the controller's current of the biased measurement (the output map
    # once evaluated every sample with the last segment's parameters)
    from ehsvctl.eha.components import control_current
    from ehsvctl.twin import faults as F

    sc = ehsvctl.Scenario(com=((0.0, 0.0), (0.05, 0.002)), load=((0.0, 0.0),),
                          psr=((0.0, 20e6),), t_end=0.4)  # fmt: skip
    plant = ehsvctl.EHA("C5")
    ok = F.simulate(plant, sc, [])
    res = F.simulate(plant, sc, ["sensor_bias:0.002@0.2"])
    before, after = res.t < 0.2, res.t >= 0.2
    assert np.abs(ok["i"][before]).max() > 1e-3  # the step drives a current
    np.testing.assert_allclose(res["i"][before], ok["i"][before], atol=1e-9)
    hand = control_current(res["com"] - res["x_meas"], plant.params)
    np.testing.assert_allclose(res["i"][after], hand[after], atol=1e-12)
    assert abs(res["i"][after][0] - ok["i"][after][0]) > 3e-3  # kp x 2 mm
