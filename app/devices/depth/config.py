"""Settings of the real camera adapters (no SDK import here). ``T_world_camera``
(rows, metres; camera frame x right, y down, z forward) comes from
``gazeguide calibrate camera`` (ChArUco board), which writes it here."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from app.config.base import ConfigModel

Row4 = tuple[float, float, float, float]
Matrix4 = tuple[Row4, Row4, Row4, Row4]
IDENTITY4: Matrix4 = (
    (1.0, 0.0, 0.0, 0.0),
    (0.0, 1.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.0),
    (0.0, 0.0, 0.0, 1.0),
)


def check_rigid(T: Matrix4) -> None:
    import numpy as np

    M = np.asarray(T, dtype=float)
    R = M[:3, :3]
    if not np.allclose(M[3], (0, 0, 0, 1)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-4):
        raise ValueError("T_world_camera must be a rigid transform (rotation + translation)")
    if np.linalg.det(R) < 0:
        raise ValueError("T_world_camera: rotation has determinant -1 (a reflection)")


class RealSenseDepthConfig(ConfigModel):
    """An Intel RealSense D4xx / L515 (depth aligned to colour), or a recording of one
    (``bag_file``: a ``.bag`` or, from librealsense 2.57 on, a ``.db3``)."""

    type: Literal["realsense"] = "realsense"
    serial: str | None = None  # None: the first camera found
    bag_file: str | None = None  # play this recording instead of a camera
    real_time: bool = True  # playback at the recorded pace (False: as fast as read)
    repeat: bool = False
    width_px: int = Field(640, gt=0, le=4096)
    height_px: int = Field(480, gt=0, le=4096)
    fps: int = Field(30, gt=0, le=300)
    max_depth_m: float = Field(6.0, gt=0.0, le=20.0)  # farther is invalid (0)
    T_world_camera: Matrix4 = IDENTITY4
    frame_timeout_s: float = Field(2.0, gt=0.0, le=30.0)

    @model_validator(mode="after")
    def _rigid(self) -> RealSenseDepthConfig:
        check_rigid(self.T_world_camera)
        return self


class OpenCvCameraConfig(ConfigModel):
    """Any camera OpenCV opens (a USB webcam index, a device path, a video file or an
    RTSP URL): colour only, so there is no depth and no 3D target (depth reads 0 =
    invalid). Intrinsics from ``gazeguide calibrate intrinsics``, or a field of view."""

    type: Literal["opencv"] = "opencv"
    source: int | str = 0
    width_px: int = Field(640, gt=0, le=8192)
    height_px: int = Field(480, gt=0, le=8192)
    fps: float = Field(30.0, gt=0.0, le=500.0)
    fx_px: float | None = Field(None, gt=0.0)
    fy_px: float | None = Field(None, gt=0.0)
    cx_px: float | None = None
    cy_px: float | None = None
    horizontal_fov_deg: float = Field(70.0, gt=1.0, lt=179.0)  # when fx_px is not given
    T_world_camera: Matrix4 = IDENTITY4
    frame_timeout_s: float = Field(2.0, gt=0.0, le=30.0)

    @model_validator(mode="after")
    def _rigid(self) -> OpenCvCameraConfig:
        check_rigid(self.T_world_camera)
        return self
