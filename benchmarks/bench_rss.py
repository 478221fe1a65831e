"""Peak resident memory of a full ``ehsvctl bench`` run (target <= 300 MB).

Runs the CLI in a child process and reads the child's peak RSS from
``getrusage(RUSAGE_CHILDREN)``; prints one JSON object.  Not a test.

    python benchmarks/bench_rss.py
"""

from __future__ import annotations

import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_MB = 300.0


def _exe() -> list[str]:
    exe = Path(sys.executable).with_name("ehsvctl")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "ehsvctl"]


def main() -> dict:
    out = Path(tempfile.mkdtemp(prefix="ehsvctl-rss-"))
    try:
        env = dict(os.environ, MPLBACKEND="Agg")
        t0 = time.perf_counter()
        proc = subprocess.run(
            [*_exe(), "bench", "--out", str(out / "run"), "--no-progress"],
            env=env,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    # ru_maxrss is KiB on Linux, bytes on macOS
    peak_mb = ru.ru_maxrss / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)
    report = dict(
        benchmark="ehsvctl bench peak RSS",
        machine=dict(
            platform=platform.platform(),
            cpu_count=os.cpu_count(),
            python=platform.python_version(),
        ),
        returncode=proc.returncode,
        wall_s=round(wall, 3),
        peak_rss_mb=round(peak_mb, 1),
        target_mb=TARGET_MB,
        target_met=bool(proc.returncode == 0 and peak_mb <= TARGET_MB),
    )
    if proc.returncode != 0:
        report["stderr"] = proc.stderr.strip().splitlines()[-3:]
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
