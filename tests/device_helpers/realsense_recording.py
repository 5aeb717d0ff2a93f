"""Write a small RealSense recording with librealsense's software device: depth
(z16, 1 mm units) ``depth_size`` px, colour (rgb8) ``color_size`` px, identity
extrinsics, frame i's colour red channel = i. Depth: ``near_m`` left of the middle
column, ``far_m`` right of it."""

from __future__ import annotations

import time

import numpy as np


def _intrinsics(rs, w, h, f):
    k = rs.intrinsics()
    k.width, k.height, k.fx, k.fy, k.ppx, k.ppy = w, h, f, f, w / 2, h / 2
    k.model, k.coeffs = rs.distortion.none, [0.0] * 5
    return k


def _stream(rs, kind, uid, w, h, bpp, fmt, k):
    s = rs.video_stream()
    s.type, s.index, s.uid, s.width, s.height, s.fps = kind, 0, uid, w, h, 30
    s.bpp, s.fmt, s.intrinsics = bpp, fmt, k
    return s


def write_recording(
    path: str,
    *,
    frames: int = 8,
    depth_size=(64, 48),
    color_size=(128, 96),
    near_m: float = 0.8,
    far_m: float = 1.6,
) -> None:
    import pyrealsense2 as rs

    (dw, dh), (cw, ch) = depth_size, color_size
    dev = rs.software_device()
    ds, cs = dev.add_sensor("Depth"), dev.add_sensor("Color")
    dk, ck = _intrinsics(rs, dw, dh, dw * 0.8), _intrinsics(rs, cw, ch, cw * 0.8)
    dp = ds.add_video_stream(_stream(rs, rs.stream.depth, 0, dw, dh, 2, rs.format.z16, dk))
    cp = cs.add_video_stream(_stream(rs, rs.stream.color, 1, cw, ch, 3, rs.format.rgb8, ck))
    ds.add_read_only_option(rs.option.depth_units, 0.001)
    ex = rs.extrinsics()
    ex.rotation, ex.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    dp.register_extrinsics_to(cp, ex)
    dev.create_matcher(rs.matchers.default)
    recorder = rs.recorder(path, dev)
    sync = rs.syncer()
    ds.open(dp)
    cs.open(cp)
    ds.start(sync)
    cs.start(sync)
    depth = np.full((dh, dw), int(near_m * 1000), np.uint16)
    depth[:, dw // 2 :] = int(far_m * 1000)
    for i in range(frames):
        color = np.zeros((ch, cw, 3), np.uint8)
        color[..., 0] = i
        for sensor_profile, pixels, bpp, w in ((dp, depth, 2, dw), (cp, color, 3, cw)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pixels, bpp, bpp * w
            f.timestamp, f.frame_number = i * 33.3, i
            f.domain = rs.timestamp_domain.hardware_clock
            f.profile = sensor_profile.as_video_stream_profile()
            (ds if sensor_profile is dp else cs).on_video_frame(f)
        sync.wait_for_frames(1000)
        time.sleep(0.005)
    for s in (ds, cs):
        s.stop()
        s.close()
    del recorder  # the recording is written when the recorder goes
