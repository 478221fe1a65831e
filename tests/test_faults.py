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
    for h in (1e-3, 1e-4):
        closed = fs.simulate_fixed(eha, sc, h)
        U = fs.input_samples(sc, closed.t)
        U[0] = closed["i"]  # feed the closed loop's own servo current, sampled
        _, out, _ = fs.run_fixed(eha, x0, U[:, :-1], h, loop="current")
        err.append(np.max(np.abs(out["x"] - closed["x"])))
    # the only difference is the sample-and-hold of the current: first order in h
    assert err[0] < 2e-4 and err[1] < 0.15 * err[0]
    assert eha.dae("current").input_names == ("i", "load", "psr")
    with pytest.raises(ValueError, match="allowed: 'closed', 'open' or 'current'"):
        eha.dae("cascade")
