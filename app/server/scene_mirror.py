"""The viser scene: a mirror of the simulation plus the assistance overlays.

The console keeps its own ``MjModel``/``MjData`` copy. Each frame it sets ``qpos`` from
the snapshot, runs ``mj_kinematics`` and pushes every body pose (world frame) to viser
inside one ``server.atomic()`` block, so a frame lands whole. Meshes are converted once
(:mod:`app.server.mjcf_to_viser`). Overlays: the target, the gaze ray from the camera
through the gaze pixel into the scene, the safety boundary (rebuilt when the rendered
S, H, theta or the target change), the guidance force arrow at the tool, stylus and
proxy markers, and the camera frustum showing the camera image with the gaze drawn in.

Nothing here touches controller or simulation state: it only reads snapshots.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import logging  # noqa: E402
import math  # noqa: E402
import threading  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from app.gaze.target import project_world_to_image  # noqa: E402
from app.runtime.api import Snapshot  # noqa: E402
from app.server.boundary_mesh import boundary_mesh  # noqa: E402
from app.server.mjcf_to_viser import model_to_meshes  # noqa: E402

log = logging.getLogger(__name__)

BOUNDARY_RGB = (255, 120, 0)
TARGET_RGB = (255, 59, 48)
GAZE_RGB = (52, 199, 89)
FORCE_RGB = (0, 122, 255)
STYLUS_RGB = (90, 200, 250)
PROXY_RGB = (175, 82, 222)
FORCE_ARROW_M_PER_N = 0.15
_NO_SHADOW = {"cast_shadow": False, "receive_shadow": False}


@dataclass(frozen=True)
class PinholeCamera:
    """Camera of the mirror, OpenCV frame (x right, y down, z forward), image px."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    T_world_camera: np.ndarray  # 4x4

    def project(self, p_world_m) -> tuple[float, float] | None:
        return project_world_to_image(p_world_m, self, self.T_world_camera)

    def ray_world(self, u_px: float, v_px: float) -> tuple[np.ndarray, np.ndarray]:
        """(origin, unit direction) in the world frame of the ray through pixel (u, v)."""
        d_cam = np.array([(u_px - self.cx_px) / self.fx_px, (v_px - self.cy_px) / self.fy_px, 1.0])
        d = self.T_world_camera[:3, :3] @ d_cam
        return self.T_world_camera[:3, 3].copy(), d / np.linalg.norm(d)


def mujoco_camera(
    model: mujoco.MjModel, data: mujoco.MjData, cam_id: int, size_px: tuple[int, int]
) -> PinholeCamera:
    """The model's camera ``cam_id`` (after kinematics) as a pinhole of ``size_px``."""
    w, h = size_px
    fy = 0.5 * h / math.tan(math.radians(float(model.cam_fovy[cam_id])) / 2.0)
    r_mj = np.asarray(data.cam_xmat[cam_id], dtype=float).reshape(3, 3)
    # MuJoCo camera: x right, y up, looks along -z. OpenCV: y down, z forward.
    r_cv = r_mj @ np.diag([1.0, -1.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = r_cv
    T[:3, 3] = data.cam_xpos[cam_id]
    return PinholeCamera(w, h, fy, fy, w / 2.0, h / 2.0, T)


def rotmat_to_wxyz(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=float).reshape(9))
    return q


class SceneMirror:
    """Owns the viser scene nodes of one model. Every method that changes the scene
    (construction, ``update``, ``update_gaze``, ``set_camera_image``) runs on viser's
    event-loop thread (:mod:`app.server.viser_dispatch`); ``qpos_copy`` and ``camera``
    may be called from any thread."""

    def __init__(self, server, model: mujoco.MjModel, *, camera_size_px=(640, 480)) -> None:
        self._server = server
        self.model = model
        self.data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.data)
        mujoco.mj_camlight(model, self.data)  # camera poses are computed here, not above
        self._cam_id = 0 if model.ncam > 0 else -1
        self.camera_size_px = tuple(camera_size_px)
        self._lock = threading.Lock()
        self._qpos = self.data.qpos.copy()
        self._boundary_key = None
        self._force_key = None
        self._body_frames: dict[int, object] = {}
        self._build_static()
        # the poses last sent, per body of _body_frames (NaN: none yet)
        self._body_ids = np.fromiter(self._body_frames, dtype=np.intp)
        self._sent_xpos = np.full((len(self._body_ids), 3), np.nan)
        self._sent_xquat = np.full((len(self._body_ids), 4), np.nan)
        self._cam = self._camera_now()

    # ---- build ----------------------------------------------------------------------

    def _build_static(self) -> None:
        sc = self._server.scene
        sc.set_up_direction("+z")
        for body in model_to_meshes(self.model):
            root = f"/world/b{body.body_id}_{_safe(body.name)}"
            frame = sc.add_frame(root, show_axes=False)
            if body.body_id != 0:
                self._body_frames[body.body_id] = frame
            for g in body.geoms:
                r, gg, b, a = g.rgba
                sc.add_mesh_simple(
                    f"{root}/g{g.geom_id}",
                    g.vertices_body_m,
                    g.faces,
                    color=(int(255 * r), int(255 * gg), int(255 * b)),
                    opacity=None if a >= 0.999 else float(a),
                    flat_shading=False,
                    # no shadows: they cost most of the frame with software WebGL
                    cast_shadow=False,
                    receive_shadow=False,
                )
        self.target = sc.add_icosphere(
            "/overlay/target", radius=0.012, color=TARGET_RGB, **_NO_SHADOW
        )
        self.gaze_hit = sc.add_icosphere(
            "/overlay/gaze_point", radius=0.008, color=GAZE_RGB, **_NO_SHADOW
        )
        self.stylus = sc.add_icosphere(
            "/overlay/stylus", radius=0.01, color=STYLUS_RGB, **_NO_SHADOW
        )
        self.proxy = sc.add_icosphere("/overlay/proxy", radius=0.008, color=PROXY_RGB, **_NO_SHADOW)
        self.gaze_ray = sc.add_line_segments(
            "/overlay/gaze_ray", np.zeros((1, 2, 3), dtype=np.float32), GAZE_RGB, thickness=0.002
        )
        # the 3D view says so too whenever the data is simulated
        self.sim_label = sc.add_label(
            "/overlay/simulation_label",
            "SIMULATION",
            position=self._label_position(),
            visible=False,
        )
        self.boundary = None
        self.force = None
        self.frustum = None
        if self._cam_id >= 0:
            cam = self._camera_now()
            self.frustum = sc.add_camera_frustum(
                "/overlay/camera",
                fov=math.radians(float(self.model.cam_fovy[self._cam_id])),
                aspect=self.camera_size_px[0] / self.camera_size_px[1],
                scale=0.06,
                thickness=0.002,
                color=(60, 60, 60),
                wxyz=rotmat_to_wxyz(cam.T_world_camera[:3, :3]),
                position=cam.T_world_camera[:3, 3],
            )

    def _label_position(self) -> np.ndarray:
        """Above the middle of the scene's extent."""
        stat = self.model.stat
        return np.asarray(stat.center, dtype=float) + np.array([0.0, 0.0, 0.6 * stat.extent])

    # ---- per frame ------------------------------------------------------------------

    def camera(self) -> PinholeCamera | None:
        """The camera as of the last mirrored qpos (any thread: built once per frame,
        never from ``data`` while a frame updates it)."""
        return self._cam

    def _camera_now(self) -> PinholeCamera | None:
        if self._cam_id < 0:
            return None
        return mujoco_camera(self.model, self.data, self._cam_id, self.camera_size_px)

    def qpos_copy(self) -> np.ndarray:
        with self._lock:
            return self._qpos.copy()

    def update(self, snap: Snapshot) -> None:
        """Mirror one snapshot into the scene (one atomic batch)."""
        if snap.qpos is not None and len(snap.qpos) == self.model.nq:
            self.data.qpos[:] = snap.qpos
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
            with self._lock:
                self._qpos[:] = snap.qpos
            self._cam = self._camera_now()
        cam = self._cam
        with self._server.atomic():
            self._update_bodies()
            self._update_overlays(snap, cam)
            self._update_gaze(snap, cam)

    def _update_bodies(self) -> None:
        """Each body that moved since its pose was last sent. viser would drop an
        unchanged pose itself, but only after an ``np.allclose`` per pose and setter:
        that was most of viser's event-loop time in a still scene (py-spy, issue #12).
        One comparison of all poses, with viser's own tolerance, instead."""
        xpos, xquat = self.data.xpos[self._body_ids], self.data.xquat[self._body_ids]
        moved = ~(
            np.isclose(xpos, self._sent_xpos).all(axis=1)
            & np.isclose(xquat, self._sent_xquat).all(axis=1)
        )
        frames = self._body_frames
        for i in np.flatnonzero(moved):
            frame = frames[int(self._body_ids[i])]
            frame.position = xpos[i]
            frame.wxyz = xquat[i]
        self._sent_xpos[moved], self._sent_xquat[moved] = xpos[moved], xquat[moved]

    def update_gaze(self, snap: Snapshot) -> None:
        """Only the gaze ray and its hit point (sent the moment a new gaze sample
        arrives, between the full frames)."""
        with self._server.atomic():
            self._update_gaze(snap, self._cam)

    def _update_gaze(self, snap: Snapshot, cam: PinholeCamera | None) -> None:
        # gaze ray: from the camera through the gaze pixel to the first surface it hits
        hit = None
        if cam is not None and snap.gaze_px is not None and snap.gaze_valid:
            origin, d = cam.ray_world(*snap.gaze_px)
            geomid = np.zeros(1, dtype=np.int32)
            dist = mujoco.mj_ray(self.model, self.data, origin, d, None, 1, -1, geomid)
            end = origin + d * (dist if dist > 0 else 2.0)
            hit = end if dist > 0 else None
            self.gaze_ray.points = np.array([[origin, end]], dtype=np.float32)
            self.gaze_ray.visible = True
        else:
            self.gaze_ray.visible = False
        self.gaze_hit.visible = hit is not None
        if hit is not None:
            self.gaze_hit.position = hit

    def _update_overlays(self, snap: Snapshot, cam: PinholeCamera | None) -> None:
        sc = self._server.scene
        self.sim_label.visible = bool(snap.simulated)
        tgt = snap.target_world_m
        self.target.visible = tgt is not None
        if tgt is not None:
            self.target.position = tgt
        self.stylus.position = snap.stylus_world_m
        self.proxy.position = snap.proxy_world_m
        # boundary: the mesh is built around the origin and placed at the target, so a
        # jittering target only moves the node; the mesh is rebuilt only when S, H, theta
        # or the axis change by 1 mm / 0.5 deg (they ramp at the render rate limit)
        b = snap.boundary_rendered or {}
        key = None
        if tgt is not None and snap.mode == "boundary" and b.get("height_m", 0.0) > 1e-3:
            key = (
                round(b.get("bottom_radius_m", 0.03), 3),
                round(b["height_m"], 3),
                round(2.0 * b.get("wall_angle_deg", 45.0)) / 2.0,
                tuple(round(x, 3) for x in snap.approach_axis_world),
            )
        if key is None:
            if self.boundary is not None:
                self.boundary.visible = False
        else:
            if key != self._boundary_key:
                mesh = boundary_mesh(
                    target_world_m=(0.0, 0.0, 0.0),
                    approach_axis_world=snap.approach_axis_world,
                    bottom_radius_m=max(key[0], 1e-3),
                    height_m=key[1],
                    wall_angle_deg=min(max(key[2], 1.0), 89.0),
                )
                self.boundary = sc.add_mesh_simple(
                    "/overlay/boundary",
                    mesh.vertices_world_m,
                    mesh.faces,
                    color=BOUNDARY_RGB,
                    opacity=0.45,
                    side="double",
                    position=tgt,
                    **_NO_SHADOW,
                )
            self.boundary.position = tgt
            self.boundary.visible = True
        self._boundary_key = key
        # guidance force arrow at the tool (world frame, 15 cm per N)
        f = np.asarray(snap.guidance_force_world_n, dtype=float)
        fkey = tuple(np.round(f, 3)) + tuple(np.round(snap.tool_world_m, 3))
        if fkey != self._force_key:
            self._force_key = fkey
            if float(np.linalg.norm(f)) < 1e-3:
                if self.force is not None:
                    self.force.visible = False
            else:
                p0 = np.asarray(snap.tool_world_m, dtype=float)
                self.force = sc.add_arrows(
                    "/overlay/force",
                    np.array([[p0, p0 + f * FORCE_ARROW_M_PER_N]], dtype=np.float32),
                    FORCE_RGB,
                    shaft_radius=0.003,
                    head_radius=0.008,
                    head_length=0.015,
                )

    def set_camera_image(self, image_rgb: np.ndarray) -> None:
        frustum = self.frustum
        if frustum is None:
            return
        try:
            frustum.image = image_rgb
        except RuntimeError as exc:  # removed under us (a scene reset): stop using it
            self.frustum = None
            log.warning("camera frustum gone; the image stays in the panels: %s", exc)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "_-" else "_" for ch in name)


def draw_gaze_overlay(image_rgb: np.ndarray, gaze_px, target_px, scale: float = 1.0) -> np.ndarray:
    """A copy of the camera image with the gaze (green ring) and target (red cross)."""
    import cv2

    img = np.ascontiguousarray(image_rgb).copy()
    # sized by the image (about 1/16 and 1/24 of its width), so the marks stay readable
    # in the console's camera panel (shown about 280 px wide)
    w = img.shape[1]
    cross, ring, thick = max(18, w // 16), max(10, w // 24), max(2, w // 160)
    if target_px is not None:
        x, y = int(target_px[0] * scale), int(target_px[1] * scale)
        cv2.drawMarker(img, (x, y), TARGET_RGB, cv2.MARKER_CROSS, cross, thick + 1)
    if gaze_px is not None:
        x, y = int(gaze_px[0] * scale), int(gaze_px[1] * scale)
        cv2.circle(img, (x, y), ring, GAZE_RGB, thick + 1)
    return img
