"""The telemetry WebSocket ``/api/stream``: telemetry JSON out (~30 Hz, faster while the
gaze moves); ``auth``, ``ping`` and ``operator_input`` messages in."""

from __future__ import annotations

import asyncio
import contextlib
import json

from fastapi import APIRouter, WebSocket
from pydantic import ValidationError
from starlette.websockets import WebSocketDisconnect

from app.server.auth import ApiState, role_of
from app.server.errors import describe_validation_errors
from app.server.routers.operator import OperatorInputBody

router = APIRouter(prefix="/api", tags=["stream"])


async def _ws_reader(ws: WebSocket, state: ApiState, authed: list[bool]) -> None:
    """Messages from a browser. Anything malformed is answered with an error; only a
    connection authenticated as operator or supervisor may send operator input."""
    while True:
        raw = await ws.receive_text()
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
                await ws.send_text(json.dumps({"type": "pong", "t": msg.get("t")}))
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
        except (ValueError, TypeError) as exc:
            await ws.send_text(json.dumps({"type": "error", "detail": str(exc)[:200]}))


@router.websocket("/stream")
async def stream(ws: WebSocket) -> None:
    """Telemetry JSON (~30 Hz, faster while the gaze moves). Send
    ``{"type": "auth", "token": ...}`` (or connect with ``?token=``; the operator's or the
    supervisor's) to be allowed to send ``{"type": "operator_input", ...}``."""
    state: ApiState = ws.app.state.api
    await ws.accept()
    authed = [role_of(state, ws.query_params.get("token")) is not None]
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
