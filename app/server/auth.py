"""The console API's shared state and its supervisor check: every write needs
``Authorization: Bearer <token>`` (401 otherwise); a WebSocket authenticates with an
``auth`` message or ``?token=``."""

from __future__ import annotations

import secrets
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated

import numpy as np
from fastapi import Depends, Header, HTTPException, Request

from app.runtime.api import RuntimeHandle
from app.server.broadcast import TelemetryBroadcaster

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
