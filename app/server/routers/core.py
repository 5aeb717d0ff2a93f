"""The core process: ``POST /api/core/restart`` starts a fresh core (after it died, or
to replace a running one). It comes back e-stopped: a supervisor re-arms it. Its life
is in the status (``extra["core"]``: alive, exit code, restarts, reason)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from app.server.auth import State, Supervisor

router = APIRouter(prefix="/api/core", tags=["core"])


@router.post("/restart")
def core_restart(state: State, who: Supervisor) -> dict:
    """Start a fresh core process, e-stopped (re-arm to go on). Blocks until it runs."""
    restart = getattr(state.runtime, "restart", None)
    if restart is None:  # a replay has no core to restart
        raise HTTPException(status_code=409, detail="this runtime has no core to restart")
    try:
        restart()
    except RuntimeError as exc:
        raise HTTPException(status_code=503, detail=str(exc)) from exc
    core = state.runtime.snapshot().extra.get("core")
    return {"restarted": True, "by": who, "core": core, "estop": True}
