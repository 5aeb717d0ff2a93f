"""The console API's shared state and its two roles.

- the **supervisor** token: every write (parameters, trials, e-stop, re-arm) and the
  operator's input too;
- the **operator** token, for the participant's screen: operator input only (gaze,
  stylus, close), hand-over (``POST /api/operator``) and saving intent-collection
  recordings (:data:`Operator`). It never grants a supervisor write.

A write needs ``Authorization: Bearer <token>`` (401 otherwise); a WebSocket
authenticates with an ``auth`` message or ``?token=``. Reads (``/api/status``, the
stream) need no token."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from fastapi import Depends, Header, HTTPException, Request

from app.runtime.api import RuntimeHandle
from app.server.broadcast import TelemetryBroadcaster
from app.server.guard import bearer_token, tokens_match

CameraSource = Callable[[], "tuple[float, np.ndarray] | None"]


@dataclass
class ApiState:
    runtime: RuntimeHandle
    token: str
    camera: CameraSource
    broadcaster: TelemetryBroadcaster | None = None
    jpeg_cache: tuple | None = None
    status_cache: tuple | None = None  # (snapshot, its encoded /api/status body)
    console_priority: dict | None = None  # app.server.priority's result, in the status
    estop_station: Callable[[], dict] | None = None  # the e-stop station, in the status
    operator_token: str | None = None  # None: no operator role (supervisor only)


async def get_state(request: Request) -> ApiState:
    # async, like every dependency here: FastAPI runs a plain one in the shared thread
    # pool, where the e-stop would queue behind every other request
    return request.app.state.api


Role = Literal["supervisor", "operator"]


def role_of(state: ApiState, presented: str | None) -> Role | None:
    """The role a presented token grants (compared in constant time), or None (also for
    a token that is not text, e.g. from a WebSocket message)."""
    if not presented or not isinstance(presented, str):
        return None
    if tokens_match(presented, state.token):
        return "supervisor"
    if tokens_match(presented, state.operator_token):
        return "operator"
    return None


def token_ok(state: ApiState, presented: str | None) -> bool:
    """True for the supervisor's token only."""
    return role_of(state, presented) == "supervisor"


def _bearer(authorization: str | None) -> str | None:
    # the header as Starlette decoded it (latin-1): back to its bytes for the one parser
    if not authorization:
        return None
    return bearer_token(authorization.encode("latin-1", "replace"))


def _who(request: Request, role: Role) -> str:
    client = request.client.host if request.client else "?"
    return f"api:{client}" if role == "supervisor" else f"operator:{client}"


async def require_supervisor(
    request: Request, authorization: Annotated[str | None, Header()] = None
) -> str:
    """Dependency of every supervisor write: the supervisor's bearer token, else 401
    (403 for the operator's token: it is known, but not allowed this)."""
    role = role_of(request.app.state.api, _bearer(authorization))
    if role == "operator":
        raise HTTPException(
            status_code=403, detail="the operator token may not do this: supervisor only"
        )
    if role is None:
        raise HTTPException(
            status_code=401,
            detail="supervisor token required: send 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return _who(request, role)


async def require_operator(
    request: Request, authorization: Annotated[str | None, Header()] = None
) -> str:
    """Dependency of the operator's writes: the operator's or the supervisor's token."""
    role = role_of(request.app.state.api, _bearer(authorization))
    if role is None:
        raise HTTPException(
            status_code=401,
            detail="operator or supervisor token required: send 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return _who(request, role)


Supervisor = Annotated[str, Depends(require_supervisor)]
Operator = Annotated[str, Depends(require_operator)]
State = Annotated[ApiState, Depends(get_state)]
