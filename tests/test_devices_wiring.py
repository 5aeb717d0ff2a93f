"""The devices in the system: what runs in the device process, what the console is
told about a device without force feedback, what a missing SDK says when the system is
built."""

from __future__ import annotations

import pytest

from app.devices.base import DeviceError
from app.devices.haptic.config import TouchHapticConfig
from app.devices.robot.config import KortexRobotConfig
from app.devices.watchdog.wiring import start_for
from app.runtime.config import RuntimeConfig

TOUCH = "app.devices.sdk_fakes.factories:touch_on_fake_sdk"
KORTEX = "app.devices.sdk_fakes.factories:kortex_on_fake_sdk"


def test_device_process_timeouts_from_the_configs(monkeypatch):
    started = {}

    def fake_start(spec, **kw):
        started["spec"] = spec
        return None

    monkeypatch.setattr("app.devices.watchdog.wiring.start_device_process", fake_start)
    start_for(
        haptic_cfg=TouchHapticConfig(force_timeout_s=0.004),
        haptic_factory=TOUCH,
        robot_cfg=KortexRobotConfig(),
        robot_factory=KORTEX,
        controller=None,
        runtime=RuntimeConfig(robot_rate_hz=25.0),
    )
    spec = started["spec"]
    assert spec.force_timeout_s == 0.004
    assert spec.robot_timeout_s == pytest.approx(3 / 25.0)  # three robot periods
    # a device configured out of the device process, or a simulated one, is not in it
    started.clear()
    assert (
        start_for(
            haptic_cfg=TouchHapticConfig(in_device_process=False),
            haptic_factory=TOUCH,
            robot_cfg=object(),
            robot_factory="app.devices.robot.sim:build",
            controller=None,
            runtime=RuntimeConfig(),
        )
        is None
    )
    assert not started


def test_device_process_from_the_wiring_runs_both_on_fake_sdks():
    proc = start_for(
        haptic_cfg=TouchHapticConfig(),
        haptic_factory=TOUCH,
        robot_cfg=KortexRobotConfig(),
        robot_factory=KORTEX,
        controller=None,
        runtime=RuntimeConfig(),
    )
    try:
        assert proc.spec.context.runtime.robot_rate_hz == 20.0
        proc.haptic.connect()
        assert proc.haptic.read_fresh(30.0).pos_device_m[0] == pytest.approx(0.010)
    finally:
        proc.close()


def test_system_with_a_touch_builds_it_in_the_device_process_and_names_the_extra():
    from app.system.build import build_devices
    from app.system.config import load_system_config

    cfg = load_system_config(None, ["devices.haptic.type=touch"])
    with pytest.raises(DeviceError, match=r"gazeguide\[touch\]"):
        build_devices(cfg)


def test_console_is_told_when_the_stylus_has_no_force_feedback():
    from app.devices.fake_set import FakeClock, make_fake_devices
    from app.runtime.core import Core
    from app.runtime.fakes import FakeAssist, FakeGazePipeline

    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    assert not any("no force feedback" in w for w in core.snapshot().extra["warnings"])
    dev.haptic.force_feedback = False  # as the SpaceMouse adapter declares
    assert any("no force feedback" in w for w in core.snapshot().extra["warnings"])
