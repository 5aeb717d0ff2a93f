"""The console's HTTP API (FastAPI): status, parameters, trial control, e-stop, stream.

Routers per area (:mod:`app.server.routers`), as in FastAPI's "bigger applications"
guide; the supervisor check in :mod:`app.server.auth`, the 422 answers in
:mod:`app.server.errors`, the telemetry broadcaster in :mod:`app.server.broadcast`.
Handlers never touch controller or simulation state: reads come from the runtime's
immutable snapshot and every write becomes a :class:`~app.runtime.api.Command` on the
runtime's queue, applied at a tick boundary. Writes need ``Authorization: Bearer
<token>`` (401 otherwise): the supervisor's, or for operator input and hand-over the
operator's (:mod:`app.server.auth`). A parameter value out of range is answered 422 naming the
field, the value and the allowed range, and nothing of that request is queued.

Before any of that, :mod:`app.server.guard` checks every write's token and content type
and every WebSocket's Origin without reading a byte of the body; bodies are limited to
:data:`MAX_BODY_BYTES` (64 KiB; routes that need more say so) and refused with 413 from
their Content-Length, or as soon as a chunked one passes the limit; each token's writes
are rate-limited there, the e-stop and re-arm excepted. The e-stop, every write that
only queues a command, and every auth dependency are ``async``: they run on the event
loop, never queued in the thread pool behind other requests, and add no thread to
those competing for the interpreter (the plain ones left do file or model work).

OpenAPI docs at ``/docs`` (Swagger UI from local files, no CDN). The operator page
(``web/``) is served at ``/operator``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from app.runtime.api import RuntimeHandle
from app.server.auth import ApiState, CameraSource
from app.server.broadcast import Projector, TelemetryBroadcaster
from app.server.errors import install_error_handlers
from app.server.guard import (
    TOKEN_WRITE_BURST,
    TOKEN_WRITES_PER_S,
    WRITE_BURST,
    WRITES_PER_S,
    CloseUnreadBodies,
    GuessLimiter,
    RequestGuard,
)
from app.server.http_protocol import BoundedHttpToolsProtocol
from app.server.offline_docs import add_offline_docs
from app.server.routers import ROUTERS
from app.server.web_assets import WEB_DIR

MAX_BODY_BYTES = 64 * 1024


def _index_html(viser_url: str | None) -> str:
    console = f'<a href="{viser_url}">supervisor console (viser)</a>' if viser_url else ""
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>gazeguide</title></head>"
        "<body style='font-family:sans-serif'><h1>gazeguide</h1><ul>"
        f"<li>{console}</li><li><a href='/operator'>operator screen</a></li>"
        "<li><a href='/docs'>API docs</a></li></ul></body></html>"
    )


def server_config(app: FastAPI, *, host: str, port: int, **overrides: Any):
    """The ``uvicorn.Config`` the console serves ``app`` with (and the tests that need a
    real socket, so they see the same server). ``overrides``: more uvicorn settings.

    httptools (:mod:`app.server.http_protocol`, with h11's cap on a request's head) and
    uvloop: uvicorn's pure-Python parser (h11) and asyncio's loop cost the API thread
    most of the time it spent on a flood of requests or uploads, time the e-stop and
    the status polls then waited for (py-spy, issue #12). Forwarded-for
    headers are not believed (``proxy_headers`` off): nothing proxies the console, and
    a local process must not pick the client address the token-guess limit counts by.
    Around ``app``: :class:`~app.server.guard.CloseUnreadBodies`.
    """
    import uvicorn

    settings: dict[str, Any] = {
        "log_level": "warning",
        # uvicorn's own handlers would bypass the process's (stderr, --log-file, the
        # repeat filter that keeps a flood of one traceback out of the log)
        "log_config": None,
        "lifespan": "on",
        "http": BoundedHttpToolsProtocol,
        "loop": "uvloop",
        "proxy_headers": False,
        "ws_ping_interval": None,
        "ws_max_size": 64 * 1024,  # what /api/stream accepts; a bigger frame closes it
        **overrides,
    }
    return uvicorn.Config(CloseUnreadBodies(app), host=host, port=port, **settings)


def create_app(
    *,
    token: str,
    operator_token: str | None = None,
    runtime: RuntimeHandle | None = None,
    runtime_factory: Callable[[], RuntimeHandle] | None = None,
    viser_url: str | None = None,
    camera: CameraSource | None = None,
    project: Projector | None = None,
    stream_min_period_s: float = 0.002,
    stream_max_period_s: float = 1 / 30,
    stream_poll_s: float = 0.004,
    host: str = "127.0.0.1",
    guess_limiter: GuessLimiter | None = None,
    writes_per_s: float = WRITES_PER_S,
    write_burst: int = WRITE_BURST,
    token_writes_per_s: float = TOKEN_WRITES_PER_S,
    token_write_burst: int = TOKEN_WRITE_BURST,
    intent_collection: Any = None,
    console_priority: dict | None = None,
    estop_station: Callable[[], dict] | None = None,
) -> FastAPI:
    """The console's FastAPI app.

    Give either a running ``runtime`` (the caller owns and closes it) or a
    ``runtime_factory`` (the app's lifespan starts it and closes it on shutdown).
    ``camera`` gives the latest (t_s, HxWx3 RGB) image (default: the runtime's);
    ``project`` maps a world point (m) to camera-image px for the overlays.
    ``operator_token``: the operator role's token (operator input and hand-over only,
    :mod:`app.server.auth`); None: no operator role. ``host``: the address the
    console is served on, which a WebSocket's Origin must name (:mod:`app.server.guard`);
    ``guess_limiter``: how many wrong tokens lock an address out (default 10 a minute);
    ``writes_per_s`` / ``write_burst``: each connection's write limit per token, and
    ``token_writes_per_s`` / ``token_write_burst`` each token's over all its
    connections (e-stop and re-arm excepted; :mod:`app.server.guard`).
    ``intent_collection``: the collection page's settings
    (:class:`app.server.routers.intent.CollectionSettings`; None: the built-in defaults).
    ``console_priority``: what the console process got of the CPU priority it asked for
    (:mod:`app.server.priority`), shown in the status; None: not asked.
    ``estop_station()``: the e-stop station's URL and state, shown in the status.
    """
    if (runtime is None) == (runtime_factory is None):
        raise ValueError("give exactly one of runtime= or runtime_factory=")
    if not token:
        raise ValueError("a non-empty supervisor token is required")
    if operator_token is not None and (not operator_token or operator_token == token):
        raise ValueError("the operator token must be non-empty and differ from the supervisor's")

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        rt = runtime if runtime is not None else runtime_factory()
        state = ApiState(
            rt,
            token,
            camera if camera is not None else rt.camera_frame,
            operator_token=operator_token,
            console_priority=console_priority,
            estop_station=estop_station,
        )
        state.broadcaster = TelemetryBroadcaster(
            rt,
            min_period_s=stream_min_period_s,
            max_period_s=stream_max_period_s,
            poll_s=stream_poll_s,
            project=project,
        )
        state.broadcaster.start()
        app.state.api = state
        try:
            yield
        finally:
            await state.broadcaster.stop()
            if runtime_factory is not None:
                rt.close()

    app = FastAPI(
        docs_url=None,  # served below from local files: no CDN, works offline
        redoc_url=None,
        title="gazeguide console API",
        description="Status, tunable parameters, trial control and e-stop of the "
        "gaze-guided haptic teleoperation runtime. Writes need a supervisor bearer token.",
        lifespan=lifespan,
        max_body_size=MAX_BODY_BYTES,
    )

    if intent_collection is not None:
        app.state.intent_collection = intent_collection
    install_error_handlers(app)
    app.add_middleware(
        RequestGuard,
        token=token,
        operator_token=operator_token,
        host=host,
        limiter=guess_limiter,
        writes_per_s=writes_per_s,
        write_burst=write_burst,
        token_writes_per_s=token_writes_per_s,
        token_write_burst=token_write_burst,
    )
    for r in ROUTERS:
        app.include_router(r)

    @app.get("/", include_in_schema=False)
    def index() -> HTMLResponse:
        return HTMLResponse(_index_html(viser_url))

    @app.get("/operator", include_in_schema=False)
    def operator_page(request: Request) -> RedirectResponse:
        query = request.url.query  # keeps ?token=... for the page's script
        return RedirectResponse("/web/operator.html" + (f"?{query}" if query else ""))

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(status_code=204)

    if WEB_DIR.is_dir():
        app.mount("/web", StaticFiles(directory=WEB_DIR), name="web")
    add_offline_docs(app)
    return app
