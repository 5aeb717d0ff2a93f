"""The loads of ``bench/estop.py``, each run in a process of its own (never the
measuring one, whose GIL would otherwise be part of the figure): unauthenticated large
uploads, an authenticated PUT flood, and viser observers flooding GUI events (with a
minimal viser client, :class:`ViserClient`, that the bench's supervisor uses too)."""

from __future__ import annotations

import contextlib
import os
import socket
import time

UPLOAD_BYTES = 300 * 1024 * 1024
_messages = None  # viser._messages, imported by the first ViserClient


def uploader(api_port: int, stop, counts) -> None:
    head = (
        "PUT /api/params HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        f"Content-Length: {UPLOAD_BYTES}\r\n\r\n"
    ).encode()
    chunk = b" " * (1024 * 1024)
    while not stop.is_set():
        try:
            with socket.create_connection(("127.0.0.1", api_port), timeout=5) as s:
                s.sendall(head)
                sent = 0
                s.settimeout(0.0)
                answer = b""
                while sent < UPLOAD_BYTES and not stop.is_set():
                    with contextlib.suppress(BlockingIOError):
                        answer += s.recv(4096)
                    if answer:
                        break
                    try:
                        sent += s.send(chunk)
                    except BlockingIOError:
                        time.sleep(0.001)
                s.settimeout(5)
                while b"\r\n" not in answer and not stop.is_set():
                    data = s.recv(4096)
                    if not data:
                        break
                    answer += data
                code = answer[9:12].decode() if answer.startswith(b"HTTP/") else "none"
        except OSError:
            code = "conn_error"
        counts[code] = counts.get(code, 0) + 1


def put_flooder(api_port: int, token: str, stop, counts) -> None:
    import httpx

    auth = {"Authorization": f"Bearer {token}"}
    with httpx.Client(base_url=f"http://127.0.0.1:{api_port}", headers=auth, timeout=10) as c:
        while not stop.is_set():
            try:
                code = str(c.put("/api/params", json={"sigma": 0.4}).status_code)
            except httpx.HTTPError:
                code = "conn_error"
            counts[code] = counts.get(code, 0) + 1


def _viser_messages(raw: bytes) -> list[dict]:
    """viser's server-to-client wire format: sizes, zstd-compressed msgpack, buffers."""
    import msgspec
    import zstandard

    size = int.from_bytes(raw[0:8], "little")
    clen = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16 : 16 + clen], max_output_size=size)
    return list(msgspec.msgpack.decode(inner).get("messages", ()))


class ViserClient:
    """A minimal viser browser: connects, collects the GUI it is sent, sends updates."""

    def __init__(self, viser_port: int) -> None:
        import viser
        from websockets.sync.client import connect

        global _messages
        from viser import _messages  # the wire messages a browser sends

        self.ws = connect(
            f"ws://127.0.0.1:{viser_port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
            # read on in the background whatever this client does, so the server's
            # keepalive pings are answered (drain() throws the backlog away)
            max_queue=None,
            open_timeout=20,
            close_timeout=2,
        )
        self.gui: dict[str, dict] = {}  # label -> {"uuid", "type"}
        # viser counts a client as connected (and the console builds its panel) on its
        # first camera message, as a browser sends on load
        self._send(
            _messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0), position=(1.0, 1.0, 1.0), fov=1.0, near=0.01,
                far=100.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )  # fmt: skip

    def _send(self, msg) -> None:
        import msgspec

        self.ws.send(msgspec.msgpack.encode(msg.as_serializable_dict()))

    def collect(self, seconds: float, want: tuple[str, ...] = (), enabled: str = "") -> bool:
        """Read what the server sends for up to ``seconds``: until every label of
        ``want`` is known and, with ``enabled``, that control was enabled (an update
        with ``disabled`` false). True when that happened."""
        t_end = time.monotonic() + seconds
        seen_enabled = not enabled
        while time.monotonic() < t_end:
            if want and all(w in self.gui for w in want) and seen_enabled:
                return True
            try:
                raw = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if not isinstance(raw, bytes):
                continue
            for m in _viser_messages(raw):
                kind = m.get("type", "")
                if kind.startswith("Gui") and "uuid" in m and isinstance(m.get("props"), dict):
                    label = m["props"].get("label")
                    if label:
                        self.gui.setdefault(label, {"uuid": m["uuid"], "type": kind})
                if enabled and kind == "GuiUpdateMessage" and enabled in self.gui:
                    updates = m.get("updates") or {}
                    if m.get("uuid") == self.gui[enabled]["uuid"]:
                        seen_enabled = seen_enabled or updates.get("disabled") is False
        return bool(want and all(w in self.gui for w in want) and seen_enabled)

    def drain(self) -> None:
        while True:
            try:
                self.ws.recv(timeout=0)
            except TimeoutError:
                return

    def send_update(self, label: str, value) -> None:
        self._send(
            _messages.GuiUpdateMessage(uuid=self.gui[label]["uuid"], updates={"value": value})
        )

    def close(self) -> None:
        self.ws.close()


def gui_flooder(viser_port: int, stop, counts) -> None:
    """Floods until ``stop``; a connection the server closes is replaced by a new one
    (at most one a second), as a hostile page reloading would."""
    while not stop.is_set():
        t_conn = time.monotonic()
        try:
            c = ViserClient(viser_port)
            c.collect(20.0, want=("S bottom radius (cm)", "Start trial"))
        except Exception:  # noqa: BLE001 - a client that cannot connect is counted
            counts["conn_error"] = counts.get("conn_error", 0) + 1
            stop.wait(1.0)
            continue
        counts[f"connected_{os.getpid()}"] = 1  # one key per observer: no lost update
        flood(c, stop, counts)
        stop.wait(max(0.0, 1.0 - (time.monotonic() - t_conn)))


def flood(c: ViserClient, stop, counts) -> None:
    targets = [(lb, v) for lb, v in (("S bottom radius (cm)", 4.0), ("Start trial", True))]
    targets = [(lb, v) for lb, v in targets if lb in c.gui]
    i = 0
    try:
        while not stop.is_set() and targets:
            label, value = targets[i % len(targets)]
            c.send_update(label, value + (i % 2) * 0.5 if isinstance(value, float) else value)
            i += 1
            if i % 200 == 0:
                c.drain()
                counts["sent"] = counts.get("sent", 0) + 200
    except Exception:  # noqa: BLE001 - the server closed us: counted, not fatal
        counts["closed"] = counts.get("closed", 0) + 1
    finally:
        with contextlib.suppress(Exception):
            c.close()
