"""The intent endpoints over the real runtime core (simulated devices): saving a
collection run, reading and replacing the active model through the core's command queue."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.controller.intent import IntentModel
from app.devices.gaze.fake import FakeGaze
from app.intent.recording import read_recording
from app.runtime.api import intent_model_info
from app.runtime.local import InProcessRuntime
from app.server.http_api import create_app
from app.server.intent_panel import IntentModelPanel
from app.server.routers.intent import CollectionSettings
from app.system.build import build_core, build_sim_devices
from app.system.config import shipped_config

TOKEN = "intent-test-token"
# writes carry JSON (the API refuses other content types with 415 before reading them)
AUTH = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}


def _sim_runtime():
    cfg = shipped_config()
    devices = build_sim_devices("grasping", 0)
    return InProcessRuntime(build_core(devices, cfg))


@pytest.fixture(scope="module")
def runtime():
    rt = _sim_runtime()
    yield rt
    rt.close()


@pytest.fixture()
def own_runtime():
    """A runtime of the test's own (its model is not one another test loaded)."""
    rt = _sim_runtime()
    yield rt
    rt.close()


@pytest.fixture()
def client(runtime, tmp_path):
    app = create_app(token=TOKEN, runtime=runtime)
    with TestClient(app) as c:
        app.state.intent_collection = CollectionSettings(directory=tmp_path / "rec")
        yield c


def _model_json(rate_hz=60.0, unit="px", **meta) -> str:
    rng = np.random.default_rng(0)
    X = np.r_[rng.normal((20, 8, 60), 3, (80, 3)), rng.normal((300, 150, 50), 30, (80, 3))]
    y = np.r_[np.ones(80, int), np.zeros(80, int)]
    return IntentModel(rate_hz=rate_hz, unit=unit, metadata=meta).fit(X, y).to_json()


def _run_body(n=600, rate=60.0, presses=(4.0, 7.5)):
    t = (np.arange(n) / rate).tolist()
    return {
        "participant": "P07",
        "tracker": "browser mouse (demo gaze source)",
        "rate_hz": rate,
        "screen": {
            "width_px": 1280,
            "height_px": 720,
            "width_cm": 30.0,
            "height_cm": 17.0,
            "distance_cm": 55.0,
        },  # fmt: skip
        "t_s": t,
        "x_px": [640.0 + (i % 7) for i in range(n)],
        "y_px": [360.0] * (n - 10) + [None] * 10,
        "valid": [True] * (n - 10) + [False] * 10,
        "presses_t_s": list(presses),
    }


def test_the_default_model_is_the_synthetic_simulated_eye_model(client):
    info = client.get("/api/intent/model").json()
    assert info["synthetic"] is True
    assert "simulated eye" in info["name"]
    assert info["rate_hz"] == 60.0 and info["unit"] == "px"
    assert info["gaze_rate_hz"] == 60.0 and info["gaze_unit"] == "px"


def test_save_a_collection_run(client, tmp_path):
    body = _run_body()
    assert client.post("/api/intent/recordings", json=body).status_code == 401
    r = client.post("/api/intent/recordings", json=body, headers=AUTH)
    assert r.status_code == 201, r.text
    out = r.json()
    assert out["n_presses"] == 2 and out["n_samples"] == 600
    rec = read_recording(out["csv"])
    assert rec.sidecar.participant == "P07" and rec.sidecar.rate_hz == 60.0
    assert rec.sidecar.screen.distance_cm == 55.0
    assert rec.t_s[rec.press_indices].tolist() == [4.0, 7.5]
    assert int(rec.valid.sum()) == 590


def test_the_operator_token_saves_a_run_but_does_not_replace_the_model(runtime, tmp_path):
    """The collection page is the participant's screen: the operator's token saves a run
    (and runs a server-side capture); replacing the model stays the supervisor's."""
    op = {"Authorization": "Bearer intent-operator-token"}
    app = create_app(token=TOKEN, operator_token="intent-operator-token", runtime=runtime)
    with TestClient(app) as c:
        app.state.intent_collection = CollectionSettings(directory=tmp_path / "op")
        r = c.post("/api/intent/recordings", json=_run_body(), headers=op)
        assert r.status_code == 201, r.text
        assert r.json()["saved_by"].startswith("operator:")
        assert read_recording(r.json()["csv"]).sidecar.participant == "P07"
        as_json = {**op, "Content-Type": "application/json"}
        r = c.put("/api/intent/model", content=_model_json(synthetic=False), headers=as_json)
        assert r.status_code == 403
        bad = {"Authorization": "Bearer not-a-token"}
        assert c.post("/api/intent/recordings", json=_run_body(), headers=bad).status_code == 401
    assert [p.suffix for p in sorted((tmp_path / "op").iterdir())] == [".csv", ".json"]


@pytest.mark.parametrize(
    ("change", "status", "message"),
    [
        (lambda b: b.update(t_s=b["t_s"][::-1]), 422, "unsorted"),
        (lambda b: b.update(valid=b["valid"][:-1]), 422, "equally long"),
        (lambda b: b.update(participant="../etc"), 422, "participant"),
        (lambda b: b.update(rate_hz=-1), 422, "rate_hz"),
        (lambda b: b.update(extra=1), 422, "extra"),
    ],
)
def test_a_bad_run_is_refused_and_nothing_is_written(client, tmp_path, change, status, message):
    body = _run_body()
    change(body)
    r = client.post("/api/intent/recordings", json=body, headers=AUTH)
    assert r.status_code == status
    assert message in r.text
    folder = tmp_path / "rec"
    assert not folder.exists() or list(folder.iterdir()) == []


def test_a_run_with_early_and_close_presses_is_saved_with_warnings(client):
    r = client.post("/api/intent/recordings", json=_run_body(presses=(1.0, 6.0, 7.0)),
                    headers=AUTH)  # fmt: skip
    assert r.status_code == 201
    warnings = " | ".join(r.json()["warnings"])
    assert "first 2 s" in warnings and "overlap" in warnings


def test_put_model_goes_through_the_core(client):
    good = _model_json(synthetic=False, source="lab")
    assert client.put("/api/intent/model", content=good).status_code == 401
    # refused with the field named, at another rate, in another unit: the model stays
    bad = json.loads(good)
    del bad["var"]
    r = client.put("/api/intent/model", content=json.dumps(bad), headers=AUTH)
    assert r.status_code == 422 and "field 'var' is missing" in r.json()["detail"]
    r = client.put("/api/intent/model", content=_model_json(rate_hz=120.0), headers=AUTH)
    assert r.status_code == 409 and "120 Hz" in r.json()["detail"]
    r = client.put("/api/intent/model?resample=true", content=_model_json(rate_hz=120.0),
                   headers=AUTH)  # fmt: skip
    assert r.status_code == 409 and "cannot resample live gaze" in r.json()["detail"]
    r = client.put("/api/intent/model", content=_model_json(unit="deg"), headers=AUTH)
    assert r.status_code == 409 and "'deg'" in r.json()["detail"]
    assert client.get("/api/intent/model").json()["synthetic"] is True
    # a good one: swapped by the core at a tick, reported back from its snapshot
    r = client.put("/api/intent/model?name=lab-2026", content=good, headers=AUTH)
    assert r.status_code == 200, r.text
    info = r.json()
    assert info["loaded"] is True and info["name"] == "lab-2026" and info["synthetic"] is False
    assert client.get("/api/intent/model").json()["name"] == "lab-2026"
    assert client.get("/api/status").json()["intent_model_synthetic"] is False
    # a model file that does not say whether its data were simulated is not called real
    r = client.put("/api/intent/model?name=old", content=_model_json(), headers=AUTH)
    assert r.status_code == 200 and r.json()["synthetic"] is None


def test_server_side_capture_from_a_gaze_source(client, tmp_path):
    def clock():
        return time.monotonic() + 777.0

    gaze = FakeGaze(clock, rate_hz=120.0)
    gaze.fixate_px = (500.0, 400.0)
    client.app.state.intent_collection = CollectionSettings(
        directory=tmp_path / "srv", gaze_source="server", tracker="fake tracker",
        rate_hz=120.0, gaze_source_factory=lambda: gaze,
    )  # fmt: skip
    assert client.get("/api/intent/collection").json()["gaze_source"] == "server"
    start = {"participant": "P09", "screen": {"width_px": 640, "height_px": 480}}
    assert client.post("/api/intent/collection/press", headers=AUTH).status_code == 409
    assert client.post("/api/intent/collection/start", json=start, headers=AUTH).status_code == 201
    assert client.post("/api/intent/collection/start", json=start, headers=AUTH).status_code == 409
    presses = []
    deadline = time.monotonic() + 30
    while len(presses) < 2 and time.monotonic() < deadline:
        time.sleep(0.3)
        r = client.post("/api/intent/collection/press", headers=AUTH)
        if r.status_code == 200:
            presses.append(r.json()["t_s"])
    r = client.post("/api/intent/collection/stop", headers=AUTH)
    assert r.status_code == 201, r.text
    rec = read_recording(r.json()["csv"])
    assert rec.t_s[rec.press_indices].tolist() == presses
    assert rec.t_s[0] > 777.0 and rec.sidecar.tracker == "fake tracker"
    assert rec.sidecar.rate_hz == 120.0


class _Markdown:
    def __init__(self, content=""):
        self.content = content


class _Upload:
    def __init__(self, disabled):
        self.disabled = disabled


class _PanelGui:
    def add_markdown(self, content):
        return _Markdown(content)

    def add_upload_button(self, label, *, disabled, mime_type):
        return _Upload(disabled)


def test_console_panel_shows_and_loads_the_model(own_runtime):
    runtime = own_runtime
    panel = IntentModelPanel(_PanelGui(), runtime)
    assert panel.upload.disabled  # until its user is the supervisor
    panel.refresh(runtime.snapshot())
    assert "**SYNTHETIC** (simulated data), 60 Hz, px" in panel.info_md.content
    good = _model_json(synthetic=False).encode()
    assert not panel.load("lab.json", good, supervisor=False, who="viser:client1")
    assert "only the supervisor" in panel.message_md.content
    assert not panel.load("bad.json", b'{"format": "pickle"}', supervisor=True, who="viser:1")
    assert "bad.json refused" in panel.message_md.content and "'format'" in panel.message_md.content
    assert not panel.load("fast.json", _model_json(rate_hz=120.0).encode(), supervisor=True,
                          who="viser:1")  # fmt: skip
    assert "120 Hz" in panel.message_md.content
    assert panel.load("lab.json", good, supervisor=True, who="viser:client1")
    deadline = time.monotonic() + 10
    while intent_model_info(runtime.snapshot())["name"] != "lab.json":
        assert time.monotonic() < deadline, "the core did not take the model"
        time.sleep(0.02)
    panel.refresh(runtime.snapshot())
    assert "intent model: **lab.json**" in panel.info_md.content
    assert "recorded data, 60 Hz, px, CV AUC not measured" in panel.info_md.content
