"""Settings of the real arm adapters (no SDK import here)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from app.config.base import ConfigModel

Row4 = tuple[float, float, float, float]
IDENTITY4: tuple[Row4, Row4, Row4, Row4] = (
    (1.0, 0.0, 0.0, 0.0),
    (0.0, 1.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.0),
    (0.0, 0.0, 0.0, 1.0),
)


class KortexRobotConfig(ConfigModel):
    """A Kinova Gen3 / Gen3 lite through the Kortex API (TCP, port 10000).

    ``mode: velocity`` servos a Cartesian twist toward the commanded tool position at
    ``servo_rate_hz`` (gain ``gain_per_s``, speed capped at ``max_speed_m_s`` or the
    runtime's ``robot_max_speed_m_s``); ``mode: position`` sends each command as a
    reach-pose action at that speed. The tool orientation is kept as found at connect.
    ``T_world_base`` maps the arm's base frame into the world frame (rows, m)."""

    type: Literal["kortex"] = "kortex"
    ip: str = "192.168.1.10"
    port: int = Field(10000, gt=0, lt=65536)
    username: str = "admin"
    password: str = "admin"
    mode: Literal["velocity", "position"] = "velocity"
    servo_rate_hz: float = Field(100.0, gt=0.0, le=1000.0)
    gain_per_s: float = Field(4.0, gt=0.0, le=50.0)
    max_speed_m_s: float | None = Field(None, gt=0.0, le=0.5)
    tolerance_m: float = Field(0.001, ge=0.0, le=0.05)
    gripper: bool = True
    T_world_base: tuple[Row4, Row4, Row4, Row4] = IDENTITY4
    session_inactivity_timeout_ms: int = Field(60000, ge=1000)
    connection_inactivity_timeout_ms: int = Field(2000, ge=100)  # the arm stops itself
    in_device_process: bool = True  # drive it from the watchdog's device process
