"""Device <-> world mapping and the normalized device workspace."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from app.controller.workspace import WorkspaceMapping

WS = WorkspaceMapping()


def test_default_axes_are_a_right_handed_rotation():
    r = np.asarray(WS.R_world_device)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)
    c = np.asarray(WS.device_to_world((0, 0, 0)))
    # device x (right) -> world -y, y (up) -> +z, z (toward the operator) -> -x
    np.testing.assert_allclose(np.asarray(WS.device_to_world((0.01, 0, 0))) - c, (0, -0.04, 0))
    np.testing.assert_allclose(np.asarray(WS.device_to_world((0, 0.01, 0))) - c, (0, 0, 0.04))
    np.testing.assert_allclose(np.asarray(WS.device_to_world((0, 0, 0.01))) - c, (-0.04, 0, 0))
    assert WS.depth_axis_device((1.0, 0.0, 0.0)) == 2  # the camera looks along world +x


def test_round_trips_and_box():
    rng = np.random.default_rng(0)
    for p in rng.uniform(-0.1, 0.1, (50, 3)):
        np.testing.assert_allclose(WS.world_to_device(WS.device_to_world(p)), p, atol=1e-15)
        e = rng.normal(size=3)
        np.testing.assert_allclose(
            WS.velocity_device_to_world(WS.displacement_world_to_device(e)), e, atol=1e-14
        )
        f = rng.normal(size=3)
        np.testing.assert_allclose(WS.force_world_to_device(WS.force_device_to_world(f)), f)
    he = np.asarray(WS.device_half_extent_m)
    corners = [np.asarray(s) * he for s in itertools.product((-1, 1), repeat=3)]
    world = np.array([WS.device_to_world(c) for c in corners])
    # the stated world box is the image of the device's usable box
    np.testing.assert_allclose(world.min(0), WS.world_min_m, atol=1e-12)
    np.testing.assert_allclose(world.max(0), WS.world_max_m, atol=1e-12)
    for c in corners:
        n = WS.device_to_normalized(c)
        assert all(v in (pytest.approx(0.0), pytest.approx(1.0)) for v in n)
    assert WS.device_to_normalized((0, 0, 0)) == pytest.approx((0.5, 0.5, 0.5))
    assert WS.world_to_normalized(WS.device_to_world((0, 0, 0))) == pytest.approx((0.5,) * 3)
    assert WS.clamp_world((2.0, -2.0, -1.0)) == (0.59, -0.32, 0.0)


def test_invalid_mappings_are_refused():
    with pytest.raises(ValueError, match="rotation"):
        WorkspaceMapping(R_world_device=((1, 0, 0), (0, 1, 0), (0, 0, -1)))  # a reflection
    with pytest.raises(ValueError, match="scale"):
        WorkspaceMapping(scale=(4.0, 0.0, 4.0))
    with pytest.raises(ValueError, match="world_min_m"):
        WorkspaceMapping(world_min_m=(1.0, 0.0, 0.0), world_max_m=(0.5, 1.0, 1.0))


def test_mapping_facing_a_camera():
    np.testing.assert_allclose(
        WorkspaceMapping.facing_camera((1.0, 0.0, -0.3)).R_world_device, WS.R_world_device
    )
    # a camera looking along world +y from the -y side: screen right is world +x
    m = WorkspaceMapping.facing_camera((0.0, 1.0, -0.5))
    c = np.asarray(m.device_to_world((0, 0, 0)))
    np.testing.assert_allclose(np.asarray(m.device_to_world((0.01, 0, 0))) - c, (0.04, 0, 0))
    np.testing.assert_allclose(np.asarray(m.device_to_world((0, 0, 0.01))) - c, (0, -0.04, 0))
    assert np.linalg.det(np.asarray(m.R_world_device)) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="horizontal"):
        WorkspaceMapping.facing_camera((0.0, 0.0, -1.0))


def test_camera_aligned_mapping_follows_the_camera_axes():
    # a camera 40 deg to the side, 44 deg down (OpenCV axes: x right, y down, z forward)
    fwd = np.array([0.55, 0.46, -0.70])
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R_cam = np.column_stack([right, down, fwd])
    m = WorkspaceMapping.camera_aligned(R_cam)
    r = np.asarray(m.R_world_device)
    np.testing.assert_allclose(r[:, 0], right, atol=1e-9)  # device x: image right
    np.testing.assert_allclose(r[:, 1], -down, atol=1e-9)  # device y: image up
    np.testing.assert_allclose(r[:, 2], -fwd, atol=1e-9)  # device z: toward the camera
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert m.depth_axis_device(fwd) == 2
    with pytest.raises(ValueError, match="rotation"):
        WorkspaceMapping.camera_aligned(np.diag([1.0, 1.0, -1.0]))


def test_workspace_config_orientation_camera_aligned_or_fixed():
    from app.config.controller import Workspace

    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # along +x
    aligned = Workspace().mapping(T)
    np.testing.assert_allclose(np.asarray(aligned.R_world_device)[:, 2], [-1.0, 0.0, 0.0])
    fixed = Workspace(orientation="fixed", R_world_device=((1, 0, 0), (0, 1, 0), (0, 0, 1)))
    assert fixed.mapping(T).R_world_device == ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    assert Workspace().mapping(None).R_world_device == WS.R_world_device  # no camera given
