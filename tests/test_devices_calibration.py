"""Calibration: camera-to-robot extrinsics from rendered images of a ChArUco board at
known poses; the screen-to-video-pane fit; the stylus-to-robot workspace fit; results
written into the config and read back."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.config.base import read_yaml
from app.devices.base import CameraIntrinsics
from app.devices.calibration.camera import (
    BoardSpec,
    detect_board,
    render_board_view,
    world_from_camera,
)
from app.devices.calibration.screen import fit_video_pane
from app.devices.calibration.store import write_calibration
from app.devices.calibration.workspace import fit_workspace
from app.devices.depth.config import RealSenseDepthConfig

K = CameraIntrinsics(640, 480, 615.0, 615.0, 318.0, 242.0)
SPEC = BoardSpec(squares=(7, 5), square_m=0.04, marker_m=0.03)


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _rot_deg(T_a, T_b) -> float:
    R = T_a[:3, :3].T @ T_b[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def _look_at(eye, target):
    """OpenCV camera (x right, y down, z forward) at ``eye`` looking at ``target``."""
    z = np.subtract(target, eye) / np.linalg.norm(np.subtract(target, eye))
    x = np.cross(z, (0.0, 0.0, 1.0))
    x /= np.linalg.norm(x)
    return _T(np.column_stack([x, np.cross(z, x), z]), eye)


# The true camera: 0.65 m above the table, in front of the arm, looking down at it.
T_WORLD_CAMERA = _look_at((0.42, -0.40, 0.65), (0.42, 0.0, 0.0))


def _board_on_table(x, y, yaw_deg):
    # board frame: x along the first row, y down the columns, z into the board; laid
    # face up on the table (z = 0): board z points down (-world z)
    Rz = cv2.Rodrigues(np.array([0.0, 0.0, np.radians(yaw_deg)]))[0]
    R_flip = np.diag([1.0, -1.0, -1.0])
    return _T(Rz @ R_flip, (x, y, 0.0))


def test_extrinsics_from_rendered_board_views_at_known_poses():
    poses = [_board_on_table(0.28, 0.10, 0), _board_on_table(0.36, -0.02, 20),
             _board_on_table(0.40, 0.12, -15)]  # fmt: skip
    views = []
    for T_wb in poses:
        T_cb = np.linalg.inv(T_WORLD_CAMERA) @ T_wb
        img = render_board_view(SPEC, K, T_cb)
        assert (img < 128).mean() > 0.02  # the board is in the image
        v = detect_board(img, SPEC, K)
        assert v is not None and len(v.image_points_px) == 24
        views.append(v)
    res = world_from_camera(views, poses, K)
    assert res.views == 3 and res.corners == 72
    assert np.linalg.norm(res.T_world_camera[:3, 3] - T_WORLD_CAMERA[:3, 3]) < 0.005  # m
    assert _rot_deg(res.T_world_camera, T_WORLD_CAMERA) < 0.5
    assert res.reprojection_rms_px < 1.0
    # a wrong board pose for one view shows as a large reprojection error
    bad = list(poses)
    bad[1] = _board_on_table(0.41, -0.02, 20)
    assert world_from_camera(views, bad, K).reprojection_rms_px > 5 * res.reprojection_rms_px


def test_board_not_in_view_and_mismatched_inputs():
    blank = np.full((480, 640), 255, np.uint8)
    assert detect_board(blank, SPEC, K) is None
    with pytest.raises(ValueError, match="no image showed the board"):
        world_from_camera([], [], K)
    with pytest.raises(ValueError):
        BoardSpec(marker_m=0.05, square_m=0.04)


def test_video_pane_fit_recovers_the_pane_and_drops_lost_gaze():
    rng = np.random.default_rng(3)
    img = np.array([[u, v] for u in (64, 320, 576) for v in (48, 240, 432)], float)
    true = dict(x_px=300.0, y_px=70.0, width_px=1290.0, height_px=950.0)
    scr = np.column_stack(
        [true["x_px"] + img[:, 0] * true["width_px"] / 640,
         true["y_px"] + img[:, 1] * true["height_px"] / 480]
    ) + rng.normal(0, 3.0, (9, 2))  # fmt: skip
    scr[4] = np.nan  # one target lost
    fit = fit_video_pane(img, scr, image_width_px=640, image_height_px=480)
    assert fit.points == 8
    for key, value in true.items():
        assert getattr(fit, key) == pytest.approx(value, abs=8.0)
    assert 1.0 < fit.rms_px < 8.0
    with pytest.raises(ValueError, match="span"):
        fit_video_pane(img[:3] * 0 + 100, scr[:3], image_width_px=640, image_height_px=480)


def test_workspace_fit_recovers_rotation_scale_and_centre():
    rng = np.random.default_rng(0)
    R = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    yaw = cv2.Rodrigues(np.array([0.0, 0.0, np.radians(7.0)]))[0]
    R_true = yaw @ R
    s_true = np.array([3.5, 4.0, 4.5])
    c_true = np.array([0.45, 0.02, 0.24])
    dev = rng.uniform(-1, 1, (12, 3)) * (0.08, 0.06, 0.035)
    wld = (R_true @ (s_true * dev).T).T + c_true + rng.normal(0, 0.0005, (12, 3))
    fit = fit_workspace(dev, wld)
    assert np.allclose(fit.R_world_device, R_true, atol=0.02)
    assert np.allclose(fit.scale, s_true, rtol=0.03)
    assert np.allclose(fit.world_center_m, c_true, atol=0.003)
    assert fit.rms_m < 0.002
    with pytest.raises(ValueError, match="coplanar"):
        fit_workspace(dev * (1, 1, 0), wld)


def test_results_written_into_the_config_and_read_back(tmp_path):
    cfg_dir = tmp_path / "cfg"
    cfg_dir.mkdir()
    (cfg_dir / "devices.yaml").write_text("gaze: {type: lsl, stream_name: X}\n")
    T = [[float(v) for v in row] for row in T_WORLD_CAMERA]
    written = write_calibration(
        cfg_dir,
        {
            "devices.depth.type": "realsense",
            "devices.depth.T_world_camera": T,
            "gaze.video_pane.x_px": 300.0,
        },
    )
    assert sorted(p.name for p in written) == ["devices.yaml", "gaze.yaml"]
    dev = read_yaml(cfg_dir / "devices.yaml")
    assert dev["gaze"] == {"type": "lsl", "stream_name": "X"}  # kept
    depth = RealSenseDepthConfig.model_validate(dev["depth"])
    assert np.allclose(np.asarray(depth.T_world_camera), T_WORLD_CAMERA)
    assert read_yaml(cfg_dir / "gaze.yaml") == {"video_pane": {"x_px": 300.0}}
    # and the system loads them: the camera's pose, the pane
    from app.system.config import load_system_config

    system = load_system_config(cfg_dir)
    assert np.allclose(np.asarray(system.devices.depth.T_world_camera), T_WORLD_CAMERA)
    assert system.gaze.video_pane.x_px == 300.0 and system.devices.gaze.stream_name == "X"
    one = tmp_path / "system.yaml"
    write_calibration(one, {"controller.workspace.scale": [4.0, 4.0, 4.0]})
    assert read_yaml(one) == {"controller": {"workspace": {"scale": [4.0, 4.0, 4.0]}}}


def test_calibrate_commands_fit_print_and_write(tmp_path, capsys):
    import argparse

    import yaml

    from app.devices.calibration import cli

    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers())
    poses = [_board_on_table(0.28, 0.10, 0), _board_on_table(0.36, -0.02, 20)]
    img_dir = tmp_path / "imgs"
    img_dir.mkdir()
    for i, T_wb in enumerate(poses):
        img = render_board_view(SPEC, K, np.linalg.inv(T_WORLD_CAMERA) @ T_wb)
        cv2.imwrite(str(img_dir / f"view{i}.png"), img)
    (tmp_path / "poses.yaml").write_text(yaml.safe_dump([p.tolist() for p in poses]))
    out = tmp_path / "system.yaml"
    args = parser.parse_args(
        ["calibrate", "camera", "--images", str(img_dir), "--board-poses",
         str(tmp_path / "poses.yaml"), "--intrinsics", "615,615,318,242", "--write", str(out)]
    )  # fmt: skip
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "reprojection error:" in text and "48 corners in 2 views" in text
    T = np.asarray(read_yaml(out)["devices"]["depth"]["T_world_camera"])
    assert np.linalg.norm(T[:3, 3] - T_WORLD_CAMERA[:3, 3]) < 0.005

    rows = ["u_px,v_px,x_screen_px,y_screen_px"] + [
        f"{u},{v},{320 + 2 * u},{60 + 2 * v}" for u in (50, 300, 600) for v in (40, 400)
    ]
    (tmp_path / "pane.csv").write_text("\n".join(rows))
    args = parser.parse_args(["calibrate", "pane", "--points", str(tmp_path / "pane.csv"),
                              "--write", str(out)])  # fmt: skip
    assert args.func(args) == 0
    pane = read_yaml(out)["gaze"]["video_pane"]
    assert pane["x_px"] == pytest.approx(320.0) and pane["width_px"] == pytest.approx(1280.0)
    assert "devices" in read_yaml(out)  # the camera result is kept

    bad = tmp_path / "ws.csv"
    bad.write_text("1,2,3\n")
    args = parser.parse_args(["calibrate", "workspace", "--points", str(bad), "--write", str(out)])
    assert args.func(args) == 1
    assert "expected 6 columns" in capsys.readouterr().err
