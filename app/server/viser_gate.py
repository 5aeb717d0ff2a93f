"""What the console does with each viser WebSocket before viser sees any of its
messages (issue #12). The one module that reaches into viser's internals; should they
move, :meth:`ViserGates.install` says so in the log and the console runs on viser's own
path (tests/test_server_viser_gate.py fails at once, so an upgrade cannot hide it).

Why: viser (1.1) reads each connection in a loop that deserializes every frame and
creates two asyncio tasks for it, with no bound (``infra._infra._message_consumer``),
and a GUI callback then goes to a 32-thread pool. An observer's flood (thousands of
frames a second) filled viser's event loop with over 10,000 ready tasks (measured: the
loop 1-5 s behind, 32 pool threads fighting it for the GIL), and everything else on
that loop -- a supervisor's E-STOP click, a new browser's handshake, the console's own
GUI jobs -- waited behind them: the panel e-stop took p50 1.1 s, p99 2.0 s.

So each connection's ``recv`` is replaced, when viser registers the connection and
before its first frame is read, by a :class:`ConnectionGate`:

- **Origin**: a browser whose page is not on the configured host is closed (1008)
  before any of its frames reaches viser (:func:`app.server.guard.origin_allowed`);
- **new connections**: at most ``connections_per_s`` new connections a second from one
  address (bursts of ``connection_burst``) and ``total_connections_per_s`` from all
  addresses together: a connection over either is closed (1013, try again later)
  before its first frame is read, so it never gets a panel built or the scene sent
  beyond what viser had queued at the handshake. A browser connects once per page
  load; a page that reconnects in a loop (or a script opening sockets) would otherwise
  cost the console a panel each time. All of loopback is one address: a local process
  opening connections at the cap keeps a local supervisor's *new* page out until it
  stops (an open panel and ``POST /api/estop`` are never affected);
- **rate**: at most ``messages_per_s`` frames a second (bursts of ``burst``) reach
  viser from one connection, and at most ``shared_per_s`` from all connections that
  are not a supervisor's together (so many observers cannot add up to a flood either).
  viser's own browser sends at most about 120 a second, and that only while its user
  drags (camera every 20 ms, GUI updates and clicks every 50 ms). Beyond that, a
  connection is not read until its buckets refill: its frames wait in its own socket
  (TCP flow control slows the sender), never in a queue other clients share, and are
  never even parsed;
- **the E-STOP**: a supervisor's panel registers its E-STOP button
  (:meth:`ViserGates.watch_button`). That connection is read on when over its rate (its
  extra frames are dropped unread, so its click is never behind its own backlog), and a
  frame that is a click of that button runs the e-stop right there, on viser's loop, as
  the frame is read: no task queue, no thread pool, nothing of another client's in front
  of it. viser never sees that frame (its click is handled; the button's own coroutine
  callback stays as the path when the gate is not installed).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass

import msgspec

from app.server.guard import origin_allowed
from app.server.rate_limit import BucketsByKey, TokenBucket

log = logging.getLogger(__name__)

MESSAGES_PER_S = 150.0  # viser's browser: <= ~120 frames/s (its own throttles), with room
MESSAGE_BURST = 60
# all connections but the supervisors' together: each frame costs viser's loop two tasks
# and a GUI callback in its pool (~0.3-1 ms on this 2-core machine under load), so this
# keeps that below about a fifth of the loop whatever the number of observers
SHARED_MESSAGES_PER_S = 200.0
SHARED_MESSAGE_BURST = 60
# new connections: a page load is one; a few reloads in a row stay within the burst
CONNECTIONS_PER_S = 1.0  # per address
CONNECTION_BURST = 10
TOTAL_CONNECTIONS_PER_S = 4.0  # all addresses together
TOTAL_CONNECTION_BURST = 20
MAX_TRACKED_ADDRESSES = 4096  # bounded memory, whatever the number of addresses


@dataclass(frozen=True)
class WatchedButton:
    uuid: str
    on_click: Callable[[], None]


def _button_uuid(handle) -> str:
    """The id viser's browser names a button by in its GuiUpdateMessage (private)."""
    return handle._impl.uuid


class ConnectionGate:
    """One connection's receive, gated as the module docstring says. ``conn`` is a
    websockets connection (``recv()``, ``close(code, reason)``); ``recv`` is replaced on
    the instance, which is where viser's reader looks it up."""

    def __init__(
        self,
        conn,
        *,
        client_id: int,
        allowed: bool = True,
        messages_per_s: float = MESSAGES_PER_S,
        burst: int = MESSAGE_BURST,
        shared: TokenBucket | None = None,
        refusal: tuple[int, str] = (1008, "origin not allowed"),
    ) -> None:
        """``shared``: the bucket of all unwatched connections together (None: none);
        ``refusal``: the close code and reason when not ``allowed``."""
        self.client_id = client_id
        self.allowed = allowed
        self.refusal = refusal
        self._conn = conn
        self._recv = conn.recv
        self._bucket = TokenBucket(messages_per_s, burst)
        self._shared = shared
        self.watched: WatchedButton | None = None
        self.passed = 0  # frames handed to viser
        self.dropped = 0  # frames read and dropped unparsed (a watched connection over rate)
        self.paused = 0  # times reading stopped until the bucket refilled
        self.clicks = 0  # watched-button clicks handled here
        self._warned = False
        self.closing = False  # the console is stopping: no frame reaches viser any more
        self.host_header: str | None = None  # as its browser sent it
        conn.recv = self.recv

    async def recv(self, decode: bool | None = None):
        if not self.allowed:
            await self._refuse(decode)
        while True:
            if self.watched is None:
                wait_s = self._bucket.wait_s()
                if self._shared is not None:
                    wait_s = max(wait_s, self._shared.wait_s())
                if wait_s > 0.0:
                    self._over_rate("paused")
                    self.paused += 1
                    await asyncio.sleep(wait_s)
                    continue
            raw = await self._recv(decode)
            if self.closing:
                # viser stops its GUI thread pool next; a frame handed on now would reach
                # it after that ("cannot schedule new futures after shutdown" in the log)
                self.allowed, self.refusal = False, (1001, "console stopping")
                await self._refuse(decode)
            watched = self.watched  # now: the watch may have come while this recv waited
            if watched is not None and self._is_click(raw, watched):
                self.clicks += 1
                try:
                    watched.on_click()
                except Exception:  # the frame is not handed on: a failure is logged
                    log.exception("viser client %s: the watched button failed", self.client_id)
                continue
            if self._bucket.take():
                if watched is None and self._shared is not None:
                    # another gate may have taken the last token meanwhile: this frame
                    # goes on all the same (it is read), the next waits
                    self._shared.take()
                self.passed += 1
                return raw
            self._over_rate("dropping its extra frames")
            self.dropped += 1
            await asyncio.sleep(0)  # reading on must not hold viser's loop

    async def _refuse(self, decode: bool | None):
        await self._conn.close(*self.refusal)
        while True:  # frames already received are dropped; ends in ConnectionClosed
            await self._recv(decode)

    @staticmethod
    def _is_click(raw, watched: WatchedButton) -> bool:
        if not isinstance(raw, bytes) or watched.uuid.encode() not in raw:
            return False  # the cheap test first: a click names the button's id
        try:
            msg = msgspec.msgpack.decode(raw)
        except msgspec.DecodeError:
            return False
        return (
            isinstance(msg, dict)
            and msg.get("type") == "GuiUpdateMessage"
            and msg.get("uuid") == watched.uuid
        )

    def _over_rate(self, action: str) -> None:
        if not self._warned:  # once per connection: a flood must not flood the log
            self._warned = True
            log.warning(
                "viser client %s sends over %g messages/s: %s",
                self.client_id,
                self._bucket.rate_per_s,
                action,
            )


class ViserGates:
    """The gates of one viser server's connections, by client id. Every method runs on
    viser's loop thread (connect callbacks, GUI jobs), except :meth:`gate` (a read)."""

    def __init__(
        self,
        viser_server,
        host: str,
        *,
        messages_per_s: float = MESSAGES_PER_S,
        burst: int = MESSAGE_BURST,
        shared_per_s: float = SHARED_MESSAGES_PER_S,
        shared_burst: int = SHARED_MESSAGE_BURST,
        connections_per_s: float = CONNECTIONS_PER_S,
        connection_burst: int = CONNECTION_BURST,
        total_connections_per_s: float = TOTAL_CONNECTIONS_PER_S,
        total_connection_burst: int = TOTAL_CONNECTION_BURST,
    ) -> None:
        self._viser = viser_server
        self._host = host
        self._rate = messages_per_s
        self._burst = burst
        self._shared = TokenBucket(shared_per_s, shared_burst)
        self._gates: dict[int, ConnectionGate] = {}
        self._per_address = BucketsByKey(
            connections_per_s, connection_burst, max_keys=MAX_TRACKED_ADDRESSES
        )
        self._all_connections = TokenBucket(total_connections_per_s, total_connection_burst)
        self.refused_connections = 0  # closed for the connection rate
        self.installed = False
        self.closing = False

    def connection_allowed(self, address: str) -> bool:
        """Take a new connection from ``address`` out of its bucket and the total's;
        False: over either, the connection is to be closed."""
        if not self._per_address.bucket(address).take():
            return False
        return self._all_connections.take()

    def install(self) -> bool:
        """Gate every connection from now on; False (logged): viser moved its internals."""
        ws = getattr(self._viser, "_websock_server", None)
        if ws is None or not isinstance(getattr(ws, "_live_connections", None), dict):
            log.error(
                "cannot gate viser's connections (viser moved its internals): no Origin "
                "check, no per-browser rate limit, the panel E-STOP goes through viser's queue"
            )
            return False
        ws.on_client_connect(self._connected)
        ws.on_client_disconnect(self._disconnected)
        self.installed = True
        return True

    def gate(self, client_id: int) -> ConnectionGate | None:
        return self._gates.get(client_id)

    def close_all(self) -> None:
        """Stop handing frames to viser, from any thread (the console calls this before
        it stops viser); each connection then closes at its next frame. New connections
        are refused too."""
        self.closing = True
        for gate in list(self._gates.values()):
            gate.closing = True

    def allowed(self, client_id: int) -> bool:
        """False when the connection is being closed for its Origin (True ungated)."""
        gate = self._gates.get(client_id)
        return gate is None or gate.allowed

    def watch_button(self, client_id: int, button, on_click: Callable[[], None]) -> None:
        gate = self._gates.get(client_id)
        if gate is not None:
            gate.watched = WatchedButton(_button_uuid(button), on_click)

    def unwatch(self, client_id: int) -> None:
        gate = self._gates.get(client_id)
        if gate is not None:
            gate.watched = None

    def _connected(self, client) -> None:
        # viser's connect callback: on its loop, before the connection's first frame
        conn = self._viser._websock_server._live_connections.get(client.client_id)
        request = getattr(conn, "request", None)
        if conn is None or request is None or not callable(getattr(conn, "recv", None)):
            log.error("cannot gate viser client %s: viser moved it", client.client_id)
            return
        origin = request.headers.get("Origin")
        allowed = origin_allowed(origin, self._host, request.headers.get("Host"))
        refusal = (1008, "origin not allowed")
        if not allowed:
            log.warning(
                "viser client %s refused: Origin %r is not this host", client.client_id, origin
            )
        else:
            remote = getattr(conn, "remote_address", None)
            address = str(remote[0]) if isinstance(remote, tuple) and remote else "?"
            if not self.connection_allowed(address):
                allowed = False
                refusal = (1013, "too many new connections: try again later")
                self.refused_connections += 1
                if self.refused_connections == 1 or self.refused_connections % 100 == 0:
                    log.warning(
                        "viser client %s from %s refused: over the new-connection rate "
                        "(%d refused so far)",
                        client.client_id, address, self.refused_connections,
                    )  # fmt: skip
        gate = self._gates[client.client_id] = ConnectionGate(
            conn,
            client_id=client.client_id,
            allowed=allowed,
            messages_per_s=self._rate,
            burst=self._burst,
            shared=self._shared,
            refusal=refusal,
        )
        gate.closing = self.closing
        gate.host_header = request.headers.get("Host")

    def host_header(self, client_id: int) -> str | None:
        """The ``Host`` its browser sent (where that browser reaches this machine)."""
        gate = self._gates.get(client_id)
        return None if gate is None else gate.host_header

    def _disconnected(self, client) -> None:
        self._gates.pop(client.client_id, None)
