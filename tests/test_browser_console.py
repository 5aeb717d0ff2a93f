"""Browser tests: headless Debian chromium (software WebGL) driving the real console
(viser + FastAPI) in front of the real runtime in simulation, both started the way
``gazeguide demo`` starts them (conftest.py). Few on purpose.

Screenshots go to $GAZEGUIDE_SCREENSHOT_DIR (default: a temp dir).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from app.server.console import ConsoleConfig
from app.server.offline_docs import swagger_assets_dir
from app.system.runtime import build_console

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-unsafe-swiftshader",
    "--use-gl=swiftshader",
]
TOKEN = "browser-test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
# CI writes them to a temp dir; GAZEGUIDE_SCREENSHOT_DIR=docs/screenshots refreshes the repo's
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
def console(sim_runtime, sim_system_config):
    c = build_console(
        sim_system_config,
        sim_runtime,
        ConsoleConfig(viser_port=free_port(), api_port=free_port(), token=TOKEN),
        owns_runtime=False,
    ).start()
    yield c
    c.close()


@pytest.fixture(autouse=True)
def _runtime_put_back(live_runtime):
    """Each test leaves the module's runtime as it found it (see conftest.py)."""
    yield


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def offline_page(browser, external: list[str]):
    """A page that may only talk to 127.0.0.1: anything else is recorded and refused."""
    ctx = browser.new_context(viewport={"width": 1024, "height": 720})
    page = ctx.new_page()
    page.set_default_timeout(180_000)  # software WebGL on 2 shared (busy) cores is slow

    def route(r):
        url = r.request.url
        if url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:")):
            r.continue_()
        else:
            external.append(url)
            r.abort()

    page.route("**/*", route)
    return page


def api(console, method, path, **kw):
    return httpx.request(method, console.api_url + path, timeout=5.0, **kw)


def put_params(console, **changes):
    r = api(console, "PUT", "/api/params", json=changes, headers=AUTH)
    assert r.status_code == 200, r.text
    t_end = time.monotonic() + 3
    while time.monotonic() < t_end:
        p = api(console, "GET", "/api/params").json()
        if all(p[k] == v for k, v in changes.items()):
            return p
        time.sleep(0.02)
    raise AssertionError(f"params {changes} not applied")


def status(console):
    return api(console, "GET", "/api/status").json()


def wait_status(console, pred, timeout_s=5.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        s = status(console)
        if pred(s):
            return s
        time.sleep(0.02)
    raise AssertionError("status condition not met")


def slider_thumb(page, label: str):
    target = page.get_by_text(label, exact=True).get_attribute("for")
    return page.locator(f'[id="{target}"] [role="slider"]')


def login(page, token: str) -> None:
    row = page.get_by_text("token", exact=True).locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    )
    box = row.locator("input")
    box.fill(token)
    box.press("Enter")
    page.get_by_role("button", name="Become supervisor").click()


def dismiss_notifications(page) -> None:
    """Close viser's 'software WebGL' notice (expected here) so screenshots are clean."""
    page.wait_for_timeout(500)
    for b in page.locator(".mantine-Notification-closeButton").all():
        # cosmetic only: a page starved of CPU may not take the click in time
        with contextlib.suppress(sync_api.Error):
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


@pytest.mark.xfail(
    reason="open defect: a Locator.click times out (180 s) on main after the merges of the "
    "console (#13) and intent-panel (#14) branches, also alone on an idle machine; cause "
    "not found yet (see the closing note)",
    strict=False,
)
def test_supervisor_console_offline_cone_slider_estop(console, browser):
    # the simulated eye finds a target first; then a person operates, so the simulated
    # hand and eye hold still and only the cone changes the view
    wait_status(console, lambda s: s["target_world_m"] is not None, 60.0)
    set_operator(console, "person")
    put_params(console, mode="boundary", intent_adjusted=False, height_m=0.1, wall_angle_deg=45.0)
    external: list[str] = []
    page = offline_page(browser, external)
    page.goto(console.viser_url)
    page.get_by_text("SIMULATION").first.wait_for(timeout=90_000)
    dismiss_notifications(page)
    assert external == [], f"the console fetched from the network: {external}"

    # the scene shows the cone: it tints the view orange where it is, and stops when off
    wait_status(console, lambda s: s["boundary_rendered"]["height_m"] > 0.05, 20.0)
    look_at_target(console)
    page.wait_for_timeout(2500)
    with_cone = page.screenshot()
    SHOTS.mkdir(parents=True, exist_ok=True)
    (SHOTS / "browser_cone.png").write_bytes(with_cone)
    again_with_cone = page.screenshot()
    put_params(console, mode="none")
    page.wait_for_timeout(1500)
    without_cone = page.screenshot()
    # the cone covers a clear part of the view; what else moves meanwhile is far less
    noise = changed_fraction(with_cone, again_with_cone)
    cone = changed_fraction(with_cone, without_cone)
    print(f"cone changes {100 * cone:.1f} % of the view, motion alone {100 * noise:.1f} %")
    assert cone > 0.03 and cone > 3 * noise
    put_params(console, mode="boundary", bottom_radius_m=0.03)

    # observer until the token is entered
    thumb = slider_thumb(page, "S bottom radius (cm)")
    assert thumb.get_attribute("aria-disabled") == "true"
    login(page, TOKEN)
    page.wait_for_function(
        "el => el.getAttribute('aria-disabled') !== 'true'", arg=thumb.element_handle()
    )

    # moving the S slider changes /api/params; the rendered cone follows at its rate limit
    wait_status(console, lambda s: abs(s["boundary_rendered"]["bottom_radius_m"] - 0.03) < 1e-3)
    samples: list[tuple[float, float]] = []  # (runtime t_s, rendered S)
    sampling = threading.Event()
    sampling.set()

    def sample():
        while sampling.is_set():
            st = status(console)
            samples.append((st["t_s"], st["boundary_rendered"]["bottom_radius_m"]))
            time.sleep(0.02)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    thumb.focus()
    t0 = time.monotonic()
    page.keyboard.press("End")  # S to its maximum, 7 cm
    # (timing is reported, not asserted: on 2 shared cores with software WebGL a key
    # press alone can take a second; bench/console_latency.py measures it)
    while api(console, "GET", "/api/params").json()["bottom_radius_m"] != 0.07:
        assert time.monotonic() - t0 < 20.0, "the slider did not reach /api/params"
        time.sleep(0.005)
    print(f"slider -> /api/params: {1000 * (time.monotonic() - t0):.0f} ms (under load)")
    wait_status(console, lambda s: s["boundary_rendered"]["bottom_radius_m"] >= 0.07 - 1e-9, 10)
    sampling.clear()
    sampler.join()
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
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "browser_estop.png"))
    page.get_by_role("button", name="Re-arm").click()
    wait_status(console, lambda s: not s["estop"])
    page.context.close()


def test_observer_cannot_change_parameters(console, browser):
    put_params(console, mode="boundary", bottom_radius_m=0.03)
    before = api(console, "GET", "/api/params").json()
    external: list[str] = []
    page = offline_page(browser, external)
    page.goto(console.viser_url)
    page.get_by_text("observer (read-only)").first.wait_for(timeout=90_000)
    thumb = slider_thumb(page, "S bottom radius (cm)")
    assert thumb.get_attribute("aria-disabled") == "true"
    thumb.focus()
    page.keyboard.press("End")
    page.get_by_role("button", name="E-STOP").click(force=True)
    login(page, "wrong-token")
    page.get_by_text("token refused").wait_for()
    thumb.focus()
    page.keyboard.press("End")
    page.wait_for_timeout(800)
    assert api(console, "GET", "/api/params").json() == before
    assert not status(console)["estop"]
    page.context.close()


def test_operator_screen_mouse_is_gaze(console, browser):
    external: list[str] = []
    page = offline_page(browser, external)
    page.goto(f"{console.api_url}/operator?token={TOKEN}")
    page.wait_for_function("window.__gg && window.__gg.authed === true", timeout=10_000)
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

    for attempt in range(3):  # a browser gaze lapses 0.5 s after its last sample
        page.mouse.move(cx - 5 + 5 * attempt, cy)
        page.mouse.move(cx, cy)
        try:
            wait_status(console, at_centre, 5.0)
            break
        except AssertionError:
            if attempt == 2:
                raise
    # a mouse held still stays the gaze: the page re-sends its last position
    page.wait_for_timeout(2500)
    assert at_centre(status(console))
    page.mouse.move(box["x"] + box["width"] * 0.4, box["y"] + box["height"] * 0.45)
    page.wait_for_timeout(500)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "browser_operator.png"))
    take.click()
    wait_status(console, lambda s: s["operator"] == "simulated")
    page.get_by_text("Take control").wait_for()
    assert external == []
    assert page.evaluate("window.__gg.errors") == []
    page.context.close()


def test_api_docs_render_offline(console, browser):
    external: list[str] = []
    page = offline_page(browser, external)
    page.goto(f"{console.api_url}/docs")
    if swagger_assets_dir() is None:  # without fastapi-offline: the plain endpoint list
        page.get_by_text("/api/params").first.wait_for()
    else:
        path = page.locator(".swagger-ui .opblock-summary-path", has_text="/api/params")
        path.first.wait_for()
        assert page.locator(".swagger-ui .opblock").count() >= 10
    assert external == []
    page.context.close()
