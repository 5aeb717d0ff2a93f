"""The telemetry WebSocket ``/api/stream``: telemetry JSON out (~30 Hz, faster while the
gaze moves); ``auth``, ``ping`` and ``operator_input`` messages in.

Messages in are rate-limited per connection (:data:`MESSAGES_PER_S`, bursts of
:data:`MESSAGE_BURST`): beyond that they are dropped, with an error now and then saying so,
so one browser cannot flood the core's queue or the server's loop. Each message is at
most :data:`MAX_MESSAGE_CHARS` long. The Origin is checked before the connection is
accepted (:mod:`app.server.guard`).

Telemetry out is rate-limited per connection too: at most :data:`TELEMETRY_MAX_HZ`
frames a second (a display's rate; the broadcaster publishes up to 500 a second while
the gaze moves), fewer when the client asks (``?max_hz=``, e.g. a dashboard at 2 Hz).
A frame that comes sooner waits for the connection's next slot and is then replaced by
the newest, so a client always gets the latest state, never a backlog; a client that
reads slowly is sent less, in the same way."""

from __future__ import annotations

import asyncio
import contextlib
import json

from fastapi import APIRouter, HTTPException, WebSocket
from pydantic import ValidationError
from starlette.websockets import WebSocketDisconnect

from app.runtime.api import CoreUnavailable
from app.server.auth import ApiState, role_of
from app.server.errors import describe_validation_errors, json_safe
from app.server.rate_limit import TokenBucket
from app.server.routers.operator import OperatorInputBody

router = APIRouter(prefix="/api", tags=["stream"])

MESSAGES_PER_S = 250.0  # a gamepad or mouse at 120 Hz plus pings, with room
MESSAGE_BURST = 250
MAX_MESSAGE_CHARS = 4096
TELEMETRY_MAX_HZ = 60.0


def telemetry_hz(asked: str | None) -> tuple[float, str | None]:
    """The connection's telemetry rate for ``?max_hz=`` (None: the cap), and an error
    text when the value is refused (the cap is used then)."""
    if asked is None:
        return TELEMETRY_MAX_HZ, None
    try:
        hz = float(asked)
    except ValueError:
        hz = float("nan")
    if not (0.0 < hz <= TELEMETRY_MAX_HZ):  # NaN fails too
        return TELEMETRY_MAX_HZ, (
            f"max_hz={asked!r} refused: must be a number in (0, {TELEMETRY_MAX_HZ:g}]; "
            f"sending at {TELEMETRY_MAX_HZ:g} Hz"
        )
    return hz, None


async def _ws_reader(ws: WebSocket, state: ApiState, authed: list[bool]) -> None:
    """Messages from a browser. Anything malformed is answered with an error; only a
    connection authenticated as operator or supervisor may send operator input."""
    bucket = TokenBucket(MESSAGES_PER_S, MESSAGE_BURST)
    warned_at_drops = 0
    while True:
        raw = await ws.receive_text()
        if not bucket.take():
            if bucket.dropped >= warned_at_drops:  # one error per MESSAGES_PER_S dropped
                warned_at_drops = bucket.dropped + int(MESSAGES_PER_S)
                await ws.send_text(
                    json.dumps({"type": "error", "detail": "too many messages: dropped"})
                )
            continue
        if len(raw) > MAX_MESSAGE_CHARS:
            await ws.send_text(
                json.dumps({"type": "error", "detail": f"message over {MAX_MESSAGE_CHARS} chars"})
            )
            continue
        try:
            msg = json.loads(raw)
            if not isinstance(msg, dict):
                raise ValueError("expected a JSON object")
            kind = msg.get("type")
            if kind == "auth":
                role = role_of(state, msg.get("token"))
                authed[0] = role is not None
                await ws.send_text(json.dumps({"type": "auth", "ok": authed[0], "role": role}))
            elif kind == "ping":
                await ws.send_text(json.dumps({"type": "pong", "t": json_safe(msg.get("t"))}))
            elif kind == "operator_input":
                if not authed[0]:
                    await ws.send_text(
                        json.dumps(
                            {"type": "error", "detail": "operator or supervisor token required"}
                        )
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
        except HTTPException as exc:  # a command's own check (app.server.errors.command)
            await ws.send_text(json.dumps({"type": "error", "detail": json_safe(exc.detail)}))
        except CoreUnavailable as exc:
            await ws.send_text(json.dumps({"type": "error", "detail": json_safe(exc.reason)}))
        except (ValueError, TypeError) as exc:
            await ws.send_text(json.dumps({"type": "error", "detail": json_safe(str(exc))}))


@router.websocket("/stream")
async def stream(ws: WebSocket) -> None:
    """Telemetry JSON (~30 Hz, faster while the gaze moves). Send
    ``{"type": "auth", "token": ...}`` (or connect with ``?token=``; the operator's or the
    supervisor's) to be allowed to send ``{"type": "operator_input", ...}``. At most
    ``max_hz`` frames a second (default and cap: 60)."""
    state: ApiState = ws.app.state.api
    await ws.accept()
    hz, refused = telemetry_hz(ws.query_params.get("max_hz"))
    if refused is not None:
        await ws.send_text(json.dumps({"type": "error", "detail": refused}))
    authed = [role_of(state, ws.query_params.get("token")) is not None]
    reader = asyncio.create_task(_ws_reader(ws, state, authed))
    bc = state.broadcaster
    loop = asyncio.get_running_loop()
    version, next_send = 0, 0.0
    try:
        while not reader.done():
            if (gap := next_send - loop.time()) > 0:  # this connection's next slot
                await asyncio.wait({reader}, timeout=gap)
                continue
            waiter = asyncio.create_task(bc.wait_newer(version))
            done, _ = await asyncio.wait({waiter, reader}, return_when=asyncio.FIRST_COMPLETED)
            if waiter in done:
                version, text = waiter.result()  # the newest frame, whatever came between
                next_send = loop.time() + 1.0 / hz
                await ws.send_text(text)
            else:
                waiter.cancel()
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        reader.cancel()
        with contextlib.suppress(BaseException):
            await reader
