"""What the console does per snapshot, not per poll (issue #12: status readable at 50+
polls/s under load, e-stop not queued behind the console's own work):

- the process runtime hands out the same snapshot object until something new is
  published, so ``snap is last`` tells a poller so (a fresh object per call had the
  console's poller act on every one of its 250 polls a second);
- ``GET /api/status`` encodes each snapshot once, and a new snapshot is never answered
  with an old body;
- the telemetry broadcaster reads no snapshot while no ``/api/stream`` client waits.

No timing is asserted: what is counted is calls and objects.
"""

from __future__ import annotations

import asyncio
import dataclasses
import time

from fastapi.testclient import TestClient

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline, fake_core_factory, fake_device_factory
from app.runtime.process import start_runtime
from app.server import telemetry
from app.server.broadcast import TelemetryBroadcaster
from app.server.http_api import create_app
from app.server.routers import status as status_router


def _snapshot():
    clock = FakeClock()
    dev = make_fake_devices(clock)
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    for i in range(50):
        clock.t_s = (i + 1) * 1e-3
        core.tick(clock.t_s)
    return core.snapshot()


class StillRuntime:
    """A runtime whose snapshot changes only when the test says so; counts reads."""

    def __init__(self) -> None:
        self.snap = _snapshot()
        self.reads = 0

    def snapshot(self):
        self.reads += 1
        return self.snap

    def camera_frame(self):
        return None

    def __getattr__(self, name):
        raise AttributeError(name)


def test_process_runtime_gives_the_same_snapshot_until_a_new_one_is_published():
    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
    )
    try:
        end = time.monotonic() + 30.0
        while h.snapshot().qpos is None and time.monotonic() < end:
            time.sleep(0.01)
        # the core publishes every 10 ms: two reads a few microseconds apart see the
        # same publication nearly always; 1000 tries make a miss on every pair absurd
        # however loaded the machine (the old code never gave the same object)
        pairs = [(h.snapshot(), h.snapshot()) for _ in range(1000)]
        assert any(a is b for a, b in pairs)
        a, b = pairs[-1]
        assert "recorder" in a.extra and "core" in a.extra  # still decorated
        # and a new publication is a new object
        t0 = h.snapshot().t_s
        end = time.monotonic() + 30.0
        while h.snapshot().t_s == t0 and time.monotonic() < end:
            time.sleep(0.01)
        assert h.snapshot().t_s != t0
    finally:
        h.close()


def test_status_encodes_each_snapshot_once_and_never_serves_an_old_one(monkeypatch):
    rt = StillRuntime()
    encoded = []

    def counting(snap):
        encoded.append(snap)
        return telemetry.snapshot_to_json(snap)

    monkeypatch.setattr(status_router, "snapshot_to_json", counting)
    with TestClient(create_app(token="t" * 16, runtime=rt)) as c:
        first = [c.get("/api/status") for _ in range(5)]
        assert all(r.status_code == 200 for r in first)
        assert len({r.content for r in first}) == 1
        assert len(encoded) == 1  # five polls of one snapshot: one encoding
        assert first[0].json()["force_device_n"] == list(rt.snap.force_device_n)
        rt.snap = dataclasses.replace(rt.snap, force_device_n=(0.0, 0.0, 0.0), estop=True)
        r = c.get("/api/status")
        assert r.json()["force_device_n"] == [0.0, 0.0, 0.0] and r.json()["estop"] is True
        assert len(encoded) == 2


def test_broadcaster_reads_no_snapshot_without_a_client_and_serves_one_that_comes():
    rt = StillRuntime()

    async def scenario() -> tuple[int, int, str]:
        bc = TelemetryBroadcaster(rt, min_period_s=0.0, max_period_s=0.0, poll_s=0.001)
        bc.start()
        for _ in range(200):  # pokes and polls with nobody listening
            bc.poke()
            await asyncio.sleep(0)
        await asyncio.sleep(0.05)
        idle_reads = rt.reads
        version, text = await asyncio.wait_for(bc.wait_newer(0), timeout=30.0)
        await bc.stop()
        return idle_reads, version, text

    idle_reads, version, text = asyncio.run(scenario())
    assert idle_reads == 0
    assert version == 1 and '"type": "telemetry"' in text
