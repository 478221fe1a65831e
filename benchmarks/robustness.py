"""What bounded work costs and how fast it stops (JSON; not a test).

* ``overhead``: the C5 and HF seed runs with ``ehsvctl.guard`` as shipped
  against the same runs with the guard replaced by a no-op, interleaved in
  rounds (medians, quartiles and the per-round ratio); plus the guard alone
  (one budget with seven native calls, as a seed run has).
* ``budget_latency``: a 200 s HF scenario (rtol 1e-8, built and warm) under
  budgets of 10, 25 and 50 % of its run time: wall time past the budget when
  BudgetExceeded arrives, main thread and a worker thread (where only the
  checks between segments stop it).
* ``sigint``: ``python -m ehsvctl bench`` given SIGINT while IDAS integrates
  a 200 s scenario and while gcc compiles ``--jit``: seconds from the signal to
  the exit, exit code, and whether anything was written.

    python benchmarks/robustness.py [--rounds 40] [--sigint-repeats 3]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import ehsvctl
from ehsvctl import guard
from ehsvctl.errors import BudgetExceeded

LONG = """[scenario]
t_end = 200.0
com = [[0.0, 0.02], [60.0, -0.02], [140.0, 0.01]]
load = [[0.0, 0.0], [100.0, 5000.0]]
psr = [[0.0, 20e6]]
"""


class _Null:
    deadline = float("inf")
    reached = 0.0
    text = ""

    def check(self, reached=None):
        pass

    def native(self):
        return contextlib.nullcontext(self)

    def call(self, fn, *a, **k):
        return fn(*a, **k)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def overhead(rounds: int) -> dict:
    real = guard.budget
    sc = ehsvctl.seed_scenario()
    out = {}
    for law in ("C5", "HF"):
        eha = ehsvctl.EHA(law)
        eha.simulate(sc)
        on, off = [], []
        for r in range(rounds):
            for use in (True, False) if r % 2 else (False, True):
                guard.budget = real if use else (lambda *a, **k: _Null())
                t0 = time.perf_counter()
                eha.simulate(sc)
                (on if use else off).append(time.perf_counter() - t0)
        guard.budget = real
        ratio = np.array(on) / np.array(off)
        out[law] = dict(
            guarded_ms=_q(on, 1e3),
            unguarded_ms=_q(off, 1e3),
            ratio_median=float(np.median(ratio)),
            ratio_quartiles=[float(np.quantile(ratio, 0.25)), float(np.quantile(ratio, 0.75))],
        )

    def alone():
        with guard.budget("simulate", "C5", None, horizon=1.2) as b:
            for _ in range(7):
                b.check(0.1)
                with b.native():
                    pass

    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        alone()
    out["guard_alone_us"] = (time.perf_counter() - t0) / n * 1e6
    return out


def _q(xs, scale):
    a = np.asarray(xs) * scale
    return dict(median=float(np.median(a)), q25=float(np.quantile(a, 0.25)),
                q75=float(np.quantile(a, 0.75)), min=float(a.min()))  # fmt: skip


def budget_latency() -> dict:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "long.toml"
        p.write_text(LONG)
        sc = ehsvctl.Scenario.from_toml(p)
    eha = ehsvctl.EHA("HF")
    eha.simulate(sc)  # built and warm: the budgets below cut the integration itself
    t0 = time.perf_counter()
    eha.simulate(sc, rtol=1e-8, atol=1e-10)
    eha.simulate(sc, rtol=1e-8, atol=1e-10)
    full = (time.perf_counter() - t0) / 2
    out = {"full_run_s": full}
    for where in ("main", "thread"):
        rows = []
        for budget in (0.1 * full, 0.25 * full, 0.5 * full):
            rec = {}

            def run(budget=budget, rec=rec):
                t0 = time.perf_counter()
                try:
                    eha.simulate(sc, rtol=1e-8, atol=1e-10, max_wall_time=budget)
                except BudgetExceeded as exc:
                    rec["late_s"] = time.perf_counter() - t0 - budget
                    rec["message"] = str(exc)

            if where == "main":
                run()
            else:
                th = threading.Thread(target=run)
                th.start()
                th.join()
            rows.append(dict(budget_s=budget, **rec))
        out[where] = rows
    return out


def _interrupt(args, cwd, after: float) -> dict:
    p = subprocess.Popen(
        [sys.executable, "-m", "ehsvctl", *args], cwd=cwd,
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(after)
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    return dict(
        seconds_to_exit=time.monotonic() - t0,
        exit_code=p.returncode,
        stderr_lines=len(err.strip().splitlines()),
        written=sorted(x for x in os.listdir(cwd) if x != "long.toml"),
    )


def sigint(repeats: int) -> dict:
    out = {}
    cases = {
        "in_sundials": ["bench", "--out", "o", "--no-progress", "--models", "C5",
                        "--scenario", "long.toml"],
        "in_gcc": ["bench", "--out", "o", "--no-progress", "--models", "C5", "--jit"],
    }  # fmt: skip
    for name, args in cases.items():
        rows = []
        for k in range(repeats):
            with tempfile.TemporaryDirectory() as d:
                (Path(d) / "long.toml").write_text(LONG)
                rows.append(_interrupt(args, d, 2.0 + 0.7 * k))
        secs = [r["seconds_to_exit"] for r in rows]
        out[name] = dict(runs=rows, max_s=max(secs), median_s=statistics.median(secs))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--sigint-repeats", type=int, default=3)
    a = ap.parse_args(argv)
    res = dict(
        overhead=overhead(a.rounds),
        budget_latency=budget_latency(),
        sigint=sigint(a.sigint_repeats),
        versions=ehsvctl.io.versions(),
    )
    res["sigint_within_2s"] = all(v["max_s"] < 2.0 for v in res["sigint"].values())
    print(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
