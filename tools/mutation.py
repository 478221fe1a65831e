"""Mutation testing of the physics core with mutmut 3 (never part of CI).

    pip install -e '.[test,mutation]'
    python tools/mutation.py                      # every module below
    python tools/mutation.py valves io            # some of them
    python tools/mutation.py --sample 60          # 60 random mutants per module
    python tools/mutation.py --report-only        # re-read the last run's results

Runs ``nice -n 19 mutmut run`` (the machine may be shared) on the modules'
mutants, from the repository root with the ``[tool.mutmut]`` settings of
pyproject.toml.  mutmut runs, for each mutant, only the tests that call the
mutated function (recorded once in its stats pass), slow grids excluded, and
stops at the first failure, so each module is its own targeted subset.

A full run of every module takes hours on a shared two-core machine; with
``--sample N`` it generates all mutants (and mutmut's stats pass), then runs N
of each module drawn at random (``--seed``), and reports the score with a 95 %
Wilson interval; the sample is a fair estimate of the module's score.

Then it classifies every mutant: killed, survived, timeout, no tests, and
*equivalent*: a survivor whose diff matches an entry of
``tools/mutation_equivalent.toml`` (function, removed line, added line, or
``"*"`` for any change of that line, and the reason it cannot change a
result).  Score = killed / (all - equivalent), strict: timeouts are reported
apart and not counted as kills.
Prints a Markdown table per module and the survivors not argued, and writes
``mutants/report.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EQUIVALENT = ROOT / "tools" / "mutation_equivalent.toml"

#: report name -> mutmut name glob (dotted module path, functions and methods)
MODULES = {
    "valves": "ehsvctl.valves.*",
    "components": "ehsvctl.eha.components.*",
    "model": "ehsvctl.eha.model.*",
    "linearize": "ehsvctl.linear.linearize.*",
    "trim": "ehsvctl.linear.trim.*",
    "metrics": "ehsvctl.metrics.*",
    "io": "ehsvctl.io.*",
}


def _status(code) -> str:
    from mutmut.stats import status_by_exit_code

    return status_by_exit_code[code]


def _module_of(key: str) -> str | None:
    for name, glob in MODULES.items():
        if key.startswith(glob[:-1]):
            return name
    return None


def _results() -> dict[str, int | None]:
    out = {}
    for meta in (ROOT / "mutants" / "ehsvctl").rglob("*.py.meta"):
        out.update(json.loads(meta.read_text())["exit_code_by_key"])
    return out


def _diff_lines(name: str) -> tuple[str, str, str]:
    """(function, removed line, added line) of a mutant, whitespace-stripped."""
    from mutmut.__main__ import find_mutant, get_diff_for_mutant

    m = find_mutant(name)
    diff = get_diff_for_mutant(name, path=m.path)
    minus = [ln[1:].strip() for ln in diff.splitlines() if ln[:1] == "-" and ln[:3] != "---"]
    plus = [ln[1:].strip() for ln in diff.splitlines() if ln[:1] == "+" and ln[:3] != "+++"]
    tail = name.split("__mutmut_")[0].rsplit(".", 1)[-1]
    # mutmut names a function x_<name> and a method xǁ<Class>ǁ<name>
    func = tail[2:] if tail.startswith("x_") else tail[1:].replace("ǁ", ".").strip(".")
    return func, " / ".join(minus), " / ".join(plus)


_STR = re.compile(r"""[rbfuRBFU]{0,2}("(?:[^"\\]|\\.)*"|'(?:[^'\\]|\\.)*')""")


def _message_only(old: str, new: str) -> bool:
    """The mutant only rewords an error or warning message (string contents)."""
    if _STR.sub('""', old) != _STR.sub('""', new):
        return False
    return bool(re.search(r"raise |Error\(|warn\(", old)) or old[:1] in "\"'f"


def _new_matches(spec, new: str) -> bool:
    """``spec``: "*" (any change of the line), an exact line, or a list of lines."""
    if isinstance(spec, list):
        return new in spec
    return spec in ("*", new)


def _equivalents() -> list[dict]:
    if not EQUIVALENT.exists():
        return []
    return tomllib.loads(EQUIVALENT.read_text()).get("equivalent", [])


def _wilson(k: int, n: int, z: float = 1.96) -> list[float] | None:
    """95 % Wilson score interval of a proportion k / n, in percent."""
    if n == 0:
        return None
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [round(100 * (c - h), 1), round(100 * (c + h), 1)]


def _mutmut(args: list[str], log: Path, nice: int = 19) -> int:
    cmd = ["nice", "-n", str(nice), sys.executable, "-m", "mutmut", "run", *args]
    log.parent.mkdir(exist_ok=True)
    with open(log, "a") as fh:
        return subprocess.run(cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT).returncode


def sample(names: list[str], n: int, seed: int) -> list[str]:
    """n mutant names per module, drawn at random (all of a smaller module)."""
    rng = random.Random(seed)
    keys = sorted(_results())
    out = []
    for mod in names:
        mine = [k for k in keys if _module_of(k) == mod]
        out += mine if len(mine) <= n else rng.sample(mine, n)
    return out


def report(names: list[str], only: set[str] | None = None) -> dict:
    os.chdir(ROOT)
    eq = _equivalents()
    per = {
        n: dict(total=0, killed=0, survived=0, message=0, equivalent=0, timeout=0, other=0)
        for n in names
    }
    survivors, argued, messages = [], [], []
    for key, code in sorted(_results().items()):
        mod = _module_of(key)
        if mod not in per or (only is not None and key not in only):
            continue
        st = _status(code)
        row = per[mod]
        row["total"] += 1
        if st in ("killed", "caught by type check"):
            row["killed"] += 1
        elif st == "timeout":
            row["timeout"] += 1
        elif st == "not checked":
            row["other"] += 1
        else:
            func, old, new = _diff_lines(key)
            hit = next(
                (
                    e
                    for e in eq
                    if e["function"] == func
                    and e["old"] == old
                    and _new_matches(e.get("new", "*"), new)
                ),
                None,
            )
            if hit is not None:
                row["equivalent"] += 1
                argued.append(dict(mutant=key, reason=hit["reason"]))
            elif _message_only(old, new):
                # counted as a survivor, listed apart: the wording, not the result
                row["survived"] += 1
                row["message"] += 1
                messages.append(dict(mutant=key, function=func, old=old, new=new))
            else:
                row["survived"] += 1
                survivors.append(dict(mutant=key, status=st, function=func, old=old, new=new))
    keys = list(next(iter(per.values())))
    tot = {k: sum(r[k] for r in per.values()) for k in keys}  # before the scores
    for row in (*per.values(), tot):
        live = row["total"] - row["equivalent"] - row["other"]
        # strict: a timeout is not counted as a kill (on a loaded machine it may be
        # the load, not the mutant); it is reported in its own column
        caught = row["killed"]
        row["score_pct"] = round(100.0 * caught / live, 1) if live else None
        row["ci95_pct"] = _wilson(caught, live)
        # the same without the message-wording survivors (a result-changing score)
        res = live - row["message"]
        row["score_results_pct"] = round(100.0 * caught / res, 1) if res else None
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    out = dict(
        commit=commit,
        sampled=only is not None,
        modules=per,
        total=tot,
        survivors=survivors,
        message_survivors=messages,
        equivalent=argued,
    )
    (ROOT / "mutants" / "report.json").write_text(json.dumps(out, indent=2, ensure_ascii=False))
    print(f"mutation score at {commit}: killed / (all - equivalent - not checked)\n")
    print(
        "| module | mutants | killed | timeout | equivalent | survived (of them wording) "
        "| score | 95 % CI | score without wording |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n, r in {**per, "all": tot}.items():
        ci = "-" if r["ci95_pct"] is None else f"{r['ci95_pct'][0]}-{r['ci95_pct'][1]} %"
        print(
            f"| {n} | {r['total']} | {r['killed']} | {r['timeout']} | {r['equivalent']} | "
            f"{r['survived']} ({r['message']}) | {r['score_pct']} % | {ci} | "
            f"{r['score_results_pct']} % |"
        )
    print(f"\n{len(messages)} survivors that reword a message:")
    for m in messages:
        print(f"  {m['mutant']}\n      - {m['old']}\n      + {m['new']}")
    print(f"\n{len(survivors)} other survivors not argued:")
    for s in survivors:
        print(f"  {s['mutant']} [{s['status']}]\n      - {s['old']}\n      + {s['new']}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help=f"default: all of {', '.join(MODULES)}")
    ap.add_argument("--max-children", type=int, default=2, help="parallel mutant runs")
    ap.add_argument("--sample", type=int, default=0, help="mutants per module (0: all)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the sample")
    ap.add_argument("--report-only", action="store_true", help="summarise the last run")
    ap.add_argument("--nice", type=int, default=19, help="niceness of the mutmut run")
    args = ap.parse_args(argv)
    names = args.modules or list(MODULES)
    unknown = sorted(set(names) - set(MODULES))
    if unknown:
        ap.error(f"unknown module(s) {', '.join(unknown)}; allowed: {', '.join(MODULES)}")
    log = ROOT / "mutants" / "run.log"
    jobs = ["--max-children", str(args.max_children)]
    chosen = None
    if args.sample and not args.report_only:
        _mutmut([*jobs, "no-such-mutant"], log, args.nice)  # generate mutants and the stats only
        chosen = sample(names, args.sample, args.seed)
        (ROOT / "mutants" / "sample.json").write_text(json.dumps(chosen, indent=0))
    elif args.sample:
        chosen = json.loads((ROOT / "mutants" / "sample.json").read_text())
    if not args.report_only:
        t0 = time.time()
        targets = chosen if chosen is not None else [MODULES[n] for n in names]
        rc = _mutmut([*jobs, *targets], log, args.nice)
        print(f"mutmut run: exit {rc}, {time.time() - t0:.0f} s (log: {log})", file=sys.stderr)
    report(names, None if chosen is None else set(chosen))
    return 0


if __name__ == "__main__":
    sys.exit(main())
