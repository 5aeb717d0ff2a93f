"""Scene, arm IK and depth camera of the simulation (mechanisms, not outcomes)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.sim import arm, layout, mjcf_names, scene  # noqa: E402
from app.sim.camera import SimDepthCamera  # noqa: E402


@pytest.fixture(scope="module", params=["grasping", "cutting"])
def model_data(request):
    m = scene.build_model(request.param, seed=3)
    d = mujoco.MjData(m)
    scene.reset_data(m, d)
    return request.param, m, d


def test_layout_is_deterministic_per_seed_and_varies_between_seeds():
    for task in layout.TASKS:
        a = layout.object_layout(task, seed=5)
        b = layout.object_layout(task, seed=5)
        c = layout.object_layout(task, seed=6)
        assert a == b
        assert a.target_world_m != c.target_world_m


def test_build_model_is_deterministic():
    m1 = scene.build_model("grasping", seed=11)
    m2 = scene.build_model("grasping", seed=11)
    assert m1.nq == m2.nq and m1.ngeom == m2.ngeom
    np.testing.assert_array_equal(m1.geom_pos, m2.geom_pos)
    np.testing.assert_array_equal(m1.key_qpos, m2.key_qpos)


def test_unknown_task_is_refused():
    with pytest.raises(ValueError, match="task 'sorting'"):
        scene.build_model("sorting", seed=0)


def test_names_and_home_pose(model_data):
    task, m, d = model_data
    for j in mjcf_names.ARM_JOINTS:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) >= 0
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, mjcf_names.TOOL_SITE)
    assert sid >= 0
    np.testing.assert_allclose(d.site_xpos[sid], arm.HOME_TOOL_WORLD_M, atol=1e-3)
    R = d.site_xmat[sid].reshape(3, 3)
    assert R[2, 2] > 0.999  # site z = world up: fingers / blades point down


def test_ball_rests_on_its_stand():
    m = scene.build_model("grasping", seed=2)
    d = mujoco.MjData(m)
    scene.reset_data(m, d)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf_names.BALL_BODY)
    p0 = d.xpos[bid].copy()
    for _ in range(500):
        mujoco.mj_step(m, d)
    assert np.linalg.norm(d.xpos[bid] - p0) < 2e-3


def test_ik_tracks_workspace_points_holding_orientation(model_data):
    _, m, d = model_data
    ik = arm.ArmIK(m)
    q = d.qpos[ik.qadr].copy()
    for p in [(0.58, 0.18, 0.06), (0.42, -0.2, 0.08), (0.5, 0.0, 0.25)]:
        for _ in range(150):
            q = ik.step(q, np.array(p))
        pos, R = ik.forward(q)
        assert np.linalg.norm(pos - np.array(p)) < 1e-3
        assert np.linalg.norm(arm.orientation_error(R, ik.R_des)) < 1e-3


def test_ik_stays_bounded_out_of_reach_and_within_limits(model_data):
    _, m, d = model_data
    ik = arm.ArmIK(m)
    q = d.qpos[ik.qadr].copy()
    far = np.array([1.5, 0.0, 0.2])  # beyond the arm's reach: a singular, stretched arm
    for _ in range(300):
        q_new = ik.step(q, far)
        assert np.all(np.isfinite(q_new))
        assert np.max(np.abs(q_new - q)) <= ik.config.max_step_rad + 1e-12
        assert np.all(q_new >= ik.lo - 1e-12) and np.all(q_new <= ik.hi + 1e-12)
        q = q_new


def test_camera_intrinsics_are_kinect_like_and_depth_matches_geometry(model_data):
    task, m, d = model_data
    cam = SimDepthCamera(m, d)
    cam.connect()
    k = cam.intrinsics
    assert (k.width_px, k.height_px) == (640, 480)
    assert 520 <= k.fx_px <= 580 and k.fx_px == k.fy_px
    lay = layout.object_layout(task, seed=3)
    u, v, z = cam.project(lay.target_surface_world_m)
    assert 0 <= u < 640 and 0 <= v < 480
    patch = cam.depth_patch(u, v, 2)
    assert patch.shape == (13,)
    # depth along the optical axis under the projected surface point is that point's depth
    assert abs(float(np.median(patch)) - z) < 3e-3
    # deprojecting the ray depth gives back the world point (intrinsics + extrinsics)
    ray = cam.pixel_ray_world(u, v)
    zc = cam.T_world_camera[:3, 2] @ ray  # depth per unit ray length
    p = cam.T_world_camera[:3, 3] + ray * (cam.ray_depth(u, v) / zc)
    assert np.linalg.norm(p - np.array(lay.target_surface_world_m)) < 3e-3


def test_camera_refuses_bad_input_and_disconnected_reads(model_data):
    from app.devices.base import DepthCamera, DeviceDisconnected

    _, m, d = model_data
    cam = SimDepthCamera(m, d)
    assert isinstance(cam, DepthCamera)
    with pytest.raises(DeviceDisconnected):
        cam.depth_patch(10, 10)
    cam.connect()
    with pytest.raises(ValueError, match="not finite"):
        cam.depth_patch(float("nan"), 3.0)
    assert np.all(cam.depth_patch(-50, -50, 1) == 0.0)  # off the image: invalid depth


def test_raycast_fallback_agrees_with_rendered_depth():
    m = scene.build_model("grasping", seed=1)
    d = mujoco.MjData(m)
    scene.reset_data(m, d)
    cam = SimDepthCamera(m, d)
    cam.connect()
    depth_rays, color_rays = cam.raycast_frame(step_px=1)
    assert depth_rays.shape == (480, 640) and color_rays.shape == (480, 640, 3)
    try:
        depth = cam.read_depth()
        color = cam.read_color()
    except Exception as exc:  # noqa: BLE001
        pytest.skip(f"no offscreen GL here: {exc}")
    finally:
        cam.close()
    assert color.shape == (480, 640, 3) and color.dtype == np.uint8
    both = (depth > 0) & (depth_rays > 0)
    assert both.mean() > 0.5
    assert float(np.median(np.abs(depth[both] - depth_rays[both]))) < 2e-3


def test_the_stylus_depth_axis_is_within_5_deg_of_the_view_ray_at_every_target():
    """Camera-aligned teleoperation: the guidance's d = 1 axis (device z, as the
    controller maps it for the scene's camera) lies within 5 deg of the camera's view
    ray through the target, for both shipped scenes over many seeds."""
    from app.config.controller import ControllerConfig

    cfg = ControllerConfig()
    worst = 0.0
    for task in ("grasping", "cutting"):
        m = scene.build_model(task, seed=0)
        cam = SimDepthCamera(m, mujoco.MjData(m))
        ws = cfg.assist_settings(task, T_world_camera=cam.T_world_camera).workspace
        d_axis = int(np.argmax(cfg.d))
        axis_world = np.asarray(ws.R_world_device)[:, d_axis]
        for seed in range(200):
            t = np.asarray(layout.object_layout(task, seed=seed).target_world_m)
            ray = t - cam.T_world_camera[:3, 3]
            c = abs(float(axis_world @ ray)) / float(np.linalg.norm(ray))
            worst = max(worst, float(np.degrees(np.arccos(min(1.0, c)))))
    assert worst < 5.0
