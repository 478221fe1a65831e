"""Build and run the exported C harness with the system C compiler."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

__all__ = ["c_compiler", "build_harness", "run_harness"]


def c_compiler() -> str | None:
    """The system C compiler (``cc`` or ``gcc`` on PATH), or None."""
    return shutil.which("cc") or shutil.which("gcc")


def build_harness(directory, cc: str | None = None, flags=("-O2",)) -> Path:
    """Compile ``harness`` in an exported C directory; returns its path.

    Raises ValueError when no C compiler is found, RuntimeError with the
    compiler's message when compilation fails.
    """
    d = Path(directory).resolve()  # the compiler runs in d: no path relative to the caller
    cc = cc or c_compiler()
    if cc is None:
        raise ValueError("no C compiler found (cc or gcc on PATH); install one to build")
    exe = d / "harness"
    cmd = [cc, *flags, "-o", str(exe), "harness.c", "eha.c", "eha_model.c", "-lm"]
    proc = subprocess.run(cmd, cwd=d, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"compiling the harness failed: {proc.stderr.strip()[-2000:]}")
    return exe


def run_harness(
    exe, scenario_file, h: float | None = None, x0: float = 0.0, repeat: int = 0, params=None
):
    """Run a built harness; returns (DataFrame of its CSV, summary dict from stderr).

    ``params``: parameter values by name (``--p NAME=VALUE``; defaults otherwise).
    """
    import io

    import pandas as pd

    cmd = [str(exe), str(scenario_file), "--x0", repr(float(x0))]
    if h is not None:
        cmd += ["--h", repr(float(h))]
    if repeat:
        cmd += ["--repeat", str(int(repeat))]
    for name, value in (params or {}).items():
        cmd += ["--p", f"{name}={float(value)!r}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"harness failed ({proc.returncode}): {proc.stderr.strip()}")
    summary = json.loads(proc.stderr.strip().splitlines()[-1])
    return pd.read_csv(io.StringIO(proc.stdout)), summary
