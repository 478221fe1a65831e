"""Bounded work: wall-clock budgets, Ctrl-C inside SUNDIALS, size limits (ehsvctl.guard).

No test asserts a wall-clock time: a budget is shown to work by the run
stopping early (simulated time reached < end) with a message naming the
model, the time and the budget.
"""

import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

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


# -- the supervised CLI: Ctrl-C at any moment, no orphans, the child's own deadline ------------
_LONG_TOML = """[scenario]
t_end = 200.0
com = [[0.0, 0.02], [60.0, -0.02], [140.0, 0.01]]
load = [[0.0, 0.0], [100.0, 5000.0]]
psr = [[0.0, 20e6]]
"""


def _running(pid):
    """Process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _sigint_default():
    # a non-interactive shell starts background jobs with SIGINT ignored: restore it
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(args, cwd, **env):
    env = {k: v for k, v in os.environ.items() if k != "EHSVCTL_NO_SUPERVISE"} | env
    return subprocess.run([sys.executable, "-m", "ehsvctl", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300,
                          preexec_fn=_sigint_default)  # fmt: skip


@pytest.mark.parametrize(
    "point, args",
    [
        ("startup", ["scenario"]),  # as ehsvctl starts importing CasADi, NumPy...
        ("import", ["scenario"]),  # during the start-up imports (ehsvctl.cli's)
        ("command", ["scenario"]),  # in the command, before it parses its options
        # the parent's, just after the fork: it stops the child (a 200 s bench)
        ("supervise", ["bench", "--scenario", "long.toml", "--models", "C5", "--out", "o"]),
    ],
)
def test_ctrl_c_at_a_named_moment_is_one_line_and_130(tmp_path, point, args):
    """SIGINT raised by the process itself at a named point (EHSVCTL_SIGINT_AT):
    no timing, so the same moment under any load."""
    (tmp_path / "long.toml").write_text(_LONG_TOML)
    r = _cli(args, tmp_path, EHSVCTL_SIGINT_AT=point)
    assert r.returncode == 130, r.stderr[-3000:]
    assert r.stderr == "ehsvctl: interrupted\n" and r.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml"]


def test_ctrl_c_as_the_command_ends_gives_its_own_exit(tmp_path):
    """The parent's SIGINT lands just after waitpid() returned the child's
    status (it used to give a ChildProcessError traceback): the command had
    finished, its output and exit code stand."""
    r = _cli(["scenario"], tmp_path, EHSVCTL_SIGINT_AT="reaped")
    want = _cli(["scenario"], tmp_path)
    assert (r.returncode, r.stderr) == (0, "") and r.stdout == want.stdout != ""


def test_max_time_beyond_the_timer_range_is_one_line(tmp_path):
    r = _cli(["bench", "--models", "C5", "--t-end", "0.05", "--out", "o", "--max-time", "1e10"],
             tmp_path)  # fmt: skip
    assert r.returncode == 2, r.stderr[-3000:]
    assert r.stderr == (
        "ehsvctl: error: --max-time=1e+10 s; allowed range (0, 1e+07] s, or inf (no limit)\n"
    )
    assert not (tmp_path / "o").exists()
    with pytest.raises(ValueError, match=r"max_wall_time=1e\+10 s; allowed range \(0, 1e\+07\]"):
        EHA("C5").simulate(max_wall_time=1e10)


def test_the_command_dies_with_its_parent_and_commits_nothing(tmp_path):
    """SIGKILL of the ``ehsvctl`` parent once the study's first chunk is on disk:
    the command (its child) and the study's pool workers end too, and nothing
    is committed."""
    from ehsvctl.cli._supervise import _descendants

    spec = tmp_path / "s.toml"
    spec.write_text(textwrap.dedent(
        """
        [study]
        samples = 60
        chunk = 2
        metrics = ["x_max"]
        solver = "auto"
        [factors]
        mass = { range = [150.0, 600.0] }
        [scenario]
        t_end = 0.5
        com = [[0.0, 0.01], [0.25, 0.02]]
        load = [[0.0, 0.0]]
        psr = [[0.0, 2e7]]
        """))  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "EHSVCTL_NO_SUPERVISE"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "ehsvctl", "study", "run", str(spec), "--out", "out",
         "--workers", "2", "--no-progress"],
        cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    partial = tmp_path / "out" / ".study-partial"
    deadline = time.monotonic() + 240
    while not list(partial.glob("chunk-*.parquet")) and time.monotonic() < deadline:
        time.sleep(0.02)  # the readiness marker: a chunk written by the command
    kids = _descendants(proc.pid)
    assert len(kids) >= 3, kids  # the command and its two pool workers
    proc.kill()
    proc.wait()

    deadline = time.monotonic() + 60
    while any(_running(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not any(_running(k) for k in kids), "the command outlived its parent"
    assert not (tmp_path / "out" / "results.parquet").exists()
    assert len(list(partial.glob("chunk-*.parquet"))) < 30  # stopped part-way


def test_the_child_s_own_deadline_holds_inside_a_call_that_holds_the_gil(tmp_path):
    """hard_deadline: a kernel timer, so even a native call that never returns
    to Python (libc sleep through PyDLL keeps the GIL) is killed at it."""
    code = textwrap.dedent(
        """
        import ctypes
        from ehsvctl._lifeline import hard_deadline
        hard_deadline(0.2)
        ctypes.PyDLL(None).sleep(120)
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=100)
    assert r.returncode == -signal.SIGKILL, r.stderr


@pytest.mark.parametrize("platform", ["linux", "elsewhere"])
def test_a_child_tied_to_its_parent_ends_when_the_parent_is_killed(tmp_path, platform):
    """die_with_parent: PR_SET_PDEATHSIG on Linux; elsewhere (sys.platform
    patched) the thread watching getppid().  The parent is SIGKILLed once the
    child says it is tied; the child, asleep for 120 s, must be gone."""
    code = textwrap.dedent(
        f"""
        import os, sys, time
        from ehsvctl import _lifeline
        pid = os.fork()
        if pid == 0:
            if {platform!r} != "linux":
                sys.platform = "darwin"
            _lifeline.die_with_parent()
            print(os.getpid(), flush=True)
            time.sleep(120)
            os._exit(0)
        time.sleep(120)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    child = int(proc.stdout.readline())  # the readiness marker: tied
    proc.kill()
    proc.wait()
    proc.stdout.close()

    deadline = time.monotonic() + 60
    while _running(child) and time.monotonic() < deadline:
        time.sleep(0.02)
    alive = _running(child)
    if alive:
        os.kill(child, signal.SIGKILL)
    assert not alive, "the child outlived its parent"
