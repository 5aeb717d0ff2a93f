"""The viser connection gate (app.server.viser_gate, issue #12): an over-rate browser is
not read (its frames wait in its own socket), a supervisor's connection is read on and
its E-STOP click runs as the frame is read, a foreign Origin is closed before viser
sees a frame. Against a stand-in connection (the websockets surface viser's reader
uses), and against a real viser server and console: these fail at once when a viser
upgrade moves what the gate reaches into. No timing asserts: rates far below or far
above what the test does, waits on conditions with generous timeouts."""

from __future__ import annotations

import asyncio
import socket
import threading
import time

import msgspec
import pytest
from websockets.exceptions import ConnectionClosed, ConnectionClosedOK

from app.runtime.api import EStop
from app.server.console import ConsoleConfig
from app.server.viser_gate import ConnectionGate, ViserGates, WatchedButton
from app.system.runtime import build_console

CLOSED = object()


class FakeConnection:
    """What viser's reader uses of a websockets connection: ``recv()``, ``close()``."""

    def __init__(self, frames=()) -> None:
        self.q: asyncio.Queue = asyncio.Queue()
        for f in frames:
            self.q.put_nowait(f)
        self.pulled = 0
        self.closed: tuple | None = None

    async def recv(self, decode=None):
        item = await self.q.get()
        self.pulled += 1
        if item is CLOSED:
            raise ConnectionClosedOK(None, None)
        return item

    async def close(self, code=1000, reason=""):
        self.closed = (code, reason)
        self.q.put_nowait(CLOSED)


def gui_update(uuid: str, value) -> bytes:
    from viser import _messages

    msg = _messages.GuiUpdateMessage(uuid=uuid, updates={"value": value})
    return msgspec.msgpack.encode(msg.as_serializable_dict())


async def spin_until(cond, max_steps: int = 100_000) -> None:
    for _ in range(max_steps):
        if cond():
            return
        await asyncio.sleep(0)
    raise AssertionError("condition not reached")


def test_an_over_rate_connection_is_not_read_until_its_bucket_refills():
    async def main():
        frames = [gui_update("slider", float(i)) for i in range(10)]
        conn = FakeConnection(frames)
        gate = ConnectionGate(conn, client_id=1, messages_per_s=1e-3, burst=3)
        assert conn.recv == gate.recv  # viser's reader now reads through the gate
        assert [await conn.recv() for _ in range(3)] == frames[:3]
        pending = asyncio.create_task(conn.recv())
        for _ in range(200):
            await asyncio.sleep(0)
        assert not pending.done()
        assert conn.pulled == 3  # the rest wait in the connection, unread and unparsed
        assert gate.paused >= 1 and gate.dropped == 0
        pending.cancel()

    asyncio.run(main())


def test_a_watched_button_click_runs_at_once_behind_its_own_flood():
    async def main():
        clicks = []
        flood = [gui_update("slider", float(i)) for i in range(100)]
        frames = [gui_update("token", "x"), *flood, gui_update("estop", True), *flood[:5]]
        conn = FakeConnection(frames)
        gate = ConnectionGate(conn, client_id=2, messages_per_s=1e-3, burst=1)
        gate.watched = WatchedButton("estop", lambda: clicks.append(time.monotonic()))
        assert await conn.recv() == frames[0]
        pending = asyncio.create_task(conn.recv())
        await spin_until(lambda: conn.pulled == len(frames))
        assert len(clicks) == 1 and gate.clicks == 1
        assert gate.dropped == 105  # read and dropped, never handed to viser
        assert not pending.done()  # the click itself is not handed on either
        # the id in another field (a text typed into a box) is not a click
        conn.q.put_nowait(gui_update("token", "estop"))
        await spin_until(lambda: gate.dropped == 106)
        assert len(clicks) == 1
        pending.cancel()

    asyncio.run(main())


def test_a_refused_origin_is_closed_before_viser_reads_a_frame():
    async def main():
        conn = FakeConnection([gui_update("slider", 1.0)])
        gate = ConnectionGate(conn, client_id=3, allowed=False)
        with pytest.raises(ConnectionClosed):
            await conn.recv()
        assert conn.closed[0] == 1008
        assert gate.passed == 0

    asyncio.run(main())


def test_a_closing_gate_hands_no_frame_on_and_closes_its_connection():
    async def main():
        frames = [gui_update("slider", 1.0), gui_update("slider", 2.0)]
        conn = FakeConnection(frames)
        gate = ConnectionGate(conn, client_id=4)
        assert await conn.recv() == frames[0]
        gate.closing = True  # the console stops: viser's GUI thread pool goes next
        with pytest.raises(ConnectionClosed):
            await conn.recv()
        assert conn.closed == (1001, "console stopping")
        assert gate.passed == 1  # the frame read after closing was dropped

    asyncio.run(main())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _browser(port: int, origin: str | None = None):
    """A viser client as a browser opens it: its version's subprotocol, then a camera
    message (viser builds the client's handle on it)."""
    import viser
    from viser import _messages
    from websockets.sync.client import connect

    ws = connect(
        f"ws://127.0.0.1:{port}",
        subprotocols=[f"viser-v{viser.__version__}"],
        additional_headers={"Origin": origin} if origin else None,
        max_size=None,
        close_timeout=1,
    )
    cam = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(1.0, 1.0, 1.0), fov=1.0, near=0.01, far=100.0,
        image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0),
    )  # fmt: skip
    ws.send(msgspec.msgpack.encode(cam.as_serializable_dict()))
    return ws


def _wait(cond, timeout_s: float = 60.0, what: str = "condition") -> None:
    t_end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def test_the_gate_reaches_what_it_needs_in_the_installed_viser():
    """Fails at once when viser moves its connections or a button's id."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        gates = ViserGates(server, "127.0.0.1")
        assert gates.install()
        clients = []
        server.on_client_connect(clients.append)
        ws = _browser(server.get_port(), origin=f"http://127.0.0.1:{server.get_port()}")
        _wait(lambda: clients and gates.gate(clients[0].client_id) is not None, what="a gate")
        client = clients[0]
        clicked = threading.Event()
        button = client.gui.add_button("E-STOP")
        loop = server.get_event_loop()
        loop.call_soon_threadsafe(gates.watch_button, client.client_id, button, clicked.set)
        _wait(lambda: gates.gate(client.client_id).watched is not None, what="the watch")
        ws.send(gui_update(gates.gate(client.client_id).watched.uuid, True))
        assert clicked.wait(60)
        assert gates.gate(client.client_id).clicks == 1
        ws.close()
    finally:
        server.stop()


def test_a_supervisor_estop_click_lands_while_an_observer_floods(
    recorded_runtime, sim_system_config
):
    rt = recorded_runtime
    vp, ap = _free_port(), _free_port()
    cfg = ConsoleConfig(
        viser_port=vp,
        api_port=ap,
        estop_port=0,
        token="t",
        viser_messages_per_s=1.0,
        viser_message_burst=20,
    )
    c = build_console(sim_system_config, rt, cfg, owns_runtime=False).start()
    flooder = supervisor = None
    try:
        flooder = _browser(vp)
        _wait(lambda: len(c.panels()) == 1, what="the observer's panel")
        (flood_id,) = c.panels()
        sent = 400
        for i in range(sent):  # far over 20 + 1/s: the gate stops reading it
            flooder.send(gui_update("no-such-control", float(i)))
        supervisor = _browser(vp)
        _wait(lambda: len(c.panels()) == 2, what="the supervisor's panel")
        (sup_id,) = set(c.panels()) - {flood_id}
        panel = c.panels()[sup_id]
        c.dispatch.call(lambda: panel.set_supervisor(True))
        gate = c.gates.gate(sup_id)
        assert gate.watched is not None
        supervisor.send(gui_update(gate.watched.uuid, True))
        _wait(lambda: any(isinstance(x, EStop) for x in rt.sent), what="the e-stop")
        (estop,) = [x for x in rt.sent if isinstance(x, EStop)]
        assert estop.who == f"viser:client{sup_id}"
        assert gate.clicks == 1
        flood_gate = c.gates.gate(flood_id)
        assert flood_gate.paused >= 1 and flood_gate.passed < sent
    finally:
        for ws in (flooder, supervisor):
            if ws is not None:
                ws.close()
        c.close()


# ---- new connections: per address and in all ------------------------------------------

SLOW = 1e-3  # connections a second: none comes back during a test


class _Request:
    def __init__(self, headers) -> None:
        self.headers = headers


class _FakeViser:
    """What ViserGates reaches of a viser server: its websocket server's live
    connections by client id."""

    class _Ws:
        def __init__(self) -> None:
            self._live_connections: dict = {}
            self.connect_callbacks: list = []

        def on_client_connect(self, cb) -> None:
            self.connect_callbacks.append(cb)

        def on_client_disconnect(self, cb) -> None:
            pass

    def __init__(self) -> None:
        self._websock_server = self._Ws()


class _Client:
    def __init__(self, client_id: int) -> None:
        self.client_id = client_id


def test_new_connections_are_capped_per_address_and_in_all():
    gates = ViserGates(
        _FakeViser(),
        "127.0.0.1",
        connections_per_s=SLOW,
        connection_burst=2,
        total_connections_per_s=SLOW,
        total_connection_burst=3,
    )
    assert [gates.connection_allowed("10.0.0.1") for _ in range(3)] == [True, True, False]
    assert gates.connection_allowed("10.0.0.2")  # another address: its own bucket
    assert not gates.connection_allowed("10.0.0.3")  # but all together are capped too


def test_a_connection_over_the_rate_is_closed_before_viser_reads_a_frame():
    async def main():
        viser = _FakeViser()
        gates = ViserGates(viser, "127.0.0.1", connections_per_s=SLOW, connection_burst=1)
        assert gates.install()
        (connected,) = viser._websock_server.connect_callbacks
        conns = []
        for cid in (1, 2):
            conn = FakeConnection([gui_update("slider", 1.0)])
            conn.request = _Request({"Origin": "http://127.0.0.1:8080", "Host": "x"})
            conn.remote_address = ("127.0.0.1", 50000 + cid)
            viser._websock_server._live_connections[cid] = conn
            connected(_Client(cid))  # viser's connect callback
            conns.append(conn)
        assert gates.allowed(1) and not gates.allowed(2)  # the console builds no panel
        assert await conns[0].recv() == gui_update("slider", 1.0)
        with pytest.raises(ConnectionClosed):
            await conns[1].recv()
        assert conns[1].closed[0] == 1013 and gates.gate(2).passed == 0
        assert gates.refused_connections == 1

    asyncio.run(main())
