"""Typed interfaces of the four device kinds and their sample types.

Every device kind (haptic stylus, gaze tracker, depth camera, robot arm) is a small
``Protocol``; real adapters (optional extras) and the simulated stand-ins implement the
same one, so the runtime never branches on which it has. Frames and units are in the
names: ``_device_m`` is the stylus workspace frame (metres; x right, y up, z toward the
operator, as OpenHaptics reports it), ``_world_m`` the robot base frame (metres, z up),
``_px`` screen or image pixels (origin top-left).

Lifecycle for every device: ``connect()`` then reads/writes, ``close()`` bounded and
idempotent. A read on a disconnected device raises :class:`DeviceDisconnected`; the
runtime turns that into the safe state (zero force, robot holds).

Two read modes on every kind (as LeRobot's cameras have them):

- ``read_fresh(timeout_s)`` for control: a reading not returned by an earlier
  ``read_fresh``, waiting at most ``timeout_s`` for it; :class:`DeviceTimeout` when none
  comes. A lockstep (simulated) device produces readings only when the world steps, and
  nothing steps it while its caller waits, so there the timeout is honest but useless:
  call it after a step.
- ``read_latest(max_age_s)`` for display: the most recent reading, whatever earlier
  calls returned; :class:`StaleReading` when it is older than ``max_age_s`` on the
  device's own clock (the one its ``t_s`` stamps are on).

The older single-mode calls (``read``, ``read_new``, ``read_state``, ``depth_patch``,
``read_color``/``read_depth``) stay: the runtime's loops use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from app.devices.sim_controls import SimControls


class DeviceError(RuntimeError):
    """A device failed; the runtime goes to the safe state."""


class DeviceDisconnected(DeviceError):
    """The device is not (or no longer) connected."""


class DeviceTimeout(DeviceError):
    """``read_fresh`` waited ``timeout_s`` and no new reading came."""


class StaleReading(DeviceError):
    """``read_latest``: the newest reading is older than the age asked for."""


class DeviceUnavailable(DeviceError):
    """The device's SDK (or its system library) is not installed or cannot load; the
    message names the pip extra and the system library to install."""


@dataclass(frozen=True, slots=True)
class StylusSample:
    """One reading of the haptic stylus, device frame."""

    t_s: float  # device/host monotonic time of the reading
    pos_device_m: tuple[float, float, float]
    vel_device_m_s: tuple[float, float, float]
    button_close: bool = False  # the button that closes the fingers / scissors


@dataclass(frozen=True, slots=True)
class GazeSample:
    """One eye-tracker sample on the operator's screen.

    ``x_px``/``y_px`` are NaN when lost. ``valid`` follows the SPEC: both eyes tracked
    where the tracker reports both (left/right validity), else the tracker's own flag.
    """

    t_s: float
    x_px: float
    y_px: float
    left_valid: bool = True
    right_valid: bool = True

    @property
    def valid(self) -> bool:
        # math.isfinite on scalars: a plain bool, no numpy call per sample
        return bool(
            self.left_valid
            and self.right_valid
            and math.isfinite(self.x_px)
            and math.isfinite(self.y_px)
        )


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the colour/depth camera (depth registered to colour)."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float


@dataclass(frozen=True, slots=True, eq=False)
class DepthFrame:
    """One registered RGB-D frame: ``color`` HxWx3 uint8 (RGB), ``depth_m`` HxW float32
    metres along the optical axis (0 = invalid), depth aligned to colour."""

    t_s: float
    color: np.ndarray
    depth_m: np.ndarray


@dataclass(frozen=True, slots=True)
class RobotState:
    """Measured state of the arm: tool reference point (between fingertips / the
    scissors' cutting point) in the world frame."""

    t_s: float
    tool_pos_world_m: tuple[float, float, float]
    gripper_closed: bool
    holding: bool = False  # True while the arm holds position (fault, e-stop)


@dataclass(frozen=True, slots=True)
class RobotCommand:
    """Desired tool position (world frame) and gripper state."""

    tool_pos_world_m: tuple[float, float, float]
    gripper_closed: bool


@runtime_checkable
class HapticDevice(Protocol):
    """A force-feedback stylus (Geomagic Touch or a simulated hand)."""

    def connect(self) -> None: ...
    def close(self) -> None: ...
    @property
    def is_connected(self) -> bool: ...
    def read(self) -> StylusSample: ...
    def read_fresh(self, timeout_s: float) -> StylusSample: ...
    def read_latest(self, max_age_s: float) -> StylusSample: ...
    def write_force(self, force_device_n: tuple[float, float, float]) -> None: ...


@runtime_checkable
class GazeSource(Protocol):
    """An eye tracker. ``read_new()`` returns the samples since the last call (may be
    empty), oldest first."""

    rate_hz: float
    screen_width_px: int
    screen_height_px: int

    def connect(self) -> None: ...
    def close(self) -> None: ...
    @property
    def is_connected(self) -> bool: ...
    def read_new(self) -> list[GazeSample]: ...
    def read_fresh(self, timeout_s: float) -> list[GazeSample]: ...  # non-empty, drains
    def read_latest(self, max_age_s: float) -> GazeSample: ...  # does not drain


@runtime_checkable
class DepthCamera(Protocol):
    """An RGB-D camera registered to its colour image.

    ``depth_patch`` is what the control path uses: depths (metres along the optical
    axis, 0 = invalid) of the pixels within ``radius_px`` of (u, v), cheap enough for
    the gaze loop. ``read_color``/``read_depth`` are full frames for display.
    """

    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray  # 4x4, camera frame: x right, y down, z forward (OpenCV)

    def connect(self) -> None: ...
    def close(self) -> None: ...
    @property
    def is_connected(self) -> bool: ...
    def depth_patch(self, u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray: ...
    def read_color(self) -> np.ndarray: ...  # HxWx3 uint8
    def read_depth(self) -> np.ndarray: ...  # HxW float32 metres, 0 = invalid
    def read_fresh(self, timeout_s: float) -> DepthFrame: ...
    def read_latest(self, max_age_s: float) -> DepthFrame: ...


@runtime_checkable
class RobotArm(Protocol):
    """A position-commanded arm with a gripper (fingers or scissors)."""

    def connect(self) -> None: ...
    def close(self) -> None: ...
    @property
    def is_connected(self) -> bool: ...
    def command(self, cmd: RobotCommand) -> None: ...
    def hold(self) -> None: ...  # stop where it is (safe state)
    def read_state(self) -> RobotState: ...
    def read_fresh(self, timeout_s: float) -> RobotState: ...
    def read_latest(self, max_age_s: float) -> RobotState: ...


@runtime_checkable
class OperatorInputSink(Protocol):
    """A device fed by a person at the operator page (the ``browser`` types): each
    input the page sends is handed to every such device. ``gaze_px`` is the mouse over
    the camera image (image px), ``stylus_delta_device_m`` a keyboard / drag / gamepad
    step (device m), ``close`` the stylus button; None means not part of this input.
    Raises ``ValueError`` on a malformed value."""

    def take_operator_input(
        self,
        gaze_px: tuple[float, float] | None,
        stylus_delta_device_m: tuple[float, float, float] | None,
        close: bool | None,
    ) -> None: ...


@dataclass
class DeviceSet:
    """The devices one runtime drives. ``sim`` is what a simulated (or fake) set adds
    beyond the four kinds (its world, trial monitor, operator input, clock); None for
    real devices. ``simulated`` labels every snapshot as simulation."""

    haptic: HapticDevice
    gaze: GazeSource
    camera: DepthCamera
    robot: RobotArm
    simulated: bool = False
    sim: SimControls | None = None

    def all(self) -> tuple:
        return (self.haptic, self.gaze, self.camera, self.robot)

    def operator_input_sinks(self) -> tuple[OperatorInputSink, ...]:
        """The devices a person at the operator page feeds (``browser`` types)."""
        return tuple(d for d in self.all() if isinstance(d, OperatorInputSink))
