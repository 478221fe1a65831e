"""report.html read as a reader would: in a real headless browser (Chromium).

Runs where a Chromium/Chrome binary is on PATH (Debian: ``apt-get install
chromium``) and is skipped otherwise.  The report (a small envelope, so it is
quick) is opened with a probe script appended; the probe measures the laid-out
page and writes its findings into the DOM, which ``--dump-dom`` returns.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import pytest

BROWSER = next(
    (
        shutil.which(b)
        for b in ("chromium", "chromium-browser", "google-chrome")
        if shutil.which(b)
    ),
    None,
)
pytestmark = pytest.mark.skipif(
    BROWSER is None, reason="no Chromium/Chrome on PATH (Debian: apt-get install chromium)"
)

#: typical reading widths [CSS px]: a desktop window and a laptop half-screen
WIDTHS = (1280, 800)

PROBE = """<script>
window.addEventListener('load', () => {
  const W = document.documentElement.clientWidth;
  const box = e => e.getBoundingClientRect();
  const r = {
    width: W,
    page_width: document.documentElement.scrollWidth,
    images: [...document.images].map(i => ({
      alt: i.alt, loaded: i.complete && i.naturalWidth > 0, right: box(i).right})),
    tables: [...document.querySelectorAll('table')].map(t => ({
      right: box(t).right, scroll: t.scrollWidth, room: t.parentElement.clientWidth})),
    overflowing: [...document.body.querySelectorAll('*')]
      .filter(e => box(e).right > W + 0.5)
      .map(e => e.tagName + ' ' + (e.alt || e.textContent || '').slice(0, 60)),
  };
  const pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(r);
  document.body.appendChild(pre);
});
</script>"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from ehsvctl.linear.report import write_report
    from ehsvctl.linear.tune import Envelope

    out = tmp_path_factory.mktemp("report")
    env = Envelope(psr=(20e6,), load=(0.0, 0.5), speed=(0.0,), models=("C5",))
    write_report(out, envelope=env)
    probe = out / "probe.html"  # beside report.html: relative figure paths resolve
    html = (out / "report.html").read_text()
    assert html.count("</body>") == 1
    probe.write_text(html.replace("</body>", PROBE + "</body>"))
    return probe


def _look(page, width):
    cmd = [
        BROWSER,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        f"--window-size={width},900",
        "--virtual-time-budget=5000",
        "--dump-dom",
        page.as_uri(),
    ]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    m = re.search(r'<pre id="probe">(.*?)</pre>', dom, flags=re.S)
    assert m, f"the page did not finish loading in {BROWSER}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.fixture(scope="module")
def looks(report):
    return {w: _look(report, w) for w in WIDTHS}


@pytest.mark.parametrize("width", WIDTHS)
def test_figures_load(looks, width):
    seen = looks[width]
    assert len(seen["images"]) >= 4  # Bode, root locus, margin map, steps
    for img in seen["images"]:
        assert img["loaded"], img["alt"]


@pytest.mark.parametrize("width", WIDTHS)
def test_tables_fit(looks, width):
    seen = looks[width]
    assert seen["tables"]
    for t in seen["tables"]:
        assert t["scroll"] <= t["room"] + 1 and t["right"] <= seen["width"] + 0.5, t


@pytest.mark.parametrize("width", WIDTHS)
def test_nothing_overflows(looks, width):
    seen = looks[width]
    assert seen["page_width"] <= seen["width"], seen["overflowing"]
    assert not seen["overflowing"]
