"""The collection page's gaze source follows the system config: the page's own mouse
with a simulated, fake or browser gaze source, the configured tracker otherwise."""

from __future__ import annotations

from fastapi.testclient import TestClient

from app.devices.gaze.lsl import LslGaze
from app.runtime.local import InProcessRuntime
from app.server.http_api import create_app
from app.system.build import build_core, build_devices
from app.system.config import load_system_config
from app.system.runtime import intent_collection_settings


def test_a_simulated_or_browser_gaze_source_records_the_page_mouse():
    for gaze_type in ("sim", "fake", "browser"):
        s = intent_collection_settings(load_system_config(None, [f"devices.gaze.type={gaze_type}"]))
        assert s.gaze_source == "browser" and s.gaze_source_factory is None


def test_a_real_tracker_is_recorded_by_the_server_from_the_configured_stream():
    cfg = load_system_config(
        None,
        [
            "devices.gaze.type=lsl",
            "devices.gaze.stream_name=LabTracker",
            "devices.gaze.rate_hz=250",
        ],
    )
    s = intent_collection_settings(cfg)
    assert s.gaze_source == "server" and s.rate_hz == 250.0
    assert s.tracker.startswith("lsl: ")
    device = s.gaze_source_factory()  # built, not connected (no stream here)
    assert isinstance(device, LslGaze) and device.config.stream_name == "LabTracker"
    assert not device.is_connected


def test_the_api_reports_the_configured_source():
    fakes = [f"devices.{k}.type=fake" for k in ("haptic", "depth", "robot")]
    cfg = load_system_config(None, [*fakes, "devices.gaze.type=lsl", "devices.gaze.rate_hz=120"])
    run_cfg = load_system_config(None, [*fakes, "devices.gaze.type=fake"])  # no stream here
    rt = InProcessRuntime(build_core(build_devices(run_cfg), run_cfg), realtime=False)
    try:
        app = create_app(token="t", runtime=rt, intent_collection=intent_collection_settings(cfg))
        with TestClient(app) as client:
            got = client.get("/api/intent/collection").json()
        assert got["gaze_source"] == "server" and got["rate_hz"] == 120.0
        assert got["tracker"].startswith("lsl: ")
        with TestClient(create_app(token="t", runtime=rt)) as client:
            assert client.get("/api/intent/collection").json()["gaze_source"] == "browser"
    finally:
        rt.close()
