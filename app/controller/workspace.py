"""Mapping between the stylus device frame and the world (robot base) frame.

Device frame (OpenHaptics): metres, x right, y up, z toward the operator, origin at the
device's workspace centre. World frame: robot base, metres, z up, x forward (away from
the operator, the camera's viewing direction), y to the operator's left.

    p_world = R_world_device @ (scale * (p_device - device_center)) + world_center

Camera-aligned rotation (:meth:`WorkspaceMapping.camera_aligned`, the configured
default): the stylus moves the tool the way the operator sees it in the camera image,
device x (right) -> the image's right, device y (up) -> the image's up, device z (toward
the operator) -> toward the camera, against its optical axis. So the device z axis is
the depth the operator cannot see, and the guidance weight ``d`` is 1.0 on it. The fixed
rotation (``DEFAULT_R_WORLD_DEVICE``, for a camera looking along world +x, level): device
x -> world -y, y -> +z, z -> -x.

Forces: a spring of stiffness ``k`` (N/m) acting on the *device* displacement is what
the hand feels. A world penetration vector ``e_world`` is ``e_device = M^-1 e_world``
with ``M = R diag(scale)``, so the device force is ``k M^-1 e_world`` -- i.e. a world
stiffness is the device stiffness divided by the scale. Forces expressed in world axes
for display are ``R f_device`` (rotation only; a force is not scaled).

The guidance field works in the device's normalized workspace: each device axis of the
usable box mapped to [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

Vec3 = tuple[float, float, float]

# Columns are the world images of device x, y, z.
DEFAULT_R_WORLD_DEVICE: tuple[Vec3, Vec3, Vec3] = (
    (0.0, 0.0, -1.0),
    (-1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
)


def _v3(v: Sequence[float], name: str) -> Vec3:
    if len(v) != 3:
        raise ValueError(f"{name} must have 3 components, got {len(v)}")
    out = (float(v[0]), float(v[1]), float(v[2]))
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name} = {out!r}: must be finite")
    return out


@dataclass(frozen=True, slots=True, kw_only=True)
class WorkspaceMapping:
    """Device frame <-> world frame and the normalized device workspace.

    Defaults fit a Geomagic Touch (usable box about 160 x 120 x 70 mm around its centre)
    and a tabletop workspace in front of the arm: scale 4 maps it to world
    x in [0.31, 0.59], y in [-0.32, 0.32], z in [0.0, 0.48] m (table at z = 0).
    """

    R_world_device: tuple[Vec3, Vec3, Vec3] = DEFAULT_R_WORLD_DEVICE
    scale: Vec3 = (4.0, 4.0, 4.0)  # world metres per device metre, per device axis
    device_center_m: Vec3 = (0.0, 0.0, 0.0)
    world_center_m: Vec3 = (0.45, 0.0, 0.24)
    device_half_extent_m: Vec3 = (0.08, 0.06, 0.035)  # usable box half sizes
    world_min_m: Vec3 = (0.31, -0.32, 0.0)  # robot commands are clamped to this box
    world_max_m: Vec3 = (0.59, 0.32, 0.48)
    # precomputed (derived in __post_init__)
    _m: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _minv: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rot = np.asarray(self.R_world_device, dtype=float)
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise ValueError("R_world_device must be a finite 3x3 matrix")
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0.0:
            raise ValueError(
                f"R_world_device = {rot.tolist()!r}: must be a rotation (orthonormal, det +1)"
            )
        sc = np.asarray(_v3(self.scale, "scale"))
        if np.any(sc <= 0.0):
            raise ValueError(f"scale = {sc.tolist()!r}: must be > 0 on every axis")
        he = np.asarray(_v3(self.device_half_extent_m, "device_half_extent_m"))
        if np.any(he <= 0.0):
            raise ValueError(f"device_half_extent_m = {he.tolist()!r}: must be > 0")
        _v3(self.device_center_m, "device_center_m")
        _v3(self.world_center_m, "world_center_m")
        lo = np.asarray(_v3(self.world_min_m, "world_min_m"))
        hi = np.asarray(_v3(self.world_max_m, "world_max_m"))
        if np.any(lo >= hi):
            raise ValueError(f"world_min_m {lo.tolist()} must be < world_max_m {hi.tolist()}")
        m = rot * sc[None, :]
        object.__setattr__(self, "_m", tuple(m.ravel().tolist()))
        object.__setattr__(self, "_minv", tuple(np.linalg.inv(m).ravel().tolist()))

    @classmethod
    def camera_aligned(
        cls, R_world_camera: Sequence[Sequence[float]], **kwargs: object
    ) -> WorkspaceMapping:
        """A mapping whose device axes are the camera's: device x -> the camera's x (the
        image's right), y -> against the camera's y (the image's up), z -> against its
        optical axis (toward the camera). ``R_world_camera`` is the rotation of
        ``T_world_camera`` in the OpenCV convention (x right, y down, z forward). Other
        fields as keywords."""
        rc = np.asarray(R_world_camera, dtype=float)
        if rc.shape != (3, 3) or not np.all(np.isfinite(rc)):
            raise ValueError("R_world_camera must be a finite 3x3 matrix")
        if not np.allclose(rc @ rc.T, np.eye(3), atol=1e-6) or np.linalg.det(rc) < 0.0:
            raise ValueError("R_world_camera must be a rotation (orthonormal, det +1)")
        rot = np.column_stack([rc[:, 0], -rc[:, 1], -rc[:, 2]])
        # re-orthonormalize exactly (the camera pose comes through float math)
        u, _, vt = np.linalg.svd(rot)
        rot = u @ vt
        r = tuple(tuple(float(v) for v in row) for row in rot)
        return cls(R_world_device=r, **kwargs)  # type: ignore[arg-type]

    @classmethod
    def facing_camera(
        cls, optical_axis_world: Sequence[float], **kwargs: object
    ) -> WorkspaceMapping:
        """A mapping whose device axes follow the camera the operator watches: device x
        (right) -> the camera's right, horizontal; y (up) -> world up; z (toward the
        operator) -> against the camera's viewing direction, horizontal. With the camera
        looking along world +x this is the default rotation. Other fields as keywords."""
        f = np.asarray(optical_axis_world, dtype=float)
        fh = np.array([f[0], f[1], 0.0])
        n = float(np.linalg.norm(fh))
        if not np.all(np.isfinite(f)) or n < 1e-9:
            raise ValueError(
                f"optical axis {tuple(optical_axis_world)!r}: needs a horizontal component"
            )
        fh /= n
        right = np.cross(fh, [0.0, 0.0, 1.0])
        rot = np.column_stack([right, [0.0, 0.0, 1.0], -fh])
        r = tuple(tuple(float(v) for v in row) for row in rot)
        return cls(R_world_device=r, **kwargs)  # type: ignore[arg-type]

    # ---- numpy-friendly public API ------------------------------------------------

    @property
    def matrix(self) -> np.ndarray:
        """``M = R_world_device @ diag(scale)`` (world m per device m)."""
        return np.asarray(self._m).reshape(3, 3)

    def device_to_world(self, p_device_m: Sequence[float]) -> Vec3:
        """Stylus position (device frame, m) -> world frame (m)."""
        m = self._m
        c = self.device_center_m
        w = self.world_center_m
        x = float(p_device_m[0]) - c[0]
        y = float(p_device_m[1]) - c[1]
        z = float(p_device_m[2]) - c[2]
        return (
            m[0] * x + m[1] * y + m[2] * z + w[0],
            m[3] * x + m[4] * y + m[5] * z + w[1],
            m[6] * x + m[7] * y + m[8] * z + w[2],
        )

    def world_to_device(self, p_world_m: Sequence[float]) -> Vec3:
        """World position (m) -> device frame (m)."""
        mi = self._minv
        c = self.device_center_m
        w = self.world_center_m
        x = float(p_world_m[0]) - w[0]
        y = float(p_world_m[1]) - w[1]
        z = float(p_world_m[2]) - w[2]
        return (
            mi[0] * x + mi[1] * y + mi[2] * z + c[0],
            mi[3] * x + mi[4] * y + mi[5] * z + c[1],
            mi[6] * x + mi[7] * y + mi[8] * z + c[2],
        )

    def velocity_device_to_world(self, v_device_m_s: Sequence[float]) -> Vec3:
        """Stylus velocity (device frame, m/s) -> world frame (m/s)."""
        m = self._m
        x, y, z = float(v_device_m_s[0]), float(v_device_m_s[1]), float(v_device_m_s[2])
        return (
            m[0] * x + m[1] * y + m[2] * z,
            m[3] * x + m[4] * y + m[5] * z,
            m[6] * x + m[7] * y + m[8] * z,
        )

    def displacement_world_to_device(self, e_world_m: Sequence[float]) -> Vec3:
        """World displacement (m) -> device displacement (m): ``M^-1 e``."""
        mi = self._minv
        x, y, z = float(e_world_m[0]), float(e_world_m[1]), float(e_world_m[2])
        return (
            mi[0] * x + mi[1] * y + mi[2] * z,
            mi[3] * x + mi[4] * y + mi[5] * z,
            mi[6] * x + mi[7] * y + mi[8] * z,
        )

    def force_device_to_world(self, f_device_n: Sequence[float]) -> Vec3:
        """A force in device axes expressed in world axes (N): ``R f`` (no scaling)."""
        r = self.R_world_device
        x, y, z = float(f_device_n[0]), float(f_device_n[1]), float(f_device_n[2])
        return (
            r[0][0] * x + r[0][1] * y + r[0][2] * z,
            r[1][0] * x + r[1][1] * y + r[1][2] * z,
            r[2][0] * x + r[2][1] * y + r[2][2] * z,
        )

    def force_world_to_device(self, f_world_n: Sequence[float]) -> Vec3:
        """A force in world axes expressed in device axes (N): ``R^T f``."""
        r = self.R_world_device
        x, y, z = float(f_world_n[0]), float(f_world_n[1]), float(f_world_n[2])
        return (
            r[0][0] * x + r[1][0] * y + r[2][0] * z,
            r[0][1] * x + r[1][1] * y + r[2][1] * z,
            r[0][2] * x + r[1][2] * y + r[2][2] * z,
        )

    def device_to_normalized(self, p_device_m: Sequence[float]) -> Vec3:
        """Device position (m) -> normalized workspace ([0, 1] per axis inside the usable
        box; outside it the value runs past 0 or 1, not clamped)."""
        c = self.device_center_m
        he = self.device_half_extent_m
        return (
            (float(p_device_m[0]) - c[0] + he[0]) / (2.0 * he[0]),
            (float(p_device_m[1]) - c[1] + he[1]) / (2.0 * he[1]),
            (float(p_device_m[2]) - c[2] + he[2]) / (2.0 * he[2]),
        )

    def world_to_normalized(self, p_world_m: Sequence[float]) -> Vec3:
        """World position (m) -> normalized device workspace."""
        return self.device_to_normalized(self.world_to_device(p_world_m))

    def normalized_scale_m(self) -> Vec3:
        """Device metres per normalized unit, per device axis (the box size)."""
        he = self.device_half_extent_m
        return (2.0 * he[0], 2.0 * he[1], 2.0 * he[2])

    def clamp_world(self, p_world_m: Sequence[float]) -> Vec3:
        """Clamp a world position (m) to the world workspace box."""
        lo = self.world_min_m
        hi = self.world_max_m
        return (
            min(max(float(p_world_m[0]), lo[0]), hi[0]),
            min(max(float(p_world_m[1]), lo[1]), hi[1]),
            min(max(float(p_world_m[2]), lo[2]), hi[2]),
        )

    def depth_axis_device(self, optical_axis_world: Sequence[float] = (1.0, 0.0, 0.0)) -> int:
        """Index of the device axis whose world image is most parallel to the camera's
        optical axis (world frame); the guidance ``d`` is 1.0 on it by default."""
        o = np.asarray(optical_axis_world, dtype=float)
        cols = np.asarray(self.R_world_device, dtype=float)
        return int(np.argmax(np.abs(cols.T @ o)))
