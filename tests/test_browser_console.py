"""Browser tests: headless Debian chromium (software WebGL) driving the real console
(viser + FastAPI) in front of the real runtime in simulation, both started the way
``gazeguide demo`` starts them (conftest.py). Few on purpose.

Screenshots go to $GAZEGUIDE_SCREENSHOT_DIR (default: a temp dir).
"""

from __future__ import annotations

import contextlib
import threading
import time

import httpx
import numpy as np
import pytest
from playwright.sync_api import Error as PlaywrightError
from viser_input import AFTER_THROTTLE_JS, enter_in_viser_field

from app.runtime.api import StartTrial
from app.server.offline_docs import swagger_assets_dir
from app.system.runtime import build_console

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TOKEN = "browser-test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
# a state the runtime reaches in well under a second when idle; the limit only bounds a
# test on a starved machine (CI and 6 helpers on 2 cores), it is not a timing check
STATE_TIMEOUT_S = 60.0
# one request to the console in the test process: at load 35 one took over 5 s
HTTP_TIMEOUT_S = 30.0


@pytest.fixture(scope="module")
def console(sim_runtime, sim_system_config, browser_console_config):
    c = build_console(
        sim_system_config,
        sim_runtime,
        browser_console_config(token=TOKEN),
        owns_runtime=False,
    ).start()
    yield c
    c.close()


@pytest.fixture(autouse=True)
def _runtime_put_back(live_runtime):
    """Each test leaves the module's runtime as it found it (see conftest.py)."""
    yield


def api(console, method, path, **kw):
    return httpx.request(method, console.api_url + path, timeout=HTTP_TIMEOUT_S, **kw)


def put_params(console, **changes):
    r = api(console, "PUT", "/api/params", json=changes, headers=AUTH)
    assert r.status_code == 200, r.text
    t_end = time.monotonic() + STATE_TIMEOUT_S
    while time.monotonic() < t_end:
        p = api(console, "GET", "/api/params").json()
        if all(p[k] == v for k, v in changes.items()):
            return p
        time.sleep(0.02)
    raise AssertionError(f"params {changes} not applied")


def status(console):
    return api(console, "GET", "/api/status").json()


def wait_status(console, pred, timeout_s=STATE_TIMEOUT_S):
    t_end = time.monotonic() + timeout_s
    s = None
    while time.monotonic() < t_end:
        s = status(console)
        if pred(s):
            return s
        time.sleep(0.02)
    raise AssertionError(f"status condition not met in {timeout_s} s; last status: {s}")


def slider_thumb(page, label: str):
    target = page.get_by_text(label, exact=True).get_attribute("for")
    return page.locator(f'[id="{target}"] [role="slider"]')


def login(page, token: str, *, submit: str) -> None:
    """Enter ``token`` in the panel's token field and submit it with ``submit``:
    ``"enter"`` (the field is a form) or ``"click"`` (the Become supervisor button).
    Only one of the two: a token accepted by Enter hides the token row, button included,
    so a click after it waits for a button that is gone."""
    row = page.get_by_text("token", exact=True).locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    )
    box = row.locator("input")
    if submit == "enter":
        enter_in_viser_field(box, token)
    else:
        box.fill(token)
        box.evaluate(AFTER_THROTTLE_JS)  # the value first (enter_in_viser_field)
        page.get_by_role("button", name="Become supervisor").click()


def dismiss_notifications(page) -> None:
    """Close viser's 'software WebGL' notice (expected here) so screenshots are clean."""
    page.wait_for_timeout(500)
    for b in page.locator(".mantine-Notification-closeButton").all():
        # cosmetic only: a page starved of CPU may not take the click in time
        with contextlib.suppress(PlaywrightError):
            b.click(timeout=10_000)


def look_at_target(console, page_index: int = -1) -> None:
    """Point the newest browser's view at the target from close by."""
    s = status(console)
    tgt = np.asarray(s["target_world_m"])
    client = list(console.viser_server.get_clients().values())[page_index]
    client.camera.position = tgt + np.array([0.0, -0.28, 0.22])
    client.camera.look_at = tgt + np.array([0.0, 0.0, 0.03])


def changed_fraction(png_a: bytes, png_b: bytes) -> float:
    """Fraction of scene pixels (left of the GUI panel) that differ clearly."""
    import cv2

    a, b = (
        cv2.imdecode(np.frombuffer(p, np.uint8), cv2.IMREAD_COLOR).astype(int)
        for p in (png_a, png_b)
    )
    diff = np.abs(a - b).sum(axis=2)[:, : int(a.shape[1] * 0.72)]
    return float((diff > 40).mean())


def set_operator(console, kind: str) -> None:
    r = api(console, "POST", "/api/operator", json={"kind": kind}, headers=AUTH)
    assert r.status_code == 200, r.text
    wait_status(console, lambda s: s["operator"] == kind)


def screenshot_when(page, pred, what: str, timeout_s: float = 2 * STATE_TIMEOUT_S) -> bytes:
    """The first screenshot (one every 0.3 s) for which ``pred(shot)`` holds: a browser
    with software WebGL on busy cores draws a change late, so a fixed wait would be a
    timing check."""
    t_end = time.monotonic() + timeout_s
    while True:
        shot = page.screenshot()
        if pred(shot):
            return shot
        assert time.monotonic() < t_end, f"the view never {what} in {timeout_s} s"
        page.wait_for_timeout(300)


def settled_view(page, after: bytes) -> tuple[bytes, bytes]:
    """Two screenshots in a row, once the view has changed from ``after`` and stopped
    moving (under 0.5 % of the scene's pixels differ between them)."""
    screenshot_when(page, lambda shot: changed_fraction(after, shot) > 0.01, "changed")
    last = [page.screenshot()]

    def still(shot: bytes) -> bool:
        if changed_fraction(last[0], shot) < 0.005:
            return True
        last[0] = shot
        return False

    now = screenshot_when(page, still, "settled")
    return last[0], now


def test_supervisor_console_offline_cone_slider_estop(console, offline_page, screenshot_dir):
    # A fresh trial starts the hand above the scene, where a cone may engage as soon as
    # the simulated eye picks the target (the engagement rule never grows a cone around a
    # hand inside it: a hand left below the target by the trial before would see none).
    # Once it is engaged a person operates, so the hand and the eye hold still and only
    # the cone changes the view.
    set_operator(console, "simulated")
    put_params(console, mode="boundary", intent_adjusted=False, height_m=0.1, wall_angle_deg=45.0)
    before = status(console)["trial_number"]
    console.runtime.submit(StartTrial(who="test", seed=2000 + before))
    wait_status(
        console,
        lambda s: (
            s["trial_number"] > before
            and s["target_world_m"] is not None
            and s["boundary_rendered"]["height_m"] > 0.05
        ),
    )
    set_operator(console, "person")
    wait_status(console, lambda s: s["boundary_rendered"]["height_m"] >= 0.1 - 1e-9)
    external: list[str] = []
    page = offline_page(external)
    page.goto(console.viser_url)
    page.get_by_text("SIMULATION").first.wait_for()
    dismiss_notifications(page)
    assert external == [], f"the console fetched from the network: {external}"

    # the scene shows the cone: it tints the view orange where it is, and stops when off
    before_look = page.screenshot()
    look_at_target(console)
    with_cone, again_with_cone = settled_view(page, before_look)
    (screenshot_dir / "browser_cone.png").write_bytes(with_cone)
    put_params(console, mode="none")
    without_cone = screenshot_when(
        page, lambda shot: changed_fraction(with_cone, shot) > 0.03, "lost the cone"
    )
    # the cone covers a clear part of the view; what else moves meanwhile is far less
    noise = changed_fraction(with_cone, again_with_cone)
    cone = changed_fraction(with_cone, without_cone)
    print(f"cone changes {100 * cone:.1f} % of the view, motion alone {100 * noise:.1f} %")
    assert cone > 3 * noise
    put_params(console, mode="boundary", bottom_radius_m=0.03)

    # observer until the token is entered
    thumb = slider_thumb(page, "S bottom radius (cm)")
    assert thumb.get_attribute("aria-disabled") == "true"
    login(page, TOKEN, submit="enter")
    page.wait_for_function(
        "el => el.getAttribute('aria-disabled') !== 'true'", arg=thumb.element_handle()
    )

    # moving the S slider changes /api/params; the rendered cone follows at its rate limit
    wait_status(console, lambda s: abs(s["boundary_rendered"]["bottom_radius_m"] - 0.03) < 1e-3)
    samples: list[tuple[float, float]] = []  # (runtime t_s, rendered S)
    sampling = threading.Event()
    sampling.set()

    def sample():
        # samples until it has seen the set value itself, so its last sample is the end
        # of the ramp (a wait on another thread could see it between two samples)
        while sampling.is_set():
            st = status(console)
            samples.append((st["t_s"], st["boundary_rendered"]["bottom_radius_m"]))
            if samples[-1][1] >= 0.07 - 1e-9:
                return
            time.sleep(0.02)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    thumb.focus()
    t0 = time.monotonic()
    page.keyboard.press("End")  # S to its maximum, 7 cm
    # (timing is reported, not asserted: on 2 shared cores with software WebGL a key
    # press alone can take a second; bench/console_latency.py measures it)
    while api(console, "GET", "/api/params").json()["bottom_radius_m"] != 0.07:
        assert time.monotonic() - t0 < STATE_TIMEOUT_S, "the slider did not reach /api/params"
        time.sleep(0.005)
    print(f"slider -> /api/params: {1000 * (time.monotonic() - t0):.0f} ms (under load)")
    sampler.join(timeout=STATE_TIMEOUT_S)
    sampling.clear()
    assert not sampler.is_alive(), "the rendered S never reached the set S"
    # the rendered S ramps from 3 to 7 cm at the 5 cm/s rate limit (runtime time), never
    # jumping, and ends at the set value
    s_values = [v for _, v in samples]
    assert s_values == sorted(s_values), "rendered S must move monotonically to the set S"
    for (ta, va), (tb, vb) in zip(samples, samples[1:], strict=False):
        assert vb - va <= 0.05 * (tb - ta) + 1e-6
    ramp = [t for t, v in samples if 0.0305 < v < 0.0695]
    assert ramp and s_values[-1] == pytest.approx(0.07, abs=1e-6)
    t_start = max(t for t, v in samples if v <= 0.0301)
    t_end = min(t for t, v in samples if v >= 0.0699)
    assert t_end - t_start >= 0.04 / 0.05 - 0.05  # 4 cm at 5 cm/s

    # the e-stop button zeroes the force
    put_params(console, mode="guidance", intent_adjusted=False)
    wait_status(console, lambda s: s["force_norm_n"] > 0.01)
    page.get_by_role("button", name="E-STOP").click()
    s = wait_status(console, lambda s: s["estop"])
    assert s["force_norm_n"] == 0.0
    page.wait_for_timeout(600)
    page.screenshot(path=str(screenshot_dir / "browser_estop.png"))
    page.get_by_role("button", name="Re-arm (trial resumes)").click()
    wait_status(console, lambda s: not s["estop"])

    # the station's E-STOP in the panel: the browser posts it to the e-stop station (a
    # frame of the station's own page), past the console's process
    health = f"http://127.0.0.1:{console.station.port}/health"
    acked = httpx.get(health, timeout=HTTP_TIMEOUT_S).json()["core_acked"]
    wait_status(console, lambda s: s["force_norm_n"] > 0.01)
    frame = page.frame_locator('iframe[title="e-stop station"]')
    frame.get_by_role("button", name="E-STOP").click()
    frame.locator('#answer[data-state="stopped"]').wait_for()
    s = wait_status(console, lambda s: s["estop"])
    assert s["force_norm_n"] == 0.0
    assert httpx.get(health, timeout=HTTP_TIMEOUT_S).json()["core_acked"] == acked + 1
    page.wait_for_timeout(600)
    page.screenshot(path=str(screenshot_dir / "browser_station_estop.png"))
    page.get_by_role("button", name="Re-arm (trial resumes)").click()
    wait_status(console, lambda s: not s["estop"])
    page.context.close()


def test_observer_cannot_change_parameters(console, offline_page):
    put_params(console, mode="boundary", bottom_radius_m=0.03)
    before = api(console, "GET", "/api/params").json()
    external: list[str] = []
    page = offline_page(external)
    page.goto(console.viser_url)
    page.get_by_text("observer (read-only)").first.wait_for()
    thumb = slider_thumb(page, "S bottom radius (cm)")
    assert thumb.get_attribute("aria-disabled") == "true"
    thumb.focus()
    page.keyboard.press("End")
    # a click on the disabled button (dispatched: a forced mouse click waits for a frame
    # that a starved software-WebGL page may not draw for minutes) changes nothing
    page.get_by_role("button", name="E-STOP").dispatch_event("click")
    login(page, "wrong-token", submit="click")
    page.get_by_text("token refused").wait_for()
    assert page.locator('iframe[title="e-stop station"]').count() == 0  # no station page
    thumb.focus()
    page.keyboard.press("End")
    page.wait_for_timeout(800)
    assert api(console, "GET", "/api/params").json() == before
    assert not status(console)["estop"]
    page.context.close()


def test_operator_screen_mouse_is_gaze(console, offline_page, screenshot_dir):
    external: list[str] = []
    page = offline_page(external)
    page.goto(f"{console.api_url}/operator?token={TOKEN}")
    page.wait_for_function("window.__gg && window.__gg.authed === true")
    page.wait_for_function("window.__gg.telemetry && window.__gg.telemetry.simulated")
    assert page.locator("#sim").is_visible()
    box = page.locator("#view").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    # the person takes control (SetOperator through POST /api/operator): from then on the
    # mouse over the camera image is the gaze
    take = page.locator("#take")
    take.wait_for(state="visible")
    assert take.text_content() == "Take control"
    take.click()
    wait_status(console, lambda s: s["operator"] == "person")
    page.get_by_text("Hand back to the simulated operator").wait_for()
    assert "a person" in page.locator("#operator").text_content()

    def at_centre(s) -> bool:  # the centre of the 640 x 480 camera image
        g = s["gaze_px"]
        return bool(g) and abs(g[0] - 320) < 2 and abs(g[1] - 240) < 2

    page.mouse.move(cx - 5, cy)
    page.mouse.move(cx, cy)
    wait_status(console, at_centre)
    # A mouse held still stays the gaze: the runtime counts a gaze as lost 0.5 s after its
    # last sample, and a still mouse sends no pointermove, so the page re-sends its last
    # position. Held 2.5 s (five lapse times), then the still mouse must be the gaze.
    # Without the re-send the gaze is lost after 0.5 s and stays lost (as it does when the
    # pointer leaves the image, below), so the wait fails; a browser starved of CPU for
    # over 0.5 s may lose the gaze for a moment and the re-send brings it back, which is
    # load, not a defect (a timing is not asserted here; bench/console_latency.py).
    page.wait_for_timeout(2500)
    held = wait_status(console, at_centre)
    print(f"held-still gaze {held['gaze_px']} px after 2.5 s")
    page.mouse.move(box["x"] + box["width"] * 0.4, box["y"] + box["height"] * 0.45)
    wait_status(console, lambda s: s["gaze_px"] is not None and abs(s["gaze_px"][0] - 320) > 20)
    page.wait_for_timeout(500)
    page.screenshot(path=str(screenshot_dir / "browser_operator.png"))
    # the pointer off the image (the letterbox left of it): no gaze, and it stays lost
    page.mouse.move(box["x"] + 5, cy)
    wait_status(console, lambda s: s["gaze_px"] is None)
    page.wait_for_timeout(1000)
    assert status(console)["gaze_px"] is None
    take.click()
    wait_status(console, lambda s: s["operator"] == "simulated")
    page.get_by_text("Take control").wait_for()
    assert external == []
    assert page.evaluate("window.__gg.errors") == []
    page.context.close()


def test_offline_page_refuses_only_what_is_not_loopback(console, offline_page):
    # what every browser test's "fetched from the network" check stands on
    external: list[str] = []
    page = offline_page(external)
    page.goto(f"{console.api_url}/api/params")
    outcome = page.evaluate(
        """async (urls) => Promise.all(urls.map((u) => fetch(u).then(
            (r) => r.status, () => "refused")))""",
        [
            f"{console.api_url}/api/status",
            "http://example.invalid/x.js",
            "http://127.0.0.1.example.invalid/y",
        ],
    )
    assert outcome == [200, "refused", "refused"]
    # (the two fetches run at once: in either order)
    assert sorted(external) == ["http://127.0.0.1.example.invalid/y", "http://example.invalid/x.js"]
    page.context.close()


def test_api_docs_render_offline(console, offline_page):
    external: list[str] = []
    page = offline_page(external)
    page.goto(f"{console.api_url}/docs")
    if swagger_assets_dir() is None:  # without fastapi-offline: the plain endpoint list
        page.get_by_text("/api/params").first.wait_for()
    else:
        path = page.locator(".swagger-ui .opblock-summary-path", has_text="/api/params")
        path.first.wait_for()
        assert page.locator(".swagger-ui .opblock").count() >= 10
    assert external == []
    page.context.close()
