"""Refresh the README's pictures (docs/screenshots/console.png, operator.png) from a
running simulated demo, in headless Debian Chromium (/usr/bin/chromium via Playwright).

    .venv/bin/python scripts/screenshots.py [--out docs/screenshots] [--settle-s 20]

Starts ``gazeguide demo`` on free loopback ports, becomes supervisor in the console,
waits for the scene and for a gazed target (so the funnel is in view), and takes the
console page; then takes the operator page with the
person in control and the mouse resting on the camera image. Look at the pictures
before committing them: this script checks nothing about what they show.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

CHROMIUM = "/usr/bin/chromium"
TOKEN = "screenshots-token"
OPERATOR_TOKEN = "screenshots-operator"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_status(api: str, timeout_s: float = 180.0) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            r = httpx.get(f"{api}/api/status", timeout=5.0)
            if r.status_code == 200:
                return r.json()
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    raise SystemExit(f"the demo did not answer at {api} in {timeout_s} s")


def wait_target(api: str, timeout_s: float = 180.0) -> dict:
    """Status once the gaze has picked a target with some confidence, so the shot shows
    the safety funnel around it (a fixed wait could shoot before the first target)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        st = wait_status(api)
        if st.get("target_world_m") is not None and (st.get("scaled_confidence") or 0) > 0.3:
            return st
        time.sleep(0.2)
    raise SystemExit(f"no target was acquired in {timeout_s} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/screenshots", help="folder for the PNGs")
    ap.add_argument("--settle-s", type=float, default=20.0, help="wait before each shot")
    ap.add_argument(
        "--task",
        choices=("grasping", "cutting"),
        default="grasping",
        help="the demo's task; cutting writes console_cutting.png and operator_cutting.png",
    )
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    out = Path(args.out)
    suffix = "" if args.task == "grasping" else f"_{args.task}"
    console_png, operator_png = out / f"console{suffix}.png", out / f"operator{suffix}.png"
    out.mkdir(parents=True, exist_ok=True)
    viser_port, api_port = free_port(), free_port()
    env = dict(os.environ, MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl")
    demo = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "demo", "--port", str(viser_port), "--api-port",
         str(api_port), "--estop-port", str(free_port()), "--token", TOKEN,
         "--operator-token", OPERATOR_TOKEN,
         "--task", args.task],
        env=env,
    )  # fmt: skip
    api = f"http://127.0.0.1:{api_port}"
    try:
        wait_status(api)
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-gl=swiftshader"],
            )
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.set_default_timeout(180_000)
            page.goto(f"http://127.0.0.1:{viser_port}")
            row = page.get_by_text("token", exact=True).locator(
                "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
            )
            row.locator("input").fill(TOKEN)
            row.locator("input").press("Enter")
            page.get_by_text("supervisor", exact=True).first.wait_for()
            page.wait_for_timeout(int(args.settle_s * 1000))
            wait_target(api)
            # close the toasts (software WebGL ...) from the page itself: under load
            # Playwright's click timed out waiting for them to stop sliding in
            page.evaluate(
                "document.querySelectorAll('.mantine-Notification-closeButton')"
                ".forEach(b => b.click())"
            )
            page.wait_for_timeout(1000)
            page.screenshot(path=str(console_png))
            op = browser.new_page(viewport={"width": 1280, "height": 800})
            op.set_default_timeout(180_000)
            op.goto(f"{api}/operator?token={OPERATOR_TOKEN}")
            op.wait_for_function("window.__gg && window.__gg.authed === true")
            op.locator("#take").click()
            box = op.locator("#view").bounding_box()
            op.mouse.move(box["x"] + box["width"] * 0.55, box["y"] + box["height"] * 0.6)
            op.wait_for_timeout(int(args.settle_s * 1000 / 2))
            op.screenshot(path=str(operator_png))
            browser.close()
    finally:
        demo.terminate()
        demo.wait(timeout=30)
    print(f"wrote {console_png} and {operator_png}: look at them")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
