"""The console's target overlay: a failing projection is logged once, not swallowed.

(the overlay projection lives in app/server/broadcast.py)"""

from __future__ import annotations

import logging
from types import SimpleNamespace

from app.server import broadcast


def test_failing_projection_hides_the_overlay_and_logs_once(caplog, monkeypatch):
    monkeypatch.setattr(broadcast, "_projection_warned", set())
    snap = SimpleNamespace(target_world_m=(0.1, 0.2, 0.3), extra={})

    def broken(p):
        raise RuntimeError("camera pose not set")

    with caplog.at_level(logging.DEBUG, logger="app.server.broadcast"):
        for _ in range(5):
            assert broadcast.target_px(snap, broken) is None
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "camera pose not set" in warnings[0].getMessage()
    assert sum(r.levelno == logging.DEBUG for r in caplog.records) == 4


def test_working_projection_gives_pixels():
    snap = SimpleNamespace(target_world_m=(0.1, 0.2, 0.3), extra={})
    assert broadcast.target_px(snap, lambda p: (10.0, 20.0)) == [10.0, 20.0]
