"""studies/: one argument convention (--out DIR, --fast), each script runs (fast mode)."""

from __future__ import annotations

import importlib
import json
import re
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pandas as pd
import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"
SCRIPTS = sorted(p.stem for p in STUDIES.glob("*.py") if not p.stem.startswith("_"))
#: files each script writes into --out (fast mode)
WRITES = {
    "fig6_maps": {"fig6_maps.png", "characterise_hf.png"},
    "fig7_bench": {"bench_fig7.png"},
    "fig8_hf": {"bench_fig8.png"},
    "fig9_nrmse": {"nrmse.png", "bench.png", "signals.png"},
    "hf_lap": {"hf_lap.csv"},
    "findings_sensitivity": {"findings_sensitivity.csv"},
    "envelope": {"envelope.csv", "study_envelope.png"},
    "leakage_wear": {"leakage_wear.csv", "study_leakage.png"},
    "tolerance_mc": {"tolerance_mc.csv", "study_tolerance.png"},
    "twin_monitoring": {"monitoring.csv", "monitor_roc.png", "monitor_seed_tm_gain.png"},
    "c5lq": {"heldout.csv", "heldout.png"},
}
# every CSV comes with its CSVW units sidecar
WRITES = {
    k: v | {f"{f}-metadata.json" for f in v if f.endswith(".csv")} for k, v in WRITES.items()
}


def _module(name):
    if str(STUDIES) not in sys.path:
        sys.path.insert(0, str(STUDIES))
    return importlib.import_module(name)


def test_every_script_is_listed():
    assert set(SCRIPTS) == set(WRITES), "new study script: add it to WRITES"


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_shares_the_argument_convention(name, capsys):
    mod = _module(name)
    with pytest.raises(SystemExit) as exc:
        mod.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert exc.value.code == 0
    assert "--out DIR" in out and "--fast" in out and "created if missing" in out
    usage = re.search(r"python studies/\S+\.py \[--out DIR\] \[--fast\]", mod.__doc__)
    assert usage, "the module docstring shows the common usage line"


def test_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "a.png"
    f.write_text("")
    with pytest.raises(SystemExit, match="is not a folder"):
        _module("fig7_bench").main(["--out", str(f), "--fast"])


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_runs_fast_and_makes_its_folder(name, tmp_path, capsys):
    out = tmp_path / "new" / "dir"  # not there yet: the script makes it
    _module(name).main(["--out", str(out), "--fast"])
    plt.close("all")
    text = capsys.readouterr().out
    assert {p.name for p in out.iterdir()} == WRITES[name]
    for f in (f for f in WRITES[name] if not f.endswith("-metadata.json")):  # its CSV's
        assert f"wrote {out / f}" in text or str(out / f) in text
    # numbers print as numbers, not numpy reprs
    assert "np.float64" not in text and "array(" not in text and "np.int" not in text
    for f in out.glob("*.csv"):  # plain CSV: the defaults read the header; units beside it
        cols = json.loads(Path(f"{f}-metadata.json").read_text())["tableSchema"]["columns"]
        assert [c["titles"] for c in cols] == list(pd.read_csv(f).columns)
        assert all(c["schema:unitText"] for c in cols)
