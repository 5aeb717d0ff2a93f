"""The console's target overlay: a failing projection is logged once, not swallowed.

(Engineer D's test of app/server/http_api.py review item 8.)"""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pytest

http_api = pytest.importorskip("app.server.http_api")


def test_failing_projection_hides_the_overlay_and_logs_once(caplog, monkeypatch):
    monkeypatch.setattr(http_api, "_projection_warned", set(), raising=False)
    snap = SimpleNamespace(target_world_m=(0.1, 0.2, 0.3), extra={})

    def broken(p):
        raise RuntimeError("camera pose not set")

    with caplog.at_level(logging.DEBUG, logger="app.server.http_api"):
        for _ in range(5):
            assert http_api._target_px(snap, broken) is None
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "camera pose not set" in warnings[0].getMessage()
    assert sum(r.levelno == logging.DEBUG for r in caplog.records) == 4


def test_working_projection_gives_pixels():
    snap = SimpleNamespace(target_world_m=(0.1, 0.2, 0.3), extra={})
    assert http_api._target_px(snap, lambda p: (10.0, 20.0)) == [10.0, 20.0]
