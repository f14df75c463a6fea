"""The reports' check in headless Chromium: load a copy of a page with a test-only checker script
and read back what the browser decoded and fetched. Skips (saying why) without Chromium."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-extensions",
    "--disable-default-apps",
    "--virtual-time-budget=10000",
)
#: Test-only checker, injected into a copy of the page: after load, records each image's decoded size
#: and every resource the page fetched, in a <pre id="report-check">; --dump-dom prints it.
CHECKER = """<script>
window.addEventListener('load', () => {
  const imgs = [...document.images].map(i => ({figure: i.dataset.figure || i.id, complete: i.complete,
                                              w: i.naturalWidth, h: i.naturalHeight}));
  const res = performance.getEntriesByType('resource').map(e => e.name);
  const pre = document.createElement('pre');
  pre.id = 'report-check';
  pre.textContent = JSON.stringify({title: document.title, sections: document.querySelectorAll('section').length,
                                    imgs: imgs, resources: res});
  document.body.appendChild(pre);
});
</script>"""
CONTROL = '<img id="broken-control" src="data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAA" alt="control">'


def _chromium() -> str | None:
    for c in CHROMIUM_CANDIDATES:
        p = shutil.which(c)
        if p:
            return p
    return None


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def check_in_chromium(page_path: Path, tmp_path: Path) -> dict:
    """Load ``page_path`` (a copy with the checker) in headless Chromium; the checker's record."""
    exe = _chromium()
    if exe is None:
        pytest.skip(
            "chromium is not installed (Debian: apt-get install chromium; .ci/run installs it when it runs "
            "as root with apt-get): the report's browser check is skipped"
        )
    page = page_path.read_text()
    # the checker needs a script: drop the page's no-script policy in the test copy only
    page = re.sub(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "", page)
    assert "</body>" in page
    checked = tmp_path / "checked.html"
    checked.write_text(page.replace("</body>", CONTROL + CHECKER + "</body>"))
    cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", checked.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="report-check">(.*?)</pre>', proc.stdout, re.S)
    assert m, f"chromium did not load the page (exit {proc.returncode}): {proc.stderr[-800:]}"
    return json.loads(html.unescape(m.group(1)))


def assert_images_decoded(check: dict, report_dir: Path) -> None:
    """Every figure file of ``report_dir`` is an image of the page, decoded at its PNG size."""
    imgs = {i["figure"]: i for i in check["imgs"]}
    control = imgs.pop("broken-control")
    assert control["complete"] and control["w"] == 0  # the checker does see a broken image
    names = {p.stem for p in (report_dir / "figures").glob("*.png")}
    assert set(imgs) == names
    for name, i in imgs.items():
        w, h = _png_size((report_dir / "figures" / f"{name}.png").read_bytes())
        assert i["complete"] and (i["w"], i["h"]) == (w, h), (name, i, (w, h))
