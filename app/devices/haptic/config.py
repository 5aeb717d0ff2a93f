"""Settings of the real haptic adapters (no SDK import here)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from app.config.base import ConfigModel


class TouchHapticConfig(ConfigModel):
    """A 3D Systems (Geomagic) Touch / Touch X through pyOpenHaptics.

    The device's servo loop (OpenHaptics' scheduler, 1 kHz) owns the tick: its callback
    reads the pose and outputs the last force command while that is younger than
    ``force_timeout_s``, else zero. The core's haptic loop reads the newest sample and
    writes commands at its own rate. Forces are clamped to ``controller.device.
    peak_force_n`` (configs/controller.yaml), or to ``max_force_n`` when lower."""

    type: Literal["touch"] = "touch"
    device_name: str = "Default Device"  # the name given in Touch_Setup
    max_force_n: float | None = Field(None, gt=0.0, le=50.0)
    force_timeout_s: float = Field(0.005, gt=0.0, le=0.1)
    velocity_filter_hz: float = Field(30.0, gt=0.0, le=500.0)  # low-pass of d(pos)/dt
    close_button: Literal[1, 2] = 1  # stylus button that closes the gripper
    in_device_process: bool = True  # drive it from the watchdog's device process


class SpaceMouseHapticConfig(ConfigModel):
    """A 3Dconnexion SpaceMouse through pyspacemouse: position only, NO force feedback
    (the console says so). The puck's deflection is a velocity that integrates the
    stylus position inside ``half_extent_m``."""

    type: Literal["spacemouse"] = "spacemouse"
    device_name: str | None = None  # None: the first one found
    speed_m_s: float = Field(0.15, gt=0.0, le=2.0)  # at full deflection
    half_extent_m: tuple[float, float, float] = (0.08, 0.06, 0.035)
    deadband: float = Field(0.05, ge=0.0, lt=1.0)
    close_button: int = Field(0, ge=0, le=31)
    rate_hz: float = Field(200.0, gt=0.0, le=1000.0)  # integration / poll rate


class BrowserStylusConfig(ConfigModel):
    """The operator page's keyboard / drag / gamepad as the stylus (position only)."""

    type: Literal["browser"] = "browser"
    half_extent_m: tuple[float, float, float] = (0.08, 0.06, 0.035)
    velocity_tau_s: float = Field(0.03, gt=0.0, le=1.0)
    max_step_m: float = Field(0.02, gt=0.0, le=0.2)  # one input moves at most this far
