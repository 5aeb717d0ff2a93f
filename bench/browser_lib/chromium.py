"""Headless Chromium for the benches and the browser tests (a library, not a benchmark:
no ``--json``): Debian's ``/usr/bin/chromium`` through Playwright's ``executable_path``
(never ``playwright install``), with one of two argument sets.

- :data:`WEBGL_ARGS`: software WebGL (SwiftShader), for the console pages, which render
  WebGL (``bench/console_latency.py``, ``bench/loop.py``, the soak's browsers).
- :data:`PLAIN_ARGS`: no WebGL, for plain pages (the e-stop station's page).

``tests/conftest.py``'s browser fixture uses the same path and WebGL set.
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
