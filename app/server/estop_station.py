"""The e-stop station: a supervisor's e-stop over HTTP that waits for no one.

A small process of its own (``spawn``), SCHED_FIFO below the core when granted, with
its own port (``--estop-port``, 8001 by default). It does one thing: a request ::

    POST /estop[?trial=pause|abort]        Authorization: Bearer <supervisor token>

raises the core's station line (:mod:`app.runtime.station_line`); the core zeroes the
force at its next tick edge (pausing or aborting the trial, recording the event) and
acknowledges; the station answers ``200 {"estop": true, "force_zero": true,
"core_ack_ms": ...}`` once it has. A core that does not acknowledge within
:data:`ACK_TIMEOUT_S` (dead, restarting) gets ``503`` with ``force_zero: false`` -- the
e-stop is still signalled, and a restarted core comes back e-stopped anyway.

Why a process apart: the console's e-stop (``POST /api/estop``, the panel's E-STOP)
shares its process with viser, the scene, the camera and every request; under the
soak's combined load (three browsers, the fuzzer, a PUT flood, two cores) its p99 was
0.6-0.7 s, although its own work is a millisecond (issue #12). The station's work is
bounded and it takes the CPU whenever it has some:

- a request is its first 8 KiB (request line and headers) within
  :data:`REQUEST_TIMEOUT_S`, else it is closed; a body is never read;
- all requests together: :data:`REQUESTS_PER_S` (burst :data:`REQUEST_BURST`), over
  that a connection gets ``429`` unread; at most :data:`MAX_CONNECTIONS` open at once;
- the right token is never locked out; wrong ones from one address are, after 10 in a
  minute (``429``), as at the console's API (:class:`~app.server.guard.GuessLimiter`).

``GET /health`` (no token) says it is up and how many e-stops the core acknowledged;
``GET /`` (no token) is its page, an E-STOP button that posts here
(:mod:`app.server.estop_page`): the console's panel shows it to the supervisor.
"""

from __future__ import annotations

import asyncio
import contextlib
import http.client
import io
import json
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

from app.runtime.station_line import TRIAL_ACTIONS, StationLine
from app.server.estop_page import StationPage
from app.server.guard import GuessLimiter, bearer_token, tokens_match, url_host
from app.server.rate_limit import TokenBucket

log = logging.getLogger("app.server.estop_station")

ESTOP_PORT = 8001
STATION_FIFO_PRIORITY = 20  # below the core's 50 and above the recorder's 10 (defaults)
MAX_REQUEST_BYTES = 8 * 1024  # request line and headers
REQUEST_TIMEOUT_S = 1.0  # to send them
ACK_TIMEOUT_S = 0.25  # the core's acknowledgement (it ticks at 1 kHz)
ACK_POLL_S = 0.0005
REQUESTS_PER_S = 200.0
REQUEST_BURST = 400
MAX_CONNECTIONS = 64
RESTART_PAUSE_S = 0.2  # between a station's death and its restart (no tight loop)


@dataclass(frozen=True)
class Answer:
    """A JSON answer (``body``), or a page (``page``, served with its CSP)."""

    status: int
    body: dict
    page: StationPage | None = None

    def to_bytes(self) -> bytes:
        if self.page is not None:
            payload, kind = self.page.html, "text/html; charset=utf-8"
        else:
            payload, kind = json.dumps(self.body).encode(), "application/json"
        reason = http.client.responses.get(self.status, "")
        head = (
            f"HTTP/1.1 {self.status} {reason}\r\nContent-Type: {kind}\r\n"
            f"Content-Length: {len(payload)}\r\nConnection: close\r\n"
            "Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n"
            "Referrer-Policy: no-referrer\r\n"
        )
        if self.page is not None:
            head += f"Content-Security-Policy: {self.page.csp}\r\n"
        if self.status == 429:
            head += "Retry-After: 1\r\n"
        return (head + "\r\n").encode() + payload


class StationLogic:
    """What the station answers (no sockets: the tests drive it directly). One event
    loop calls it; ``signal`` raises the line, ``acked`` reads the core's answer."""

    def __init__(self, line: StationLine, token: str, page: StationPage | None = None) -> None:
        self._line = line
        self._token = token
        self._guesses = GuessLimiter()
        self._page = page

    def parse(self, head: bytes, client: str) -> tuple[Answer | None, str | None]:
        """(an answer now, None) or (None, the trial action) for an e-stop to raise."""
        try:
            request_line, _, rest = head.partition(b"\r\n")
            method, target, version = request_line.decode("ascii").split(" ")
            headers = http.client.parse_headers(io.BytesIO(rest))
        except (ValueError, UnicodeDecodeError, http.client.HTTPException):
            return self._refuse(400, "not an HTTP request line and headers"), None
        if not version.startswith("HTTP/1."):
            return self._refuse(400, "HTTP/1.x only"), None
        url = urlsplit(target)
        if url.path == "/health":
            if method != "GET":
                return self._refuse(405, "GET /health"), None
            return Answer(200, {"station": "up", "core_acked": self._line.acked()}), None
        if url.path == "/" and self._page is not None:
            if method != "GET":
                return self._refuse(405, "GET / (the e-stop page)"), None
            return Answer(200, {}, page=self._page), None
        if url.path != "/estop":
            return self._refuse(404, "the station has POST /estop, GET / and GET /health"), None
        if method != "POST":
            return self._refuse(405, "POST /estop"), None
        raw = headers.get("authorization")
        presented = bearer_token(raw.encode("latin-1", "replace") if raw else None)
        now = time.monotonic()
        if not tokens_match(presented, self._token):
            if presented is not None:  # a missing token is not a guess
                if wait := self._guesses.retry_after_s(client, now):
                    return self._refuse(429, f"too many wrong tokens; wait {wait:.0f} s"), None
                self._guesses.failed(client, now)
            return self._refuse(401, "the supervisor token is required"), None
        trials = parse_qs(url.query).get("trial", ["pause"])
        if len(trials) != 1 or trials[0] not in TRIAL_ACTIONS:
            return self._refuse(422, f"trial must be one of {list(TRIAL_ACTIONS)}"), None
        return None, trials[0]

    def _refuse(self, status: int, why: str) -> Answer:
        return Answer(status, {"detail": why})

    def signal(self, trial: str) -> int:
        return self._line.signal(trial)

    def acked(self, n: int) -> bool:
        return self._line.acked() >= n


async def _serve_one(logic: StationLogic, reader, writer, slots: asyncio.Semaphore) -> None:
    client = str((writer.get_extra_info("peername") or ("?",))[0])
    trial = answer = None
    try:
        try:
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), REQUEST_TIMEOUT_S)
        except (asyncio.LimitOverrunError, ValueError):
            answer = Answer(431, {"detail": f"request headers over {MAX_REQUEST_BYTES} bytes"})
        else:
            answer, trial = logic.parse(head[:-4], client)
            if answer is None:
                t0 = time.perf_counter()
                n = logic.signal(trial)
                end = t0 + ACK_TIMEOUT_S
                while not logic.acked(n) and time.perf_counter() < end:
                    await asyncio.sleep(ACK_POLL_S)
                ms = round((time.perf_counter() - t0) * 1e3, 2)
                if logic.acked(n):
                    answer = Answer(200, {"estop": True, "force_zero": True, "core_ack_ms": ms})
                else:
                    reason = f"the core did not acknowledge within {ACK_TIMEOUT_S * 1e3:.0f} ms"
                    answer = Answer(503, {"estop": True, "force_zero": False, "detail": reason})
        writer.write(answer.to_bytes())
        await asyncio.wait_for(writer.drain(), REQUEST_TIMEOUT_S)
    except (TimeoutError, asyncio.IncompleteReadError, ConnectionError):
        pass  # too slow, or gone: closed below
    finally:
        if answer is not None and "estop" in answer.body:
            # logged once answered (or the client gone): a slow log never delays it
            log.warning("e-stop at the station (trial: %s): %s", trial, answer.body)
        slots.release()
        writer.close()
        with contextlib.suppress(Exception):
            await asyncio.wait_for(writer.wait_closed(), 0.2)


async def serve(logic: StationLogic, host: str, port: int, on_bound) -> None:
    """Accept until cancelled; ``on_bound(port)`` once listening."""
    bucket = TokenBucket(REQUESTS_PER_S, REQUEST_BURST)
    slots = asyncio.Semaphore(MAX_CONNECTIONS)

    async def accept(reader, writer) -> None:
        if not bucket.take() or slots.locked():
            writer.write(Answer(429, {"detail": "the station is busy"}).to_bytes())
            writer.close()
            return
        await slots.acquire()
        await _serve_one(logic, reader, writer, slots)

    server = await asyncio.start_server(accept, host, port, limit=MAX_REQUEST_BYTES)
    on_bound(server.sockets[0].getsockname()[1])
    async with server:
        await server.serve_forever()


def _realtime(priority: int | None) -> bool:
    if priority is None:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        log.warning("e-stop station: SCHED_FIFO %d refused (%s); at normal priority", priority, exc)
        return False
    log.info("e-stop station: SCHED_FIFO %d granted", priority)
    return True


def station_main(line, host, port, token, fifo_priority, bound, realtime) -> None:
    """The station process. ``bound``/``realtime``: shared values it fills in."""
    from app.config.logs import configure_logging
    from app.runtime.parent_watch import watch_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when it stops
    configure_logging(process="estop-station")
    watch_parent(lambda: os._exit(0), hard_exit_after_s=0.0)
    realtime.value = 1 if _realtime(fifo_priority) else 0
    try:
        page = StationPage.load()
    except (OSError, ValueError) as exc:  # the e-stop itself does not need it
        log.error("e-stop station: no page to serve (%s); POST /estop works", exc)
        page = None
    logic = StationLogic(line, token, page)

    def on_bound(got: int) -> None:
        bound.value = got
        log.info("e-stop station on %s:%d", host, got)

    try:
        asyncio.run(serve(logic, host, port, on_bound))
    except OSError as exc:
        log.error("e-stop station cannot listen on %s:%d: %s", host, port, exc)
        bound.value = -1


class EStopStation:
    """The console's handle on the station process: start, where it listens, alive,
    stop. ``port`` 0: a free port (:attr:`port` says which). A station that dies (a
    crash, a ``kill``) is started again on the same port at once, at most once every
    :data:`RESTART_PAUSE_S`; the log says so and ``info()["restarts"]`` counts them."""

    def __init__(
        self,
        line: StationLine,
        *,
        host: str,
        port: int,
        token: str,
        fifo_priority: int | None = STATION_FIFO_PRIORITY,
    ) -> None:
        import multiprocessing as mp

        self._ctx = mp.get_context("spawn")
        self._line = line
        self._token = token
        self._fifo_priority = fifo_priority
        self.host = host
        self._bound = self._ctx.RawValue("i", 0)
        self._realtime = self._ctx.RawValue("b", -1)
        self._closing = threading.Event()
        self._watch: threading.Thread | None = None
        self.restarts = 0
        self._proc = self._process(port)

    def _process(self, port: int):
        return self._ctx.Process(
            target=station_main,
            args=(
                self._line,
                self.host,
                port,
                self._token,
                self._fifo_priority,
                self._bound,
                self._realtime,
            ),
            name="gazeguide-estop-station",
            daemon=True,
        )

    def start(self) -> EStopStation:
        """Start the process (it listens within a second or so: :meth:`wait_listening`)."""
        self._proc.start()
        return self

    def wait_listening(self, *, timeout_s: float = 30.0) -> None:
        """Until it listens (then it is watched); RuntimeError (and stopped) if it cannot."""
        problem = self._wait_bound(timeout_s)
        if problem is not None:
            self.close()
            raise RuntimeError(problem)
        if self._watch is None:
            self._watch = threading.Thread(
                target=self._watch_loop, name="estop-station-watch", daemon=True
            )
            self._watch.start()

    def _wait_bound(self, timeout_s: float) -> str | None:
        end = time.monotonic() + timeout_s
        while self._bound.value == 0 and not self._closing.is_set():
            if not self._proc.is_alive() or time.monotonic() > end:
                return f"the e-stop station did not start (exit code {self._proc.exitcode})"
            time.sleep(0.01)
        if self._bound.value < 0:
            return (
                "the e-stop station's port is busy: stop what listens there or choose "
                "another (--estop-port)"
            )
        return None

    def _watch_loop(self) -> None:
        from multiprocessing.connection import wait

        while not self._closing.is_set():
            wait([self._proc.sentinel], timeout=0.5)
            if self._closing.is_set() or self._proc.is_alive():
                continue
            port = self.port
            log.error(
                "the e-stop station died (exit code %s): starting it again on port %d",
                self._proc.exitcode,
                port,
            )
            if self._closing.wait(RESTART_PAUSE_S):
                return
            self._bound.value = 0
            self._realtime.value = -1
            self._proc = self._process(port)
            self._proc.start()
            self.restarts += 1
            if problem := self._wait_bound(30.0):
                log.error("the e-stop station did not come back: %s", problem)
                self._bound.value = port  # where it belongs; the next try is the watch's

    @property
    def port(self) -> int:
        return int(self._bound.value)

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def info(self) -> dict[str, Any]:
        """For the console's status: where, whether it runs, whether real-time."""
        return {
            "url": f"http://{url_host(self.host)}:{self.port}/estop",
            "alive": self.alive,
            "sched_fifo": self._realtime.value == 1,
            "restarts": self.restarts,
        }

    def close(self) -> None:
        """Stop it (bounded); idempotent."""
        self._closing.set()
        if self._watch is not None and self._watch is not threading.current_thread():
            self._watch.join(timeout=2.0)
        if self._proc.pid is None:
            return
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=1.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(timeout=1.0)
