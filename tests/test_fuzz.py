"""The fuzzed envelope in CI: 200 random cases (benchmarks/_fuzz.py), every law.

Each case ends within its budget as a valid result, a flagged result, a
SimulationError naming the model and the time, or a ValueError naming the
input; never a hang, a silent invalid result or an error naming nothing.
``benchmarks/fuzz_envelope.py`` runs the same harness over 10,000 cases.
"""

import json
import pathlib
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _fuzz

from ehsvctl import VALVE_MODELS

CASES = 200
BUDGET = 3.0  # s per case (the benchmark uses 5 s)


@pytest.fixture(scope="module")
def records():
    return [_fuzz.run_case(_fuzz.sample_case(seed), BUDGET) for seed in range(CASES)]


def test_no_hang_no_silent_invalid_no_nameless_error(records):
    summary = _fuzz.summarise(records)
    failing = [r for r in records if r["outcome"] in _fuzz.FAILURES]
    print(json.dumps(summary["counts"]))
    assert not failing, json.dumps(failing[:5], indent=1)
    assert summary["failures"] == 0


def test_the_cases_cover_every_law_and_outcome(records):
    summary = _fuzz.summarise(records)
    assert all(sum(summary["per_law"][m].values()) >= 10 for m in VALVE_MODELS)
    c = summary["counts"]
    assert c["valid"] >= CASES // 2  # most cases run to a physical result
    assert c["value_error"] >= 5  # parameters or inputs refused, by name
    abused = [r for r in records if r["abuse"]]
    assert abused and all(r["outcome"] == "value_error" for r in abused)


def test_cases_are_reproducible_and_inside_the_documented_ranges():
    from dataclasses import fields

    from ehsvctl import EHAParams
    from ehsvctl.valves import law_class

    a, b = _fuzz.sample_case(7), _fuzz.sample_case(7)
    assert a == b
    for seed in range(300):
        c = _fuzz.sample_case(seed)
        for cls, drawn in ((EHAParams, c.eha), (law_class(c.law).Params, c.valve)):
            meta = {f.name: f.metadata for f in fields(cls) if "unit" in f.metadata}
            for name, v in drawn.items():
                m = meta[name]
                assert m["lo"] <= v <= m["hi"], (seed, name, v)


@pytest.mark.parametrize("law", ["HF", "C5"])
def test_the_independent_check_can_fail(law):
    """The oracle catches a wrong P12: one sample moved 5 % of P_SR off the closed
    form and off its neighbours' values fails the check, for the DAE (HF,
    neighbour-bracketed at 2 % P_SR) and an explicit law (1e-6 P_SR)."""
    import numpy as np

    from ehsvctl import EHA
    from ehsvctl.eha.scenario import seed_scenario

    eha = EHA(law)
    res = eha.simulate(seed_scenario())
    assert _fuzz.independent_check(eha, res) == []
    p12 = np.array(res.signals["p12"], float)
    k = len(p12) // 2
    p12[k] = max(p12[k - 1 : k + 2]) + 0.05 * 20e6
    res.signals["p12"] = p12
    assert _fuzz.independent_check(eha, res) == ["P12 differs from the valve law at the output"]


# -- fuzzed input files: study specs, fit data, export parameters (issue 28) --------------------
import _fuzz_files  # noqa: E402

FILE_CASES = 900  # 300 per kind, ~2 s; the benchmark runs 10,000


@pytest.fixture(scope="module")
def file_records(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_files")
    return [
        _fuzz_files.run_file_case(_fuzz_files.sample_file_case(s, d)) for s in range(FILE_CASES)
    ]


@pytest.mark.parametrize("kind", _fuzz_files.KINDS)
def test_fuzzed_files_are_refused_by_name_or_accepted(file_records, kind):
    recs = [r for r in file_records if r["kind"] == kind]
    failing = [r for r in recs if r["outcome"] in _fuzz_files.FILE_FAILURES]
    assert not failing, json.dumps(failing[:5], indent=1)
    counts = _fuzz_files.summarise_files(recs)["counts"]
    assert counts["value_error"] >= len(recs) // 2 and counts["accepted"] >= 10, counts


def test_file_cases_inject_booleans_and_a_bom_is_accepted(tmp_path):
    cases = [_fuzz_files.sample_file_case(s, tmp_path) for s in range(FILE_CASES)]
    bools = [c for c in cases if c["bool_injected"]]
    assert {c["kind"] for c in bools} == {"study", "export"} and len(bools) >= 20
    assert all(_fuzz_files.run_file_case(c)["outcome"] == "value_error" for c in bools)
    for kind in _fuzz_files.KINDS:  # the base files with a BOM load
        base = next(c for c in cases if c["kind"] == kind)
        path = tmp_path / f"bom-{pathlib.Path(base['path']).name}"
        good = _fuzz_files.sample_file_case(base["seed"], tmp_path)
        text = (
            _fuzz_files._toml_text(_fuzz_files.STUDY if kind == "study" else _fuzz_files.EXPORT)
            if kind != "fit"
            else _fuzz_files._csv(_fuzz_files.MAP_ROWS, ("xs", "q", "psr", "p12"))
        )
        path.write_bytes(b"\xef\xbb\xbf" + text.encode())
        rec = _fuzz_files.run_file_case(dict(good, path=str(path), bool_injected=False))
        assert rec["outcome"] == "accepted", rec
