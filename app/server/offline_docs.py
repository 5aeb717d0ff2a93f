"""``/docs`` with no network: Swagger UI from the ``fastapi-offline`` package's local
files (FastAPI's default loads it from a CDN, which a lab machine without internet
cannot reach); without them, a plain page listing the endpoints."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles


def swagger_assets_dir() -> Path | None:
    """Swagger UI's JS/CSS as shipped by the ``fastapi-offline`` package, if installed."""
    try:
        import importlib.resources

        d = Path(str(importlib.resources.files("fastapi_offline") / "static"))
    except (ImportError, TypeError):
        return None
    ok = (d / "swagger-ui-bundle.js").is_file() and (d / "swagger-ui.css").is_file()
    return d if ok else None


def add_offline_docs(app: FastAPI) -> None:
    """``/docs``: Swagger UI from local files (FastAPI's default loads it from a CDN,
    which a lab machine without internet cannot reach); without the assets, a plain page
    listing the endpoints from ``/openapi.json``."""
    assets = swagger_assets_dir()
    if assets is not None:
        from fastapi.openapi.docs import get_swagger_ui_html

        app.mount("/docs-assets", StaticFiles(directory=assets), name="docs-assets")

        @app.get("/docs", include_in_schema=False)
        def docs() -> HTMLResponse:
            return get_swagger_ui_html(
                openapi_url=app.openapi_url,
                title=f"{app.title} - docs",
                swagger_js_url="/docs-assets/swagger-ui-bundle.js",
                swagger_css_url="/docs-assets/swagger-ui.css",
                swagger_favicon_url="/docs-assets/favicon.png",
            )

        return

    @app.get("/docs", include_in_schema=False)
    def docs_plain() -> HTMLResponse:
        return HTMLResponse(endpoints_html(app.openapi()))


def endpoints_html(spec: dict) -> str:
    """A self-contained page listing every endpoint of an OpenAPI document."""
    import html

    rows = []
    for path, ops in spec.get("paths", {}).items():
        for method, op in ops.items():
            summary = html.escape(op.get("summary", ""))
            desc = html.escape((op.get("description") or "").split("\n\n")[0])
            rows.append(
                f"<tr><td><code>{method.upper()}</code></td><td><code>{html.escape(path)}"
                f"</code></td><td><b>{summary}</b><br>{desc}</td></tr>"
            )
    info = spec.get("info", {})
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>API docs</title></head>"
        "<body style='font-family:sans-serif'>"
        f"<h1>{html.escape(info.get('title', 'API'))}</h1>"
        f"<p>{html.escape(info.get('description', ''))}</p>"
        "<p>Full schema: <a href='/openapi.json'>/openapi.json</a>. The WebSocket "
        "<code>/api/stream</code> sends telemetry JSON.</p>"
        "<table border='1' cellpadding='4' style='border-collapse:collapse'>"
        + "".join(rows)
        + "</table></body></html>"
    )
