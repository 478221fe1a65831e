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
