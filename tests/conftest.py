"""Fixtures shared by the test modules.

``sim_runtime``: the real runtime in simulation, started the way ``gazeguide demo``
starts it (:func:`app.system.runtime.start_runtime` on the system config's embedded
defaults: every device simulated, the core in its own process, SCHED_FIFO when granted).
Two keys differ from the demo: no recording (nothing to keep), and no busy-wait before
each tick (``runtime.realtime.spin_s=0``). Real-time priority stays on: the core's clock
is the simulation's, and at normal priority on a loaded 2-core machine the simulation
fell to a quarter of real time, so every wall-clock wait in a test would have had to
guess the load. The spin goes: at real-time priority it is CPU nobody else can have
(the core took 55 % of a core with it, 35 % without, still 1000 ticks/s and real time,
measured here), and the browser tests' Chromium and servers need that CPU; no test
asserts the loop's jitter (bench/ measures it, with the demo's spin). One runtime per
test module: starting one costs a few seconds, and a module's tests put it back as they
found it (``live_runtime``).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import time
from pathlib import Path

import pytest

# anyio imports its submodules lazily, and the first one a server thread needs (the file
# reading of a static page: anyio.open_file) was then compiled by pytest's assertion
# rewriter (anyio is a pytest plugin) on that thread, beside another thread's compile:
# CPython 3.11 raised "SystemError: AST constructor recursion depth mismatch" and the
# page was never served (CI run of 3839f0c). Imported here, once, on the main thread.
from anyio import open_file  # noqa: E402, F401

os.environ.setdefault("MUJOCO_GL", "egl")

from app.runtime.api import (  # noqa: E402
    ParamsUpdate,
    Rearm,
    ResetTrial,
    SetOperator,
    SetParams,
)
from app.system.build import initial_params  # noqa: E402
from app.system.config import SystemConfig, load_system_config  # noqa: E402

TEST_OVERRIDES = ("runtime.recording.enabled=false", "runtime.realtime.spin_s=0")


@pytest.fixture(scope="session")
def sim_system_config() -> SystemConfig:
    """The demo's system config (embedded defaults) with :data:`TEST_OVERRIDES`."""
    return load_system_config(None, TEST_OVERRIDES)


@pytest.fixture(scope="module")
def sim_runtime(sim_system_config):
    """The real-time runtime over the simulation, as ``gazeguide demo`` starts it."""
    from app.system.runtime import start_runtime

    handle = start_runtime(sim_system_config)
    yield handle
    handle.close()


@pytest.fixture()
def live_runtime(sim_runtime, sim_system_config):
    """The module's runtime for one test; afterwards re-armed, the simulated operator
    back, the initial parameters restored and the trial reset, each through the command
    queue like any client, and waited for."""
    yield sim_runtime
    if not sim_runtime.core_alive:
        return
    initial = initial_params(sim_system_config)
    for cmd in (
        Rearm(who="test-teardown"),
        SetOperator(kind="simulated", who="test-teardown"),
        SetParams(ParamsUpdate(**initial.model_dump()), who="test-teardown"),
        ResetTrial(who="test-teardown"),
    ):
        sim_runtime.submit(cmd)
    # the next test starts from that state, not from its commands still in the queue (a
    # settle, not a check: a test that needs another state waits for it itself)
    end = time.monotonic() + 60.0
    while time.monotonic() < end and sim_runtime.core_alive:
        s = sim_runtime.snapshot()
        if s.trial_state == "idle" and not s.estop and s.extra.get("operator") != "person":
            break
        time.sleep(0.01)


class RecordingRuntime:
    """A runtime handle that remembers every command sent through it (``sent``) and
    passes everything on to the real one."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.sent: list = []

    def submit(self, command) -> None:
        self.sent.append(command)
        self.inner.submit(command)

    def __getattr__(self, name):
        return getattr(self.inner, name)


@pytest.fixture()
def recorded_runtime(live_runtime) -> RecordingRuntime:
    """``live_runtime`` behind a :class:`RecordingRuntime`."""
    return RecordingRuntime(live_runtime)


# ---- browser tests (tests/test_browser_*.py, tests/test_study_report_browser.py) -------
# Headless Debian chromium through Playwright's own package (never `playwright install`),
# software WebGL. One copy of the launch, the free ports and the offline page here.

# the benches' launch settings (bench/browser_lib/chromium.py): one copy of the path and
# of the software-WebGL arguments for tests and benches alike
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench" / "browser_lib"))
from chromium import PATH as CHROMIUM  # noqa: E402
from chromium import WEBGL_ARGS as CHROMIUM_ARGS  # noqa: E402

# Every address but the console on loopback and inline data. A regular expression, not
# a Python predicate: Playwright then matches in the browser's driver and only a request
# that matches waits for this process. A predicate routes every request through the test
# process's sync API, which answers only while the test calls Playwright: a request sent
# just after a click then waited for the test's next call (15-60 s in a status wait).
EXTERNAL_URL = re.compile(r"^(?!(?:https?|wss?)://127\.0\.0\.1(?:[:/]|$)|data:|blob:)")


@pytest.fixture(scope="session")
def free_port():
    """``free_port()``: a TCP port on 127.0.0.1 that nothing listens on now."""
    import socket

    def pick() -> int:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    return pick


@pytest.fixture(scope="session")
def browser_console_config(free_port):
    """``browser_console_config(token=..., ...)``: a :class:`ConsoleConfig` on free ports
    for a console that a test's Chromium shows. The browser draws every scene batch with
    software WebGL (most of a core each time); at the demo's rates (30 frames and up to
    60 gaze batches a second, the camera at 4 Hz) it wanted more CPU than a loaded 2-core
    machine has, and a screenshot of the console waited over 180 s at load 35 (measured
    here). The tests check what is drawn and that it follows the runtime, not how often:
    10 frames/s with the gaze in them, the camera at 2 Hz."""
    from app.server.console import ConsoleConfig

    def make(**kw) -> ConsoleConfig:
        rates = {"publish_hz": 10.0, "gaze_scene_hz": 0.0, "camera_hz": 2.0}
        return ConsoleConfig(
            estop_port=0, viser_port=free_port(), api_port=free_port(), **(rates | kw)
        )

    return make


@pytest.fixture(scope="session")
def screenshot_dir():
    """Where browser tests write their screenshots: $GAZEGUIDE_SCREENSHOT_DIR (CI: a temp
    dir; ``GAZEGUIDE_SCREENSHOT_DIR=docs/screenshots`` refreshes the README's)."""
    import tempfile

    default = Path(tempfile.gettempdir()) / "gazeguide-screenshots"
    d = Path(os.environ.get("GAZEGUIDE_SCREENSHOT_DIR", str(default)))
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def browser():
    """Headless Debian chromium, one per test module (skips when it is not installed)."""
    import shutil

    if not Path(CHROMIUM).exists() or shutil.which("chromium") is None:
        pytest.skip("Debian chromium (/usr/bin/chromium) not installed")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_ARGS))
        yield b
        b.close()


@pytest.fixture()
def offline_page(browser):
    """``offline_page(external, viewport=(w, h))``: a new page that may only reach
    loopback (and inline data); any other request is appended to ``external`` and refused.
    Every page opened is closed after the test, also when it fails: a page left open (a
    console with software WebGL) would keep eating the CPU the next tests need."""
    from playwright.sync_api import Error

    contexts = []

    def open_page(external: list[str], viewport: tuple[int, int] = (1024, 720)):
        ctx = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]})
        contexts.append(ctx)
        page = ctx.new_page()
        # software WebGL on 2 shared (busy) cores is slow: a wait is for a state, never a
        # timing, so the limit only bounds a test that would hang
        page.set_default_timeout(180_000)

        def refuse(r):
            external.append(r.request.url)
            r.abort()

        page.route(EXTERNAL_URL, refuse)
        return page

    yield open_page
    for ctx in contexts:
        with contextlib.suppress(Error):  # closed by the test already
            ctx.close()
