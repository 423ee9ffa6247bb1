"""index.html renders in headless Chromium, offline, with every figure decoded and no script error.

Skipped only where no Chromium/Chrome binary is installed, and an error then under
``--require-fixtures`` (CI installs Debian's ``chromium``, see README "Test").
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from audit_fakes import fake_result
from snapcheck_testing import require_or_skip

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")


def _browser():
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _render(browser: str, page, profile) -> str:
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
           "--virtual-time-budget=10000", "--dump-dom", page.as_uri()]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.slow
def test_report_renders_in_headless_chromium_with_all_figures(tmp_path, request):
    browser = _browser()
    if browser is None:
        require_or_skip(request.config, f"no Chromium/Chrome installed (looked for {', '.join(BROWSERS)})")
    result = fake_result(1)
    page = result.write_report(tmp_path / "rep")
    dom = _render(browser, page, tmp_path / "profile")
    body = re.search(r"<body([^>]*)>", dom)
    assert body, dom[:500]
    attrs = dict(re.findall(r'([\w-]+)="([^"]*)"', body.group(1)))
    # the 5 figures of the snapshot, all decoded by the browser
    assert attrs.get("data-images-total") == "5"
    assert attrs.get("data-images-loaded") == "5"
    assert attrs.get("data-errors") == ""
    assert "Verdict:" in dom and "run_0000.hdf5" in dom
