"""A stand-in for the core process in the watchdog tests: starts the device process
(fake Touch + fake Kortex on the SDK fakes), prints its pid, then commands a constant
force at ~1 kHz and a robot position at 20 Hz until killed (bounded: 10 min)."""

from __future__ import annotations

import sys
import time

from app.devices.base import RobotCommand
from app.devices.haptic.config import TouchHapticConfig
from app.devices.robot.config import KortexRobotConfig
from app.devices.sdk_fakes.factories import FakeSdkOptions
from app.devices.watchdog.process import DeviceProcessSpec
from app.devices.watchdog.proxies import start_device_process


def main(log_path: str) -> None:
    spec = DeviceProcessSpec(
        haptic_factory="app.devices.sdk_fakes.factories:touch_on_fake_sdk",
        haptic_config=TouchHapticConfig(),
        robot_factory="app.devices.sdk_fakes.factories:kortex_on_fake_sdk",
        robot_config=KortexRobotConfig(),
        context=FakeSdkOptions(log_path=log_path),
        force_timeout_s=0.005,
        robot_timeout_s=0.15,
    )
    dp = start_device_process(spec)
    dp.haptic.connect()
    dp.robot.connect()
    print(f"device_pid {dp.pid}", flush=True)
    t_end = time.monotonic() + 600.0
    next_robot = 0.0
    x = 0.45
    while time.monotonic() < t_end:
        dp.haptic.write_force((1.0, 0.0, 0.0))
        now = time.monotonic()
        if now >= next_robot:
            x = 0.5 if x < 0.475 else 0.45
            dp.robot.command(RobotCommand(tool_pos_world_m=(x, 0.0, 0.3), gripper_closed=False))
            next_robot = now + 0.05
        time.sleep(0.0005)


if __name__ == "__main__":
    main(sys.argv[1])
