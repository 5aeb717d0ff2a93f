"""Trial control: ``POST /api/trial/{start,stop,reset,outcome,attempt}``."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from app.runtime.api import (
    REASON_MAX_CHARS,
    SEED_LIMIT,
    CountAttempt,
    MarkOutcome,
    ResetTrial,
    StartTrial,
    StopTrial,
)
from app.server.auth import State, Supervisor
from app.server.errors import command

router = APIRouter(prefix="/api/trial", tags=["trial"])


class StartTrialBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: int | None = Field(
        None, ge=0, lt=SEED_LIMIT, description="lay the scene out anew with this seed"
    )


class OutcomeBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    success: bool
    reason: str | None = Field(None, max_length=REASON_MAX_CHARS)


@router.post("/start")
async def trial_start(state: State, who: Supervisor, body: StartTrialBody | None = None) -> dict:
    state.runtime.submit(command(StartTrial, who=who, seed=None if body is None else body.seed))
    return {"queued": "start"}


@router.post("/stop")
async def trial_stop(state: State, who: Supervisor) -> dict:
    state.runtime.submit(StopTrial(who=who))
    return {"queued": "stop"}


@router.post("/reset")
async def trial_reset(state: State, who: Supervisor) -> dict:
    state.runtime.submit(ResetTrial(who=who))
    return {"queued": "reset"}


@router.post("/outcome")
async def trial_outcome(body: OutcomeBody, state: State, who: Supervisor) -> dict:
    """Mark the current trial's outcome by hand (real trials)."""
    state.runtime.submit(command(MarkOutcome, success=body.success, reason=body.reason, who=who))
    return {"queued": "outcome"}


@router.post("/attempt")
async def trial_attempt(state: State, who: Supervisor) -> dict:
    """Count one close attempt by hand."""
    state.runtime.submit(CountAttempt(who=who))
    return {"queued": "attempt"}
