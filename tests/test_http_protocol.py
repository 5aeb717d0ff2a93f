"""The served HTTP protocol (httptools with h11's head limit, app.server.http_protocol)
on a real loopback socket, as the console serves it (``http_api.server_config``):
malformed requests get a 4xx and the server goes on; a head too long is refused
however it arrives, before anything of it reaches the app; a normal request with a
body in the same bytes as its head is served."""

from __future__ import annotations

import socket
import time
from contextlib import suppress

import pytest

from app.runtime.api import EStop
from app.server.http_api import create_app
from app.server.http_protocol import MAX_HEAD_BYTES
from tests.test_api_hardening import _raw_request, served
from tests.test_status_path_costs import StillRuntime

TOKEN = "protocol-test-token-0123"


class Runtime(StillRuntime):
    def __init__(self) -> None:
        super().__init__()
        self.sent: list = []

    def submit(self, command) -> None:
        self.sent.append(command)


STATUS = "GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
AUTH = f"Authorization: Bearer {TOKEN}\r\n"
MALFORMED = {
    "no request line": "GARBAGE\r\n\r\n",
    "NUL in a header": "GET /api/status HTTP/1.1\r\nHost: x\r\nX-A: a\x00b\r\n\r\n",
    "length not a number": "PUT /api/params HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n",
    "negative length": "PUT /api/params HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n",
    "two lengths": "PUT /api/params HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\n"
    "Content-Length: 2\r\n\r\nab",
    "length and chunked": "PUT /api/params HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n"
    "Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n",
    "header without colon": "GET /api/status HTTP/1.1\r\nHost: x\r\nNoColon\r\n\r\n",
    "bad chunk size": f"PUT /api/params HTTP/1.1\r\nHost: x\r\n{AUTH}Content-Type: "
    "application/json\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n{}\r\n0\r\n\r\n",
    "non-ASCII path": "GET /api/st\xe4tus HTTP/1.1\r\nHost: x\r\n\r\n",
    "space in path": "GET /api/st atus HTTP/1.1\r\nHost: x\r\n\r\n",
    "unknown version": "GET /api/status HTTP/9.9\r\nHost: x\r\n\r\n",
    "HTTP/2 preface": "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n",
    "non-ASCII header name": "GET /api/status HTTP/1.1\r\nHost: x\r\nX-\xff: a\r\n\r\n",
    "non-ASCII token": "POST /api/estop HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer "
    "t\xf6k\xe9n\r\nContent-Length: 0\r\n\r\n",
    "non-ASCII content type": f"PUT /api/params HTTP/1.1\r\nHost: x\r\n{AUTH}Content-Type: "
    "appl\xe9cation/json\r\nContent-Length: 2\r\n\r\n{}",
    "websocket upgrade without key": "GET /api/stream HTTP/1.1\r\nHost: x\r\n"
    "Upgrade: websocket\r\nConnection: Upgrade\r\n\r\n",
}


def _flood(s: socket.socket, chunk: bytes, max_bytes: int, *, until_answer: bool):
    """Send ``chunk`` after ``chunk`` on ``s`` (non-blocking; bounded: ``max_bytes`` and
    60 s), reading what comes back, until the server cuts the connection off or, with
    ``until_answer``, its answer starts. Returns (bytes sent, answer so far, cut off)."""
    s.setblocking(False)
    sent, answer, cut_off = 0, b"", False
    t_end = time.monotonic() + 60.0
    while sent < max_bytes and time.monotonic() < t_end:
        try:
            answer += s.recv(65536)
        except BlockingIOError:
            pass
        except ConnectionResetError:
            cut_off = True
            break
        if answer and until_answer:
            break
        try:
            sent += s.send(chunk)
        except BlockingIOError:
            time.sleep(0.001)
        except (BrokenPipeError, ConnectionResetError):
            cut_off = True
            break
    return sent, answer, cut_off


def _status_code(answer: bytes) -> int:
    assert answer.startswith(b"HTTP/1.1 "), answer[:80]
    return int(answer[9:12])


@pytest.fixture()
def server():
    rt = Runtime()
    with served(create_app(token=TOKEN, runtime=rt)) as port:
        yield port, rt


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_a_malformed_request_is_4xx_and_the_server_goes_on(server, name):
    port, rt = server
    code = _status_code(_raw_request(port, MALFORMED[name]))
    assert 400 <= code < 500, (name, code)
    assert rt.sent == []  # nothing of it reached the core
    assert _status_code(_raw_request(port, STATUS)) == 200


def test_a_head_that_never_ends_is_refused_after_the_limit(server):
    port, rt = server
    chunk = b"a" * 65536
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(b"GET /api/status HTTP/1.1\r\nHost: x\r\nX-Big: ")
        # 64 MB of header at most (the old protocol took them all)
        sent, answer, _ = _flood(s, chunk, 64 * 2**20, until_answer=True)
        s.settimeout(30)
        with suppress(ConnectionResetError, TimeoutError):
            while b"\r\n" not in answer and (data := s.recv(4096)):
                answer += data
    assert _status_code(answer) == 400
    # refused near the limit: what was sent is the limit, one read over it and what the
    # kernel's socket buffers took (a few MB at most on loopback), never the 64 MB
    assert sent < 16 * 2**20
    assert _status_code(_raw_request(port, STATUS)) == 200


@pytest.mark.parametrize("over", [False, True])
def test_a_head_that_ended_is_measured_before_the_app_sees_it(server, over):
    port, rt = server
    size = MAX_HEAD_BYTES + 100 if over else MAX_HEAD_BYTES - 1000
    head = f"POST /api/estop HTTP/1.1\r\nHost: x\r\n{AUTH}X-Pad: {'p' * size}\r\n"
    code = _status_code(_raw_request(port, head + "Content-Length: 0\r\n\r\n"))
    if over:
        assert code == 400 and rt.sent == []
    else:
        assert code == 200 and isinstance(rt.sent[-1], EStop)


def test_a_body_in_the_same_bytes_as_its_head_is_not_counted_as_head(server):
    port, rt = server
    body = '{"trial": "pause"' + " " * 40_000 + "}"  # JSON whitespace: a 40 kB body
    head = (
        f"POST /api/estop HTTP/1.1\r\nHost: x\r\n{AUTH}Content-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    )
    assert _status_code(_raw_request(port, head + body)) == 200
    assert isinstance(rt.sent[-1], EStop)


@pytest.mark.parametrize("pieces", [1, 3])
def test_a_body_that_ends_in_a_read_of_its_own_is_not_counted_as_head(server, pieces):
    """A large body whose last bytes come in a read after its head's (the collection
    page's recording, 40 kB and more): the read that completes the message is body, not
    the start of a head (CI run of 7478fcf: 400 'Request head too large' here)."""
    port, rt = server
    body = ('{"trial": "pause"' + " " * 60_000 + "}").encode()
    head = (
        f"POST /api/estop HTTP/1.1\r\nHost: x\r\n{AUTH}Content-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode()
    step = -(-len(body) // pieces)
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(head)
        for k in range(pieces):
            time.sleep(0.2)  # so that the server reads them apart (not a timing check)
            s.sendall(body[k * step : (k + 1) * step])
        answer = b""
        while b"\r\n\r\n" not in answer and (data := s.recv(4096)):
            answer += data
    assert _status_code(answer) == 200, answer[:200]
    assert isinstance(rt.sent[-1], EStop)


def test_a_foreign_origin_is_refused_on_the_socket_too(server):
    """The guard's Origin check behind the served protocol's WebSocket upgrade."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    port, _ = server
    url = f"ws://127.0.0.1:{port}/api/stream"
    with pytest.raises(InvalidStatus) as info:
        connect(url, origin="http://evil.example", open_timeout=30)
    assert info.value.response.status_code == 403
    with connect(url, origin="http://127.0.0.1:8000", open_timeout=30) as ws:
        assert '"type": "telemetry"' in ws.recv(timeout=30)


@pytest.mark.parametrize("token", [False, True])
def test_a_refused_upload_whose_sender_goes_on_is_cut_off(server, token):
    """The 413 (from the announced length) closes the connection: the rest of the body
    is never read, however long its sender goes on (the server used to read all of it
    to throw it away)."""
    port, rt = server
    auth = AUTH if token else ""
    head = (
        f"PUT /api/params HTTP/1.1\r\nHost: x\r\n{auth}Content-Type: application/json\r\n"
        f"Content-Length: {300 * 2**20}\r\n\r\n"
    )
    chunk = b" " * 2**20
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(head.encode())
        sent, answer, cut_off = _flood(s, chunk, 200 * 2**20, until_answer=False)
    assert _status_code(answer) == 413 and b"connection: close" in answer.lower()
    assert cut_off and sent < 64 * 2**20  # the kernel's buffers' worth, not the body
    assert rt.sent == []
    assert _status_code(_raw_request(port, STATUS)) == 200
