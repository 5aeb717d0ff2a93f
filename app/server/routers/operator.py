"""Who operates the simulation (``POST /api/operator``) and a person's input from the
browser (``POST /api/operator_input``; also accepted on the WebSocket)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from app.runtime.api import OperatorInput, OperatorKind, SetOperator
from app.server.auth import Operator, State
from app.server.errors import command

router = APIRouter(prefix="/api", tags=["operator"])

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
        return command(
            OperatorInput,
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


@router.post("/operator")
async def set_operator(body: OperatorBody, state: State, who: Operator) -> dict:
    """Who operates the simulation (hand-over; operator or supervisor token); the
    current kind is ``operator`` in the status."""
    state.runtime.submit(command(SetOperator, kind=body.kind, who=who))
    return {"queued": "operator", "kind": body.kind}


@router.post("/operator_input")
async def operator_input(body: OperatorInputBody, state: State, who: Operator) -> dict:
    state.runtime.submit(body.to_command())
    return {"queued": "operator_input"}
