"""Telemetry out of ``/api/stream`` is rate-limited per connection (issue #12): at most
60 frames a second, fewer when the client asks (``?max_hz=``), the newest frame each
time. The checks are upper bounds far from what an uncapped stream sends (the
broadcaster publishes at >= 30 Hz, up to 500 Hz while the gaze moves): load only
makes a stream slower, so they cannot fail by the machine being busy."""

from __future__ import annotations

import json
import time

import pytest
from fastapi.testclient import TestClient

from app.server.http_api import create_app
from app.server.routers.stream import TELEMETRY_MAX_HZ, telemetry_hz


@pytest.fixture()
def client(recorded_runtime):
    with TestClient(create_app(token="stream-test-token", runtime=recorded_runtime)) as c:
        yield c


def test_the_rate_a_client_asks_for_is_checked():
    assert telemetry_hz(None) == (TELEMETRY_MAX_HZ, None)
    assert telemetry_hz("2") == (2.0, None)
    for bad in ("0", "-1", "61", "nan", "inf", "fast"):
        hz, error = telemetry_hz(bad)
        assert hz == TELEMETRY_MAX_HZ and "refused" in error


def _frames_within(ws, seconds: float) -> list[dict]:
    first = ws.receive_json()  # the window starts at a frame, not at a connect
    assert first["type"] == "telemetry"
    frames, t_end = [first], time.monotonic() + seconds
    while time.monotonic() < t_end:
        frames.append(ws.receive_json())
    return frames


def test_a_client_gets_no_more_telemetry_than_it_asked_for(client):
    with client.websocket_connect("/api/stream?max_hz=2") as ws:
        frames = _frames_within(ws, 3.0)
    assert all(f["type"] == "telemetry" for f in frames)
    # 2 Hz over 3 s: 7 frames, one more received after the window, and one per 0.5 s
    # that the first frame took to arrive (room for 2 s of it); uncapped: 90 or more
    assert len(frames) <= 12, len(frames)
    stamps = [f["sent_unix_s"] for f in frames]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # newest, each once


def test_a_refused_rate_is_answered_and_the_cap_applies(client):
    with client.websocket_connect("/api/stream?max_hz=1e9") as ws:
        msg = json.loads(ws.receive_text())
        assert msg["type"] == "error" and "max_hz" in msg["detail"]
        assert ws.receive_json()["type"] == "telemetry"
