"""The API's front door: what every request passes before any of it is read.

An ASGI middleware (:class:`RequestGuard`, outermost after FastAPI's own error handling),
so a request that will be refused costs the server a header check and nothing else --
above all, never its body, which is what let a 300 MB unauthenticated upload delay a
supervisor's e-stop by seconds (issue #12):

- **writes** (POST/PUT/PATCH/DELETE under ``/api/``) must present a known token
  (supervisor's or operator's; the route's dependency then checks which role it needs)
  before the body is touched: 401 otherwise. A header that is not ASCII is a wrong
  token, never a server error;
- **token guesses**: a client address whose wrong tokens reach ``max_failures`` within
  ``window_s`` has every further wrong token answered 429 at once (``Retry-After``)
  for the rest of the window -- no connection held, no body read. A *missing* token is
  not a guess and is not counted. A *right* token (supervisor's or operator's) is never
  locked out, on any route: the address cannot tell the supervisor from a guesser
  (all of loopback is one address, so a buggy script or a hostile local process would
  otherwise lock the supervisor out of the console -- seen in the 30-minute soak), and
  telling them apart by the token costs one constant-time comparison. What that gives
  up: during a lockout guesses are still compared, so the lockout no longer slows
  guessing; it refuses guesses cheaply and says so. Slowing guesses is the token's
  length's job: the default token has 96 random bits (``secrets.token_urlsafe(12)``),
  beyond any guessing at the few thousand requests a second this server can answer,
  and the console warns at start about a chosen token shorter than
  :data:`STRONG_TOKEN_CHARS`;
- **write rate**: writes with a known token (supervisor's, operator's) are limited
  per connection, :data:`WRITES_PER_S` a second on average in bursts of
  :data:`WRITE_BURST`, and per token over all its connections together,
  :data:`TOKEN_WRITES_PER_S` (bursts of :data:`TOKEN_WRITE_BURST`); beyond either a
  write is answered 429 at once (``Retry-After``), its body unread. The e-stop and the
  re-arm (:data:`SAFETY_PATHS`) are never limited: a runaway script holding the
  supervisor's token must not keep the supervisor from stopping or re-arming.
  Without a limit such a script kept the console's interpreter busy with full
  requests (an authenticated PUT flood delayed the e-stop past 100 ms, issue #12).
  Per connection first, so one looping script does not use up what the supervisor's
  own tools with the same token have (they are other connections); the per-token cap
  bounds a script that opens many. Such a 429 keeps its connection when the body is
  small (:data:`DRAIN_MAX_BYTES`; it is read and dropped): a closed one would come
  back as a new connection with a fresh bucket. The console's own controls need no HTTP (its
  panel talks to the runtime directly, the operator's stylus and gaze go over
  ``/api/stream``); what is left is parameter changes, trial control and the
  collection page's key presses, a few a second;
- **content type**: a write with a body must say it is JSON (``application/json`` or
  ``+json``): 415 otherwise (FastAPI would otherwise hand the raw bytes to validation);
- **WebSockets** (``/api/stream``): a browser's ``Origin`` must name the configured host
  (any loopback name when that is loopback): 403 otherwise, so no other web page the
  operator has open can drive or read the console (cross-site WebSocket hijacking).

Body sizes are FastAPI's own limit (``max_body_size``: 64 KiB app-wide, more on the
routes that need it), which answers 413 from the Content-Length before reading and caps
a chunked body as it streams in. Around everything, :class:`CloseUnreadBodies` makes
any answer given before its request's body was all received close the connection
(the 413 kept it: the server then read and threw away all of a body whose sender went
on sending, 200 MB in 0.4-0.7 s of the API thread's time).
"""

from __future__ import annotations

import email.message
import ipaddress
import json
import math
import secrets
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.server.rate_limit import BucketsByKey, TokenBucket

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
SAFETY_PATHS = frozenset({"/api/estop", "/api/rearm"})  # never rate-limited
WRITES_PER_S = 20.0  # per connection and token, on average
WRITE_BURST = 40
TOKEN_WRITES_PER_S = 50.0  # per token, all its connections together
TOKEN_WRITE_BURST = 100
MAX_TRACKED_CONNECTIONS = 4096  # bounded memory, whatever the number of connections
DRAIN_MAX_BYTES = 16 * 1024  # a refused write's body read to keep its connection
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
STRONG_TOKEN_CHARS = 16  # e.g. secrets.token_urlsafe(12): 96 random bits


def bearer_token(raw: bytes | None) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header (raw bytes), or None for
    no header, another scheme, or bytes that are not ASCII (which no token we issue or
    accept contains: :func:`token_problem`)."""
    if not raw:
        return None
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        return None
    if text[:7].lower() != "bearer ":
        return None
    return text[7:].strip() or None


def token_problem(token: str) -> str | None:
    """Why ``token`` cannot be a bearer token (it must travel in an HTTP header as
    itself: visible ASCII, no spaces), or None when it can."""
    if not token:
        return "it is empty"
    bad = sorted({c for c in token if not (0x21 <= ord(c) <= 0x7E)})
    if bad:
        shown = ", ".join(repr(c) for c in bad[:5])
        return (
            f"it contains {shown}: a token must be visible ASCII characters without "
            "spaces, to travel in an HTTP Authorization header"
        )
    return None


def tokens_match(presented: str | None, expected: str | None) -> bool:
    """Constant-time comparison on bytes (``compare_digest`` refuses non-ASCII str)."""
    if not presented or not expected:
        return False
    return secrets.compare_digest(
        presented.encode("utf-8", "surrogatepass"), expected.encode("utf-8", "surrogatepass")
    )


@dataclass
class GuessLimiter:
    """Wrong tokens per client address: ``max_failures`` within ``window_s`` locks the
    address out until the window ends. Used on the event loop thread only."""

    max_failures: int = 10
    window_s: float = 60.0
    _failures: dict[str, list[float]] = field(default_factory=dict)
    _max_clients: int = 4096  # bounded memory, whatever the number of addresses

    def retry_after_s(self, client: str, now: float) -> float:
        """Seconds the client is still locked out (0: not locked)."""
        times = self._recent(client, now)
        if len(times) < self.max_failures:
            return 0.0
        return max(0.0, times[0] + self.window_s - now)

    def failed(self, client: str, now: float) -> None:
        if client not in self._failures and len(self._failures) >= self._max_clients:
            self._failures.pop(next(iter(self._failures)))
        times = self._recent(client, now)
        times.append(now)
        del times[: max(0, len(times) - self.max_failures)]
        self._failures[client] = times

    def _recent(self, client: str, now: float) -> list[float]:
        times = [t for t in self._failures.get(client, ()) if now - t < self.window_s]
        if times:
            self._failures[client] = times
        else:
            self._failures.pop(client, None)
        return times


def is_loopback_host(host: str) -> bool:
    """``localhost`` or a loopback address: a console bound there needs no token."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def url_host(host: str) -> str:
    """The host part of a URL for a server bound to ``host`` (a wildcard bind is
    reached on loopback; an IPv6 address goes in brackets)."""
    if host in ("0.0.0.0", "::"):
        return "127.0.0.1"
    return f"[{host}]" if ":" in host else host


def origin_allowed(origin: str | None, configured_host: str, host_header: str | None) -> bool:
    """A WebSocket's ``Origin`` is allowed when absent (not a browser), or when its host
    is the configured host (any loopback name for a loopback host; for a wildcard bind,
    the host the request was sent to)."""
    if origin is None:
        return True
    try:
        origin_host = urlsplit(origin).hostname
    except ValueError:
        return False
    if not origin_host:
        return False
    if configured_host in LOOPBACK_NAMES or configured_host.startswith("127."):
        return origin_host in LOOPBACK_NAMES or origin_host.startswith("127.")
    if configured_host in ("0.0.0.0", "::", ""):
        if not host_header:
            return False
        try:
            return origin_host == urlsplit(f"//{host_header}").hostname
        except ValueError:
            return False
    return origin_host == configured_host.strip("[]").lower()


def _is_json(content_type: str) -> bool:
    msg = email.message.Message()
    msg["content-type"] = content_type
    if msg.get_content_maintype() != "application":
        return False
    sub = msg.get_content_subtype()
    return sub == "json" or sub.endswith("+json")


async def _answer(
    send: Send, status: int, detail: str, headers: Iterable = (), *, close: bool = True
) -> None:
    body = json.dumps({"detail": detail}).encode()
    # close: the unread body, if any, is not waited for
    connection = [(b"connection", b"close")] if close else []
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                *connection,
                *headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


async def _drain(receive: Receive) -> bool:
    """Read a (small, announced) body to its end; False when the client went away."""
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            return False
        if not message.get("more_body", False):
            return True


class RequestGuard:
    """ASGI middleware: the checks of this module's docstring, in that order."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        token: str,
        operator_token: str | None,
        host: str = "127.0.0.1",
        limiter: GuessLimiter | None = None,
        writes_per_s: float = WRITES_PER_S,
        write_burst: int = WRITE_BURST,
        token_writes_per_s: float = TOKEN_WRITES_PER_S,
        token_write_burst: int = TOKEN_WRITE_BURST,
    ) -> None:
        self.app = app
        self.token = token
        self.operator_token = operator_token
        self.host = host
        self.limiter = limiter if limiter is not None else GuessLimiter()
        self._connection_buckets = BucketsByKey(  # by (role, client address, port)
            writes_per_s, write_burst, max_keys=MAX_TRACKED_CONNECTIONS
        )
        # one bucket per known token: two in all, whatever the number of clients
        self._token_buckets = {
            role: TokenBucket(token_writes_per_s, token_write_burst)
            for role in ("supervisor", "operator")
        }

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":
            headers = dict(scope.get("headers") or ())
            origin = _latin1(headers.get(b"origin"))
            if not origin_allowed(origin, self.host, _latin1(headers.get(b"host"))):
                await send({"type": "websocket.close", "code": 1008, "reason": "origin"})
                return
        elif scope["type"] == "http" and scope["method"] in WRITE_METHODS:
            refused = self._refusal(scope)
            if refused is not None:
                if len(refused) > 3 and refused[3] and _small_body(scope):
                    # a write over the rate with the right token, its body a few bytes
                    # already on their way: read and dropped, so its connection stays
                    # (a closed one would come back as a new one with a fresh bucket)
                    if await _drain(receive):
                        await _answer(send, *refused[:3], close=False)
                    return
                await _answer(send, *refused[:3])
                return
        await self.app(scope, receive, send)

    def _refusal(self, scope: Scope) -> tuple | None:
        """None: the request goes on; else (status, detail, headers[, keep]): ``keep``
        only for a write over the rate with a right token, whose connection may stay."""
        if not scope["path"].startswith("/api/"):
            return None
        headers: dict[bytes, bytes] = {}
        for k, v in scope.get("headers") or ():
            headers.setdefault(k, v)
        client = scope["client"][0] if scope.get("client") else "?"
        now = time.monotonic()
        presented = bearer_token(headers.get(b"authorization"))
        has_header = b"authorization" in headers
        role = None
        if tokens_match(presented, self.token):
            role = "supervisor"
        elif tokens_match(presented, self.operator_token):
            role = "operator"
        known = role is not None
        wait_s = 0.0 if known or not has_header else self.limiter.retry_after_s(client, now)
        if wait_s > 0:
            return (
                429,
                f"too many wrong tokens from {client}: try again in {wait_s:.0f} s",
                [(b"retry-after", str(max(1, round(wait_s))).encode())],
            )
        if not known:
            if has_header:
                self.limiter.failed(client, now)
            return (
                401,
                "token required: send 'Authorization: Bearer <token>'",
                [(b"www-authenticate", b"Bearer")],
            )
        content_type = _latin1(headers.get(b"content-type"))
        if _has_body(headers) and not (content_type and _is_json(content_type)):
            return (415, "the body must be JSON: send 'Content-Type: application/json'")
        if scope["path"] not in SAFETY_PATHS:
            bucket = self._over_write_rate(role, scope.get("client"))
            if bucket is not None:
                wait_s = bucket.wait_s()
                return (
                    429,
                    f"too many writes with the {role}'s token (at most "
                    f"{bucket.rate_per_s:g}/s, bursts of {bucket.burst:g}): try again in "
                    f"{wait_s:.2f} s",
                    [(b"retry-after", str(max(1, math.ceil(wait_s))).encode())],
                    True,  # a right token: its small body may be read, its connection kept
                )
        return None

    def _over_write_rate(self, role: str, client: tuple | None) -> TokenBucket | None:
        """Take one write from the connection's bucket, then the token's; the bucket
        that had none (None: the write may go on)."""
        conn = self._connection_buckets.bucket((role, *(client or ("?", 0))))
        if not conn.take():
            return conn
        token = self._token_buckets[role]
        return None if token.take() else token


class CloseUnreadBodies:
    """ASGI wrapper, outermost (around FastAPI's body limit): an answer that starts
    before its request's body was all received says ``Connection: close``, so the server
    closes the connection after it instead of reading the rest of the body to throw it
    away. A refused upload (413 from its announced length, 401, 404, ...) then costs
    the rest of its bytes nothing, however long its sender goes on."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not _has_body(dict(scope.get("headers") or ())):
            await self.app(scope, receive, send)
            return
        received_all = False

        async def receive_noting_the_end() -> Message:
            nonlocal received_all
            message = await receive()
            if message["type"] != "http.request" or not message.get("more_body", False):
                received_all = True
            return message

        async def send_closing_early(message: Message) -> None:
            if message["type"] == "http.response.start" and not received_all:
                headers = [(k, v) for k, v in message.get("headers", ()) if k != b"connection"]
                message = {**message, "headers": [*headers, (b"connection", b"close")]}
            await send(message)

        await self.app(scope, receive_noting_the_end, send_closing_early)


def _small_body(scope: Scope) -> bool:
    """No body, or one announced at most :data:`DRAIN_MAX_BYTES` long (never chunked)."""
    headers = dict(scope.get("headers") or ())
    if b"transfer-encoding" in headers:
        return False
    length = headers.get(b"content-length", b"0").strip() or b"0"
    return length.isdigit() and int(length) <= DRAIN_MAX_BYTES


def _has_body(headers: dict[bytes, bytes]) -> bool:
    if b"transfer-encoding" in headers:
        return True
    length = headers.get(b"content-length")
    return length is not None and length.strip() not in (b"0", b"")


def _latin1(raw: bytes | None) -> str | None:
    return None if raw is None else raw.decode("latin-1")
