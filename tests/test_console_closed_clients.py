"""Nothing is queued on a closed viser connection: a browser's panel is left out once
its client left viser's client list (viser closes the connection's buffer in the same
loop step, before the console's own ``drop`` job runs), and no posted job runs once the
dispatcher is closed (the console stops viser right after)."""

from __future__ import annotations

import asyncio
import threading

from app.server.console import Console
from app.server.viser_dispatch import ViserDispatcher

WAIT_S = 60.0  # generous: a loaded machine only makes these waits longer


class _Panel:
    def __init__(self) -> None:
        self.refreshed = 0
        self.images = 0

    def refresh(self, snap) -> None:
        self.refreshed += 1

    def set_camera_image(self, image) -> None:
        self.images += 1


class _Server:
    def __init__(self, clients) -> None:
        self.clients = clients

    def get_clients(self):
        return dict(self.clients)


def test_a_panel_whose_client_left_gets_no_update_and_is_dropped():
    console = Console(runtime=None, owns_runtime=False)
    stay, gone = _Panel(), _Panel()
    console.viser_server = _Server({1: object()})  # client 2 has disconnected
    console._panels.update({1: stay, 2: gone})
    console._extra_panels.update({2: _Panel()})
    console._refresh_panels(snap=None)
    console._show_camera(image_rgb=None)
    assert (stay.refreshed, stay.images) == (1, 1)
    assert (gone.refreshed, gone.images) == (0, 0)
    assert set(console.panels()) == {1}
    assert not console._extra_panels  # bounded: a left client's panels do not pile up


def test_no_job_runs_after_close_returns():
    loop = asyncio.new_event_loop()
    t = threading.Thread(target=loop.run_forever, daemon=True)
    t.start()
    try:
        d = ViserDispatcher(loop)
        started, release = threading.Event(), threading.Event()
        ran: list[str] = []

        def slow() -> None:  # a job in progress when the console closes
            started.set()
            release.wait(WAIT_S)
            ran.append("slow")

        d.post(slow)
        d.post(lambda: ran.append("after"))  # same batch, after the slow one
        assert started.wait(WAIT_S)
        closed = threading.Event()
        closer = threading.Thread(target=lambda: (d.close(timeout_s=WAIT_S), closed.set()))
        closer.start()
        # close() waits for the job in progress: it cannot have returned while the job
        # is held (the job only ends once released, below)
        assert not closed.wait(0.3)
        release.set()
        closer.join(WAIT_S)
        assert closed.is_set()
        d.post(lambda: ran.append("late"))
        done = threading.Event()
        loop.call_soon_threadsafe(done.set)  # anything posted would have been drained by now
        assert done.wait(WAIT_S)
        assert ran == ["slow"]
    finally:
        loop.call_soon_threadsafe(loop.stop)
        t.join(WAIT_S)
        loop.close()
