"""The fuzzed envelope, 10,000 cases: counts per outcome and per law (JSON).

Bar: zero hangs, zero silent invalid results, zero errors that name nothing
(see ``benchmarks/_fuzz.py`` for the cases and the verdicts).  Cases run in a
``multiprocessing`` pool, each in a worker's main thread (where the budget
can stop a native call); a case that does not come back within its budget
plus a minute counts as a hang and its worker is replaced.

    python benchmarks/fuzz_envelope.py [--cases 10000] [--budget 5] [--workers 2]
        [--seed 0] [--out fuzz.json] [--kind envelope|files]

``--kind files`` fuzzes input files instead (``benchmarks/_fuzz_files.py``):
study specs, fit data and export parameters, one mutation each, loaded in
this process; bar: zero silent booleans, nameless or non-ValueError errors
and hangs.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _fuzz


def _one(args):
    seed, budget = args
    return _fuzz.run_case(_fuzz.sample_case(seed), budget)


def _files(a) -> dict:
    import tempfile

    import _fuzz_files

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ehsvctl-fuzz-") as tmp:
        records = [
            _fuzz_files.run_file_case(_fuzz_files.sample_file_case(s, Path(tmp)), a.budget)
            for s in range(a.seed, a.seed + a.cases)
        ]
    out = _fuzz_files.summarise_files(records)
    out.update(
        first_seed=a.seed,
        total_wall_s=time.perf_counter() - t0,
        bar_met=out["failures"] == 0,
        failing=[r for r in records if r["outcome"] in _fuzz_files.FILE_FAILURES][:50],
    )
    text = json.dumps(out, indent=2)
    print(text)
    if a.out:
        Path(a.out).write_text(json.dumps(dict(out, records=records), indent=1))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--budget", type=float, default=5.0, help="max_wall_time per case [s]")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0, help="first case seed")
    ap.add_argument("--out", default=None, help="also write the JSON (and every record) here")
    ap.add_argument("--kind", choices=("envelope", "files"), default="envelope")
    a = ap.parse_args(argv)
    if a.kind == "files":
        return _files(a)
    t0 = time.perf_counter()
    seeds = list(range(a.seed, a.seed + a.cases))
    records, hung = [], []
    ctx = mp.get_context("fork")
    pool = ctx.Pool(a.workers, maxtasksperchild=200)
    pending = [(s, pool.apply_async(_one, ((s, a.budget),))) for s in seeds]
    for s, job in pending:
        try:
            records.append(job.get(timeout=a.budget + 60.0))
        except mp.TimeoutError:  # the budget did not stop it: a hang
            case = _fuzz.sample_case(s)
            hung.append(s)
            records.append(
                dict(seed=s, law=case.law, abuse=case.abuse, outcome="hang", message="",
                     wall_s=a.budget + 60.0, compressible=case.compressible)
            )  # fmt: skip
            pool.terminate()
            pool = ctx.Pool(a.workers, maxtasksperchild=200)
            rest = [x for x, _ in pending if x > s]
            pending_map = {x: pool.apply_async(_one, ((x, a.budget),)) for x in rest}
            for x in rest:
                pending[seeds.index(x)] = (x, pending_map[x])
    pool.close()
    pool.join()
    out = _fuzz.summarise(records)
    out.update(
        budget_s=a.budget,
        first_seed=a.seed,
        hung_seeds=hung,
        total_wall_s=time.perf_counter() - t0,
        bar_met=out["failures"] == 0,
        failing=[r for r in records if r["outcome"] in _fuzz.FAILURES][:50],
        flagged=[(r["seed"], r["law"], r["message"][:160]) for r in records
                 if r["outcome"] == "flagged"],
        simulation_errors={
            law: [(r["seed"], r["message"][:160]) for r in records
                  if r["outcome"] == "simulation_error" and r["law"] == law][:8]
            for law in _fuzz.VALVE_MODELS
        },
    )  # fmt: skip
    text = json.dumps(out, indent=2)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
