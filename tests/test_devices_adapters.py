"""Every adapter whose SDK cannot run here, against a fake of that SDK's own API
surface (app/devices/sdk_fakes): Tobii Pro SDK, Pupil Labs Realtime API, pyOpenHaptics,
pyspacemouse, Kortex. And the messages when an SDK is missing."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from app.devices.base import (
    DeviceDisconnected,
    DeviceTimeout,
    DeviceUnavailable,
    GazeSource,
    HapticDevice,
    RobotArm,
    RobotCommand,
    StaleReading,
)
from app.devices.gaze.config import PupilGazeConfig, TobiiGazeConfig
from app.devices.gaze.pupil import PupilGaze
from app.devices.gaze.tobii import TobiiGaze
from app.devices.haptic.config import SpaceMouseHapticConfig, TouchHapticConfig
from app.devices.haptic.spacemouse import SpaceMouseHaptic
from app.devices.haptic.touch import TouchHaptic
from app.devices.robot.config import KortexRobotConfig
from app.devices.robot.kortex import KortexArm
from app.devices.sdk_fakes.factories import kortex_sdk, openhaptics_sdk
from app.devices.sdk_fakes.gaze_sdks import FakePupilApi, FakeTobii
from app.devices.sdk_fakes.kortex import FakeKortex
from app.devices.sdk_fakes.openhaptics import FakeOpenHaptics
from app.devices.sdk_fakes.spacemouse import FakeSpaceMouse

HANG_GUARD_S = 30.0


def _until(pred, what, timeout_s=HANG_GUARD_S):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.002)
    raise AssertionError(f"timed out waiting for {what}")


# ---- gaze ---------------------------------------------------------------------------


def test_tobii_averages_valid_eyes_maps_clock_and_validity():
    sdk = FakeTobii(frequency_hz=120.0)
    gaze = TobiiGaze(TobiiGazeConfig(screen_width_px=1000, screen_height_px=500), sdk=sdk)
    gaze.connect()
    assert isinstance(gaze, GazeSource) and gaze.rate_hz == 120.0
    et = sdk.trackers[0]
    now = time.monotonic()
    et.emit((0.2, 0.4), (0.4, 0.6))
    et.emit((0.1, 0.1), (math.nan, math.nan), rv=0)  # right eye lost: left only, flagged
    et.emit((math.nan, math.nan), (math.nan, math.nan), lv=0, rv=0)
    s = gaze.read_fresh(1.0)
    assert len(s) == 3
    assert (s[0].x_px, s[0].y_px) == pytest.approx((300.0, 250.0)) and s[0].valid
    assert (s[1].x_px, s[1].y_px) == pytest.approx((100.0, 50.0))
    assert not s[1].valid and s[1].left_valid and not s[1].right_valid  # SPEC: both eyes
    assert math.isnan(s[2].x_px) and not s[2].valid
    assert all(abs(x.t_s - now) < 0.5 for x in s)  # SDK clock -> host monotonic
    with pytest.raises(DeviceTimeout):
        gaze.read_fresh(0.01)
    et.emit((0.5, 0.5), (0.5, 0.5), age_s=2.0)
    assert gaze.read_new()[0].x_px == pytest.approx(500.0)
    with pytest.raises(StaleReading):
        gaze.read_latest(1.0)  # the newest is 2 s old
    gaze.close()
    assert et.callbacks == []
    with pytest.raises(DeviceDisconnected):
        gaze.read_new()


def test_tobii_missing_tracker_and_missing_sdk_say_so():
    with pytest.raises(DeviceDisconnected, match="Eye Tracker Manager"):
        TobiiGaze(TobiiGazeConfig(), sdk=FakeTobii(trackers=0)).connect()
    with pytest.raises(DeviceUnavailable, match=r"CPython 3\.10.*lsl"):
        TobiiGaze(TobiiGazeConfig()).connect()  # tobii_research cannot install here


def test_pupil_scene_to_screen_worn_and_clock():
    api = FakePupilApi(offset_s=2.5)
    H = ((0.5, 0.0, 10.0), (0.0, 0.5, 20.0), (0.0, 0.0, 1.0))
    gaze = PupilGaze(PupilGazeConfig(scene_to_screen=H), sdk=api)
    gaze.connect()
    dev = api.devices[0]
    now = time.monotonic()
    dev.emit(100.0, 200.0)
    dev.emit(5.0, 5.0, worn=False)
    got = []
    _until(lambda: got.extend(gaze.read_new()) or len(got) >= 2, "pupil samples")
    assert (got[0].x_px, got[0].y_px) == pytest.approx((60.0, 120.0))
    assert not got[1].valid
    # the companion clock runs 2.5 s ahead; mapped back onto this host's
    assert abs(got[0].t_s - now) < 0.5
    gaze.close()
    assert dev.closed


def test_pupil_not_found():
    with pytest.raises(DeviceDisconnected, match="Companion app"):
        PupilGaze(PupilGazeConfig(discover_timeout_s=0.1), sdk=FakePupilApi(found=False)).connect()


# ---- haptic -------------------------------------------------------------------------


def test_touch_in_process_servo_owns_the_tick_clamps_and_times_out():
    fake = FakeOpenHaptics(position_mm=(12.0, -3.0, 40.0))
    touch = TouchHaptic(TouchHapticConfig(), force_limit_n=3.3, sdk=openhaptics_sdk(fake))
    touch.connect()
    try:
        assert isinstance(touch, HapticDevice) and touch.force_feedback
        s = touch.read_fresh(HANG_GUARD_S)
        assert s.pos_device_m == pytest.approx((0.012, -0.003, 0.040))
        fake.buttons = 1
        _until(lambda: touch.read().button_close, "button 1")
        fake.position_mm[0] = 22.0  # moved 10 mm: the filtered velocity sees it
        _until(lambda: touch.read().vel_device_m_s[0] > 0.0, "velocity")

        def pushing(f):
            touch.write_force(f)
            return fake.force_n != [0.0, 0.0, 0.0]

        _until(lambda: pushing((0.0, 10.0, 0.0)), "force out")
        assert math.hypot(*fake.force_n) == pytest.approx(3.3)  # clamped to the peak
        # no further command: after force_timeout_s the servo outputs zero by itself
        _until(lambda: fake.force_n == [0.0, 0.0, 0.0], "zero force when stale")
        with pytest.raises(ValueError):
            touch.write_force((math.nan, 0.0, 0.0))
    finally:
        touch.close()
    assert fake.force_n == [0.0, 0.0, 0.0] and not fake.initialized
    with pytest.raises(DeviceDisconnected):
        touch.read()


def test_touch_failed_init_is_not_opaque():
    fake = FakeOpenHaptics(fail_init=True)
    touch = TouchHaptic(TouchHapticConfig(), force_limit_n=3.3, sdk=openhaptics_sdk(fake))
    with pytest.raises(DeviceDisconnected, match="LD_LIBRARY_PATH.*dialout"):
        touch.connect()
    assert not touch.is_connected


def test_touch_without_pyopenhaptics_names_the_extra():
    with pytest.raises(DeviceUnavailable, match=r"gazeguide\[touch\]|libHD"):
        TouchHaptic(TouchHapticConfig(), force_limit_n=3.3).connect()


def test_spacemouse_integrates_deflection_no_force():
    fake = FakeSpaceMouse()
    cfg = SpaceMouseHapticConfig(speed_m_s=0.1, half_extent_m=(0.01, 0.01, 0.01), rate_hz=500.0)
    sm = SpaceMouseHaptic(cfg, sdk=fake)
    sm.connect()
    try:
        assert isinstance(sm, HapticDevice) and not sm.force_feedback
        fake.state.x = 1.0  # full right
        fake.state.y = -1.0  # toward the user: device +z
        _until(lambda: sm.read().pos_device_m[0] >= 0.01, "clamped at the extent")
        s = sm.read_fresh(HANG_GUARD_S)
        assert s.pos_device_m[0] == pytest.approx(0.01)
        assert s.pos_device_m[2] == pytest.approx(0.01) and s.pos_device_m[1] == 0.0
        fake.state.x = fake.state.y = 0.04  # inside the deadband: no motion
        p0 = sm.read_fresh(HANG_GUARD_S).pos_device_m
        assert sm.read_fresh(HANG_GUARD_S).pos_device_m == p0
        fake.state.buttons = [1, 0]
        _until(lambda: sm.read().button_close, "button")
        sm.write_force((1.0, 0.0, 0.0))
        assert sm.forces_dropped == 1
    finally:
        sm.close()
    assert fake.closed


def test_spacemouse_not_plugged_in():
    with pytest.raises(DeviceDisconnected, match="hidraw"):
        SpaceMouseHaptic(SpaceMouseHapticConfig(), sdk=FakeSpaceMouse(plugged_in=False)).connect()


# ---- robot --------------------------------------------------------------------------


def test_kortex_velocity_mode_servos_capped_and_stops_on_hold():
    fake = FakeKortex(tool_pose_m=(0.4, 0.0, 0.3))
    T = ((1.0, 0.0, 0.0, 0.1), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    arm = KortexArm(KortexRobotConfig(T_world_base=T), max_speed_m_s=0.3, sdk=kortex_sdk(fake))
    arm.connect()
    try:
        assert isinstance(arm, RobotArm) and fake.session_open
        st = arm.read_fresh(HANG_GUARD_S)
        assert st.tool_pos_world_m == pytest.approx((0.5, 0.0, 0.3))  # base -> world
        arm.command(RobotCommand(tool_pos_world_m=(0.6, 0.0, 0.3), gripper_closed=True))
        _until(lambda: arm.read_state().tool_pos_world_m[0] > 0.58, "servo to the target")
        speeds = [math.hypot(*map(float, v)) for _, n, v in fake.log.events if n == "twist"]
        assert speeds and max(speeds) <= 0.3 + 1e-9  # the runtime's speed limit
        assert fake.gripper == 1.0
        arm.hold()
        assert fake.twist == [0.0, 0.0, 0.0] and arm.read_state().holding
        with pytest.raises(ValueError):
            arm.command(RobotCommand(tool_pos_world_m=(math.nan, 0.0, 0.3), gripper_closed=True))
    finally:
        arm.close()
    assert not fake.session_open and not fake.connected


def test_kortex_position_mode_and_twist_law():
    fake = FakeKortex()
    cfg = KortexRobotConfig(mode="position", max_speed_m_s=0.1)
    arm = KortexArm(cfg, max_speed_m_s=0.3, sdk=kortex_sdk(fake))
    arm.connect()
    arm.command(RobotCommand(tool_pos_world_m=(0.5, 0.1, 0.2), gripper_closed=False))
    reach = [v for _, n, v in fake.log.events if n == "reach"]
    assert [float(x) for x in reach[-1]] == pytest.approx([0.5, 0.1, 0.2, 0.1])  # speed 0.1
    v = arm.twist_toward(np.array([1.0, 0.0, 0.0]), np.zeros(3))
    assert np.linalg.norm(v) == pytest.approx(0.1)
    assert not arm.twist_toward(np.array([0.0005, 0, 0]), np.zeros(3)).any()  # tolerance
    arm.close()


def test_kortex_unreachable_and_not_installed():
    fake = FakeKortex(refuse_connect=True)
    with pytest.raises(DeviceDisconnected, match="192.168.1"):
        KortexArm(KortexRobotConfig(), max_speed_m_s=0.3, sdk=kortex_sdk(fake)).connect()
    with pytest.raises(DeviceUnavailable, match="not on the package index"):
        KortexArm(KortexRobotConfig(), max_speed_m_s=0.3).connect()
