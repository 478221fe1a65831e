"""Wrong-type and wrong-value calls of the public API: a TypeError or ValueError
that names the argument, never an AttributeError or a bare numpy/CasADi error."""

import re

import pytest

import ehsvctl
from ehsvctl import EHA, Scenario, seed_scenario


@pytest.fixture(scope="module")
def eha():
    return EHA("C5")


@pytest.fixture(scope="module")
def op(eha):
    return ehsvctl.trim(eha, com=0.0)


SC = dict(com=[(0, 0.0)], load=[(0, 0.0)], psr=[(0, 20e6)], t_end=0.1)

# (argument named in the message, call(eha, op))
CALLS = [
    ("valve", lambda e, o: EHA(5)),
    ("params", lambda e, o: EHA("C5", params="x")),
    ("valve_params", lambda e, o: EHA("C5", valve_params="xss=1")),
    ("mass", lambda e, o: EHA("C5", mass="heavy")),
    ("C9", lambda e, o: EHA("C9")),
    ("bogus", lambda e, o: EHA("C5", bogus=1.0)),
    ("scenario", lambda e, o: e.simulate("seed")),
    ("eha", lambda e, o: ehsvctl.eha.simulate("C5", seed_scenario())),
    ("t_end", lambda e, o: e.simulate(t_end="one")),
    ("dt", lambda e, o: e.simulate(dt=None)),
    ("rtol", lambda e, o: e.simulate(rtol="x")),
    ("max_num_steps", lambda e, o: e.simulate(max_num_steps=1.5)),
    ("jit", lambda e, o: e.simulate(jit="yes")),
    ("solver", lambda e, o: e.simulate(solver=3)),
    ("max_wall_time", lambda e, o: e.simulate(max_wall_time="10")),
    ("segment_params", lambda e, o: e.simulate(segment_params="x")),
    ("bogus", lambda e, o: e.simulate(bogus=1)),
    ("com", lambda e, o: Scenario(**dict(SC, com="abc"))),
    ("t_end", lambda e, o: Scenario(**dict(SC, t_end="x"))),
    ("x0", lambda e, o: Scenario(**dict(SC, x0=None))),
    ("eha", lambda e, o: ehsvctl.trim("C5")),
    ("com", lambda e, o: ehsvctl.trim(e, com="a")),
    ("load", lambda e, o: ehsvctl.trim(e, load=None)),
    ("psr", lambda e, o: ehsvctl.trim(e, psr=[1, 2])),
    ("v", lambda e, o: ehsvctl.trim(e, v=object())),
    ("op", lambda e, o: ehsvctl.linearize(e, None)),
    ("eha", lambda e, o: ehsvctl.linearize("C5", o)),
    ("loop", lambda e, o: ehsvctl.linearize(e, o, loop=3)),
    ("friction", lambda e, o: ehsvctl.linearize(e, o, friction=None)),
    ("zz", lambda e, o: ehsvctl.linearize(e, o, outputs=["zz"])),
    ("eha", lambda e, o: ehsvctl.loop_transfer(None, o)),
    ("omega", lambda e, o: ehsvctl.estimate_frequency_response(e, o, None, 1e-4)),
    ("amplitude", lambda e, o: ehsvctl.estimate_frequency_response(e, o, [1.0], "big")),
    ("op", lambda e, o: ehsvctl.estimate_frequency_response(e, {}, [1.0], 1e-4)),
    ("params", lambda e, o: ehsvctl.tune_gain(params=5, verify=False)),
    ("envelope", lambda e, o: ehsvctl.tune_gain(envelope="x", verify=False)),
    ("gm", lambda e, o: ehsvctl.tune_gain(gm="x", verify=False)),
    ("kp_range", lambda e, o: ehsvctl.tune_gain(kp_range=None, verify=False)),
    ("envelope psr", lambda e, o: ehsvctl.Envelope(psr="x")),
    ("models", lambda e, o: ehsvctl.run_bench(models=5, progress=False)),
    ("params", lambda e, o: ehsvctl.run_bench(params=3, progress=False)),
    ("scenario", lambda e, o: ehsvctl.run_bench(scenario=3, progress=False)),
    ("dt", lambda e, o: ehsvctl.run_bench(dt="x", progress=False)),
    ("5", lambda e, o: ehsvctl.valve(5)),
    ("x_S", lambda e, o: ehsvctl.valve("C5").p12("a", 0.0, 2e7)),
    ("P_SR", lambda e, o: ehsvctl.valve("C5").p12(0.0, 0.0, None)),
    ("xss", lambda e, o: ehsvctl.valve("C5", xss="x")),
    ("models", lambda e, o: ehsvctl.pressure_flow_map(models=5)),
    ("psr", lambda e, o: ehsvctl.pressure_flow_map(["C5"], psr="x")),
    ("valve", lambda e, o: ehsvctl.characterise(5)),
    ("n", lambda e, o: ehsvctl.characterise("C5", n="x")),
    ("out", lambda e, o: ehsvctl.write_report(None)),
    ("y", lambda e, o: ehsvctl.nrmse("a", [1.0, 2.0])),
]


@pytest.mark.parametrize("name, call", CALLS, ids=[f"{k}-{n}" for k, (n, _) in enumerate(CALLS)])
def test_wrong_argument_is_named(eha, op, name, call):
    with pytest.raises((TypeError, ValueError)) as ei:
        call(eha, op)
    assert not isinstance(ei.value, AttributeError)
    assert re.search(re.escape(name), str(ei.value)), str(ei.value)


def test_there_are_at_least_forty():
    assert len(CALLS) >= 40
