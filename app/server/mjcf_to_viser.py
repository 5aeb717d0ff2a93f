"""Convert a MuJoCo model's visible geoms into plain triangle meshes for viser.

Done once at start. Each geom becomes a mesh whose vertices are already in its body's
frame (the geom's own pose in the body is baked in), so the live mirror only has to set
one pose per body (``data.xpos``/``data.xquat``, world frame) each frame.

Supported geom types: plane (finite; an infinite plane is drawn ``plane_half_size_m``
wide), sphere, capsule, ellipsoid, cylinder, box, mesh. Height fields and SDFs are
skipped. Geoms that are fully transparent or in a hidden group (>= ``max_group``) are
skipped: they are collision-only in most models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GeomMesh:
    """One geom as a triangle mesh in its body's frame (metres)."""

    geom_id: int
    name: str
    vertices_body_m: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) uint32
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class BodyMeshes:
    """All visible geoms of one body; ``body_id`` 0 is the world (static)."""

    body_id: int
    name: str
    geoms: tuple[GeomMesh, ...]


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised here)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def uv_sphere(radius: float, *, n_lat: int = 12, n_lon: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere centred at the origin."""
    verts = [(0.0, 0.0, radius)]
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for j in range(n_lon):
            ph = 2 * math.pi * j / n_lon
            verts.append(
                (
                    radius * math.sin(th) * math.cos(ph),
                    radius * math.sin(th) * math.sin(ph),
                    radius * math.cos(th),
                )
            )
    verts.append((0.0, 0.0, -radius))
    faces = []
    for j in range(n_lon):
        faces.append((0, 1 + j, 1 + (j + 1) % n_lon))
    for i in range(n_lat - 2):
        r0, r1 = 1 + i * n_lon, 1 + (i + 1) * n_lon
        for j in range(n_lon):
            j1 = (j + 1) % n_lon
            faces.append((r0 + j, r1 + j, r1 + j1))
            faces.append((r0 + j, r1 + j1, r0 + j1))
    last = len(verts) - 1
    r0 = 1 + (n_lat - 2) * n_lon
    for j in range(n_lon):
        faces.append((r0 + j, last, r0 + (j + 1) % n_lon))
    return np.asarray(verts, dtype=float), np.asarray(faces, dtype=np.int64)


def capsule(radius: float, half_length: float, *, n_lat: int = 12, n_lon: int = 20):
    """A capsule along z: a UV sphere whose upper half is moved up and lower half down."""
    v, f = uv_sphere(radius, n_lat=n_lat, n_lon=n_lon)
    v = v.copy()
    v[:, 2] += np.where(v[:, 2] >= 0.0, half_length, -half_length)
    return v, f


def cylinder(radius: float, half_height: float, *, n: int = 24):
    """A closed cylinder along z."""
    ph = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([radius * np.cos(ph), radius * np.sin(ph)], axis=1)
    top = np.column_stack([ring, np.full(n, half_height)])
    bot = np.column_stack([ring, np.full(n, -half_height)])
    verts = np.vstack([top, bot, [[0, 0, half_height], [0, 0, -half_height]]])
    ct, cb = 2 * n, 2 * n + 1
    faces = []
    for j in range(n):
        j1 = (j + 1) % n
        faces += [(j, n + j, n + j1), (j, n + j1, j1), (ct, j, j1), (cb, n + j1, n + j)]
    return verts, np.asarray(faces, dtype=np.int64)


def box(half: np.ndarray):
    """An axis-aligned box of half-sizes ``half``."""
    hx, hy, hz = (float(x) for x in half)
    verts = np.array(
        [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    )
    # vertex index = 4*ix + 2*iy + iz
    faces = [
        (0, 1, 3), (0, 3, 2),  # -x
        (4, 6, 7), (4, 7, 5),  # +x
        (0, 4, 5), (0, 5, 1),  # -y
        (2, 3, 7), (2, 7, 6),  # +y
        (0, 2, 6), (0, 6, 4),  # -z
        (1, 5, 7), (1, 7, 3),  # +z
    ]  # fmt: skip
    return verts, np.asarray(faces, dtype=np.int64)


def geom_local_mesh(model, geom_id: int, *, plane_half_size_m: float = 1.0):
    """(vertices, faces) of a geom in its own frame, or None if its type is unsupported."""
    import mujoco

    gt = mujoco.mjtGeom
    t = int(model.geom_type[geom_id])
    size = np.asarray(model.geom_size[geom_id], dtype=float)
    if t == gt.mjGEOM_PLANE:
        hx = size[0] if size[0] > 0 else plane_half_size_m
        hy = size[1] if size[1] > 0 else plane_half_size_m
        v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], dtype=float)
        return v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    if t == gt.mjGEOM_SPHERE:
        return uv_sphere(size[0])
    if t == gt.mjGEOM_CAPSULE:
        return capsule(size[0], size[1])
    if t == gt.mjGEOM_ELLIPSOID:
        v, f = uv_sphere(1.0)
        return v * size[None, :], f
    if t == gt.mjGEOM_CYLINDER:
        return cylinder(size[0], size[1])
    if t == gt.mjGEOM_BOX:
        return box(size)
    if t == gt.mjGEOM_MESH:
        mid = int(model.geom_dataid[geom_id])
        if mid < 0:
            return None
        va, vn = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
        fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
        v = np.asarray(model.mesh_vert[va : va + vn], dtype=float)
        f = np.asarray(model.mesh_face[fa : fa + fn], dtype=np.int64)
        return v, f
    return None


def geom_rgba(model, geom_id: int) -> tuple[float, float, float, float]:
    """The geom's colour: its material's when it has one and no colour of its own."""
    rgba = np.asarray(model.geom_rgba[geom_id], dtype=float)
    mat = int(model.geom_matid[geom_id])
    default = np.allclose(rgba, (0.5, 0.5, 0.5, 1.0))
    if mat >= 0 and default:
        rgba = np.asarray(model.mat_rgba[mat], dtype=float)
    return tuple(float(x) for x in rgba)  # type: ignore[return-value]


def model_to_meshes(
    model, *, max_group: int = 3, plane_half_size_m: float = 1.0
) -> list[BodyMeshes]:
    """Every visible geom of ``model`` as a mesh in its body's frame, grouped by body."""
    import mujoco

    by_body: dict[int, list[GeomMesh]] = {}
    for g in range(model.ngeom):
        if int(model.geom_group[g]) >= max_group:
            continue
        rgba = geom_rgba(model, g)
        if rgba[3] <= 0.0:
            continue
        local = geom_local_mesh(model, g, plane_half_size_m=plane_half_size_m)
        if local is None:
            continue
        v, f = local
        rot = quat_wxyz_to_matrix(model.geom_quat[g])
        v_body = v @ rot.T + np.asarray(model.geom_pos[g], dtype=float)[None, :]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        by_body.setdefault(int(model.geom_bodyid[g]), []).append(
            GeomMesh(
                geom_id=g,
                name=name,
                vertices_body_m=v_body.astype(np.float32),
                faces=f.astype(np.uint32),
                rgba=rgba,
            )
        )
    out = []
    for b in sorted(by_body):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        out.append(BodyMeshes(body_id=b, name=name, geoms=tuple(by_body[b])))
    return out
