"""Headless Chromium for the benches: Debian's ``/usr/bin/chromium`` through Playwright's
``executable_path`` (never ``playwright install``; Playwright's own browser builds are not
used), with one of two argument sets.

- :data:`WEBGL_ARGS`: software WebGL (SwiftShader), for the console pages, which render
  WebGL (``bench/console_latency.py``, ``bench/loop.py``, the soak's browsers).
- :data:`PLAIN_ARGS`: no WebGL, for plain pages (the e-stop station's page).

``tests/conftest.py`` keeps its own copy of the WebGL set for its browser fixture: the
tests do not import bench code for their fixtures.
"""

from __future__ import annotations

PATH = "/usr/bin/chromium"
WEBGL_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--enable-unsafe-swiftshader",
    "--use-gl=swiftshader",
)
PLAIN_ARGS = ("--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run")


def launch(playwright, *, webgl: bool):
    """A headless Debian Chromium from ``playwright`` (a started sync Playwright):
    :data:`WEBGL_ARGS` with ``webgl``, :data:`PLAIN_ARGS` without."""
    return playwright.chromium.launch(
        executable_path=PATH, args=list(WEBGL_ARGS if webgl else PLAIN_ARGS)
    )
