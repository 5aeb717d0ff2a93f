"""Real adapters built on the SDK fakes (``module:function`` factories, so the
watchdog's device process, which builds its devices itself, can use them in tests and
rehearsals). ``context`` is a :class:`FakeSdkOptions`."""

from __future__ import annotations

from dataclasses import dataclass

from app.devices.haptic.config import TouchHapticConfig
from app.devices.haptic.touch import OpenHapticsSdk, TouchHaptic
from app.devices.robot.config import KortexRobotConfig
from app.devices.robot.kortex import KortexArm, KortexSdk
from app.devices.sdk_fakes.kortex import FakeKortex
from app.devices.sdk_fakes.openhaptics import FakeOpenHaptics


@dataclass(frozen=True)
class FakeSdkOptions:
    log_path: str | None = None
    stylus_position_mm: tuple[float, float, float] = (10.0, 20.0, 30.0)
    tool_pose_m: tuple[float, float, float] = (0.45, 0.0, 0.3)
    fail_init: bool = False
    force_limit_n: float = 3.3
    max_speed_m_s: float = 0.3
    first_tick_delay_s: float = 0.0  # the Touch scheduler's first servo callback


def openhaptics_sdk(fake: FakeOpenHaptics) -> OpenHapticsSdk:
    return OpenHapticsSdk(
        hd=fake.hd, hd_callback=fake.hd_callback.hd_callback, HapticDevice=fake.HapticDevice
    )


def kortex_sdk(fake: FakeKortex) -> KortexSdk:
    return KortexSdk(
        TCPTransport=fake.TCPTransport,
        RouterClient=fake.RouterClient,
        SessionManager=fake.SessionManager,
        BaseClient=fake.BaseClient,
        BaseCyclicClient=fake.BaseCyclicClient,
        Base_pb2=fake.Base_pb2,
        Session_pb2=fake.Session_pb2,
    )


def _options(context) -> FakeSdkOptions:
    """The fake's options, or its defaults when built with the system's own context."""
    return context if isinstance(context, FakeSdkOptions) else FakeSdkOptions()


def touch_on_fake_sdk(config: TouchHapticConfig, context) -> TouchHaptic:
    context = _options(context)
    fake = FakeOpenHaptics(
        position_mm=context.stylus_position_mm,
        fail_init=context.fail_init,
        log_path=context.log_path,
        first_tick_delay_s=context.first_tick_delay_s,
    )
    return TouchHaptic(config, force_limit_n=context.force_limit_n, sdk=openhaptics_sdk(fake))


def kortex_on_fake_sdk(config: KortexRobotConfig, context) -> KortexArm:
    context = _options(context)
    fake = FakeKortex(tool_pose_m=context.tool_pose_m, log_path=context.log_path)
    return KortexArm(config, max_speed_m_s=context.max_speed_m_s, sdk=kortex_sdk(fake))
