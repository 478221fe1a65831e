"""Safe writing: atomic outputs, no silent overwrite, JSON conversion."""

import json
import math

import numpy as np
import pytest

import ehsvctl
from ehsvctl.io import jsonable, output_dir, write_text


def test_write_text_refuses_existing_file(tmp_path):
    f = tmp_path / "a.toml"
    write_text(f, "x = 1\n")
    with pytest.raises(ValueError, match="exists; use force"):
        write_text(f, "x = 2\n")
    assert f.read_text() == "x = 1\n"
    write_text(f, "x = 2\n", force=True)
    assert f.read_text() == "x = 2\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.toml"]  # no temp left behind


@pytest.mark.parametrize("obj", [ehsvctl.EHAParams(mass=50.0), ehsvctl.seed_scenario()])
def test_to_toml_keeps_user_file(tmp_path, obj):
    f = tmp_path / "user.toml"
    f.write_text("# mine\n")
    with pytest.raises(ValueError, match="exists"):
        obj.to_toml(f)
    assert f.read_text() == "# mine\n"
    obj.to_toml(f, force=True)
    assert type(obj).from_toml(f) == obj


def test_output_dir_leaves_nothing_on_failure(tmp_path):
    with pytest.raises(RuntimeError, match="boom"):
        with output_dir(tmp_path / "out", ["a.csv"]) as tmp:
            (tmp / "a.csv").write_text("half")
            raise RuntimeError("boom")
    # nothing at all: no OUT (this run made it), no temporary folder next to it
    assert list(tmp_path.iterdir()) == []


def test_output_dir_needs_force_to_replace(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.csv").write_text("old")
    with pytest.raises(ValueError, match="would overwrite a.csv"):
        with output_dir(out, ["a.csv"]):
            pass
    with output_dir(out, ["a.csv"], force=True) as tmp:
        (tmp / "a.csv").write_text("new")
    assert (out / "a.csv").read_text() == "new"


def test_jsonable_is_strict_json():
    data = {
        "a": np.float64(1.5),
        "b": np.arange(3),
        "c": math.inf,
        "d": (np.int64(2), None),
        "p": ehsvctl.EHAParams(),
    }
    text = json.dumps(jsonable(data), allow_nan=False)
    back = json.loads(text)
    assert back["a"] == 1.5 and back["b"] == [0, 1, 2] and back["c"] is None
    assert back["p"]["mass"] == ehsvctl.EHAParams().mass


def test_failed_commit_rolls_back_a_file_the_old_set_did_not_have(tmp_path, monkeypatch):
    """The commit fails at its last rename: OUT is the old set again, so the new
    file the old set did not have is removed, the replaced one is back, the user's
    own file is untouched and no staging or backup folder is left."""
    import ehsvctl.io as eio

    out = tmp_path / "out"
    out.mkdir()
    (out / "a.csv").write_text("old a")
    (out / "notes.txt").write_text("the user's own file")
    real, calls = eio.os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 3:  # out/a -> backup, tmp/b -> out/b, then tmp/a -> out/a fails
            raise OSError("disk gone")
        real(src, dst)

    monkeypatch.setattr(eio.os, "replace", replace)
    with pytest.raises(OSError, match="disk gone"):
        with output_dir(out, ["b.csv", "a.csv"], force=True) as tmp:
            (tmp / "b.csv").write_text("new b")
            (tmp / "a.csv").write_text("new a")
    monkeypatch.undo()
    assert sorted(p.name for p in out.iterdir()) == ["a.csv", "notes.txt"]
    assert (out / "a.csv").read_text() == "old a"
    assert (out / "notes.txt").read_text() == "the user's own file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize(
    "comm, state, sigpnd, gone",
    [
        ("python", "S", "0000000000000000", False),
        ("x) Z 4 y", "S", "0000000000000000", False),  # a ')' in the name: the last one counts
        ("python", "Z", "0000000000000000", True),  # zombie
        ("python", "S", "0000000000000100", True),  # SIGKILL (9: bit 8) pending
        ("python", "S", "0000000000004000", False),  # SIGTERM (15) pending: may be handled
    ],
)
def test_gone_reads_the_kernels_process_state(monkeypatch, comm, state, sigpnd, gone):
    """``io._gone`` on proc(5) records: field 3 of /proc/PID/stat after the LAST ')'
    (the command name may hold one), the PF_EXITING flag 0x4, and the pending-signal
    masks of /proc/PID/status (bit n-1 for signal n)."""
    import io as stdio

    import ehsvctl.io as eio

    pid = 4242
    stat = f"{pid} ({comm}) {state} 1 {pid} {pid} 0 -1 4194560 120 0 0 0\n"
    status = f"Name:\t{comm}\nSigPnd:\t{sigpnd}\nShdPnd:\t0000000000000000\n"
    files = {f"/proc/{pid}/stat": stat, f"/proc/{pid}/status": status}
    monkeypatch.setattr(eio.os, "kill", lambda p, s: None)  # the pid exists
    monkeypatch.setattr(
        eio, "open", lambda name, *a, **k: stdio.StringIO(files[name]), raising=False
    )
    assert eio._gone(pid) is gone


def test_write_csv_names_every_column_without_a_unit(tmp_path):
    """The whole message lists each unlabelled column, and nothing is written."""
    import pandas as pd

    from ehsvctl.io import write_csv

    df = pd.DataFrame({"t": [0.0], "x": [1.0], "flag": ["ok"]})
    with pytest.raises(ValueError) as exc:
        write_csv(df, tmp_path / "r.csv", {"t": "s"})
    assert str(exc.value) == "write_csv: no unit for column(s) x, flag"
    assert not (tmp_path / "r.csv").exists()


# -- files every reader opens: plain CSV, CSVW units sidecar, Parquet field units --------
def _table():
    import pandas as pd

    return pd.DataFrame(
        {
            "model": ["C5", "HF#2", "a,b"],  # a '#' and a comma in a label survive
            "t": [0.0, 0.1, 0.2],
            "n": [1, 2, 3],
            "ok": pd.array([True, None, False], dtype="boolean"),
        }
    )


UNITS = dict(model="-", t="s", n="1", ok="-")


def test_csv_is_plain_and_its_units_are_a_csvw_sidecar(tmp_path):
    import csv

    import pandas as pd

    from ehsvctl.io import read_csv, write_csv

    df = _table()
    f = write_csv(df, tmp_path / "r.csv", UNITS)
    back = pd.read_csv(f)  # pandas defaults: the header is the first line
    assert list(back.columns) == list(df.columns)
    pd.testing.assert_series_equal(back["t"], df["t"])
    assert list(back["model"]) == list(df["model"])
    with open(f, newline="") as fh:
        rows = list(csv.reader(fh))  # the csv module's defaults too
    assert rows[0] == list(df.columns) and len(rows) == 1 + len(df)
    meta = json.loads((tmp_path / "r.csv-metadata.json").read_text())
    assert meta["@context"] == "http://www.w3.org/ns/csvw" and meta["url"] == "r.csv"
    cols = meta["tableSchema"]["columns"]
    assert {c["titles"]: c["schema:unitText"] for c in cols} == UNITS
    assert [c["datatype"] for c in cols][:3] == ["string", "number", "integer"]
    assert read_csv(f).attrs["units"] == UNITS


def test_old_units_line_files_are_still_read(tmp_path):
    from ehsvctl.io import csv_units, read_csv

    f = tmp_path / "old.csv"
    f.write_text("# units: model=-, t=s\nmodel,t\nC5#1,0.5\n")
    df = read_csv(f)
    assert list(df.columns) == ["model", "t"] and df["model"][0] == "C5#1"
    assert df.attrs["units"] == csv_units(f) == dict(model="-", t="s")


def test_parquet_carries_units_and_metadata(tmp_path):
    import pandas as pd
    import pyarrow.parquet as pq

    from ehsvctl.io import parquet_units, write_parquet

    df = _table()
    f = write_parquet(df, tmp_path / "r.parquet", UNITS, dict(spec_digest="0123abcd"))
    pd.testing.assert_frame_equal(pd.read_parquet(f), df)
    schema = pq.read_schema(f)
    assert {n: schema.field(n).metadata[b"unit"].decode() for n in df.columns} == UNITS
    assert schema.metadata[b"ehsvctl.spec_digest"] == b"0123abcd"
    assert parquet_units(f) == UNITS
    with pytest.raises(ValueError, match="no unit for column.*ok"):
        write_parquet(df, tmp_path / "s.parquet", dict(model="-", t="s", n="1"))


def test_a_csvs_sidecar_is_part_of_its_output_set(tmp_path):
    from ehsvctl.io import OutputExists, write_csv

    out = tmp_path / "out"
    with output_dir(out, ["r.csv"]) as tmp:
        write_csv(_table(), tmp / "r.csv", UNITS)
    assert sorted(p.name for p in out.iterdir()) == ["r.csv", "r.csv-metadata.json"]
    (out / "r.csv").unlink()  # only the sidecar is left: still an existing output
    with pytest.raises(OutputExists, match="would overwrite r.csv-metadata.json"):
        with output_dir(out, ["r.csv"]):
            pass
    with output_dir(out, ["r.csv"], force=True) as tmp:  # a CSV without units now
        (tmp / "r.csv").write_text("a\n1\n")
    assert sorted(p.name for p in out.iterdir()) == ["r.csv"]  # no stale sidecar


def test_save_csv_writes_the_table_and_its_units_both_or_neither(tmp_path):
    import pandas as pd

    from ehsvctl.io import OutputExists, read_csv, save_csv

    f = save_csv(tmp_path / "rows.csv", _table(), UNITS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rows.csv", "rows.csv-metadata.json"]
    assert read_csv(f).attrs["units"] == UNITS and list(pd.read_csv(f).columns) == list(UNITS)
    with pytest.raises(OutputExists, match="would overwrite rows.csv"):
        save_csv(f, _table().head(1), UNITS)
    assert len(pd.read_csv(f)) == 3  # kept
    with pytest.raises(ValueError, match="no unit for column"):  # nothing half-written
        save_csv(f, _table(), dict(model="-"), force=True)
    assert len(pd.read_csv(f)) == 3 and read_csv(f).attrs["units"] == UNITS
    save_csv(f, _table().head(1), UNITS, force=True)
    assert len(pd.read_csv(f)) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rows.csv", "rows.csv-metadata.json"]
