"""How the console's API answers bad input: a malformed body is a 422 naming the field,
the value and, for a tunable parameter, its allowed range (the running runtime's
:class:`~app.runtime.api.ParamSchema`, from its controller config)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from app.runtime.api import ParamSchema, TunableParams


def describe_validation_errors(
    errors: list[dict[str, Any]], ranges: Mapping[str, str] | None = None
) -> list[dict[str, Any]]:
    """Pydantic errors -> [{field, value, allowed, msg}]; ``allowed`` from ``ranges``
    (field -> allowed text, e.g. the runtime's :class:`ParamSchema`) where it names one."""
    ranges = ranges or {}
    out = []
    for e in errors:
        loc = [str(p) for p in e.get("loc", ()) if p not in ("body",)]
        fname = loc[0] if loc else "<body>"
        item = {"field": ".".join(loc) or "<body>", "value": e.get("input"), "msg": e.get("msg")}
        if fname in ranges:
            item["allowed"] = ranges[fname]
        if e.get("type") == "extra_forbidden":
            item["msg"] = f"unknown parameter '{fname}'"
            item["allowed"] = "one of " + ", ".join(TunableParams.model_fields)
        out.append(item)
    return out


def schema_ranges(schema: ParamSchema) -> dict[str, str]:
    """Field -> allowed range text of the tunable parameters."""
    return {name: r.allowed() for name, r in schema.ranges.items()}


def install_error_handlers(app: FastAPI) -> None:
    """Every request validation error -> 422 with :func:`describe_validation_errors`."""

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        state = getattr(request.app.state, "api", None)
        ranges = schema_ranges(state.runtime.param_schema()) if state is not None else None
        return JSONResponse(
            status_code=422,
            content={"detail": describe_validation_errors(list(exc.errors()), ranges)},
        )
