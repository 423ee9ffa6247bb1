"""index.html renders in headless Chromium, offline, with every figure decoded and no script error.

Skipped only where no Chromium/Chrome binary is installed, and an error then under
``--require-fixtures`` (CI installs Debian's ``chromium``, see README "Test").
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from snapcheck_testing import require_or_skip
from snapcheck_testing.fakes import fake_result

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")


def _browser():
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _render(browser: str, page, profile, fragment: str = "") -> str:
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
           "--virtual-time-budget=10000", "--dump-dom", page.as_uri() + fragment]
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
    # the 6 figures of the snapshot (with the zone-gas map), all decoded by the browser
    assert attrs.get("data-images-total") == "6"
    assert attrs.get("data-images-loaded") == "6"
    assert attrs.get("data-errors") == ""
    assert "Verdict:" in dom and "run_0000.hdf5" in dom


def _first_column(dom: str, table_id: str) -> list:
    table = re.search(rf'<table id="{table_id}"[^>]*>(.*?)</table>', dom, flags=re.S).group(1)
    body = table[table.index("<tbody>"):]
    return [re.sub(r"<[^>]+>", "", c) for c in re.findall(r"<tr><td[^>]*>(.*?)</td>", body, flags=re.S)]


@pytest.mark.slow
def test_tables_sort_in_the_browser_and_the_contents_link_every_section(tmp_path, request):
    browser = _browser()
    if browser is None:
        require_or_skip(request.config, f"no Chromium/Chrome installed (looked for {', '.join(BROWSERS)})")
    result = fake_result(3)  # zone masses 2.1e9, 1.05e9, 7e8 Msun: by log M_zone the order reverses
    page = result.write_report(tmp_path / "rep")
    plain = _render(browser, page, tmp_path / "p1")
    assert _first_column(plain, "comparison-table") == ["run_0000.hdf5", "run_0001.hdf5", "run_0002.hdf5"]
    attrs = dict(re.findall(r'([\w-]+)="([^"]*)"', re.search(r"<body([^>]*)>", plain).group(1)))
    assert int(attrs["data-sortable-tables"]) >= 4 and attrs["data-errors"] == ""
    up = _render(browser, page, tmp_path / "p2", "#sort=comparison-table:8")  # log M_zone recomputed
    assert _first_column(up, "comparison-table") == ["run_0002.hdf5", "run_0001.hdf5", "run_0000.hdf5"]
    down = _render(browser, page, tmp_path / "p3", "#sort=comparison-table:8:desc")
    assert _first_column(down, "comparison-table") == ["run_0000.hdf5", "run_0001.hdf5", "run_0002.hdf5"]
    # the contents and the comparison rows link to sections that exist
    links = set(re.findall(r'href="#([^"]+)"', plain))
    ids = set(re.findall(r'id="([^"]+)"', plain))
    assert {"comparison", "snap0", "snap2", "snap1-figures", "files"} <= links <= ids
