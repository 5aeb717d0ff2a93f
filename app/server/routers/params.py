"""The tunable parameters: ``GET /api/params`` (the values as set, one flat object),
``PUT /api/params`` (partial, flat keys, ``task`` included; checked whole against the
runtime's ranges before anything is queued) and ``GET /api/params/schema`` (those ranges,
the task presets and the parameter sets, from the controller config it runs with)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from app.runtime.api import ParamsOutOfRange, ParamsUpdate, SetParams, TunableParams
from app.server.auth import State, Supervisor
from app.server.errors import command, json_safe

router = APIRouter(prefix="/api", tags=["params"])


@router.get("/params", response_model=TunableParams)
def get_params(state: State) -> TunableParams:
    """The tunable parameters as set (the status reports what is rendered)."""
    return state.runtime.params()


@router.get("/params/schema")
def get_params_schema(state: State) -> dict:
    """Allowed range of every tunable parameter, the task presets (what switching the
    task applies) and the parameter sets, all from the running controller config."""
    return state.runtime.param_schema().to_json()


@router.put("/params")
async def put_params(update: ParamsUpdate, state: State, who: Supervisor):
    """Partial update; checked whole before anything is queued (422 naming each field
    out of range, its value and the allowed range); applied at the next tick boundary.
    Switching ``task`` applies that task's preset boundary; explicit S/H/theta values in
    the same or a later update are kept until the next task switch or preset. Answers
    the parameters as they will be."""
    current = state.runtime.params()
    try:
        predicted = state.runtime.param_schema().apply(current, update)
    except ParamsOutOfRange as exc:
        return JSONResponse(status_code=422, content={"detail": json_safe(exc.problems)})
    state.runtime.submit(command(SetParams, update=update, who=who))
    return {"queued": True, "params": predicted.model_dump()}
