"""InProcessRuntime: the thread-driven handle (tests/dev) over a Core with fakes."""

from __future__ import annotations

import threading
import time

import pytest

from app.devices.fake_set import make_fake_devices
from app.runtime.api import EStop, ParamsUpdate, Rearm, RuntimeHandle, SetParams
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.local import InProcessRuntime


@pytest.fixture
def rt():
    dev = make_fake_devices(time.monotonic)
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    handle = InProcessRuntime(core)
    yield handle, dev
    handle.close()


def test_handle_runs_core_and_applies_commands(rt):
    handle, dev = rt
    for name in ("snapshot", "params", "submit", "camera_frame", "close"):
        assert callable(getattr(handle, name)), name
    _: RuntimeHandle = handle
    handle.wait_ticks(50)
    s0 = handle.snapshot()
    assert s0.t_s > 0 and not s0.faults
    handle.submit(EStop(who="test"))
    handle.wait_ticks(5)
    assert handle.snapshot().estop and dev.haptic.last_force == (0.0, 0.0, 0.0)
    handle.submit(Rearm(who="test"))
    handle.submit(SetParams(ParamsUpdate(mode="guidance"), who="test"))
    handle.wait_ticks(5)
    assert not handle.snapshot().estop and handle.params().mode == "guidance"
    t, img = handle.camera_frame()
    assert img.shape == (480, 640, 3)


def test_close_is_bounded_idempotent_and_safe(rt):
    handle, dev = rt
    handle.wait_ticks(10)
    closer = threading.Thread(target=lambda: (handle.close(), handle.close()), daemon=True)
    closer.start()
    closer.join(timeout=30.0)  # a hang guard only: fails if close() never returns
    assert not closer.is_alive(), "close() hung"
    assert not handle.running
    assert dev.haptic.last_force == (0.0, 0.0, 0.0) and dev.robot.holding
    with pytest.raises(RuntimeError, match="closed"):
        handle.submit(EStop())


def test_the_station_line_stops_the_thread_driven_core_too(rt):
    """The e-stop station's line (app.runtime.station_line) is read at every tick edge
    here as in the core process: zero force, the trial's e-stop event, acknowledged."""
    handle, dev = rt
    handle.wait_ticks(50)
    line = handle.station_line()
    n = line.signal("pause")
    end = time.monotonic() + 10.0
    while line.acked() < n:
        assert time.monotonic() < end, "the core never acknowledged the station's e-stop"
        time.sleep(0.001)
    assert handle.snapshot().estop and dev.haptic.last_force == (0.0, 0.0, 0.0)
    handle.submit(Rearm(who="test"))
    handle.wait_ticks(5)
    assert not handle.snapshot().estop
