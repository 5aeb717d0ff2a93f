"""The tunable parameters: ``GET /api/params`` and ``PUT /api/params`` (partial, validated
whole before anything is queued)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from app.runtime.api import ParamsUpdate, SetParams, TunableParams
from app.server.auth import State, Supervisor

router = APIRouter(prefix="/api", tags=["params"])


@router.get("/params", response_model=TunableParams)
def get_params(state: State) -> TunableParams:
    """The tunable parameters as set (the status reports what is rendered)."""
    return state.runtime.params()


@router.put("/params")
def put_params(update: ParamsUpdate, state: State, who: Supervisor) -> dict:
    """Partial update; validated whole before anything is queued; applied at the next
    tick boundary. Answers the parameters as they will be."""
    current = state.runtime.params()
    try:
        predicted = update.apply_to(current)
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from None
    state.runtime.submit(SetParams(update=update, who=who))
    return {"queued": True, "params": predicted.model_dump()}
