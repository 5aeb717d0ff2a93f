"""The HTML study report opens in headless Debian Chromium: tables, figures decoded,
the SIMULATION banner of a simulated study; a screenshot is kept to look at."""

from __future__ import annotations

import sqlite3

import pytest

from app.study.html_report import write_html_report
from app.study.report import build_report
from tests.test_study_report import build_constructed_study

pytestmark = [pytest.mark.browser]


def test_html_report_renders_in_chromium(tmp_path, browser, screenshot_dir):
    folder = tmp_path / "sim-study"
    build_constructed_study(folder)
    db = sqlite3.connect(folder / "study.sqlite")
    db.execute("UPDATE trials SET simulated = 1")
    db.commit()
    db.close()
    out = write_html_report(build_report(folder), folder / "report" / "report.html", folder=folder)
    page = browser.new_page(viewport={"width": 1200, "height": 1400})
    try:
        requests: list[str] = []
        page.on("request", lambda r: requests.append(r.url))
        page.goto(out.as_uri())
        assert page.locator("#simulation-banner").inner_text().startswith("SIMULATION")
        assert "SIMULATION" in page.title()
        rows = page.locator("table.conditions tr")
        assert rows.count() == 1 + 5  # header + the 5 cutting conditions
        assert "no assistance" in rows.nth(1).inner_text()
        assert page.locator("table.chi2 tr").count() == 1 + 10
        assert page.locator("table.ttest tr").count() == 1 + 4
        imgs = page.locator(".figs img")
        assert imgs.count() == 3
        widths = page.eval_on_selector_all(".figs img", "els => els.map(e => e.naturalWidth)")
        assert all(w > 300 for w in widths)  # the PNGs decoded
        assert all(u.startswith(("file:", "data:")) for u in requests)  # nothing fetched
        page.screenshot(path=str(screenshot_dir / "study_report.png"), full_page=True)
    finally:
        page.close()
