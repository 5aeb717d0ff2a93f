"""Cameras on their real SDKs: RealSense playback of a recording the test writes with
librealsense's software device (depth aligned to colour, librealsense's deprojection),
and an OpenCV camera on a video file the test writes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from device_helpers.realsense_recording import write_recording

from app.devices.base import DeviceDisconnected, DeviceTimeout, StaleReading
from app.devices.depth.config import OpenCvCameraConfig, RealSenseDepthConfig
from app.devices.depth.opencv_camera import OpenCvCamera

HANG_GUARD_S = 30.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    pytest.importorskip("pyrealsense2")
    # librealsense >= 2.57 writes ROS 2 bags (.db3); it plays .bag and .db3
    path = tmp_path_factory.mktemp("rs") / "scene.db3"
    write_recording(str(path), frames=30)  # 1 s at its 30 fps
    return path


def test_realsense_playback_aligned_depth_and_deprojection(recording):
    from app.devices.depth.realsense import RealSenseCamera

    # played at its recorded pace, so that each read below finds a new frame: played as
    # fast as the camera's grabbing thread takes them, 8 frames could all go by while this
    # thread waited for a CPU (CI once saw only the first and the last: {0, 7})
    cam = RealSenseCamera(RealSenseDepthConfig(bag_file=str(recording), real_time=True))
    cam.connect()
    try:
        k = cam.intrinsics
        assert (k.width_px, k.height_px) == (128, 96)  # the colour stream's
        f = cam.read_fresh(HANG_GUARD_S)
        assert f.color.shape == (96, 128, 3) and f.depth_m.shape == (96, 128)
        # aligned to colour: the depth step (depth column 32) lands at colour column 64
        row = f.depth_m[48]
        assert row[40] == pytest.approx(0.8, abs=1e-3) and row[90] == pytest.approx(1.6, abs=1e-3)
        edge = int(np.argmax(row > 1.2))
        assert 62 <= edge <= 66
        p = cam.depth_patch(20.0, 48.0, 2)
        assert p.shape == (5, 5) and np.allclose(p, 0.8, atol=1e-3)
        assert cam.depth_patch(-50.0, 48.0, 1).tolist() == [[0.0] * 3] * 3  # off-image
        x, y, z = cam.deproject(96.0, 24.0, 1.6)
        # pinhole with the colour intrinsics (no distortion in this recording)
        assert (x, y, z) == pytest.approx(
            ((96.0 - k.cx_px) / k.fx_px * 1.6, (24.0 - k.cy_px) / k.fy_px * 1.6, 1.6), abs=1e-6
        )
        reds = {int(f.color[0, 0, 0])}
        for _ in range(20):
            try:
                reds.add(int(cam.read_fresh(2.0).color[0, 0, 0]))
            except (DeviceTimeout, DeviceDisconnected):
                break
        assert len(reds) >= 3  # successive recorded frames, not one repeated
        assert isinstance(cam.read_latest(1e9).depth_m, np.ndarray)
    finally:
        cam.close()
        cam.close()
    assert not cam.is_connected


def test_realsense_missing_recording_says_what_to_check(tmp_path):
    pytest.importorskip("pyrealsense2")
    from app.devices.depth.realsense import RealSenseCamera

    cam = RealSenseCamera(RealSenseDepthConfig(bag_file=str(tmp_path / "none.bag")))
    with pytest.raises(DeviceDisconnected, match="does the file exist"):
        cam.connect()


def test_opencv_camera_on_a_video_file(tmp_path):
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 120))
    assert w.isOpened()
    for i in range(12):
        img = np.zeros((120, 160, 3), np.uint8)
        img[..., 2] = 20 * i  # BGR: red rises frame by frame
        w.write(img)
    w.release()
    cam = OpenCvCamera(OpenCvCameraConfig(source=str(path), fps=200.0, horizontal_fov_deg=90.0))
    cam.connect()
    try:
        assert (cam.intrinsics.width_px, cam.intrinsics.height_px) == (160, 120)
        assert cam.intrinsics.fx_px == pytest.approx(80.0)  # 0.5 w / tan(45 deg)
        f1 = cam.read_fresh(HANG_GUARD_S)
        f2 = cam.read_fresh(HANG_GUARD_S)
        assert f1.color.shape == (120, 160, 3)
        assert int(f2.color[60, 80, 0]) > int(f1.color[60, 80, 0])  # RGB, later frame
        assert not cam.depth_patch(80, 60, 2).any()  # colour only: depth invalid
        with pytest.raises(StaleReading):
            cam.read_latest(-1.0)
    finally:
        cam.close()


def test_opencv_camera_absent_source():
    cam = OpenCvCamera(OpenCvCameraConfig(source="/nonexistent/video.avi"))
    with pytest.raises(DeviceDisconnected, match="could not open"):
        cam.connect()
