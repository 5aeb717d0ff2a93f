"""Every device type the registry knows: one :func:`device_entry` per type.

Config models are imported here (they are small and need no SDK); each factory is named
by import path and imported only when that type is built. A new device is one adapter
module (its config model and ``build(cfg, context)``) and one entry below.
"""

from __future__ import annotations

from app.devices.depth.config import OpenCvCameraConfig, RealSenseDepthConfig
from app.devices.depth.fake import FakeDepthConfig
from app.devices.depth.sim import SimDepthConfig
from app.devices.entry import DeviceEntry, device_entry
from app.devices.gaze.config import (
    BrowserGazeConfig,
    LslGazeConfig,
    PupilGazeConfig,
    TobiiGazeConfig,
)
from app.devices.gaze.fake import FakeGazeConfig
from app.devices.gaze.sim import SimGazeConfig
from app.devices.haptic.config import (
    BrowserStylusConfig,
    SpaceMouseHapticConfig,
    TouchHapticConfig,
)
from app.devices.haptic.fake import FakeHapticConfig
from app.devices.haptic.sim import SimHapticConfig
from app.devices.robot.config import KortexRobotConfig
from app.devices.robot.fake import FakeRobotConfig
from app.devices.robot.sim import SimRobotConfig

BUILT_IN: tuple[DeviceEntry, ...] = (
    # ---- simulation (SIMULATION: the MuJoCo world runs whenever one of these is used) ----
    device_entry(
        "gaze",
        "sim",
        config_model=SimGazeConfig,
        factory="app.devices.gaze.sim:build",
        summary="simulated eye tracker (SIMULATION)",
    ),
    device_entry(
        "haptic",
        "sim",
        config_model=SimHapticConfig,
        factory="app.devices.haptic.sim:build",
        summary="simulated operator's hand on the stylus (SIMULATION)",
    ),
    device_entry(
        "depth",
        "sim",
        config_model=SimDepthConfig,
        factory="app.devices.depth.sim:build",
        summary="the simulated scene's RGB-D camera (SIMULATION)",
    ),
    device_entry(
        "robot",
        "sim",
        config_model=SimRobotConfig,
        factory="app.devices.robot.sim:build",
        summary="simulated arm with its IK and servos (SIMULATION)",
    ),
    # ---- fakes (no physics; tests and runtime development) -------------------------------
    device_entry(
        "gaze",
        "fake",
        config_model=FakeGazeConfig,
        factory="app.devices.gaze.fake:build",
        summary="scriptable fake tracker (fixate_px: a steady gaze)",
    ),
    device_entry(
        "haptic",
        "fake",
        config_model=FakeHapticConfig,
        factory="app.devices.haptic.fake:build",
        summary="scriptable fake stylus",
    ),
    device_entry(
        "depth",
        "fake",
        config_model=FakeDepthConfig,
        factory="app.devices.depth.fake:build",
        summary="fake camera over a flat table",
    ),
    device_entry(
        "robot",
        "fake",
        config_model=FakeRobotConfig,
        factory="app.devices.robot.fake:build",
        summary="fake arm that reaches each command at once",
    ),
    # ---- real devices (each SDK imported only when its type is built; docs/devices.md) ----
    device_entry(
        "gaze",
        "lsl",
        config_model=LslGazeConfig,
        factory="app.devices.gaze.lsl:build",
        extra="lsl",
        summary="Lab Streaming Layer inlet (Tobii, Pupil, EyeLink, ... through their LSL apps)",
    ),
    device_entry(
        "gaze",
        "tobii",
        config_model=TobiiGazeConfig,
        factory="app.devices.gaze.tobii:build",
        summary="Tobii Pro SDK (wheels for CPython 3.10/3.8/3.6 only: use lsl on 3.11+)",
    ),
    device_entry(
        "gaze",
        "pupil",
        config_model=PupilGazeConfig,
        factory="app.devices.gaze.pupil:build",
        extra="pupil",
        summary="Pupil Labs Neon / Invisible, Realtime API",
    ),
    device_entry(
        "haptic",
        "touch",
        config_model=TouchHapticConfig,
        factory="app.devices.haptic.touch:build",
        extra="touch",
        system_libs=("OpenHaptics libHD.so", "3D Systems Touch driver"),
        summary="Geomagic / 3D Systems Touch, pyOpenHaptics (in the device process)",
    ),
    device_entry(
        "haptic",
        "spacemouse",
        config_model=SpaceMouseHapticConfig,
        factory="app.devices.haptic.spacemouse:build",
        extra="spacemouse",
        system_libs=("hidapi (libhidapi-hidraw0)",),
        summary="3Dconnexion SpaceMouse: position only, NO force feedback",
    ),
    device_entry(
        "depth",
        "realsense",
        config_model=RealSenseDepthConfig,
        factory="app.devices.depth.realsense:build",
        extra="realsense",
        summary="Intel RealSense, depth aligned to colour, or a .bag/.db3 recording",
    ),
    device_entry(
        "depth",
        "opencv",
        config_model=OpenCvCameraConfig,
        factory="app.devices.depth.opencv_camera:build",
        summary="any OpenCV camera, colour only (no depth)",
    ),
    device_entry(
        "robot",
        "kortex",
        config_model=KortexRobotConfig,
        factory="app.devices.robot.kortex:build",
        system_libs=("Kortex API wheel from Kinova (manual install, docs/devices.md)",),
        summary="Kinova Gen3 / Gen3 lite, Kortex API (in the device process)",
    ),
    # ---- a person at the operator page (no SDK; host clock) --------------------------
    device_entry(
        "gaze",
        "browser",
        config_model=BrowserGazeConfig,
        factory="app.devices.gaze.browser:build",
        summary="the operator page's mouse over the camera image (not eye gaze)",
    ),
    device_entry(
        "haptic",
        "browser",
        config_model=BrowserStylusConfig,
        factory="app.devices.haptic.browser:build",
        summary="the operator page's keyboard / drag / gamepad: position only, NO force",
    ),
)
