"""The report page in a real browser: Debian's headless chromium loads index.html without console
errors and every <img> decodes (naturalWidth > 0). ``scripts/ensure-browser.sh`` installs chromium
(``make test`` calls it); without it this test skips and says why.

A probe script is put at the top of a copy of the page: it records errors (script errors, failed
resource loads, console.error) and, on load, writes them with each image's naturalWidth into the
DOM, which ``--dump-dom`` prints. A page with a broken image shows the probe can fail."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from test_reports import FakeBackend

from socialdrive.reports.build import build_report

PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  var t = e.target && e.target !== window ? (e.target.tagName + ' ' + String(e.target.src || '').slice(0, 40)) : '';
  window.__errors.push(String(e.message || ('failed to load ' + t)));
}, true);
var __ce = console.error;
console.error = function () { window.__errors.push(Array.prototype.join.call(arguments, ' ')); __ce.apply(console, arguments); };
window.addEventListener('load', function () {
  var imgs = Array.prototype.map.call(document.images, function (i) { return {alt: i.alt, w: i.naturalWidth, h: i.naturalHeight}; });
  var pre = document.createElement('pre');
  pre.id = '__probe';
  pre.textContent = JSON.stringify({errors: window.__errors, images: imgs});
  document.body.appendChild(pre);
});
</script>"""


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _probe(page: Path, tmp_path: Path) -> tuple[dict, str]:
    text = page.read_text()
    probed = page.with_name(f"probe-{page.name}")
    probed.write_text(text.replace("<head>", "<head>" + PROBE, 1))
    cmd = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=10000",
        "--dump-dom",
        probed.resolve().as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="__probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, f"the probe did not run (chromium exit {proc.returncode}): {proc.stderr[-800:]}"
    console = "\n".join(line for line in proc.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line)
    return json.loads(html.unescape(m.group(1))), console


@pytest.mark.skipif(
    _chromium() is None,
    reason="chromium not installed (scripts/ensure-browser.sh installs Debian's chromium with apt-get)",
)
def test_report_page_renders_in_headless_chromium(tmp_path):
    res = build_report(
        ["adaptation", "coordination", "safety", "comparison"],
        "smoke",
        tmp_path / "out",
        backend=FakeBackend(),
        workers=2,
        progress=False,
    )
    page = Path(res["index"])
    result, console = _probe(page, tmp_path)
    assert result["errors"] == [] and console == "", (result["errors"], console)
    n_img = page.read_text().count("<img ")
    assert n_img >= 7 and len(result["images"]) == n_img
    assert all(i["w"] > 0 and i["h"] > 0 for i in result["images"]), result["images"]

    # The probe can fail: a page with an undecodable image is caught.
    broken = tmp_path / "broken.html"
    broken.write_text(
        "<!DOCTYPE html><html><head><meta charset='utf-8'></head><body>"
        "<img alt='bad' src='data:image/png;base64,AAAA'></body></html>"
    )
    result, _ = _probe(broken, tmp_path)
    assert result["images"] == [{"alt": "bad", "w": 0, "h": 0}]
    assert result["errors"], "a failed image load should be recorded"
