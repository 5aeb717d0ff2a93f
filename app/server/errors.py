"""How the console's API answers bad input: a malformed body is a 422 naming the field,
the value and, for a tunable parameter, its allowed range (the running runtime's
:class:`~app.runtime.api.ParamSchema`, from its controller config). A command whose own
check refuses a value (``__post_init__``, :mod:`app.runtime.api`) is a 422 naming the
field too (:func:`command`), and a core that is not running is a 503 with the reason.

The value echoed back is made safe first (:func:`json_safe`): NaN, Infinity, 1e400, a
40-digit integer, a lone surrogate or raw bytes cannot be written as strict JSON, and an
answer that cannot be encoded was a 500 (issue #12)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from app.runtime.api import CoreUnavailable, ParamSchema, TunableParams

ECHO_MAX_CHARS = 200
_JSON_INT_LIMIT = 2**53  # beyond it a JavaScript reader gets another number

T = TypeVar("T")


def json_safe(value: Any, *, depth: int = 0) -> Any:
    """``value`` as something strict JSON can carry, shortened: non-finite floats and
    huge ints as text, text with lone surrogates escaped, bytes as their repr."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, int):
        return value if abs(value) < _JSON_INT_LIMIT else _short(_int_text(value))
    if isinstance(value, str):
        return _short(value.encode("utf-8", "backslashreplace").decode("utf-8"))
    if isinstance(value, bytes | bytearray):
        return _short(repr(bytes(value[: ECHO_MAX_CHARS + 1])))
    if depth >= 4:
        return _short(repr(value))
    if isinstance(value, Mapping):
        items = list(value.items())[:20]
        return {str(json_safe(k)): json_safe(v, depth=depth + 1) for k, v in items}
    if isinstance(value, list | tuple):
        return [json_safe(v, depth=depth + 1) for v in value[:20]]
    return _short(repr(value).encode("utf-8", "backslashreplace").decode("utf-8"))


def _int_text(value: int) -> str:
    digits = len(str(abs(value))) if abs(value).bit_length() < 10_000 else None
    return f"an integer of {digits} digits" if digits else "an integer of over 3000 digits"


def _short(text: str) -> str:
    return text if len(text) <= ECHO_MAX_CHARS else text[:ECHO_MAX_CHARS] + "..."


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
        item = {
            "field": json_safe(".".join(loc) or "<body>"),
            "value": json_safe(e.get("input")),
            "msg": json_safe(e.get("msg")),
        }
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


def command(cls: Callable[..., T], **fields: Any) -> T:
    """``cls(**fields)``, a :class:`~app.runtime.api.Command`; a field its own check
    refuses is a 422 naming the field (the check's message starts ``Class.field:``)."""
    try:
        return cls(**fields)
    except ValueError as exc:
        msg = str(exc)
        head = msg.split(":", 1)[0]
        field = head.split(".", 1)[1] if "." in head and " " not in head else "<body>"
        detail = [{"field": field, "msg": json_safe(msg)}]
        raise HTTPException(status_code=422, detail=detail) from None


def install_error_handlers(app: FastAPI) -> None:
    """Every request validation error -> 422 with :func:`describe_validation_errors`;
    :class:`~app.runtime.api.CoreUnavailable` -> 503 with its reason."""

    @app.exception_handler(CoreUnavailable)
    async def _core_unavailable(request: Request, exc: CoreUnavailable):
        return JSONResponse(status_code=503, content={"detail": json_safe(exc.reason)})

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        state = getattr(request.app.state, "api", None)
        ranges = schema_ranges(state.runtime.param_schema()) if state is not None else None
        return JSONResponse(
            status_code=422,
            content={"detail": describe_validation_errors(list(exc.errors()), ranges)},
        )
