"""How the console's API answers bad input: a parameter out of range is a 422 naming the
field, the value and the allowed range (taken from the model's constraints)."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel

from app.runtime.api import TunableParams


def field_ranges(model: type[BaseModel] = TunableParams) -> dict[str, str]:
    """'>= lo and <= hi' per constrained field (for 422 messages and the GUI)."""
    out: dict[str, str] = {}
    for name, info in model.model_fields.items():
        parts = []
        for meta in info.metadata:
            for attr, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
                val = getattr(meta, attr, None)
                if val is not None:
                    parts.append(f"{sym} {val}")
        if parts:
            out[name] = " and ".join(parts)
    out.setdefault("d", "3 values, each >= 0.0 and <= 1.0")
    return out


def describe_validation_errors(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Pydantic errors -> [{field, value, allowed, msg}] with the field's full range."""
    ranges = field_ranges()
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


def install_error_handlers(app: FastAPI) -> None:
    """Every request validation error -> 422 with :func:`describe_validation_errors`."""

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        return JSONResponse(
            status_code=422,
            content={"detail": describe_validation_errors(list(exc.errors()))},
        )
