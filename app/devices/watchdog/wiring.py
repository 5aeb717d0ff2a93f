"""Which configured devices run in the device process, and starting it for them.

A haptic device or an arm whose config has ``in_device_process: true`` (the Touch, the
Kinova arm: the default) is built in the device process, through the same registry
factory; the runtime gets its proxies. The force timeout is the haptic config's
``force_timeout_s`` (5 ms); the arm's is three robot command periods of the runtime
(``3 / runtime.robot_rate_hz``: 0.15 s at 20 Hz), so one late command does not stop it
and a stalled core stops it within 150 ms.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app.devices.watchdog.process import DeviceProcessSpec
from app.devices.watchdog.proxies import DeviceProcess, start_device_process

ROBOT_TIMEOUT_PERIODS = 3.0


@dataclass(frozen=True)
class DeviceProcessContext:
    """What a factory gets in the device process (picklable): the controller config (the
    haptic device's force limits) and the runtime config (the arm's speed limit). The
    device process's clock is the host's monotonic clock."""

    controller: Any
    runtime: Any


def in_device_process(cfg: Any) -> bool:
    return bool(getattr(cfg, "in_device_process", False))


def start_for(
    *,
    haptic_cfg: Any,
    haptic_factory: str | None,
    robot_cfg: Any,
    robot_factory: str | None,
    controller: Any,
    runtime: Any,
    clock: Callable[[], float] = time.monotonic,
) -> DeviceProcess | None:
    """Start the device process for whichever of the two wants it (None: neither)."""
    use_h = haptic_factory is not None and in_device_process(haptic_cfg)
    use_r = robot_factory is not None and in_device_process(robot_cfg)
    if not (use_h or use_r):
        return None
    spec = DeviceProcessSpec(
        haptic_factory=haptic_factory if use_h else None,
        haptic_config=haptic_cfg if use_h else None,
        robot_factory=robot_factory if use_r else None,
        robot_config=robot_cfg if use_r else None,
        context=DeviceProcessContext(controller=controller, runtime=runtime),
        force_timeout_s=float(getattr(haptic_cfg, "force_timeout_s", 0.005)),
        robot_timeout_s=ROBOT_TIMEOUT_PERIODS / float(runtime.robot_rate_hz),
    )
    return start_device_process(spec, clock=clock)
