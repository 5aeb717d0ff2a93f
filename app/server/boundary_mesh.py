"""Triangle mesh of the safety boundary (SPEC section 6) for display.

The boundary is axisymmetric about the approach axis through the assist target. With
``h`` the height above the target along the axis and ``r`` the distance from it, the
allowed region's surface has three parts, all drawn here:

- the bottom disc: ``h = 0``, ``r <= S``;
- the funnel wall: ``0 <= h <= H``, ``r = S + h / tan(theta)``;
- the upper plane ring: ``h = H``, ``S + H / tan(theta) <= r <= that + ring_width_m``.

With ``H = 0`` the boundary is off and :func:`boundary_mesh` returns ``None``.
Vertices are in the world frame (metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BoundaryMesh:
    """Vertices (V, 3) float32, world frame, metres; faces (F, 3) uint32."""

    vertices_world_m: np.ndarray
    faces: np.ndarray


def orthonormal_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to ``axis`` and the normalised axis (u, v, a),
    right-handed (u x v = a)."""
    a = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"approach axis must be a non-zero finite vector, got {axis!r}")
    a = a / n
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, a)
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    return u, v, a


def boundary_mesh(
    *,
    target_world_m: tuple[float, float, float] | np.ndarray,
    approach_axis_world: tuple[float, float, float] | np.ndarray,
    bottom_radius_m: float,
    height_m: float,
    wall_angle_deg: float,
    ring_width_m: float = 0.03,
    segments: int = 48,
) -> BoundaryMesh | None:
    """Mesh of the boundary surface around ``target_world_m``; ``None`` when off (H = 0).

    Raises ``ValueError`` on a non-positive radius, a negative height or an angle outside
    (0, 90) deg, since a mesh of those would be meaningless rather than merely wrong.
    """
    s, h_top, theta = float(bottom_radius_m), float(height_m), float(wall_angle_deg)
    if not (math.isfinite(s) and s > 0.0):
        raise ValueError(f"bottom_radius_m must be > 0, got {bottom_radius_m!r}")
    if not (math.isfinite(h_top) and h_top >= 0.0):
        raise ValueError(f"height_m must be >= 0, got {height_m!r}")
    if not (math.isfinite(theta) and 0.0 < theta < 90.0):
        raise ValueError(f"wall_angle_deg must be in (0, 90), got {wall_angle_deg!r}")
    if segments < 3:
        raise ValueError(f"segments must be >= 3, got {segments}")
    if h_top == 0.0:
        return None
    u, v, a = orthonormal_basis(np.asarray(approach_axis_world, dtype=float))
    p = np.asarray(target_world_m, dtype=float).reshape(3)
    r_top = s + h_top / math.tan(math.radians(theta))
    r_out = r_top + ring_width_m
    phi = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    radial = np.cos(phi)[:, None] * u[None, :] + np.sin(phi)[:, None] * v[None, :]

    # rings of vertices: bottom (r=S, h=0), wall top (r=r_top, h=H), outer (r=r_out, h=H)
    bottom = p + s * radial
    top = p + r_top * radial + h_top * a
    outer = p + r_out * radial + h_top * a
    centre = p[None, :]
    verts = np.vstack([centre, bottom, top, outer])
    n = segments
    ib, it, io = 1, 1 + n, 1 + 2 * n
    faces = []
    for k in range(n):
        k1 = (k + 1) % n
        faces.append((0, ib + k, ib + k1))  # bottom disc fan
        faces.append((ib + k, it + k, it + k1))  # funnel wall
        faces.append((ib + k, it + k1, ib + k1))
        faces.append((it + k, io + k, io + k1))  # upper plane ring
        faces.append((it + k, io + k1, it + k1))
    return BoundaryMesh(
        vertices_world_m=verts.astype(np.float32),
        faces=np.asarray(faces, dtype=np.uint32),
    )
