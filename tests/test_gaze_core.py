"""Geometry and targeting (the fixation filter: tests/test_gaze_fixation.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.devices.base import CameraIntrinsics
from app.gaze.geometry import ScreenGeometry, VideoPane
from app.gaze.target import GazeTargeter, TargetConfig, depth_patch_from_image, robust_depth_m

GEO = ScreenGeometry(width_px=1920, height_px=1080, width_cm=53.0, height_cm=30.0, distance_cm=60.0)


# ---- geometry ------------------------------------------------------------------------


def test_px_deg_round_trip_and_centre():
    assert GEO.px_to_deg(960, 540) == (0.0, 0.0)
    xd, yd = GEO.px_to_deg(1920, 540)
    assert xd == pytest.approx(math.degrees(math.atan(26.5 / 60.0)))
    assert yd == 0.0
    xs = np.array([0.0, 100.0, 1919.0])
    back = GEO.deg_to_px(*GEO.px_to_deg(xs, xs / 2))
    np.testing.assert_allclose(back[0], xs, atol=1e-9)
    np.testing.assert_allclose(back[1], xs / 2, atol=1e-9)


@settings(deadline=None)  # no timing in a test: under load one example can take > 200 ms
@given(st.floats(0, 1919), st.floats(0, 1079))
def test_local_scale_matches_exact_angle(x, y):
    # one px displacement: the local scale and the exact angle agree within the
    # foreshortening of an oblique view (at most ~11 % at this screen's corners)
    exact = GEO.px_to_deg_distance(x, y, x + 1.0, y)
    local = GEO.deg_per_px_at(x, y)
    assert 0.85 * exact <= local <= 1.15 * exact


def test_geometry_rejects_bad_values():
    with pytest.raises(ValueError, match="distance_cm"):
        ScreenGeometry(width_px=10, height_px=10, width_cm=1, height_cm=1, distance_cm=0)


def test_video_pane_maps_and_inverts():
    pane = VideoPane(
        x_px=320, y_px=60, width_px=1280, height_px=960, image_width_px=640, image_height_px=480
    )
    assert pane.screen_to_image(320, 60) == (-0.5, -0.5)
    assert pane.screen_to_image(319.9, 100) is None
    assert pane.screen_to_image(1600, 100) is None  # right edge is outside
    assert pane.screen_to_image(math.nan, 100) is None
    u, v = pane.screen_to_image(960, 540)
    assert (u, v) == (319.5, 239.5)
    assert pane.image_to_screen(u, v) == pytest.approx((960, 540))
    assert pane.image_to_screen(640, 0) is None


# ---- targeting -----------------------------------------------------------------------

K = CameraIntrinsics(
    width_px=640, height_px=480, fx_px=525.0, fy_px=525.0, cx_px=319.5, cy_px=239.5
)


def camera_looking_down(height_m=1.0):
    # camera at (0, 0, h), optical axis = world -z;
    # image x right = world +x, image y down = world -y
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    T[:3, 3] = [0.0, 0.0, height_m]
    return T


def test_target_deprojects_and_projects_back():
    tg = GazeTargeter(intrinsics=K, T_world_camera=camera_looking_down(), config=TargetConfig())
    depth = np.full((480, 640), 0.8)
    p = tg.target_from_image_px(319.5 + 52.5, 239.5, depth_patch_from_image(depth))
    np.testing.assert_allclose(p, [0.08, 0.0, 0.2], atol=1e-12)
    u, v = tg.project_world_to_image(p)
    assert (u, v) == pytest.approx((372.0, 239.5))
    assert tg.project_world_to_image([0.0, 0.0, 2.0]) is None  # behind the camera


def test_robust_depth_ignores_zeros_and_outliers():
    assert robust_depth_m(np.array([0.0, 0.0, 1.0, 1.1, 0.9, np.nan, 5.0, 1.02])) == pytest.approx(
        1.02
    )
    assert math.isnan(robust_depth_m(np.zeros(9)))
    tg = GazeTargeter(intrinsics=K, T_world_camera=np.eye(4))
    holes = np.zeros((480, 640))
    assert tg.target_from_image_px(100, 100, depth_patch_from_image(holes)) is None
    assert tg.target_with_reason(100, 100, depth_patch_from_image(holes)).reason == "no_depth"
    assert tg.target_with_reason(700, 100, depth_patch_from_image(holes)).reason == "outside_image"


def test_end_effector_and_object_filters():
    cfg = TargetConfig(ee_exclusion_radius_px=20.0, support_z_m=0.0, min_height_m=0.02)
    tg = GazeTargeter(intrinsics=K, T_world_camera=camera_looking_down(), config=cfg)
    depth = np.full((480, 640), 1.0)  # the bare table at z = 0
    depth[200:280, 300:340] = 0.9  # an object 10 cm tall
    patch = depth_patch_from_image(depth)
    assert tg.target_with_reason(100, 100, patch).reason == "no_object"
    r = tg.target_with_reason(320, 240, patch)
    assert r.reason == "ok" and r.p_world_m[2] == pytest.approx(0.1)
    assert (
        tg.target_with_reason(320, 240, patch, end_effector_px=(330, 250)).reason == "end_effector"
    )
    assert tg.target_with_reason(320, 240, patch, end_effector_px=(400, 250)).reason == "ok"


def test_targeter_validates_inputs():
    with pytest.raises(ValueError, match="rigid"):
        GazeTargeter(intrinsics=K, T_world_camera=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError, match="together"):
        TargetConfig(support_z_m=0.0)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
        lambda q: sum(v * v for v in q) > 0.01
    ),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.floats(0, 639),
    st.floats(0, 479),
    st.floats(0.2, 5.0),
)
def test_deproject_then_project_is_identity(q, trans, u, v, depth):
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = trans
    tg = GazeTargeter(intrinsics=K, T_world_camera=T)
    p = tg.target_from_image_px(u, v, lambda *_: np.full(5, depth))
    # the point lies at the given depth along the optical axis of the camera
    p_cam = R.T @ (p - np.asarray(trans))
    assert p_cam[2] == pytest.approx(depth, rel=1e-9)
    assert tg.project_world_to_image(p) == pytest.approx((u, v), abs=1e-6)
