"""Gaze pixel -> 3D target in the world (robot base) frame (SPEC section 4).

Frames and units:

- Image: the depth camera's image (depth registered to colour), px, OpenCV convention:
  pixel centres at integer coordinates, u right, v down; pixel ``(i, j)`` spans
  ``[i - 0.5, i + 0.5) x [j - 0.5, j + 0.5)``.
- Camera: metres, OpenCV axes (x right, y down, z forward along the optical axis); depth
  is the z coordinate (not the ray length), 0 or non-finite = invalid.
- World: metres, z up; ``T_world_camera`` (4x4) maps camera-frame points to the world.

The pipeline: robust depth (median of the valid pixels within ``neighbourhood_radius_px``
of the gaze pixel) -> pinhole deprojection with (fx, fy, cx, cy) -> world frame. Optional
filters from the paper's future work drop fixations near the end effector's projected
pixel and fixations on the bare support plane (no object there). No valid depth: no
target (None); the caller keeps its previous target.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from app.devices.base import CameraIntrinsics

DepthPatchFn = Callable[[float, float, int], np.ndarray]
TargetReason = Literal["ok", "outside_image", "end_effector", "no_depth", "no_object"]


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetConfig:
    """Options of :class:`GazeTargeter`.

    - ``neighbourhood_radius_px``: depth is read from the pixels within this radius (px).
    - ``ee_exclusion_radius_px``: drop fixations within this distance (image px) of the end
      effector's projected pixel; None = off.
    - ``support_z_m`` and ``min_height_m``: require an object: the target's world height
      must be at least ``support_z_m + min_height_m`` (metres, world z up); None = off
      (set both or neither).
    """

    neighbourhood_radius_px: int = 2
    ee_exclusion_radius_px: float | None = None
    support_z_m: float | None = None
    min_height_m: float | None = None

    def __post_init__(self) -> None:
        r = self.neighbourhood_radius_px
        if not (isinstance(r, int) and 0 <= r <= 50):
            raise ValueError(
                f"TargetConfig.neighbourhood_radius_px must be an int in [0, 50], got {r!r}"
            )
        e = self.ee_exclusion_radius_px
        if e is not None and not (math.isfinite(e) and e >= 0):
            raise ValueError(f"TargetConfig.ee_exclusion_radius_px must be >= 0 or None, got {e!r}")
        if (self.support_z_m is None) != (self.min_height_m is None):
            raise ValueError(
                "TargetConfig.support_z_m and min_height_m must be set together (or both None), "
                f"got support_z_m={self.support_z_m!r}, min_height_m={self.min_height_m!r}"
            )
        if self.support_z_m is not None and not math.isfinite(self.support_z_m):
            raise ValueError(f"TargetConfig.support_z_m must be finite, got {self.support_z_m!r}")
        if self.min_height_m is not None and not (
            math.isfinite(self.min_height_m) and self.min_height_m >= 0
        ):
            raise ValueError(f"TargetConfig.min_height_m must be >= 0, got {self.min_height_m!r}")


@dataclass(frozen=True, slots=True)
class TargetResult:
    """A target (world frame, metres) or None, and why."""

    p_world_m: np.ndarray | None
    reason: TargetReason
    depth_m: float = math.nan


def robust_depth_m(patch: np.ndarray) -> float:
    """Median of the valid (finite, > 0) depths of a patch (metres); NaN if none.

    Plain floats: a patch is a dozen pixels at each gaze sample, where numpy's masking
    and median cost ~15 us; the value is numpy's (the middle one, or the mean of the two
    middle ones)."""
    vals = sorted(v for v in np.asarray(patch, dtype=float).ravel().tolist() if 0.0 < v < math.inf)
    n = len(vals)
    if n == 0:
        return math.nan
    if n % 2:
        return vals[n // 2]
    return (vals[n // 2 - 1] + vals[n // 2]) / 2.0


def depth_patch_from_image(depth_m: np.ndarray) -> DepthPatchFn:
    """A ``depth_patch(u, v, radius_px)`` over a full depth frame (HxW metres, 0 = invalid):
    the pixels whose centres lie within ``radius_px`` of the nearest pixel to (u, v);
    empty outside the image."""
    depth = np.asarray(depth_m, dtype=float)
    if depth.ndim != 2:
        raise ValueError(f"depth image must be HxW, got shape {depth.shape}")
    h, w = depth.shape

    def patch(u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray:
        if not (math.isfinite(u_px) and math.isfinite(v_px)):
            return np.empty(0)
        uc, vc = int(round(u_px)), int(round(v_px))
        u0, u1 = max(uc - radius_px, 0), min(uc + radius_px + 1, w)
        v0, v1 = max(vc - radius_px, 0), min(vc + radius_px + 1, h)
        if u0 >= u1 or v0 >= v1:
            return np.empty(0)
        block = depth[v0:v1, u0:u1]
        vv, uu = np.mgrid[v0:v1, u0:u1]
        mask = (uu - uc) ** 2 + (vv - vc) ** 2 <= radius_px * radius_px
        return block[mask]

    return patch


def _check_transform(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_world_camera must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]) or not np.allclose(
        R @ R.T, np.eye(3), atol=1e-6
    ):
        raise ValueError(
            "T_world_camera must be a rigid transform (orthonormal rotation, last row 0 0 0 1)"
        )
    if np.linalg.det(R) < 0:
        raise ValueError("T_world_camera's rotation must be proper (det +1), got a reflection")
    return T.copy()


def project_world_to_image(
    p_world_m, intrinsics, T_world_camera: np.ndarray
) -> tuple[float, float] | None:
    """World point (m) -> image px (u, v) through a pinhole camera (OpenCV frame: x right,
    y down, z forward), or None unless it lies in front of the camera. ``intrinsics`` is
    anything with ``fx_px, fy_px, cx_px, cy_px``. The pixel may lie outside the image."""
    T = np.asarray(T_world_camera, dtype=float)
    p_cam = T[:3, :3].T @ (np.asarray(p_world_m, dtype=float).reshape(3) - T[:3, 3])
    if not p_cam[2] > 1e-6:  # also refuses NaN
        return None
    k = intrinsics
    return (
        float(k.fx_px * p_cam[0] / p_cam[2] + k.cx_px),
        float(k.fy_px * p_cam[1] / p_cam[2] + k.cy_px),
    )


class GazeTargeter:
    """Turns a gaze point on the camera image into a world-frame target (see module doc)."""

    def __init__(
        self,
        *,
        intrinsics: CameraIntrinsics,
        T_world_camera: np.ndarray,
        config: TargetConfig | None = None,
    ) -> None:
        k = intrinsics
        if not (k.fx_px > 0 and k.fy_px > 0 and k.width_px > 0 and k.height_px > 0):
            raise ValueError(
                f"camera intrinsics must have positive size and focal lengths, got {k}"
            )
        self.intrinsics = intrinsics
        self.T_world_camera = _check_transform(T_world_camera)
        self.config = config if config is not None else TargetConfig()

    def in_image(self, u_px: float, v_px: float) -> bool:
        k = self.intrinsics
        return (
            math.isfinite(u_px)
            and math.isfinite(v_px)
            and -0.5 <= u_px < k.width_px - 0.5
            and -0.5 <= v_px < k.height_px - 0.5
        )

    def deproject(self, u_px: float, v_px: float, depth_m: float) -> np.ndarray:
        """Image px + depth (m, along the optical axis) -> world-frame point (m)."""
        k = self.intrinsics
        p_cam = np.array(
            [(u_px - k.cx_px) / k.fx_px * depth_m, (v_px - k.cy_px) / k.fy_px * depth_m, depth_m]
        )
        return self.T_world_camera[:3, :3] @ p_cam + self.T_world_camera[:3, 3]

    def project_world_to_image(self, p_world_m) -> tuple[float, float] | None:
        """World point (m) -> image px (u, v), or None if it is not in front of the camera.
        The pixel may lie outside the image."""
        return project_world_to_image(p_world_m, self.intrinsics, self.T_world_camera)

    def target_with_reason(
        self,
        u_px: float,
        v_px: float,
        depth_patch: DepthPatchFn,
        *,
        end_effector_px: tuple[float, float] | None = None,
    ) -> TargetResult:
        """Like :meth:`target_from_image_px`, and says why there is no target."""
        if not self.in_image(u_px, v_px):
            return TargetResult(None, "outside_image")
        cfg = self.config
        if cfg.ee_exclusion_radius_px is not None and end_effector_px is not None:
            eu, ev = end_effector_px
            if math.hypot(u_px - eu, v_px - ev) <= cfg.ee_exclusion_radius_px:
                return TargetResult(None, "end_effector")
        depth = robust_depth_m(depth_patch(u_px, v_px, cfg.neighbourhood_radius_px))
        if not math.isfinite(depth):
            return TargetResult(None, "no_depth")
        p_world = self.deproject(u_px, v_px, depth)
        if cfg.support_z_m is not None and p_world[2] < cfg.support_z_m + cfg.min_height_m:
            return TargetResult(None, "no_object", depth)
        return TargetResult(p_world, "ok", depth)

    def target_from_image_px(
        self,
        u_px: float,
        v_px: float,
        depth_patch: DepthPatchFn,
        *,
        end_effector_px: tuple[float, float] | None = None,
    ) -> np.ndarray | None:
        """The world-frame target (metres, shape (3,)) under image pixel (u, v), or None when
        there is no valid depth there or a filter drops it. ``depth_patch(u, v, radius_px)``
        returns the depths (m, 0 = invalid) around (u, v), e.g. ``DepthCamera.depth_patch``."""
        return self.target_with_reason(
            u_px, v_px, depth_patch, end_effector_px=end_effector_px
        ).p_world_m
