"""The ``browser`` gaze and haptic types: a person at the operator page as the eye
tracker (mouse over the camera image) and the stylus (keyboard / drag / gamepad), alone
and through the real core."""

from __future__ import annotations

import math
import time

import pytest
from waiting import wait_for

from app.devices.base import GazeSource, HapticDevice, OperatorInputSink
from app.devices.gaze.browser import BrowserGaze
from app.devices.gaze.config import BrowserGazeConfig
from app.devices.haptic.browser import BrowserStylus
from app.devices.haptic.config import BrowserStylusConfig
from app.gaze.geometry import VideoPane
from app.runtime.api import OperatorInput
from app.runtime.local import InProcessRuntime
from app.system.build import build_core, build_devices
from app.system.config import load_system_config


class ManualClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _pane() -> VideoPane:
    return VideoPane(x_px=100, y_px=50, width_px=640, height_px=480, image_width_px=640,
                     image_height_px=480)  # fmt: skip


def test_browser_gaze_samples_and_holds_the_mouse_at_its_rate_through_the_pane():
    clock = ManualClock()
    g = BrowserGaze(BrowserGazeConfig(rate_hz=100.0, gaze_timeout_s=0.05), pane=_pane(),
                    clock=clock)  # fmt: skip
    assert isinstance(g, GazeSource) and isinstance(g, OperatorInputSink)
    g.connect()
    first = g.read_new()
    assert len(first) == 1 and not first[0].valid  # no mouse yet: lost
    g.take_operator_input((320.0, 240.0), None, None)
    clock.t += 0.0301
    batch = g.read_new()
    assert len(batch) == 3  # 100 Hz over 30 ms, the newest at most one period old
    # image px -> screen px (the pane at (100, 50), 1:1; OpenCV pixel centres)
    assert all(s.valid and (s.x_px, s.y_px) == pytest.approx((420.5, 290.5)) for s in batch)
    assert [round(s.t_s - 100.0, 4) for s in batch] == [0.01, 0.02, 0.03]
    clock.t += 0.1  # no mouse for longer than gaze_timeout_s: the samples are lost
    late = g.read_new()
    assert late[0].valid and not late[-1].valid and math.isnan(late[-1].x_px)
    g.take_operator_input((-50.0, 10.0), None, None)  # outside the image
    clock.t += 0.01
    assert not g.read_new()[-1].valid
    clock.t += 1000.0  # a reader that paused: a bounded batch, no flood
    assert len(g.read_new()) == BrowserGazeConfig().max_samples_per_read
    with pytest.raises(ValueError, match="finite"):
        g.take_operator_input((math.nan, 1.0), None, None)
    g.close()
    with pytest.raises(Exception, match="not connected"):
        g.read_new()


def test_browser_stylus_sums_bounded_steps_in_its_box_and_renders_no_force():
    clock = ManualClock()
    cfg = BrowserStylusConfig(half_extent_m=(0.05, 0.05, 0.05), max_step_m=0.01)
    h = BrowserStylus(cfg, clock=clock)
    assert isinstance(h, HapticDevice) and isinstance(h, OperatorInputSink)
    assert h.force_feedback is False
    h.connect()
    for _ in range(3):
        h.take_operator_input(None, (0.004, -0.5, 0.0), None)  # y: one step is at most 1 cm
    clock.t += 0.01
    s = h.read()
    assert s.pos_device_m == pytest.approx((0.012, -0.03, 0.0))
    assert s.vel_device_m_s[0] > 0.0 and s.vel_device_m_s[1] < 0.0
    for _ in range(20):
        h.take_operator_input(None, (0.01, 0.0, 0.0), None)
    assert h.read().pos_device_m[0] == pytest.approx(0.05)  # held in the box
    h.take_operator_input(None, None, True)
    h.take_operator_input(None, None, True)
    h.take_operator_input(None, None, False)
    assert h.presses == 1 and not h.read().button_close
    h.write_force((1.0, 0.0, 0.0))
    assert h.last_force_device_n == (1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        h.take_operator_input(None, (math.inf, 0.0, 0.0), None)


def test_the_core_hands_the_operator_page_input_to_browser_devices():
    cfg = load_system_config(None, [
        "devices.gaze.type=browser", "devices.haptic.type=browser",
        "devices.depth.type=fake", "devices.robot.type=fake",
    ])  # fmt: skip
    devices = build_devices(cfg)
    assert devices.simulated  # fakes are no real devices: the data says simulation
    rt = InProcessRuntime(build_core(devices, cfg), realtime=True)
    try:
        s0 = wait_for(lambda: (s := rt.snapshot()).t_s > 0.1 and s)
        assert s0.extra["operator"] == "person" and not s0.gaze_valid
        for _ in range(10):
            rt.submit(OperatorInput(gaze_x_px=320.0, gaze_y_px=240.0,
                                    stylus_delta_device_m=(0.002, 0.0, 0.0)))  # fmt: skip
            time.sleep(0.03)
        s1 = wait_for(lambda: (s := rt.snapshot()).gaze_valid and s)
        assert s1.gaze_px == pytest.approx((320.0, 240.0))
        s2 = wait_for(lambda: (s := rt.snapshot()).stylus_world_m[0] > s0.stylus_world_m[0] and s)
        assert s2.faults == ()
        # the page stops sending: the mouse gaze is lost after the timeout
        wait_for(lambda: not rt.snapshot().gaze_valid)
    finally:
        rt.close()
