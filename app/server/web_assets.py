"""Where the browser pages of ``web/`` are (the operator screen, the e-stop station's page)."""

from __future__ import annotations

from pathlib import Path

WEB_DIR = Path(__file__).resolve().parents[2] / "web"
