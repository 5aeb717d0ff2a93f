"""Safety: ``POST /api/estop`` (force to zero, robot holds, until re-armed) and
``POST /api/rearm``. Both take an optional body saying what happens to the trial.

The e-stop is an ``async`` endpoint with ``async`` dependencies: it runs on the event
loop and hands the command to the runtime at once, never waiting for a worker of the
thread pool, and the runtime's e-stop line reaches the core ahead of every queued
command (:class:`app.runtime.core_process.EStopLine`). Neither route is under the
guard's per-token write limit (:data:`app.server.guard.SAFETY_PATHS`), so a flood of
other requests with the same token cannot delay them (``bench/estop.py`` measures
it)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from app.runtime.api import EStop, EStopTrialAction, Rearm, RearmTrialAction
from app.server.auth import State, Supervisor
from app.server.errors import command

router = APIRouter(prefix="/api", tags=["safety"])


class EStopBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    trial: EStopTrialAction = Field(
        "pause",
        description="'pause': the running trial's clock stops until a re-arm (default); "
        "'abort': the trial ends as aborted (not the participant's failure)",
    )


class RearmBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    trial: RearmTrialAction = Field(
        "resume",
        description="'resume': a paused trial runs on (default); 'restart': it ends as "
        "aborted and the same scene starts again as a new trial",
    )


@router.post("/estop")
async def estop(state: State, who: Supervisor, body: EStopBody | None = None) -> dict:
    """Emergency stop: force to zero, robot holds, until re-armed."""
    action = (body or EStopBody()).trial
    state.runtime.submit(command(EStop, who=who, trial=action))  # thread-safe, non-blocking
    return {"queued": "estop", "trial": action}


@router.post("/rearm")
async def rearm(state: State, who: Supervisor, body: RearmBody | None = None) -> dict:
    """Clear the e-stop and latched faults; a paused trial resumes or restarts."""
    action = (body or RearmBody()).trial
    state.runtime.submit(command(Rearm, who=who, trial=action))
    return {"queued": "rearm", "trial": action}
