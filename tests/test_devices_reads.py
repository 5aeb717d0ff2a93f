"""The two read modes (fresh with a timeout for control, latest with a maximum age for
display) on the simulated devices and the fakes, and LatestSlot for threaded SDKs."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from app.devices.base import DeviceTimeout, GazeSample, StaleReading
from app.devices.fake_set import FakeClock, make_fake_devices
from app.devices.reads import LatestSlot


def test_fake_devices_fresh_and_latest():
    clock = FakeClock(1.0)
    ds = make_fake_devices(clock)
    h, g, cam, r = ds.haptic, ds.gaze, ds.camera, ds.robot
    s = h.read_fresh(0.01)
    with pytest.raises(DeviceTimeout):
        h.read_fresh(0.01)  # the clock has not moved: nothing new
    clock.t_s = 1.001
    s1 = h.read_fresh(0.01)
    assert s1.t_s == pytest.approx(1.001) and s1.t_s > s.t_s
    h.stale_by_s = 0.5
    with pytest.raises(StaleReading):
        h.read_latest(0.1)
    assert h.read_latest(1.0).t_s == pytest.approx(0.501)

    with pytest.raises(StaleReading):
        g.read_latest(1.0)  # nothing yet
    with pytest.raises(DeviceTimeout):
        g.read_fresh(0.01)
    g.feed(GazeSample(1.0, 10.0, 20.0))
    assert [x.x_px for x in g.read_fresh(0.01)] == [10.0]
    assert g.read_latest(0.5).y_px == 20.0
    clock.t_s = 5.0
    with pytest.raises(StaleReading):
        g.read_latest(0.5)

    f = cam.read_fresh(0.01)
    assert f.depth_m.shape == (480, 640) and np.all(f.depth_m == 1.0)
    assert cam.read_latest(10.0) is f  # young enough: the same frame
    assert r.read_fresh(0.01).tool_pos_world_m == r.read_latest(0.0).tool_pos_world_m


def test_sim_devices_read_modes_follow_the_world():
    from app.system.build import build_devices
    from app.system.config import load_system_config

    ds = build_devices(load_system_config())
    world = ds.sim.world
    h = ds.haptic
    s0 = h.read_fresh(0.01)
    with pytest.raises(DeviceTimeout):
        h.read_fresh(0.005)  # lockstep: no step, no new sample
    for _ in range(20):
        world.step(0.001)
    assert h.read_fresh(0.01).t_s > s0.t_s
    assert h.read_latest(0.0).t_s == pytest.approx(world.t_s)
    assert ds.robot.read_latest(0.0).t_s == pytest.approx(world.t_s)
    for _ in range(100):
        world.step(0.001)
    batch = ds.gaze.read_fresh(0.01)
    assert batch and ds.gaze.read_latest(1.0) == batch[-1]
    frame = ds.camera.read_fresh(0.01)
    assert frame.depth_m.shape == (ds.camera.intrinsics.height_px, ds.camera.intrinsics.width_px)


def test_latest_slot_across_threads():
    slot: LatestSlot[int] = LatestSlot("test", clock=lambda: 10.0)
    with pytest.raises(StaleReading):
        slot.latest(1.0)
    t = threading.Timer(0.05, lambda: slot.put(7, 9.5))
    t.start()
    assert slot.wait_fresh(30.0) == 7
    t.join()
    with pytest.raises(DeviceTimeout):
        slot.wait_fresh(0.01)  # already returned
    assert slot.latest(1.0) == 7
    with pytest.raises(StaleReading):
        slot.latest(0.1)
