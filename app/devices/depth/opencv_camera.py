"""Any camera OpenCV opens (``cv2.VideoCapture``: a webcam index, a device path, a
video file, an RTSP URL), colour only: depth reads are 0 (invalid), so the gaze
target falls back to whatever the targeting does without depth. OpenCV is a base
dependency; no extra."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from app.devices.base import CameraIntrinsics, DepthFrame, DeviceDisconnected
from app.devices.depth.config import OpenCvCameraConfig
from app.devices.depth.frames import GrabbedCamera

SDK_MODULE = "cv2"  # the SDK `gazeguide devices list` checks


class OpenCvCamera(GrabbedCamera):
    """:class:`~app.devices.base.DepthCamera` over ``cv2.VideoCapture`` (no depth)."""

    has_depth = False
    what = "OpenCV camera"

    def __init__(
        self, config: OpenCvCameraConfig, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.config = config
        self._clock = clock
        self.T_world_camera = np.asarray(config.T_world_camera, dtype=float)
        self.intrinsics = self._intrinsics(config.width_px, config.height_px)

    def _intrinsics(self, w: int, h: int) -> CameraIntrinsics:
        c = self.config
        fx = c.fx_px or (0.5 * w / math.tan(math.radians(c.horizontal_fov_deg) / 2))
        fy = c.fy_px or fx
        cx = c.cx_px if c.cx_px is not None else w / 2
        cy = c.cy_px if c.cy_px is not None else h / 2
        return CameraIntrinsics(w, h, fx, fy, cx, cy)

    def connect(self) -> None:
        if self._handle is not None:
            return
        c = self.config
        cap = cv2.VideoCapture(c.source)
        if not cap.isOpened():
            raise DeviceDisconnected(
                f"OpenCV could not open camera {c.source!r}: is it plugged in (v4l2-ctl "
                "--list-devices), may this user open /dev/video* (video group), is the "
                "index right? A file or URL: does it exist / answer?"
            )
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, c.width_px)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, c.height_px)
        cap.set(cv2.CAP_PROP_FPS, c.fps)
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or c.width_px
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or c.height_px
        self.intrinsics = self._intrinsics(w, h)
        is_file = isinstance(c.source, str) and not c.source.startswith(("rtsp:", "http"))

        def grab() -> DepthFrame | None:
            ok, bgr = cap.read()
            if not ok:
                if is_file:
                    raise EOFError
                return None
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            depth = np.zeros(rgb.shape[:2], np.float32)
            if is_file:
                time.sleep(1.0 / c.fps)  # a file plays at its frame rate
            return DepthFrame(t_s=self._clock(), color=rgb, depth_m=depth)

        self._start_grabbing(cap, grab)

    def _release(self, handle: Any) -> None:
        handle.release()

    def depth_patch(self, u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray:
        self._frames()
        n = 2 * radius_px + 1
        return np.zeros((n, n), np.float32)  # no depth: every pixel invalid


def build(config: OpenCvCameraConfig, context: Any = None) -> OpenCvCamera:
    return OpenCvCamera(config, clock=getattr(context, "clock", time.monotonic))


def discover(timeout_s: float = 1.0) -> list[str]:
    import glob

    return [f"video device {p}" for p in sorted(glob.glob("/dev/video*"))]
