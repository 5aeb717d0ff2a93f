"""Every device type the registry knows: one :func:`register` call per type.

Config models are imported here (they are small and need no SDK); each factory is named
by import path and imported only when that type is built. A new device is one adapter
module (its config model and ``build(cfg, context)``) and one entry below.
"""

from __future__ import annotations

from app.devices.depth.fake import FakeDepthConfig
from app.devices.depth.sim import SimDepthConfig
from app.devices.gaze.fake import FakeGazeConfig
from app.devices.gaze.sim import SimGazeConfig
from app.devices.haptic.fake import FakeHapticConfig
from app.devices.haptic.sim import SimHapticConfig
from app.devices.registry import register
from app.devices.robot.fake import FakeRobotConfig
from app.devices.robot.sim import SimRobotConfig

# ---- simulation (SIMULATION: the MuJoCo world runs whenever one of these is used) ----
register(
    "gaze",
    "sim",
    config_model=SimGazeConfig,
    factory="app.devices.gaze.sim:build",
    summary="simulated eye tracker (SIMULATION)",
)
register(
    "haptic",
    "sim",
    config_model=SimHapticConfig,
    factory="app.devices.haptic.sim:build",
    summary="simulated operator's hand on the stylus (SIMULATION)",
)
register(
    "depth",
    "sim",
    config_model=SimDepthConfig,
    factory="app.devices.depth.sim:build",
    summary="the simulated scene's RGB-D camera (SIMULATION)",
)
register(
    "robot",
    "sim",
    config_model=SimRobotConfig,
    factory="app.devices.robot.sim:build",
    summary="simulated arm with its IK and servos (SIMULATION)",
)

# ---- fakes (no physics; tests and runtime development) -------------------------------
register(
    "gaze",
    "fake",
    config_model=FakeGazeConfig,
    factory="app.devices.gaze.fake:build",
    summary="scriptable fake tracker (fixate_px: a steady gaze)",
)
register(
    "haptic",
    "fake",
    config_model=FakeHapticConfig,
    factory="app.devices.haptic.fake:build",
    summary="scriptable fake stylus",
)
register(
    "depth",
    "fake",
    config_model=FakeDepthConfig,
    factory="app.devices.depth.fake:build",
    summary="fake camera over a flat table",
)
register(
    "robot",
    "fake",
    config_model=FakeRobotConfig,
    factory="app.devices.robot.fake:build",
    summary="fake arm that reaches each command at once",
)
