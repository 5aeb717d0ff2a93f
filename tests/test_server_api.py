"""The console's HTTP API in front of the real runtime in simulation (started as
``gazeguide demo`` starts it, see conftest.py): auth, validation, commands, stream."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient
from waiting import wait_for

from app.runtime.api import EStop, OperatorInput, SetOperator, SetParams, StartTrial
from app.server.http_api import create_app

TOKEN = "test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture()
def client(recorded_runtime):
    with TestClient(create_app(token=TOKEN, runtime=recorded_runtime)) as c:
        c.rt = recorded_runtime
        yield c


def test_status_reports_simulation_and_boundary(client):
    s = client.get("/api/status").json()
    assert s["simulated"] is True
    assert set(s["boundary_rendered"]) >= {"bottom_radius_m", "height_m", "wall_angle_deg"}
    assert "qpos" not in s and s["force_norm_n"] >= 0.0


def test_writes_need_the_token(client):
    for path in ("/api/trial/start", "/api/trial/stop", "/api/estop", "/api/rearm"):
        assert client.post(path).status_code == 401
        assert client.post(path, headers={"Authorization": "Bearer wrong"}).status_code == 401
    r = client.put("/api/params", json={"bottom_radius_m": 0.05})
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert client.rt.sent == []


def test_put_params_applies_at_next_tick(client):
    r = client.put("/api/params", json={"bottom_radius_m": 0.05, "mode": "guidance"}, headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.json()["params"]["bottom_radius_m"] == 0.05
    assert isinstance(client.rt.sent[-1], SetParams)
    wait_for(lambda: client.get("/api/params").json()["bottom_radius_m"] == 0.05)
    assert client.get("/api/params").json()["mode"] == "guidance"


def test_out_of_range_names_field_and_range_and_applies_nothing(client):
    before = client.get("/api/params").json()
    r = client.put("/api/params", json={"height_m": 0.1, "bottom_radius_m": 0.5}, headers=AUTH)
    assert r.status_code == 422
    (err,) = r.json()["detail"]
    assert err["field"] == "bottom_radius_m"
    assert err["value"] == 0.5
    assert err["allowed"] == ">= 0.01 and <= 0.07"
    assert client.rt.sent == []
    time.sleep(0.05)
    assert client.get("/api/params").json() == before


def test_unknown_parameter_is_refused(client):
    r = client.put("/api/params", json={"stiffness": 3}, headers=AUTH)
    assert r.status_code == 422
    assert "unknown parameter 'stiffness'" in r.json()["detail"][0]["msg"]


def test_estop_zeroes_force_and_rearm_clears(client):
    client.put("/api/params", json={"mode": "guidance", "intent_adjusted": False}, headers=AUTH)
    wait_for(lambda: client.get("/api/status").json()["force_norm_n"] > 0.0)
    assert client.post("/api/estop", headers=AUTH).status_code == 200
    assert isinstance(client.rt.sent[-1], EStop)
    s = wait_for(lambda: (lambda s: s if s["estop"] else None)(client.get("/api/status").json()))
    assert s["force_norm_n"] == 0.0 and any("e-stop" in f for f in s["faults"])
    client.post("/api/rearm", headers=AUTH)
    wait_for(lambda: not client.get("/api/status").json()["estop"])


def test_operator_kind_needs_token_refuses_bad_kind_and_is_reported(client):
    assert client.get("/api/status").json()["operator"] == "simulated"
    assert client.post("/api/operator", json={"kind": "person"}).status_code == 401
    r = client.post("/api/operator", json={"kind": "robot"}, headers=AUTH)
    assert r.status_code == 422
    assert r.json()["detail"][0]["field"] == "kind"
    assert client.rt.sent == []
    assert client.post("/api/operator", json={"kind": "person"}, headers=AUTH).status_code == 200
    assert client.rt.sent[-1] == SetOperator(kind="person", who=client.rt.sent[-1].who)
    wait_for(lambda: client.get("/api/status").json()["operator"] == "person")


def test_trial_start_and_outcome(client):
    # a person operates (who presses nothing), so only the attempt counted below counts
    client.post("/api/operator", json={"kind": "person"}, headers=AUTH)
    wait_for(lambda: client.get("/api/status").json()["operator"] == "person")
    client.post("/api/trial/start", json={"seed": 3}, headers=AUTH)
    assert client.rt.sent[-1] == StartTrial(who="api:testclient", seed=3)
    wait_for(lambda: client.get("/api/status").json()["trial_state"] == "running")
    client.post("/api/trial/attempt", headers=AUTH)
    client.post("/api/trial/outcome", json={"success": False, "reason": "ball fell"}, headers=AUTH)
    s = wait_for(
        lambda: (lambda s: s if s["trial_state"] == "failed" else None)(
            client.get("/api/status").json()
        )
    )
    assert s["attempts"] == 1 and s["failure_reason"] == "ball fell"


def test_stream_sends_telemetry_and_answers_garbage(client):
    # a person operates: the mouse on the camera image is the gaze
    client.post("/api/operator", json={"kind": "person"}, headers=AUTH)
    wait_for(lambda: client.get("/api/status").json()["operator"] == "person")
    with client.websocket_connect("/api/stream") as ws:
        msg = ws.receive_json()
        assert msg["type"] == "telemetry" and msg["simulated"] is True
        ws.send_text("not json{")
        while (m := ws.receive_json())["type"] == "telemetry":
            pass
        assert m["type"] == "error"
        ws.send_json({"type": "operator_input", "gaze_x_px": 10, "gaze_y_px": 20})
        while (m := ws.receive_json())["type"] == "telemetry":
            pass
        assert m == {"type": "error", "detail": "operator or supervisor token required"}
        ws.send_json({"type": "auth", "token": TOKEN})
        while (m := ws.receive_json())["type"] == "telemetry":
            pass
        assert m == {"type": "auth", "ok": True, "role": "supervisor"}
        ws.send_json({"type": "operator_input", "gaze_x_px": 1e9})
        while (m := ws.receive_json())["type"] == "telemetry":
            pass
        assert m["type"] == "error" and m["detail"][0]["field"] == "gaze_x_px"
        ws.send_json({"type": "operator_input", "gaze_x_px": 111.0, "gaze_y_px": 222.0})
        wait_for(lambda: any(isinstance(c, OperatorInput) for c in client.rt.sent))
        # the stream still works after all that
        assert ws.receive_json()["type"] == "telemetry"

        def shown():
            # a mouse keeps moving: an input older than the person's gaze timeout (0.5 s
            # of simulated time) is no gaze, and one status poll can take longer on a
            # loaded machine, so the input is sent again before each poll
            ws.send_json({"type": "operator_input", "gaze_x_px": 111.0, "gaze_y_px": 222.0})
            s = client.get("/api/status").json()
            return s if s["gaze_px"] == pytest.approx([111.0, 222.0]) else None

        s = wait_for(shown, "the operator's gaze in the status")
    assert s["gaze_valid"]


def test_operator_page_is_served(client):
    r = client.get("/operator", follow_redirects=True)
    assert r.status_code == 200 and "<canvas" in r.text


def test_camera_jpeg_503_without_image_then_jpeg(live_runtime):
    import numpy as np

    frames = []
    app = create_app(
        token=TOKEN, runtime=live_runtime, camera=lambda: frames[-1] if frames else None
    )
    with TestClient(app) as c:
        assert c.get("/api/camera.jpg").status_code == 503
        frames.append((1.0, np.full((48, 64, 3), 200, dtype=np.uint8)))
        r = c.get("/api/camera.jpg")
        assert r.status_code == 200 and r.content[:2] == b"\xff\xd8"


@pytest.mark.parametrize("assets", [True, False])
def test_docs_need_no_cdn(monkeypatch, assets, live_runtime):
    """/docs: Swagger UI from fastapi-offline's files, else a plain endpoint list."""
    import app.server.offline_docs as offline_docs

    if not assets:
        monkeypatch.setattr(offline_docs, "swagger_assets_dir", lambda: None)
    elif offline_docs.swagger_assets_dir() is None:
        pytest.skip("fastapi-offline not installed")
    with TestClient(create_app(token=TOKEN, runtime=live_runtime)) as c:
        page = c.get("/docs").text
        assert "cdn" not in page.lower() and "https://" not in page
        if assets:
            assert c.get("/docs-assets/swagger-ui-bundle.js").status_code == 200
            assert "/docs-assets/swagger-ui-bundle.js" in page
        else:
            for path in ("/api/status", "/api/params", "/api/operator", "/api/estop"):
                assert f"<code>{path}</code>" in page
