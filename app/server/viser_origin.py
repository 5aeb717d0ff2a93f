"""The Origin check of viser's WebSocket (issue #12): a browser must come from a page on
the configured host, else it is closed before it gets a panel, so no other web page the
supervisor has open can watch or drive the console (cross-site WebSocket hijacking).
The rule is the API's (:func:`app.server.guard.origin_allowed`).

viser (1.1) has no hook for a connection's request headers, so they are read where its
server keeps the connection. Should that move, the check says so in the log and lets the
browser in (a console nobody can open is worse in a lab; tests/test_server_console.py's
Origin test fails at once, so an upgrade cannot hide it)."""

from __future__ import annotations

import asyncio
import logging

from app.server.guard import origin_allowed

log = logging.getLogger(__name__)


def viser_origin_ok(viser_server, client_id: int, host: str) -> bool:
    """True when viser client ``client_id`` may stay; False: it is being closed."""
    server = getattr(viser_server, "_websock_server", None)
    conn = getattr(server, "_live_connections", {}).get(client_id)
    request = getattr(conn, "request", None)
    if request is None:
        log.error("cannot check the Origin of viser client %s: viser moved it", client_id)
        return True
    origin = request.headers.get("Origin")
    if origin_allowed(origin, host, request.headers.get("Host")):
        return True
    log.warning("viser client %s refused: Origin %r is not this host", client_id, origin)
    asyncio.run_coroutine_threadsafe(
        conn.close(1008, "origin not allowed"), viser_server.get_event_loop()
    )
    return False
