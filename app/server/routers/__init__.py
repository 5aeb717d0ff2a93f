"""The console API's routers, one module per area (FastAPI's "bigger applications"
layout). Each module has a ``router``; :data:`ROUTERS` is the order
:func:`app.server.http_api.create_app` includes them in. A new area is one module here
and one line in :data:`ROUTERS`."""

from __future__ import annotations

from app.server.routers import core, intent, operator, params, safety, status, stream, trial

ROUTERS = (
    status.router,
    params.router,
    trial.router,
    safety.router,
    operator.router,
    stream.router,
    intent.router,
    core.router,
)
