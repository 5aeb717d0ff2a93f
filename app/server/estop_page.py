"""The e-stop station's own page (``web/estop.html``): an E-STOP button that posts
straight to the station, so a click in a browser reaches the core without passing
through the console's process (issue #12: the panel's E-STOP takes a path that no other
request can queue behind). The console's panel shows it in a frame once its user is the
supervisor; opened on its own (``http://HOST:8001/``) it asks for the token once.

The token travels in the URL's fragment (``#token=...``), which a browser never sends
to a server; the page keeps it in memory and takes it out of the address bar.

The page is read once when the station starts and served from memory, with a Content
Security Policy that allows only its own inline script and style (by their hashes) and
requests to its own origin.
"""

from __future__ import annotations

import base64
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote, urlsplit

from app.server.guard import url_host
from app.server.web_assets import WEB_DIR

PAGE_FILE = WEB_DIR / "estop.html"
# where the console's panel shows the page: tall enough for the button and its answer
FRAME_HEIGHT_PX = 104
FRAME_INSET_PX = 10


@dataclass(frozen=True)
class StationPage:
    html: bytes
    csp: str

    @classmethod
    def load(cls, path: Path = PAGE_FILE) -> StationPage:
        html = path.read_bytes()
        text = html.decode("utf-8")
        scripts = re.findall(r"<script>(.*?)</script>", text, flags=re.S)
        styles = re.findall(r"<style>(.*?)</style>", text, flags=re.S)
        if len(scripts) != 1 or len(styles) != 1:
            raise ValueError(f"{path}: expected one inline <script> and one <style>")
        csp = (
            f"default-src 'none'; script-src '{_sha256(scripts[0])}'; "
            f"style-src '{_sha256(styles[0])}'; connect-src 'self'; base-uri 'none'; "
            "form-action 'none'"
        )
        return cls(html=html, csp=csp)


def _sha256(source: str) -> str:
    return "sha256-" + base64.b64encode(hashlib.sha256(source.encode()).digest()).decode()


_PLAIN_HOST = re.compile(r"^(?:[A-Za-z0-9-]{1,63}\.)*[A-Za-z0-9-]{1,63}$|^\[[0-9A-Fa-f:.]+\]$")


def page_url(bound_host: str, port: int, token: str, *, host_header: str | None = None) -> str:
    """The page's address for a browser, with the token in the fragment. A station bound
    to a wildcard is reached on the host the browser used for the console (the ``Host``
    header of its connection, when that names a plain host or address); any other bind
    is reached on its own host."""
    host = url_host(bound_host)
    seen = _host_name(host_header)
    if bound_host in ("0.0.0.0", "::") and seen is not None:
        host = seen
    return f"http://{host}:{port}/#token={quote(token, safe='')}"


def _host_name(host_header: str | None) -> str | None:
    if not host_header:
        return None
    try:
        name = urlsplit("//" + host_header).hostname
    except ValueError:
        return None
    if name is None:
        return None
    name = f"[{name}]" if ":" in name else name
    return name if _PLAIN_HOST.match(name) else None


def frame_html(url: str) -> str:
    """The panel's frame that shows the page at ``url`` (an address from :func:`page_url`:
    no quote or angle bracket can be in it)."""
    if any(c in url for c in "\"'<>"):
        raise ValueError("not a page address")
    # the panel's html element has no inset of its own; its buttons sit 10 px in from the
    # section's border, so the frame does too (else its E-STOP and its choice touch it)
    return (
        f'<div style="padding:0 {FRAME_INSET_PX}px;box-sizing:border-box">'
        f'<iframe title="e-stop station" src="{url}" '
        f'style="width:100%;height:{FRAME_HEIGHT_PX}px;border:0;display:block"></iframe></div>'
    )
