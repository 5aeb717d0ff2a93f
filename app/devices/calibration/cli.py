"""``gazeguide calibrate camera|pane|workspace``: fit from recorded data, print the
error, write the result into a config (file or folder) that ``--config`` then loads.

- ``camera``: images of a ChArUco board (``--images`` files or a folder, sorted by
  name) and the board's world pose in each (``--board-poses`` YAML: a list of 4x4
  matrices, one per image, or one for all), intrinsics ``--intrinsics fx,fy,cx,cy``
  (the RealSense's own are printed by ``devices check --depth realsense``) ->
  ``devices.depth.T_world_camera``; prints the reprojection error (px).
- ``pane``: a CSV ``u_px,v_px,x_screen_px,y_screen_px`` (image px of each target shown,
  the mean gaze on it) -> ``gaze.video_pane``; prints the RMS residual (px).
- ``workspace``: a CSV ``x_device_m,y_device_m,z_device_m,x_world_m,y_world_m,z_world_m``
  -> ``controller.workspace`` (R_world_device, scale, world_center_m); prints RMS (m).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml

from app.devices.base import CameraIntrinsics
from app.devices.calibration.camera import BoardSpec, detect_board, world_from_camera
from app.devices.calibration.screen import fit_video_pane
from app.devices.calibration.store import write_calibration
from app.devices.calibration.workspace import fit_workspace

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="camera extrinsics, gaze pane, stylus workspace")
    csub = p.add_subparsers(dest="calibrate_command", metavar="WHAT")
    cam = csub.add_parser("camera", help="T_world_camera from ChArUco board images")
    cam.add_argument("--images", nargs="+", required=True, help="photos of the board")
    cam.add_argument("--board-poses", required=True, help="YAML: 4x4 T_world_board per image")
    cam.add_argument("--intrinsics", required=True, metavar="FX,FY,CX,CY", help="camera px")
    cam.add_argument("--squares", default="7x5", metavar="NXxNY", help="board squares")
    cam.add_argument("--square-m", type=float, default=0.04, help="square side (m)")
    cam.add_argument("--marker-m", type=float, default=0.03, help="marker side (m)")
    cam.add_argument("--dictionary", default="DICT_5X5_100", help="ArUco dictionary")
    cam.set_defaults(func=cmd_camera)
    pane = csub.add_parser("pane", help="gaze.video_pane from gaze on shown targets")
    pane.add_argument("--points", required=True, help="CSV u_px,v_px,x_screen_px,y_screen_px")
    pane.add_argument("--image-size", default="640x480", metavar="WxH", help="camera image px")
    pane.set_defaults(func=cmd_pane)
    ws = csub.add_parser("workspace", help="controller.workspace from stylus/robot pairs")
    ws.add_argument("--points", required=True, help="CSV device xyz (m), world xyz (m)")
    ws.set_defaults(func=cmd_workspace)
    for sp in (cam, pane, ws):
        sp.add_argument("--write", required=True, metavar="FILE_OR_DIR", help="config to update")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _pair(text: str, what: str) -> tuple[int, int]:
    a, _, b = text.lower().partition("x")
    if not (a.isdigit() and b.isdigit()):
        raise ValueError(f"{what} {text!r}: expected NxM")
    return int(a), int(b)


def _images(args) -> list[Path]:
    paths: list[Path] = []
    for item in args.images:
        p = Path(item)
        paths.extend(
            sorted(q for q in p.iterdir() if q.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
            if p.is_dir()
            else [p]
        )  # noqa: E501
    return paths


def cmd_camera(args: argparse.Namespace) -> int:
    try:
        fx, fy, cx, cy = (float(v) for v in args.intrinsics.split(","))
        spec = BoardSpec(
            _pair(args.squares, "--squares"), args.square_m, args.marker_m, args.dictionary
        )
        poses = yaml.safe_load(Path(args.board_poses).read_text())
        poses = [np.asarray(p, float) for p in (poses if np.ndim(poses) == 3 else [poses])]
    except (ValueError, OSError, yaml.YAMLError) as exc:
        print(f"calibrate camera: {exc}", file=sys.stderr)
        return 2
    paths = _images(args)
    if len(poses) == 1:
        poses = poses * len(paths)
    views, used = [], []
    for path, pose in zip(paths, poses, strict=False):
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            print(f"calibrate camera: cannot read {path}", file=sys.stderr)
            return 2
        k = CameraIntrinsics(img.shape[1], img.shape[0], fx, fy, cx, cy)
        v = detect_board(img, spec, k)
        print(f"{path.name}: " + ("board not found" if v is None else
              f"{len(v.image_points_px)} corners, {v.reprojection_rms_px:.2f} px"))  # fmt: skip
        if v is not None:
            views.append(v)
            used.append(pose)
    if len(paths) != len(poses):
        print(f"calibrate camera: {len(paths)} images but {len(poses)} poses", file=sys.stderr)
        return 2
    try:
        res = world_from_camera(views, used, k)
    except ValueError as exc:
        print(f"calibrate camera: {exc}", file=sys.stderr)
        return 1
    print(f"reprojection error: {res.reprojection_rms_px:.3f} px RMS over {res.corners} corners "
          f"in {res.views} views")  # fmt: skip
    T = [[float(v) for v in row] for row in res.T_world_camera]
    for f in write_calibration(args.write, {"devices.depth.T_world_camera": T}):
        print(f"wrote devices.depth.T_world_camera to {f}")
    return 0


def _csv(path: str, cols: int) -> np.ndarray:
    data = np.genfromtxt(path, delimiter=",", comments="#", dtype=float)
    data = np.atleast_2d(data)
    if np.isnan(data[0]).all():  # a header row
        data = data[1:]
    if data.shape[1] != cols:
        raise ValueError(f"{path}: expected {cols} columns, got {data.shape[1]}")
    return data


def cmd_pane(args: argparse.Namespace) -> int:
    try:
        w, h = _pair(args.image_size, "--image-size")
        d = _csv(args.points, 4)
        fit = fit_video_pane(d[:, :2], d[:, 2:], image_width_px=w, image_height_px=h)
    except (ValueError, OSError) as exc:
        print(f"calibrate pane: {exc}", file=sys.stderr)
        return 1
    print(
        f"video pane: x {fit.x_px:.1f} y {fit.y_px:.1f} size {fit.width_px:.1f} x "
        f"{fit.height_px:.1f} px; residual {fit.rms_px:.2f} px RMS over {fit.points} points"
    )
    updates = {f"gaze.video_pane.{k}": v for k, v in fit.as_config(w, h).items()}
    for f in write_calibration(args.write, updates):
        print(f"wrote gaze.video_pane to {f}")
    return 0


def cmd_workspace(args: argparse.Namespace) -> int:
    try:
        d = _csv(args.points, 6)
        fit = fit_workspace(d[:, :3], d[:, 3:])
    except (ValueError, OSError) as exc:
        print(f"calibrate workspace: {exc}", file=sys.stderr)
        return 1
    print(f"workspace: scale {np.round(fit.scale, 4).tolist()}, world centre "
          f"{np.round(fit.world_center_m, 4).tolist()} m; residual {fit.rms_m * 1e3:.2f} mm RMS "
          f"over {fit.points} points")  # fmt: skip
    updates = {f"controller.workspace.{k}": v for k, v in fit.as_config().items()}
    for f in write_calibration(args.write, updates):
        print(f"wrote controller.workspace to {f}")
    return 0
