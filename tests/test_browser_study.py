"""Browser tests of a study session (issue #13), on the real simulated runtime: the
console's camera panel, e-stop pausing the trial, the token field, the operator role
and 20 hand-overs from the operator page. Headless Debian chromium (software WebGL).

Screenshots go to $GAZEGUIDE_SCREENSHOT_DIR (default: a temp dir).
"""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import httpx  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.runtime.api import StartTrial  # noqa: E402
from app.runtime.local import InProcessRuntime  # noqa: E402
from app.server.console import ConsoleConfig  # noqa: E402
from app.system.build import build_core, build_devices  # noqa: E402
from app.system.config import load_system_config  # noqa: E402
from app.system.runtime import build_console  # noqa: E402

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-gl=swiftshader"]
SUP, OP = "study-supervisor", "study-operator"
AS_SUP = {"Authorization": f"Bearer {SUP}"}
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
def console():
    cfg = load_system_config(None)  # the demo's: everything simulated
    rt = InProcessRuntime(build_core(build_devices(cfg), cfg))
    cc = ConsoleConfig(viser_port=free_port(), api_port=free_port(), token=SUP, operator_token=OP)
    c = build_console(cfg, rt, cc).start()
    yield c
    c.close()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def status(console) -> dict:
    return httpx.get(console.api_url + "/api/status", timeout=5.0).json()


def wait_status(console, pred, timeout_s=15.0) -> dict:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        s = status(console)
        if pred(s):
            return s
        time.sleep(0.05)
    raise AssertionError(f"status never matched; last: {s}")


def new_page(browser):
    page = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
    page.set_default_timeout(60_000)  # software WebGL on shared cores is slow
    return page


def running_trial(console) -> None:
    if status(console)["trial_state"] != "running":
        console.runtime.submit(StartTrial(who="test"))
        wait_status(console, lambda s: s["trial_state"] == "running")


def test_console_camera_panel_token_field_and_estop_pause(console, browser):
    running_trial(console)
    page = new_page(browser)
    page.goto(console.viser_url)
    page.get_by_text("Become supervisor").wait_for()
    # the token field is masked and Enter submits it (no click on the button)
    box = page.locator("form input.mantine-TextInput-input")
    masked = box.evaluate("e => getComputedStyle(e).webkitTextSecurity")
    assert masked == "disc"
    box.fill(SUP)
    box.press("Enter")
    page.get_by_text("supervisor", exact=True).first.wait_for()
    # the camera panel: a readable image with the overlay, whatever the 3D view shows
    import cv2

    page.get_by_text("Camera (gaze: green ring, target: red cross)").wait_for()
    deadline = time.monotonic() + 30
    while True:  # the panel's image: the largest <img> on the page
        imgs = [
            (im.bounding_box() or {"width": 0, "height": 0}, im) for im in page.locator("img").all()
        ]
        bb, img = max(imgs, key=lambda p: p[0]["width"] * p[0]["height"])
        pix = cv2.imdecode(np.frombuffer(img.screenshot(), np.uint8), cv2.IMREAD_COLOR)
        if pix.std() > 10 or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert bb["width"] >= 240 and bb["height"] >= 160, bb
    assert pix.std() > 10  # a rendered scene, not the blank placeholder
    # e-stop from the panel: the trial pauses, its clock stops, the headline says so
    page.get_by_role("button", name="E-STOP").click()
    s = wait_status(console, lambda s: s["estop"] and s["trial_state"] == "paused")
    t_paused = s["trial_elapsed_s"]
    page.get_by_text("paused").first.wait_for()
    page.wait_for_timeout(1500)
    assert status(console)["trial_elapsed_s"] == pytest.approx(t_paused)
    page.get_by_text("E-stop pressed").first.wait_for()  # the fault in plain words
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "console_estop_paused.png"))
    page.get_by_role("button", name="Re-arm (trial resumes)").click()
    s = wait_status(console, lambda s: not s["estop"] and s["trial_state"] == "running")
    assert s["trial_elapsed_s"] >= t_paused
    page.context.close()


def test_operator_page_role_state_and_twenty_handovers(console, browser):
    running_trial(console)
    page = new_page(browser)
    page.goto(f"{console.api_url}/operator?token={OP}")
    page.wait_for_function("window.__gg && window.__gg.authed === true", timeout=20_000)
    assert "(operator)" in page.locator("#role").text_content()
    page.locator("#trial-state").filter(has_text="running").wait_for()
    assert "space" in page.locator("#help").text_content()
    # the operator token may not e-stop or start trials
    r = httpx.post(
        console.api_url + "/api/estop", headers={"Authorization": f"Bearer {OP}"}, timeout=5
    )
    assert r.status_code == 403
    take = page.locator("#take")
    take.wait_for(state="visible")
    box = page.locator("#view").bounding_box()
    for i in range(20):
        want = "person" if i % 2 == 0 else "simulated"
        take.click()
        wait_status(console, lambda s, w=want: s["operator"] == w)
        # the button gave up the focus: space works the gripper, never the button
        assert page.evaluate("document.activeElement.id") != "take"
        page.mouse.move(box["x"] + box["width"] * (0.3 + 0.02 * i), box["y"] + box["height"] / 2)
        page.keyboard.down(" ")
        page.wait_for_timeout(60)
        page.keyboard.up(" ")
        page.wait_for_timeout(100)
        s = status(console)
        assert s["operator"] == want, (i, s["operator"])
        assert s["faults"] == [], (i, s["faults"])
    page.locator("#trial-state").wait_for()
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "operator_page.png"))
    # an e-stop shows on the operator page: paused, in plain words
    httpx.post(console.api_url + "/api/estop", headers=AS_SUP, timeout=5)
    page.locator("#trial-state").filter(has_text="paused").wait_for()
    page.locator("#faults li").filter(has_text="E-stop pressed").wait_for()
    page.screenshot(path=str(SHOTS / "operator_page_estop.png"))
    httpx.post(console.api_url + "/api/rearm", headers=AS_SUP, timeout=5)
    wait_status(console, lambda s: not s["estop"])
    assert page.evaluate("window.__gg.errors") == []
    page.context.close()
