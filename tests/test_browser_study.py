"""Browser tests of a study session (issue #13), on the real simulated runtime: the
console's camera panel, e-stop pausing the trial, the token field, the operator role
and 20 hand-overs from the operator page. Headless Debian chromium (software WebGL).

Screenshots go to $GAZEGUIDE_SCREENSHOT_DIR (default: a temp dir).
"""

from __future__ import annotations

import time

import httpx
import numpy as np
import pytest
from viser_input import enter_in_viser_field

from app.runtime.api import StartTrial
from app.system.runtime import build_console

pytestmark = [pytest.mark.browser, pytest.mark.slow]

SUP, OP = "study-supervisor", "study-operator"
AS_SUP = {"Authorization": f"Bearer {SUP}"}
# a state the runtime reaches in well under a second when idle; the limit only bounds a
# test on a starved machine, it is not a timing check
STATE_TIMEOUT_S = 60.0
# one request to the console in the test process: at load 35 one took over 5 s
HTTP_TIMEOUT_S = 30.0


@pytest.fixture(scope="module")
def console(sim_runtime, sim_system_config, browser_console_config):
    """The console in front of the runtime as ``gazeguide demo`` starts them (its own
    core process, conftest.py), with separate supervisor and operator tokens."""
    cc = browser_console_config(token=SUP, operator_token=OP)
    c = build_console(sim_system_config, sim_runtime, cc, owns_runtime=False).start()
    yield c
    c.close()


@pytest.fixture(autouse=True)
def _runtime_put_back(live_runtime):
    """Each test leaves the module's runtime as it found it (see conftest.py)."""
    yield


def status(console) -> dict:
    return httpx.get(console.api_url + "/api/status", timeout=HTTP_TIMEOUT_S).json()


def wait_status(console, pred, timeout_s=STATE_TIMEOUT_S) -> dict:
    t_end = time.monotonic() + timeout_s
    s = None
    while time.monotonic() < t_end:
        s = status(console)
        if pred(s):
            return s
        time.sleep(0.05)
    raise AssertionError(f"status never matched; last: {s}")


def person_operates(console) -> None:
    """A person (with no input) operates: the simulated hand holds still, so a trial can
    end only by its time limit, never by a success while a slow page catches up."""
    r = httpx.post(
        console.api_url + "/api/operator",
        json={"kind": "person"},
        headers=AS_SUP,
        timeout=HTTP_TIMEOUT_S,
    )
    assert r.status_code == 200, r.text
    wait_status(console, lambda s: s["operator"] == "person")


def fresh_running_trial(console) -> None:
    """A trial that has just started (StartTrial restarts a running one): it has its
    whole time limit ahead, so it cannot end (timeout, success) during the next steps."""
    before = status(console)["trial_number"]
    # a new scene seed: the same world after a success would be judged done at once
    console.runtime.submit(StartTrial(who="test", seed=1000 + before))
    wait_status(console, lambda s: s["trial_state"] == "running" and s["trial_number"] > before)


def test_console_camera_panel_token_field_and_estop_pause(console, offline_page, screenshot_dir):
    external: list[str] = []
    page = offline_page(external, (1280, 800))
    page.goto(console.viser_url)
    page.get_by_text("Become supervisor").wait_for()
    # the token field is masked and Enter submits it (no click on the button)
    box = page.locator("form input.mantine-TextInput-input")
    masked = box.evaluate("e => getComputedStyle(e).webkitTextSecurity")
    assert masked == "disc"
    enter_in_viser_field(box, SUP)
    page.get_by_text("supervisor", exact=True).first.wait_for()
    # the camera panel: a readable image with the overlay, whatever the 3D view shows
    import cv2

    page.get_by_text("Camera (gaze: green ring, target: red cross)").wait_for()
    deadline = time.monotonic() + 2 * STATE_TIMEOUT_S  # the first rendered frame, under load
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
    # e-stop from the panel: the trial pauses, its clock stops, the headline says so (a
    # fresh trial: the simulated operator may have finished one while the page loaded)
    person_operates(console)
    fresh_running_trial(console)
    page.get_by_role("button", name="E-STOP").click()
    s = wait_status(console, lambda s: s["estop"] and s["trial_state"] == "paused")
    t_paused = s["trial_elapsed_s"]
    page.get_by_text("paused").first.wait_for()
    page.wait_for_timeout(1500)
    assert status(console)["trial_elapsed_s"] == pytest.approx(t_paused)
    page.get_by_text("E-stop pressed").first.wait_for()  # the fault in plain words
    page.screenshot(path=str(screenshot_dir / "console_estop_paused.png"))
    page.get_by_role("button", name="Re-arm (trial resumes)").click()
    s = wait_status(console, lambda s: not s["estop"] and s["trial_state"] == "running")
    assert s["trial_elapsed_s"] >= t_paused
    assert external == [], f"the console fetched from the network: {external}"
    page.context.close()


def test_operator_page_role_state_and_twenty_handovers(console, offline_page, screenshot_dir):
    external: list[str] = []
    page = offline_page(external, (1280, 800))
    page.goto(f"{console.api_url}/operator?token={OP}")
    page.wait_for_function("window.__gg && window.__gg.authed === true")
    fresh_running_trial(console)  # after the page loaded: a trial can end meanwhile
    assert "(operator)" in page.locator("#role").text_content()
    page.locator("#trial-state").filter(has_text="running").wait_for()
    assert "space" in page.locator("#help").text_content()
    # the operator token may not e-stop or start trials
    r = httpx.post(
        console.api_url + "/api/estop",
        headers={"Authorization": f"Bearer {OP}"},
        timeout=HTTP_TIMEOUT_S,
    )
    assert r.status_code == 403
    take = page.locator("#take")
    take.wait_for(state="visible")
    box = page.locator("#view").bounding_box()
    label = {"person": "Hand back to the simulated operator", "simulated": "Take control"}
    for i in range(20):
        want = "person" if i % 2 == 0 else "simulated"
        shown = "simulated" if want == "person" else "person"
        # the button acts on the operator the page last saw, as a person's click does:
        # click once the page shows the last hand-over (its telemetry lags under load)
        take.filter(has_text=label[shown]).wait_for()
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
    page.screenshot(path=str(screenshot_dir / "operator_page.png"))
    # an e-stop shows on the operator page: paused, in plain words (on a fresh trial: the
    # 20 hand-overs' presses count as attempts and may have ended the one before)
    person_operates(console)
    fresh_running_trial(console)
    page.locator("#trial-state").filter(has_text="running").wait_for()
    httpx.post(console.api_url + "/api/estop", headers=AS_SUP, timeout=HTTP_TIMEOUT_S)
    page.locator("#trial-state").filter(has_text="paused").wait_for()
    page.locator("#faults li").filter(has_text="E-stop pressed").wait_for()
    page.screenshot(path=str(screenshot_dir / "operator_page_estop.png"))
    httpx.post(console.api_url + "/api/rearm", headers=AS_SUP, timeout=HTTP_TIMEOUT_S)
    wait_status(console, lambda s: not s["estop"])
    assert page.evaluate("window.__gg.errors") == []
    assert external == [], f"the operator page fetched from the network: {external}"
    page.context.close()
