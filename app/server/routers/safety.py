"""Safety: ``POST /api/estop`` (force to zero, robot holds, until re-armed) and
``POST /api/rearm``."""

from __future__ import annotations

from fastapi import APIRouter

from app.runtime.api import EStop, Rearm
from app.server.auth import State, Supervisor

router = APIRouter(prefix="/api", tags=["safety"])


@router.post("/estop")
def estop(state: State, who: Supervisor) -> dict:
    """Emergency stop: force to zero, robot holds, until re-armed."""
    state.runtime.submit(EStop(who=who))
    return {"queued": "estop"}


@router.post("/rearm")
def rearm(state: State, who: Supervisor) -> dict:
    state.runtime.submit(Rearm(who=who))
    return {"queued": "rearm"}
