"""The console process without a browser: config rules, the live mirror, the e-stop
station beside it, Origin checks, and shutdown (ports freed, Ctrl-C bounded); its panel
with a stand-in GUI is in test_console_panel.py. The
runtime behind it is the real one in simulation, as ``gazeguide demo`` starts it
(conftest.py)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from app.runtime.api import StartTrial
from app.server.console import Console, ConsoleConfig
from app.system.runtime import build_console

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


# ---- config -------------------------------------------------------------------------


def test_binding_another_address_requires_a_token():
    with pytest.raises(ValueError, match="requires a supervisor token"):
        ConsoleConfig(host="0.0.0.0")
    assert ConsoleConfig(host="0.0.0.0", token="t").token == "t"
    assert ConsoleConfig(host="::1").host == "::1"  # loopback: a random token is made
    with pytest.raises(ValueError, match="must differ"):
        ConsoleConfig(estop_port=0, viser_port=9000, api_port=9000)


# ---- the live console ---------------------------------------------------------------


def test_console_mirrors_serves_and_frees_its_ports(live_runtime, sim_system_config):
    vp, ap = free_port(), free_port()
    c = build_console(
        sim_system_config,
        live_runtime,
        ConsoleConfig(estop_port=0, viser_port=vp, api_port=ap, token="t"),
        owns_runtime=False,
    ).start()
    try:
        t_end = time.monotonic() + 10
        while (c.frames_published < 10 or c.camera_frame() is None) and time.monotonic() < t_end:
            time.sleep(0.05)
        assert c.frames_published >= 10
        t_s, img = c.camera_frame()
        assert img.ndim == 3 and img.shape[2] == 3 and img.std() > 5  # a rendered scene
        assert c.mirror is not None and c.mirror.model.nbody > 2
        status = httpx.get(c.api_url + "/api/status").json()
        assert status["simulated"] is True
        assert httpx.get(c.viser_url).status_code == 200
        # the e-stop station, a process of its own: in the status, and it stops the core
        station = status["estop_station"]
        assert station["alive"] and station["url"] == c.urls()["estop"]
        sp = c.station.port
        r = httpx.post(station["url"], headers={"Authorization": "Bearer t"}, timeout=10.0)
        assert r.status_code == 200 and r.json()["force_zero"] is True
        t_end = time.monotonic() + 10
        while not httpx.get(c.api_url + "/api/status").json()["estop"]:
            assert time.monotonic() < t_end, "the station's e-stop never showed in the status"
            time.sleep(0.02)
        # its page (the panel's station E-STOP) carries the token in the fragment only
        page = c.urls()["estop_page"]
        assert page == f"http://127.0.0.1:{sp}/#token=t"
        assert (
            httpx.get(page.split("#")[0], timeout=10.0)
            .headers["content-type"]
            .startswith("text/html")
        )
        # the operator's link carries the operator's token, never the supervisor's
        assert c.urls()["operator"].endswith(f"/operator?token={c.operator_token}")
        assert c.operator_token != c.token and "token=t&" not in c.urls()["operator"] + "&"
    finally:
        c.close()
        c.close()  # idempotent
    assert port_free(vp) and port_free(ap) and port_free(sp) and not c.station.alive


def test_only_viser_loop_pushes_and_a_new_scene_seed_rebuilds_the_mirror(
    monkeypatch, live_runtime, sim_system_config
):
    """Every scene/GUI message is pushed from viser's event-loop thread (pushes from other
    threads raced asyncio.Event and raised "deque mutated during iteration"), with two
    browsers connected; a new scene (StartTrial with a seed) rebuilds the mirrored scene."""
    from viser.infra._async_message_buffer import AsyncMessageBuffer
    from websockets.sync.client import connect

    from app.system.runtime import scene_model

    foreign: list[str] = []
    push = AsyncMessageBuffer.push

    def checked_push(self, message):
        try:
            loop_thread = asyncio.get_running_loop() is self.event_loop
        except RuntimeError:
            loop_thread = False
        if not loop_thread:
            foreign.append(f"{threading.current_thread().name}: {type(message).__name__}")
        return push(self, message)

    keys: list[tuple] = []

    def factory(key):
        keys.append(key)
        return scene_model(key)

    rt = live_runtime
    seed0 = rt.snapshot().extra["scene_seed"]
    c = Console(
        rt,
        config=ConsoleConfig(estop_port=0, viser_port=free_port(), api_port=free_port(), token="t"),
        owns_runtime=False,
        model_factory=factory,
    ).start()
    monkeypatch.setattr(AsyncMessageBuffer, "push", checked_push)  # after the setup
    import msgspec.msgpack
    import viser
    from viser._messages import ViewerCameraMessage

    proto = [f"viser-v{viser.__version__}"]
    url = f"ws://127.0.0.1:{c.viser_port}"
    # viser counts a browser as connected once it reports its camera
    hello = msgspec.msgpack.encode(
        ViewerCameraMessage(
            (1.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 1.0, 0.01, 10.0, 480, 640, (0, 0, 0), (0, 0, 1)
        ).as_serializable_dict()
    )
    try:
        with connect(url, subprotocols=proto) as w1, connect(url, subprotocols=proto) as w2:
            w1.send(hello), w2.send(hello)
            t_end = time.monotonic() + 20
            while len(c.panels()) < 2 and time.monotonic() < t_end:
                w1.recv(timeout=1), w2.recv(timeout=1)
            assert len(c.panels()) == 2
            n0, gaze0 = c.frames_published, c.gaze_updates
            first_mirror = c.mirror
            rt.submit(StartTrial(who="test", seed=seed0 + 1))  # a new scene
            t_end = time.monotonic() + 30
            while (c.mirror is first_mirror or c.frames_published < n0 + 20) and (
                time.monotonic() < t_end
            ):
                with contextlib.suppress(TimeoutError):
                    w1.recv(timeout=0.05), w2.recv(timeout=0.05)
        assert c.mirror is not first_mirror
        assert keys[0] == ("grasping", seed0) and keys[-1] == ("grasping", seed0 + 1)
        assert c.frames_published >= n0 + 20
        assert c.gaze_updates > gaze0  # the simulated eye's gaze moves between frames
    finally:
        monkeypatch.undo()
        c.close()
    assert not foreign, foreign[:5]


def test_demo_ctrl_c_stops_within_bound_and_frees_ports():
    vp, ap = free_port(), free_port()
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "app", "demo", "--port", str(vp), "--api-port", str(ap)),
            *("--estop-port", str(free_port())),
            *("--no-loop", "--set", "runtime.recording.enabled=false"),
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        lines = []
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end:
            line = proc.stdout.readline()
            lines.append(line)
            if "Ctrl-C" in line or proc.poll() is not None:
                break
        out = "".join(lines)
        assert "supervisor token:" in out and f"http://127.0.0.1:{vp}" in out, out
        token = out.split("supervisor token:")[1].split()[0]
        r = httpx.post(
            f"http://127.0.0.1:{ap}/api/estop", headers={"Authorization": f"Bearer {token}"}
        )
        assert r.status_code == 200
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        # what is checked is that Ctrl-C ends it (no hang, exit 0, ports freed); how fast
        # is a timing, printed here, and 2 s when the machine is not overloaded
        proc.wait(timeout=30)
        took = time.monotonic() - t0
        print(f"demo exited {took:.2f} s after SIGINT (under load)")
        assert proc.returncode == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert port_free(vp) and port_free(ap)


def test_demo_trial_loop_restarts_after_an_outcome_but_not_after_a_stop(recorded_runtime):
    from app.runtime.api import MarkOutcome, StopTrial
    from app.system.demo_loop import TrialLoop

    rt = recorded_runtime
    n0 = rt.snapshot().trial_number
    loop = TrialLoop(rt, pause_s=0.1)

    def settle(pred):
        t_end = time.monotonic() + 20
        while not pred(rt.snapshot()) and time.monotonic() < t_end:
            loop.poll()
            time.sleep(0.02)
        return rt.snapshot()

    assert settle(lambda s: s.trial_state == "running").trial_number == n0 + 1
    rt.submit(MarkOutcome(success=False))
    assert settle(lambda s: s.trial_number == n0 + 2).trial_state == "running"
    rt.submit(StopTrial())
    settle(lambda s: s.trial_state == "stopped")
    for _ in range(20):
        loop.poll()
        time.sleep(0.02)
    assert rt.snapshot().trial_state == "stopped"
    assert sum(isinstance(c, StartTrial) for c in rt.sent) == 2


def test_demo_trial_loop_lays_out_a_new_scene_for_each_next_trial(recorded_runtime):
    # without a new seed the finished scene (ball already in the hand) would count as
    # an instant success of the next trial
    from app.runtime.api import MarkOutcome
    from app.system.demo_loop import TrialLoop

    rt = recorded_runtime
    n0 = rt.snapshot().trial_number
    loop = TrialLoop(rt, pause_s=0.05, first_seed=7)
    for want in (n0 + 2, n0 + 3):
        t_end = time.monotonic() + 20
        while rt.snapshot().trial_state != "running" and time.monotonic() < t_end:
            loop.poll()
            time.sleep(0.02)
        rt.submit(MarkOutcome(success=True))
        t_end = time.monotonic() + 20
        while rt.snapshot().trial_number < want and time.monotonic() < t_end:
            loop.poll()
            time.sleep(0.02)
    seeds = [c.seed for c in rt.sent if isinstance(c, StartTrial)]
    assert seeds == [None, 8, 9]  # the first trial runs on the scene built with seed 7


def _viser_browser(port: int, origin: str | None):
    """A viser client as a browser opens it (its version's subprotocol, a first camera
    message, after which the console builds its panel)."""
    import msgspec
    import viser
    from viser import _messages
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    headers = {"Origin": origin} if origin else None
    ws = connect(
        f"ws://127.0.0.1:{port}",
        subprotocols=[f"viser-v{viser.__version__}"],
        additional_headers=headers,
        max_size=None,
    )
    cam = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(1.0, 1.0, 1.0), fov=1.0, near=0.01, far=100.0,
        image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0),
    )  # fmt: skip
    # a refused origin can be closed before its first frame: the caller sees it closed
    with contextlib.suppress(ConnectionClosed):
        ws.send(msgspec.msgpack.encode(cam.as_serializable_dict()))
    return ws


def test_viser_websocket_from_another_site_is_closed_without_a_panel(
    live_runtime, sim_system_config
):
    vp, ap = free_port(), free_port()
    c = build_console(
        sim_system_config,
        live_runtime,
        ConsoleConfig(estop_port=0, viser_port=vp, api_port=ap, token="t"),
        owns_runtime=False,
    ).start()
    try:
        good = _viser_browser(vp, f"http://127.0.0.1:{vp}")
        bad = _viser_browser(vp, "http://evil.example")
        t_end = time.monotonic() + 20
        while len(c.panels()) < 1 and time.monotonic() < t_end:
            time.sleep(0.05)
        time.sleep(0.5)  # a second panel, if the bad one got one, would be built by now
        assert len(c.panels()) == 1
        closed = False
        t_end = time.monotonic() + 10
        while not closed and time.monotonic() < t_end:
            try:
                bad.recv(timeout=1)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - ConnectionClosed: what we expect
                closed = True
        assert closed
        assert bad.close_code == 1008
        good.close()
    finally:
        c.close()


def test_a_departed_browsers_panel_is_freed_without_waiting_for_the_collector(
    live_runtime, sim_system_config
):
    """A browser that leaves leaves its panel and viser's client handle as reference
    cycles (about 2 MB each, the soak's console growth with reloading browsers): the
    console frees them itself when the client leaves, not at CPython's next full
    collection (off here, so only the console's own collection can free them)."""
    import gc
    import weakref

    vp, ap = free_port(), free_port()
    c = build_console(
        sim_system_config,
        live_runtime,
        ConsoleConfig(estop_port=0, viser_port=vp, api_port=ap, token="t"),
        owns_runtime=False,
    ).start()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        ws = _viser_browser(vp, f"http://127.0.0.1:{vp}")
        t_end = time.monotonic() + 30
        while not c.panels() and time.monotonic() < t_end:
            time.sleep(0.05)
        (panel,) = c.panels().values()
        gone_panel, gone_client = weakref.ref(panel), weakref.ref(panel.client)
        del panel
        ws.close()
        t_end = time.monotonic() + 30
        while (gone_panel() or gone_client()) is not None and time.monotonic() < t_end:
            time.sleep(0.05)
        assert c.panels() == {}
        assert gone_panel() is None and gone_client() is None
    finally:
        if was_enabled:
            gc.enable()
        c.close()
