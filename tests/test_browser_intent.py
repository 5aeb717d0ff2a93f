"""Browser test of the intent workflow against the real console over the real
(simulated) runtime process: the collection page with the mouse as gaze and space
presses, and the saved CSV matching the presses. (The console loading a model is tested
over the real core in tests/test_intent_api.py: PUT /api/intent/model and the panel.)

Screenshots go to $GAZEGUIDE_SCREENSHOT_DIR (default: a temp dir).
"""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
from pathlib import Path

import numpy as np
import pytest

from app.intent.recording import read_recording
from app.server.console import ConsoleConfig
from app.system.config import shipped_config
from app.system.runtime import build_console, start_runtime

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run",
        "--enable-unsafe-swiftshader", "--use-gl=swiftshader"]  # fmt: skip
TOKEN = "intent-browser-token"
SHOTS = Path(
    os.environ.get(
        "GAZEGUIDE_SCREENSHOT_DIR", str(Path(tempfile.gettempdir()) / "gazeguide-screenshots")
    )
)

if not Path(CHROMIUM).exists() or shutil.which("chromium") is None:
    pytest.skip("Debian chromium not installed", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """Runs are saved under the working directory's recordings/intent (the default)."""
    d = tmp_path_factory.mktemp("intent_browser")
    mp = pytest.MonkeyPatch()
    mp.chdir(d)
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def console(workdir):
    cfg = shipped_config()  # the demo: every device simulated, the shipped intent model
    c = build_console(
        cfg,
        start_runtime(cfg),
        ConsoleConfig(viser_port=free_port(), api_port=free_port(), token=TOKEN),
    ).start()
    yield c
    c.close()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def new_page(browser, external: list[str], size=(1280, 720)):
    ctx = browser.new_context(viewport={"width": size[0], "height": size[1]})
    page = ctx.new_page()
    page.set_default_timeout(60_000)

    def route(r):
        url = r.request.url
        if url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:")):
            r.continue_()
        else:
            external.append(url)
            r.abort()

    page.route("**/*", route)
    return page


def test_collection_page_records_mouse_gaze_and_presses(console, browser, workdir):
    external: list[str] = []
    page = new_page(browser, external)
    page.goto(f"{console.api_url}/web/collect.html?token={TOKEN}")
    page.get_by_text("gaze source: browser mouse").wait_for()
    page.fill("#participant", "P42")
    page.fill("#width-cm", "34.0")
    page.fill("#height-cm", "19.1")
    page.fill("#distance-cm", "60")
    page.fill("#presses", "3")
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "collect_setup.png"))
    page.click("#start")
    page.locator(".num").first.wait_for()
    chosen = []
    for k in range(3):
        page.wait_for_function("document.querySelectorAll('.num.chosen').length === 0")
        box = page.locator(".num").nth(k * 2).bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(x - 150, y - 80)
        page.mouse.move(x, y, steps=8)  # a saccade to the number, then a fixation
        page.wait_for_timeout(2300)
        if k == 0:
            page.screenshot(path=str(SHOTS / "collect_looking.png"))
        page.keyboard.press("Space")
        chosen.append((x, y))
        page.wait_for_timeout(300)
        if k == 0:
            page.screenshot(path=str(SHOTS / "collect_moved.png"))
    page.wait_for_function("window.ggCollect.saved !== undefined || window.ggCollect.error")
    page.screenshot(path=str(SHOTS / "collect_saved.png"))
    run = page.evaluate("window.ggCollect")
    assert run.get("error") is None, run.get("error")
    assert external == [], f"the page fetched from the network: {external}"
    saved = run["saved"]
    csv = Path(saved["csv"])
    if not csv.is_absolute():
        csv = workdir / csv
    assert csv.parent == workdir / "recordings" / "intent"
    rec = read_recording(csv)
    assert rec.sidecar.participant == "P42" and rec.sidecar.screen.width_cm == 34.0
    assert rec.sidecar.screen.width_px == 1280 and rec.sidecar.rate_hz == 60.0
    assert "browser mouse" in rec.sidecar.tracker and not rec.sidecar.synthetic
    # one press row per space press, each the sample nearest the press, gaze on the number
    rows = rec.press_indices
    assert len(rows) == 3 == len(run["presses"]) == saved["n_presses"]
    for row, t_press, (x, y) in zip(rows, run["presses"], chosen, strict=True):
        assert row == int(np.argmin(np.abs(rec.t_s - t_press)))
        assert abs(rec.t_s[row] - t_press) < 0.05
        assert rec.valid[row]
        assert abs(rec.x_px[row] - x) < 2 and abs(rec.y_px[row] - y) < 2
    # the samples are the page's, on its clock, at about the nominal rate
    assert len(rec.t_s) == len(run["t"])
    assert 30 < 1.0 / np.median(np.diff(rec.t_s)) < 70
    # and the recording trains (labels: 2 s of valid samples before each press)
    assert not any("first 2 s" in w for w in saved["warnings"]), saved["warnings"]
