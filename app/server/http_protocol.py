"""The HTTP/1.1 protocol the console's API is served with: uvicorn's httptools one (a C
parser: uvicorn's pure-Python h11 cost the API thread most of its time under a request
flood or a stream of uploads, time the e-stop then waited for; issue #12), with the one
limit h11 had and httptools lacks: the size of a request's head.

httptools takes a request line and headers of any length; uvicorn keeps adding to them.
One client sending a 64 MB header line held the API's thread for seconds here and grew
the console by 128 MB (a status poll right after it took 975 ms; h11 answered 400 after
16 KiB). So a head longer than :data:`MAX_HEAD_BYTES` is answered 400 and its connection
closed, as h11 did: one that has not ended after that many bytes at once, one that
ended longer (its request line and headers counted) before it reaches the app.
"""

from __future__ import annotations

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

MAX_HEAD_BYTES = 16 * 1024  # h11's limit in uvicorn (h11_max_incomplete_event_size)


class HeadTooLarge(ValueError):
    """A request head over :data:`MAX_HEAD_BYTES` (raised in the parser's callback:
    httptools stops, uvicorn answers 400 and closes the connection)."""


class BoundedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol; a request head longer than :data:`MAX_HEAD_BYTES`
    gets 400 and a closed connection.

    While a head has not ended, the bytes of each read that ended inside it are counted
    (at most one read, up to 256 KiB, passes the limit before the answer); a read in
    which a head ended or a message completed (a body's start or end, or the next
    pipelined request, may be in the same bytes) starts the count anew, and body bytes
    are never counted (their limits are
    the app's, see :mod:`app.server.http_api`). A head that ended is measured as parsed
    (request target, header names and values) before the app sees the request."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._head_bytes = 0  # bytes of reads that ended inside the current head
        self._parser_events = 0  # heads ended and messages completed
        self._in_body = False

    def data_received(self, data: bytes) -> None:
        events_before = self._parser_events
        super().data_received(data)
        # A read in which a head ended or a message completed is not all head: the end
        # of a body (a large upload's last read) or a pipelined request may be in it.
        if self._parser_events != events_before or self._in_body:
            self._head_bytes = 0
            return
        self._head_bytes += len(data)
        if self._head_bytes > MAX_HEAD_BYTES and not self.transport.is_closing():
            self.logger.warning("Request head over %d bytes: refused.", MAX_HEAD_BYTES)
            self.send_400_response("Request head too large.")

    def on_headers_complete(self) -> None:
        self._parser_events += 1
        self._in_body = True
        size = len(self.url) + sum(len(name) + len(value) + 4 for name, value in self.headers)
        if size > MAX_HEAD_BYTES:
            raise HeadTooLarge(f"request head of {size} bytes (at most {MAX_HEAD_BYTES})")
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        self._parser_events += 1
        self._in_body = False
        super().on_message_complete()
