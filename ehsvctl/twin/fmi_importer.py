"""Drive an exported FMU the way the FMI reference importer does, from C.

``csrc/fmi3_importer.c`` (the project's own, built with the system C
compiler against the FMI 3 headers FMPy ships) loads the FMU's shared library
with ``dlopen``, instantiates it for Model Exchange, reads every declared
variable (``time`` included) at its first sample as Modelica's ``fmusim``
does, probes undeclared value references with Get and Set (each must return
``fmi3Error``), sets input steps at events and integrates with fixed-step
RK4.  :func:`run_importer` returns its trajectory and the probe record.
"""

from __future__ import annotations

import io
import json
import subprocess
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from importlib import resources
from pathlib import Path

from ._fmi import FMI_ERROR, fmi_headers
from ._signals import INPUTS
from .harness import c_compiler

__all__ = ["build_importer", "run_importer", "H_RK4", "FMI_ERROR"]

#: RK4 step [s]: explicit, so below the stiff modes' stability limit (the spool
#: end-stop and the friction at stick, ~1e4-1e5 1/s); 1.2 s of the seed take ~1 s
H_RK4 = 1e-5


def build_importer(directory, cc: str | None = None) -> Path:
    """Compile ``fmi3_importer`` into ``directory``; ValueError without a compiler."""

    cc = cc or c_compiler()
    if cc is None:
        raise ValueError("no C compiler found (cc or gcc on PATH); install one to build")
    d = Path(directory).resolve()
    src = d / "fmi3_importer.c"
    src.write_text(resources.files("ehsvctl.twin").joinpath("csrc/fmi3_importer.c").read_text())
    exe = d / "fmi3_importer"
    cmd = [cc, "-O2", "-std=c99", "-I", fmi_headers(), "-o", str(exe), str(src), "-ldl", "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"compiling fmi3_importer failed: {proc.stderr.strip()[-2000:]}")
    return exe


def _variables(description: str) -> tuple[str, str, list[tuple[str, int, str]]]:
    """Instantiation token, model identifier and (name, value reference, causality)."""
    root = ET.fromstring(description)
    me = root.find("ModelExchange")
    if me is None:
        raise ValueError("the FMU has no Model Exchange interface")
    rows = [
        (v.attrib["name"], int(v.attrib["valueReference"]), v.attrib.get("causality", "local"))
        for v in root.find("ModelVariables") or []
    ]
    return root.attrib["instantiationToken"], me.attrib["modelIdentifier"], rows


def run_importer(path, scenario, dt=1e-3, h=H_RK4, params=None, exe=None):
    """Run the FMU at ``path`` over ``scenario`` in the C importer.

    Returns ``(DataFrame t + outputs every dt, probe dict)``; ``params`` sets
    parameters by name in Initialization Mode.  RuntimeError if the importer
    fails (a crash included: its signal is named).
    """
    import pandas as pd

    from .replay import scenario_csv

    with tempfile.TemporaryDirectory(prefix="ehsvctl-fmi-") as tmp:
        d = Path(tmp)
        with zipfile.ZipFile(path) as z:
            z.extractall(d / "fmu")
        token, ident, rows = _variables((d / "fmu" / "modelDescription.xml").read_text())
        so = sorted((d / "fmu" / "binaries").glob(f"*/{ident}.so"))
        if not so:
            raise RuntimeError(f"{path}: no shared library for this platform in the FMU")
        (d / "scenario.csv").write_text(scenario_csv(scenario))
        exe = exe or build_importer(d)
        vr = {n: r for n, r, _ in rows}
        time_vr = next(r for _, r, c in rows if c == "independent")
        cmd = [str(exe), str(so[0]), token, str(d / "scenario.csv"), "--h", repr(h),
               "--dt", repr(dt), "--time-vr", str(time_vr),
               "--vrs", ",".join(str(r) for _, r, c in rows if c != "independent")]  # fmt: skip
        for n in INPUTS:
            cmd += ["--in", f"{n}={vr[n]}"]
        for n, _, c in rows:
            if c == "output":
                cmd += ["--out", f"{n}={vr[n]}"]
        for n, value in (params or {}).items():
            cmd += ["--p", f"{vr[n]}={float(value)!r}"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        what = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
        raise RuntimeError(f"fmi3_importer failed ({what}): {proc.stderr.strip()[-500:]}")
    probes = json.loads(proc.stderr.strip().splitlines()[-1])
    return pd.read_csv(io.StringIO(proc.stdout)), probes
