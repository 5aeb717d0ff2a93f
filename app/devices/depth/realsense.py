"""Intel RealSense through pyrealsense2 (``pip install gazeguide[realsense]``; the
wheels bundle librealsense; a live camera on Linux also wants Intel's udev rules,
``99-realsense-libusb.rules``).

A thread waits for framesets, aligns depth to colour (``rs.align(rs.stream.color)``)
and keeps the newest :class:`DepthFrame` (colour RGB, depth in metres by the sensor's
depth scale). Intrinsics are the colour stream's (depth is registered to it);
:meth:`RealSenseCamera.deproject` uses librealsense's own
``rs2_deproject_pixel_to_point`` (its distortion models). ``bag_file`` plays a
recording (``.bag``, or ``.db3`` as librealsense >= 2.57 writes) with no camera.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app.devices.base import CameraIntrinsics, DepthFrame, DeviceDisconnected, DeviceUnavailable
from app.devices.depth.config import RealSenseDepthConfig
from app.devices.depth.frames import GrabbedCamera, patch

SDK_MODULE = "pyrealsense2"  # the SDK `gazeguide devices list` checks


def import_pyrealsense2() -> Any:
    try:
        return importlib.import_module("pyrealsense2")
    except (ImportError, OSError) as exc:
        raise DeviceUnavailable(
            "RealSense needs pyrealsense2: pip install 'gazeguide[realsense]' (bundles "
            f"librealsense; for a live camera add Intel's udev rules) ({exc})"
        ) from exc


class RealSenseCamera(GrabbedCamera):
    """:class:`~app.devices.base.DepthCamera` over a RealSense or its recording."""

    what = "RealSense"

    def __init__(
        self,
        config: RealSenseDepthConfig,
        *,
        sdk: Any = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._clock = clock
        self._rs = sdk
        self.T_world_camera = np.asarray(config.T_world_camera, dtype=float)
        self.intrinsics = CameraIntrinsics(
            config.width_px,
            config.height_px,
            float(config.width_px),
            float(config.width_px),
            config.width_px / 2,
            config.height_px / 2,
        )
        self._rs_intrinsics: Any = None
        self._last_fresh: DepthFrame | None = None
        self.device_name = ""

    def connect(self) -> None:
        if self._handle is not None:
            return
        rs = self._rs or import_pyrealsense2()
        self._rs = rs
        cfg = self.config
        rc = rs.config()
        if cfg.bag_file:
            rc.enable_device_from_file(cfg.bag_file, repeat_playback=cfg.repeat)
        else:
            if cfg.serial:
                rc.enable_device(cfg.serial)
            rc.enable_stream(rs.stream.depth, cfg.width_px, cfg.height_px, rs.format.z16, cfg.fps)
            rc.enable_stream(rs.stream.color, cfg.width_px, cfg.height_px, rs.format.rgb8, cfg.fps)
        pipe = rs.pipeline()
        try:
            profile = pipe.start(rc)
        except RuntimeError as exc:
            what = f"recording {cfg.bag_file!r}" if cfg.bag_file else "a RealSense camera"
            raise DeviceDisconnected(
                f"could not start {what} ({exc}); for a camera: is it on a USB 3 port "
                "(rs-enumerate-devices lists it), are Intel's udev rules installed, does "
                "another program hold it? For a recording: does the file exist?"
            ) from exc
        dev = profile.get_device()
        if cfg.bag_file:
            dev.as_playback().set_real_time(cfg.real_time)
        name = rs.camera_info.name
        self.device_name = dev.get_info(name) if dev.supports(name) else "RealSense recording"
        scale = dev.first_depth_sensor().get_depth_scale()
        color = profile.get_stream(rs.stream.color).as_video_stream_profile()
        k = color.get_intrinsics()
        self._rs_intrinsics = k
        self.intrinsics = CameraIntrinsics(k.width, k.height, k.fx, k.fy, k.ppx, k.ppy)
        align = rs.align(rs.stream.color)
        timeout_ms = int(cfg.frame_timeout_s * 1000)
        max_depth = cfg.max_depth_m
        # a recording played to its end: try_wait_for_frames returns (False, None)
        playback = bool(cfg.bag_file)

        def grab() -> DepthFrame | None:
            ok, fs = pipe.try_wait_for_frames(timeout_ms)
            if not ok:
                if playback and not cfg.repeat:
                    raise EOFError
                return None
            fs = align.process(fs)
            d, c = fs.get_depth_frame(), fs.get_color_frame()
            if not d or not c:
                return None
            depth = np.asanyarray(d.get_data()).astype(np.float32) * np.float32(scale)
            depth[depth > max_depth] = 0.0
            rgb = np.array(np.asanyarray(c.get_data()), dtype=np.uint8, copy=True)
            return DepthFrame(t_s=self._clock(), color=rgb, depth_m=depth)

        self._start_grabbing(pipe, grab)

    def _release(self, handle: Any) -> None:
        handle.stop()

    # ---- DepthCamera ----
    def depth_patch(self, u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray:
        f = self._frames().latest_any(self.config.frame_timeout_s)
        return patch(f.depth_m, u_px, v_px, radius_px)

    def deproject(self, u_px: float, v_px: float, depth_m: float) -> tuple[float, float, float]:
        """Camera-frame point (m) of pixel (u, v) at ``depth_m``, by librealsense."""
        if self._rs_intrinsics is None:
            raise DeviceDisconnected("RealSense not connected")
        p = self._rs.rs2_deproject_pixel_to_point(
            self._rs_intrinsics, [float(u_px), float(v_px)], float(depth_m)
        )
        return (float(p[0]), float(p[1]), float(p[2]))


def build(config: RealSenseDepthConfig, context: Any = None) -> RealSenseCamera:
    return RealSenseCamera(config, clock=getattr(context, "clock", time.monotonic))


def discover(timeout_s: float = 1.0) -> list[str]:
    rs = import_pyrealsense2()
    out = []
    for d in rs.context().query_devices():
        info = rs.camera_info
        out.append(f"{d.get_info(info.name)} serial {d.get_info(info.serial_number)}")
    return out
