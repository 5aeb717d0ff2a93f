"""Camera-to-robot extrinsics (``T_world_camera``) from a ChArUco board (OpenCV).

The board is seen at one or more poses known in the world (robot base) frame
``T_world_board`` (e.g. laid at a measured spot on the table, or held by the arm's
gripper at known tool poses). Each image gives the board's pose in the camera
(``solvePnP`` on the interpolated ChArUco corners); each pair gives one estimate of
``T_world_camera = T_world_board @ inv(T_camera_board)``. The estimates are combined
(chordal mean of the rotations, mean of the translations) and the result is judged by
its reprojection error: every detected corner, taken from its known world position
through the one ``T_world_camera`` and the intrinsics, against where it was seen (RMS,
px).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from app.devices.base import CameraIntrinsics

DICTIONARIES = ("DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_APRILTAG_36h11")


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: ``squares`` (x, y) chessboard squares, their side and the
    markers' side (m), the ArUco dictionary. Board frame: origin at the top-left
    chessboard corner, x along the first row, y down the columns, z into the board."""

    squares: tuple[int, int] = (7, 5)
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if min(self.squares) < 2:
            raise ValueError(f"board squares {self.squares}: need at least 2 x 2")
        if not 0.0 < self.marker_m < self.square_m:
            raise ValueError("marker_m must be positive and smaller than square_m")
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"dictionary {self.dictionary!r}: one of {DICTIONARIES}")

    def board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square_m, self.marker_m, d)


@dataclass(frozen=True)
class BoardView:
    """One image's detection: board pose in the camera and the corners used."""

    T_camera_board: np.ndarray  # 4x4
    object_points_board_m: np.ndarray  # Nx3
    image_points_px: np.ndarray  # Nx2
    reprojection_rms_px: float


@dataclass(frozen=True)
class ExtrinsicsResult:
    T_world_camera: np.ndarray
    reprojection_rms_px: float
    views: int
    corners: int


def camera_matrix(k: CameraIntrinsics) -> np.ndarray:
    return np.array([[k.fx_px, 0.0, k.cx_px], [0.0, k.fy_px, k.cy_px], [0.0, 0.0, 1.0]])


def _to_T(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float))[0]
    T[:3, 3] = np.asarray(tvec, float).ravel()
    return T


def detect_board(
    image: np.ndarray,
    spec: BoardSpec,
    intrinsics: CameraIntrinsics,
    dist_coeffs: np.ndarray | None = None,
    *,
    min_corners: int = 6,
) -> BoardView | None:
    """The board's pose in one image (grey or RGB), or None when too few corners."""
    board = spec.board()
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ids is None or len(ids) < min_corners:
        return None
    obj, img = board.matchImagePoints(corners, ids)
    obj, img = obj.reshape(-1, 3), img.reshape(-1, 2)
    # corners on one line fix no pose: PnP would return garbage
    if np.linalg.matrix_rank(obj[:, :2] - obj[:, :2].mean(axis=0), tol=0.5 * spec.square_m) < 2:
        return None
    K = camera_matrix(intrinsics)
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, float)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    return BoardView(_to_T(rvec, tvec), obj, img, rms)


def mean_rigid(transforms: list[np.ndarray]) -> np.ndarray:
    """Chordal mean of the rotations (SVD projection of their sum), mean translation."""
    R_sum = sum(T[:3, :3] for T in transforms)
    U, _, Vt = np.linalg.svd(R_sum)
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = np.mean([T[:3, 3] for T in transforms], axis=0)
    return out


def world_from_camera(
    views: list[BoardView],
    T_world_board: list[np.ndarray],
    intrinsics: CameraIntrinsics,
    dist_coeffs: np.ndarray | None = None,
) -> ExtrinsicsResult:
    """``T_world_camera`` from board views and the board's world pose in each."""
    if not views:
        raise ValueError("no image showed the board: check the board spec and lighting")
    if len(views) != len(T_world_board):
        raise ValueError(f"{len(views)} views but {len(T_world_board)} board poses")
    estimates = [
        np.asarray(Twb, float) @ np.linalg.inv(v.T_camera_board)
        for v, Twb in zip(views, T_world_board, strict=True)
    ]
    T_wc = mean_rigid(estimates)
    T_cw = np.linalg.inv(T_wc)
    K = camera_matrix(intrinsics)
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, float)
    err2, n = 0.0, 0
    for v, Twb in zip(views, T_world_board, strict=True):
        T_cb = T_cw @ np.asarray(Twb, float)
        rvec = cv2.Rodrigues(T_cb[:3, :3])[0]
        proj, _ = cv2.projectPoints(v.object_points_board_m, rvec, T_cb[:3, 3], K, dist)
        err2 += float(np.sum((proj.reshape(-1, 2) - v.image_points_px) ** 2))
        n += len(v.image_points_px)
    return ExtrinsicsResult(T_wc, float(np.sqrt(err2 / n)), len(views), n)


def render_board_view(
    spec: BoardSpec,
    intrinsics: CameraIntrinsics,
    T_camera_board: np.ndarray,
    *,
    board_px_per_m: float = 4000.0,
    margin_squares: float = 0.5,
) -> np.ndarray:
    """A grey image of the board seen at ``T_camera_board`` by a pinhole camera (for
    tests and for checking a board spec): the board's printed image warped by the plane
    homography ``K [r1 r2 t]``. White around the board."""
    nx, ny = spec.squares
    margin = margin_squares * spec.square_m
    w_m, h_m = nx * spec.square_m + 2 * margin, ny * spec.square_m + 2 * margin
    wpx, hpx = int(round(w_m * board_px_per_m)), int(round(h_m * board_px_per_m))
    mpx = int(round(margin * board_px_per_m))
    art = spec.board().generateImage((wpx, hpx), marginSize=mpx, borderBits=1)
    # board-image px -> board-frame metres (origin at the first chessboard corner)
    S = np.array([[1 / board_px_per_m, 0, -margin], [0, 1 / board_px_per_m, -margin], [0, 0, 1]])
    T = np.asarray(T_camera_board, float)
    H = camera_matrix(intrinsics) @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ S
    size = (intrinsics.width_px, intrinsics.height_px)
    return cv2.warpPerspective(art, H, size, flags=cv2.INTER_AREA, borderValue=255)
