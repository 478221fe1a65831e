"""Bounded work: wall-clock budgets, Ctrl-C inside SUNDIALS, size limits (ehsvctl.guard).

No test asserts a wall-clock time: a budget is shown to work by the run
stopping early (simulated time reached < end) with a message naming the
model, the time and the budget.
"""

import math
import re
import signal
import threading

import numpy as np
import pytest

import ehsvctl
from ehsvctl import EHA, Scenario, guard
from ehsvctl.errors import BudgetExceeded, SimulationError

#: ~0.3-1 s of integration at these tolerances: far beyond the budgets used here
LONG = Scenario(
    com=[(0.0, 0.02), (30.0, -0.02), (70.0, 0.01)],
    load=[(0.0, 0.0), (50.0, 5000.0)],
    psr=[(0.0, 20e6)],
    t_end=100.0,
)
TIGHT = dict(rtol=1e-10, atol=1e-12)


def _reached(msg):
    m = re.search(r"at simulated t = ([0-9.e+-]+) s of 100 s", msg)
    assert m, msg
    return float(m.group(1))


@pytest.mark.parametrize("valve", ["C5", "HF"])
def test_budget_stops_a_long_run_inside_sundials(valve):
    eha = EHA(valve)
    eha.simulate(LONG, t_end=0.05, **TIGHT)  # warm the model graph
    with pytest.raises(BudgetExceeded) as ei:
        eha.simulate(LONG, max_wall_time=0.05, **TIGHT)
    msg = str(ei.value)
    assert msg.startswith(f"model {valve}: simulate stopped at simulated t = ")
    assert "budget max_wall_time=0.05 s exceeded" in msg
    assert 0.0 <= _reached(msg) < 100.0
    assert isinstance(ei.value, SimulationError)  # callers catching SimulationError see it
    # nothing is left half-done: the next run equals a fresh model's
    sc = ehsvctl.seed_scenario()
    a = eha.simulate(sc).to_pandas().to_numpy()
    b = EHA(valve).simulate(sc).to_pandas().to_numpy()
    assert np.array_equal(a, b)


def test_budget_off_the_main_thread_checks_between_segments():
    """No signal handlers off the main thread: the deadline is checked between
    integrator calls (segments between switch times)."""
    eha = EHA("C5")
    out = {}

    def run():
        try:
            eha.simulate(LONG, max_wall_time=1e-3, **TIGHT)
        except BudgetExceeded as exc:
            out["msg"] = str(exc)

    th = threading.Thread(target=run)
    th.start()
    th.join()
    assert _reached(out["msg"]) in (0.0, *LONG.switch_times)


def test_nested_budgets_inherit_and_no_retry_after_budget(monkeypatch):
    calls = []

    def fake(self, *a, **k):
        calls.append(k)
        raise BudgetExceeded("model C5: simulate stopped: budget x exceeded")

    monkeypatch.setattr(EHA, "simulate", fake)
    from ehsvctl.linear.tune import verify_gain

    with pytest.raises(BudgetExceeded):
        verify_gain(ehsvctl.EHAParams(), 2.0, ["C5"])
    assert len(calls) == 1  # SIM_RETRIES not tried once the budget is spent
    with pytest.raises(BudgetExceeded):
        ehsvctl.run_bench(models=["C5"], progress=False, keep_going=True)


def test_inner_call_takes_the_enclosing_budget():
    with guard.budget("tune", "C5,HF", 5.0) as outer:
        with guard.budget("simulate", "C5") as inner:
            assert inner.deadline == outer.deadline and inner.limit == 5.0
            assert inner._owner is outer
        with guard.budget("simulate", "C5", 100.0) as inner:
            assert inner.deadline == outer.deadline  # never past the enclosing one
        with guard.budget("simulate", "C5", 1.0) as inner:
            assert inner.deadline < outer.deadline
    with guard.budget("simulate", "C5") as top:
        assert top.limit == guard.DEFAULT_WALL_TIME["simulate"]


@pytest.mark.parametrize(
    "call",
    [
        lambda: ehsvctl.trim(EHA("C5"), com=0.0, max_wall_time=1e-9),
        lambda: ehsvctl.tune_gain(verify=False, max_wall_time=1e-9),
    ],
    ids=["trim", "tune"],
)
def test_trim_and_tune_budgets(call):
    with pytest.raises(BudgetExceeded, match=r"budget max_wall_time=1e-09 s exceeded"):
        call()


def test_sine_dwell_budget():
    eha = EHA("C5")
    op = ehsvctl.trim(eha, com=0.0, load=0.0)
    with pytest.raises(BudgetExceeded, match=r"model C5: sine dwell stopped"):
        ehsvctl.estimate_frequency_response(
            eha, op, [1.0, 10.0], 1e-4, settle=2.0, max_wall_time=1e-9
        )


@pytest.mark.parametrize(
    "value, err", [("10", TypeError), (True, TypeError), (0.0, ValueError), (-1.0, ValueError)]
)
def test_max_wall_time_validated(value, err):
    with pytest.raises(err, match="max_wall_time"):
        EHA("C5").simulate(max_wall_time=value)


def test_unlimited_budget_completes():
    res = EHA("C5").simulate(max_wall_time=math.inf)
    assert res.t[-1] == pytest.approx(1.2)


def test_ctrl_c_inside_sundials_is_keyboard_interrupt():
    """SIGINT raised while IDAS runs (a SIGVTALRM handler sends it from inside
    CasADi's signal check) ends the call as KeyboardInterrupt, not as a solver
    failure."""
    eha = EHA("HF")
    eha.simulate(LONG, t_end=0.05, **TIGHT)
    fired = []

    def send_sigint(signum, frame):
        fired.append(True)
        signal.raise_signal(signal.SIGINT)

    old = signal.signal(signal.SIGVTALRM, send_sigint)
    signal.setitimer(signal.ITIMER_VIRTUAL, 0.05)
    try:
        with pytest.raises(KeyboardInterrupt):
            eha.simulate(LONG, **TIGHT)
    finally:
        signal.setitimer(signal.ITIMER_VIRTUAL, 0.0)
        signal.signal(signal.SIGVTALRM, old)
    assert fired


def test_sample_counts_checked_before_allocation():
    with pytest.raises(ValueError, match=r"t_end/dt = 1e\+12 output samples; allowed range"):
        EHA("C5").simulate(t_end=1e9)
    long = Scenario(com=[(0, 0.0)], load=[(0, 0.0)], psr=[(0, 20e6)], t_end=2e5)
    with pytest.raises(ValueError, match=r"t_end/dt = 2e\+08 output samples"):
        ehsvctl.run_bench(models=["C5"], scenario=long, progress=False)
