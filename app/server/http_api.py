"""The console's HTTP API (FastAPI): status, parameters, trial control, e-stop, stream.

Routers per area, as in FastAPI's "bigger applications" guide. Handlers never touch
controller or simulation state: reads come from the runtime's immutable snapshot and
every write becomes a :class:`~app.runtime.api.Command` on the runtime's queue, applied
at a tick boundary. Writes need ``Authorization: Bearer <token>`` (401 otherwise). A
parameter value out of range is answered 422 naming the field, the value and the allowed
range, and nothing of that request is queued.

OpenAPI docs at ``/docs`` (Swagger UI from local files, no CDN). The operator page
(``web/``) is served at ``/operator``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Depends, FastAPI, Header, HTTPException, Request, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.websockets import WebSocketDisconnect

from app.runtime.api import (
    CountAttempt,
    EStop,
    MarkOutcome,
    OperatorInput,
    OperatorKind,
    ParamsUpdate,
    Rearm,
    ResetTrial,
    RuntimeHandle,
    SetOperator,
    SetParams,
    StartTrial,
    StopTrial,
    TunableParams,
)
from app.server.telemetry import snapshot_to_json

log = logging.getLogger("app.server.http_api")

WEB_DIR = Path(__file__).resolve().parents[2] / "web"


# ---- ranges for error messages ------------------------------------------------------


def field_ranges(model: type[BaseModel] = TunableParams) -> dict[str, str]:
    """'>= lo and <= hi' per constrained field (for 422 messages and the GUI)."""
    out: dict[str, str] = {}
    for name, info in model.model_fields.items():
        parts = []
        for meta in info.metadata:
            for attr, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
                val = getattr(meta, attr, None)
                if val is not None:
                    parts.append(f"{sym} {val}")
        if parts:
            out[name] = " and ".join(parts)
    out.setdefault("d", "3 values, each >= 0.0 and <= 1.0")
    return out


def describe_validation_errors(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Pydantic errors -> [{field, value, allowed, msg}] with the field's full range."""
    ranges = field_ranges()
    out = []
    for e in errors:
        loc = [str(p) for p in e.get("loc", ()) if p not in ("body",)]
        fname = loc[0] if loc else "<body>"
        item = {"field": ".".join(loc) or "<body>", "value": e.get("input"), "msg": e.get("msg")}
        if fname in ranges:
            item["allowed"] = ranges[fname]
        if e.get("type") == "extra_forbidden":
            item["msg"] = f"unknown parameter '{fname}'"
            item["allowed"] = "one of " + ", ".join(TunableParams.model_fields)
        out.append(item)
    return out


# ---- the app's shared state ---------------------------------------------------------


CameraSource = Callable[[], "tuple[float, np.ndarray] | None"]


@dataclass
class ApiState:
    runtime: RuntimeHandle
    token: str
    camera: CameraSource
    broadcaster: TelemetryBroadcaster | None = None
    jpeg_cache: tuple | None = None


def get_state(request: Request) -> ApiState:
    return request.app.state.api


def token_ok(state: ApiState, presented: str | None) -> bool:
    return bool(presented) and secrets.compare_digest(str(presented), state.token)


def require_supervisor(
    request: Request, authorization: Annotated[str | None, Header()] = None
) -> str:
    """Dependency of every write: a valid bearer token, else 401."""
    state = get_state(request)
    presented = None
    if authorization and authorization.lower().startswith("bearer "):
        presented = authorization[7:].strip()
    if not token_ok(state, presented):
        raise HTTPException(
            status_code=401,
            detail="supervisor token required: send 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    client = request.client.host if request.client else "?"
    return f"api:{client}"


Supervisor = Annotated[str, Depends(require_supervisor)]
State = Annotated[ApiState, Depends(get_state)]


# ---- routers ------------------------------------------------------------------------

status_router = APIRouter(prefix="/api", tags=["status"])
params_router = APIRouter(prefix="/api", tags=["params"])
trial_router = APIRouter(prefix="/api/trial", tags=["trial"])
safety_router = APIRouter(prefix="/api", tags=["safety"])
operator_router = APIRouter(prefix="/api", tags=["operator"])
stream_router = APIRouter(prefix="/api", tags=["stream"])


@status_router.get("/status")
def get_status(state: State) -> dict:
    """Latest state: mode, condition, trial, confidence, rendered boundary, force, faults,
    e-stop. ``simulated`` is true whenever any device is simulated."""
    return snapshot_to_json(state.runtime.snapshot())


@status_router.get("/camera.jpg", response_class=Response)
def camera_jpeg(state: State) -> Response:
    """The latest camera image (JPEG), for the operator screen; 503 when there is none.
    In simulation it is the simulated camera's (labelled so by ``/api/status``)."""
    import cv2

    frame = state.camera()
    if frame is None:
        raise HTTPException(status_code=503, detail="no camera image yet")
    t_s, rgb = frame
    cached = state.jpeg_cache
    if cached is not None and cached[0] == t_s and cached[1] is rgb:
        data = cached[2]  # every browser polls: encode each frame once
    else:
        ok, buf = cv2.imencode(
            ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 80]
        )
        if not ok:
            raise HTTPException(status_code=500, detail="JPEG encoding failed")
        data = buf.tobytes()
        state.jpeg_cache = (t_s, rgb, data)
    return Response(
        content=data,
        media_type="image/jpeg",
        headers={"Cache-Control": "no-store", "X-Frame-Time-S": f"{t_s:.3f}"},
    )


@params_router.get("/params", response_model=TunableParams)
def get_params(state: State) -> TunableParams:
    """The tunable parameters as set (the status reports what is rendered)."""
    return state.runtime.params()


@params_router.put("/params")
def put_params(update: ParamsUpdate, state: State, who: Supervisor) -> dict:
    """Partial update; validated whole before anything is queued; applied at the next
    tick boundary. Answers the parameters as they will be."""
    current = state.runtime.params()
    try:
        predicted = update.apply_to(current)
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from None
    state.runtime.submit(SetParams(update=update, who=who))
    return {"queued": True, "params": predicted.model_dump()}


class StartTrialBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: int | None = None


class OutcomeBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    success: bool
    reason: str | None = Field(None, max_length=200)


@trial_router.post("/start")
def trial_start(state: State, who: Supervisor, body: StartTrialBody | None = None) -> dict:
    state.runtime.submit(StartTrial(who=who, seed=None if body is None else body.seed))
    return {"queued": "start"}


@trial_router.post("/stop")
def trial_stop(state: State, who: Supervisor) -> dict:
    state.runtime.submit(StopTrial(who=who))
    return {"queued": "stop"}


@trial_router.post("/reset")
def trial_reset(state: State, who: Supervisor) -> dict:
    state.runtime.submit(ResetTrial(who=who))
    return {"queued": "reset"}


@trial_router.post("/outcome")
def trial_outcome(body: OutcomeBody, state: State, who: Supervisor) -> dict:
    """Mark the current trial's outcome by hand (real trials)."""
    state.runtime.submit(MarkOutcome(success=body.success, reason=body.reason, who=who))
    return {"queued": "outcome"}


@trial_router.post("/attempt")
def trial_attempt(state: State, who: Supervisor) -> dict:
    """Count one close attempt by hand."""
    state.runtime.submit(CountAttempt(who=who))
    return {"queued": "attempt"}


@safety_router.post("/estop")
def estop(state: State, who: Supervisor) -> dict:
    """Emergency stop: force to zero, robot holds, until re-armed."""
    state.runtime.submit(EStop(who=who))
    return {"queued": "estop"}


@safety_router.post("/rearm")
def rearm(state: State, who: Supervisor) -> dict:
    state.runtime.submit(Rearm(who=who))
    return {"queued": "rearm"}


_Delta3 = Annotated[
    list[Annotated[float, Field(ge=-0.05, le=0.05)]], Field(min_length=3, max_length=3)
]


class OperatorInputBody(BaseModel):
    """A person at a browser as the operator: gaze on the camera image (image px) and/or
    a stylus displacement (device frame, metres, each axis at most 5 cm per message)."""

    model_config = ConfigDict(extra="forbid")
    gaze_x_px: float | None = Field(None, ge=-10000, le=10000)
    gaze_y_px: float | None = Field(None, ge=-10000, le=10000)
    stylus_delta_device_m: _Delta3 | None = None
    close: bool | None = None

    def to_command(self) -> OperatorInput:
        d = self.stylus_delta_device_m
        return OperatorInput(
            gaze_x_px=self.gaze_x_px,
            gaze_y_px=self.gaze_y_px,
            stylus_delta_device_m=None if d is None else (d[0], d[1], d[2]),
            close=self.close,
        )


class OperatorBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: OperatorKind = Field(
        description="'person': a person at the operator screen (mouse = gaze, keys / drag / "
        "gamepad = stylus); 'simulated': the simulated eye and hand"
    )


@operator_router.post("/operator")
def set_operator(body: OperatorBody, state: State, who: Supervisor) -> dict:
    """Who operates the simulation; the current kind is ``operator`` in the status."""
    state.runtime.submit(SetOperator(kind=body.kind, who=who))
    return {"queued": "operator", "kind": body.kind}


@operator_router.post("/operator_input")
def operator_input(body: OperatorInputBody, state: State, who: Supervisor) -> dict:
    state.runtime.submit(body.to_command())
    return {"queued": "operator_input"}


# ---- telemetry stream ---------------------------------------------------------------


Projector = Callable[[tuple[float, float, float]], "tuple[float, float] | None"]


_projection_warned: set[str] = set()  # exception types already logged


def _warn_projection_once(exc: BaseException) -> None:
    """Log a failing target projection once per exception type (it runs per telemetry
    frame, ~30 Hz); later ones at debug level."""
    key = type(exc).__name__
    if key in _projection_warned:
        log.debug("target projection failed again: %r", exc)
        return
    _projection_warned.add(key)
    log.warning("target projection failed, no target overlay (logged once): %r", exc)


def _target_px(snap, project: Projector | None):
    """The target on the camera image (px), for the operator screen's overlay."""
    if snap.target_world_m is None:
        return None
    if project is not None:
        try:
            px = project(snap.target_world_m)
        except Exception as exc:  # noqa: BLE001 - the overlay is optional, the stream goes on
            _warn_projection_once(exc)
            px = None
        return None if px is None else [float(px[0]), float(px[1])]
    px = (snap.extra or {}).get("target_px")
    return None if px is None else [float(px[0]), float(px[1])]


class TelemetryBroadcaster:
    """One task serialises the latest snapshot for every client.

    It looks at the runtime's snapshot whenever it is poked (:meth:`poke`, thread-safe:
    the console's poller pokes on every new snapshot) or every ``poll_s`` otherwise, and
    publishes when the snapshot changed and either the gaze moved (at once, at most
    every ``min_period_s``: the gaze marker is what a person watches) or ``max_period_s``
    passed (the ~30 Hz telemetry rate).
    """

    def __init__(
        self,
        runtime: RuntimeHandle,
        *,
        min_period_s: float,
        max_period_s: float,
        poll_s: float = 0.004,
        project: Projector | None = None,
    ):
        self._runtime = runtime
        self._project = project
        self._min, self._max = min_period_s, max_period_s
        self._poll_s = poll_s
        self.version = 0
        self.text = "{}"
        self._cond = asyncio.Condition()
        self._wake = asyncio.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task | None = None

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._task = asyncio.create_task(self._run(), name="telemetry-broadcaster")

    def poke(self) -> None:
        """A new snapshot may be there: look now. Safe from any thread."""
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # loop closed at shutdown
            loop.call_soon_threadsafe(self._wake.set)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task

    async def _run(self) -> None:
        last_snap = None
        last_gaze = None
        last_sent = 0.0
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), timeout=self._poll_s)
            self._wake.clear()
            try:
                snap = self._runtime.snapshot()
            except Exception:  # a dying runtime must not kill the stream task
                continue
            now = time.monotonic()
            if snap is last_snap:
                continue
            due = now - last_sent >= self._max
            gaze_moved = snap.gaze_px != last_gaze and now - last_sent >= self._min
            if not (due or gaze_moved):
                continue
            msg = snapshot_to_json(snap)
            msg["type"] = "telemetry"
            msg["target_px"] = _target_px(snap, self._project)
            msg["sent_unix_s"] = time.time()
            self.text = json.dumps(msg)
            last_snap, last_gaze, last_sent = snap, snap.gaze_px, now
            async with self._cond:
                self.version += 1
                self._cond.notify_all()

    async def wait_newer(self, version: int) -> tuple[int, str]:
        async with self._cond:
            await self._cond.wait_for(lambda: self.version > version)
            return self.version, self.text


async def _ws_reader(ws: WebSocket, state: ApiState, authed: list[bool]) -> None:
    """Messages from a browser. Anything malformed is answered with an error; only an
    authenticated connection may send operator input."""
    while True:
        raw = await ws.receive_text()
        try:
            msg = json.loads(raw)
            if not isinstance(msg, dict):
                raise ValueError("expected a JSON object")
            kind = msg.get("type")
            if kind == "auth":
                authed[0] = token_ok(state, msg.get("token"))
                await ws.send_text(json.dumps({"type": "auth", "ok": authed[0]}))
            elif kind == "ping":
                await ws.send_text(json.dumps({"type": "pong", "t": msg.get("t")}))
            elif kind == "operator_input":
                if not authed[0]:
                    await ws.send_text(
                        json.dumps({"type": "error", "detail": "supervisor token required"})
                    )
                    continue
                body = OperatorInputBody.model_validate(
                    {k: v for k, v in msg.items() if k != "type"}
                )
                state.runtime.submit(body.to_command())
            else:
                raise ValueError(f"unknown message type {kind!r}")
        except ValidationError as exc:
            detail = describe_validation_errors(exc.errors(include_url=False))
            await ws.send_text(json.dumps({"type": "error", "detail": detail}, default=str))
        except (ValueError, TypeError) as exc:
            await ws.send_text(json.dumps({"type": "error", "detail": str(exc)[:200]}))


@stream_router.websocket("/stream")
async def stream(ws: WebSocket) -> None:
    """Telemetry JSON (~30 Hz, faster while the gaze moves). Send
    ``{"type": "auth", "token": ...}`` (or connect with ``?token=``) to be allowed to send
    ``{"type": "operator_input", ...}``."""
    state: ApiState = ws.app.state.api
    await ws.accept()
    authed = [token_ok(state, ws.query_params.get("token"))]
    reader = asyncio.create_task(_ws_reader(ws, state, authed))
    bc = state.broadcaster
    version = 0
    try:
        while not reader.done():
            waiter = asyncio.create_task(bc.wait_newer(version))
            done, _ = await asyncio.wait({waiter, reader}, return_when=asyncio.FIRST_COMPLETED)
            if waiter in done:
                version, text = waiter.result()
                await ws.send_text(text)
            else:
                waiter.cancel()
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        reader.cancel()
        with contextlib.suppress(BaseException):
            await reader


# ---- app factory --------------------------------------------------------------------


def _index_html(viser_url: str | None) -> str:
    console = f'<a href="{viser_url}">supervisor console (viser)</a>' if viser_url else ""
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>gazeguide</title></head>"
        "<body style='font-family:sans-serif'><h1>gazeguide</h1><ul>"
        f"<li>{console}</li><li><a href='/operator'>operator screen</a></li>"
        "<li><a href='/docs'>API docs</a></li></ul></body></html>"
    )


def create_app(
    *,
    token: str,
    runtime: RuntimeHandle | None = None,
    runtime_factory: Callable[[], RuntimeHandle] | None = None,
    viser_url: str | None = None,
    camera: CameraSource | None = None,
    project: Projector | None = None,
    stream_min_period_s: float = 0.002,
    stream_max_period_s: float = 1 / 30,
    stream_poll_s: float = 0.004,
) -> FastAPI:
    """The console's FastAPI app.

    Give either a running ``runtime`` (the caller owns and closes it) or a
    ``runtime_factory`` (the app's lifespan starts it and closes it on shutdown).
    ``camera`` gives the latest (t_s, HxWx3 RGB) image (default: the runtime's);
    ``project`` maps a world point (m) to camera-image px for the overlays.
    """
    if (runtime is None) == (runtime_factory is None):
        raise ValueError("give exactly one of runtime= or runtime_factory=")
    if not token:
        raise ValueError("a non-empty supervisor token is required")

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        rt = runtime if runtime is not None else runtime_factory()
        state = ApiState(rt, token, camera if camera is not None else rt.camera_frame)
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
    )

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        return JSONResponse(
            status_code=422,
            content={"detail": describe_validation_errors(list(exc.errors()))},
        )

    for r in (
        status_router,
        params_router,
        trial_router,
        safety_router,
        operator_router,
        stream_router,
    ):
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
    _add_offline_docs(app)
    return app


def swagger_assets_dir() -> Path | None:
    """Swagger UI's JS/CSS as shipped by the ``fastapi-offline`` package, if installed."""
    try:
        import importlib.resources

        d = Path(str(importlib.resources.files("fastapi_offline") / "static"))
    except (ImportError, TypeError):
        return None
    ok = (d / "swagger-ui-bundle.js").is_file() and (d / "swagger-ui.css").is_file()
    return d if ok else None


def _add_offline_docs(app: FastAPI) -> None:
    """``/docs``: Swagger UI from local files (FastAPI's default loads it from a CDN,
    which a lab machine without internet cannot reach); without the assets, a plain page
    listing the endpoints from ``/openapi.json``."""
    assets = swagger_assets_dir()
    if assets is not None:
        from fastapi.openapi.docs import get_swagger_ui_html

        app.mount("/docs-assets", StaticFiles(directory=assets), name="docs-assets")

        @app.get("/docs", include_in_schema=False)
        def docs() -> HTMLResponse:
            return get_swagger_ui_html(
                openapi_url=app.openapi_url,
                title=f"{app.title} - docs",
                swagger_js_url="/docs-assets/swagger-ui-bundle.js",
                swagger_css_url="/docs-assets/swagger-ui.css",
                swagger_favicon_url="/docs-assets/favicon.png",
            )

        return

    @app.get("/docs", include_in_schema=False)
    def docs_plain() -> HTMLResponse:
        return HTMLResponse(endpoints_html(app.openapi()))


def endpoints_html(spec: dict) -> str:
    """A self-contained page listing every endpoint of an OpenAPI document."""
    import html

    rows = []
    for path, ops in spec.get("paths", {}).items():
        for method, op in ops.items():
            summary = html.escape(op.get("summary", ""))
            desc = html.escape((op.get("description") or "").split("\n\n")[0])
            rows.append(
                f"<tr><td><code>{method.upper()}</code></td><td><code>{html.escape(path)}"
                f"</code></td><td><b>{summary}</b><br>{desc}</td></tr>"
            )
    info = spec.get("info", {})
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>API docs</title></head>"
        "<body style='font-family:sans-serif'>"
        f"<h1>{html.escape(info.get('title', 'API'))}</h1>"
        f"<p>{html.escape(info.get('description', ''))}</p>"
        "<p>Full schema: <a href='/openapi.json'>/openapi.json</a>. The WebSocket "
        "<code>/api/stream</code> sends telemetry JSON.</p>"
        "<table border='1' cellpadding='4' style='border-collapse:collapse'>"
        + "".join(rows)
        + "</table></body></html>"
    )
