"""The README's Python tour runs as written."""

import re
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def test_readme_python_block_runs():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python block"
    ns = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for code in blocks:
            exec(compile(code, "README.md", "exec"), ns)
    assert ns["res"].to_pandas().shape[0] > 1000  # 1.2 s on a 1 ms grid
    assert ns["sys"].ninputs == 3 and "x" in ns["sys"].output_labels
